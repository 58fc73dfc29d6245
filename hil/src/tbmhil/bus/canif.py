# SPDX-License-Identifier: Apache-2.0
"""The CAN interface of `tbm-hil run`: python-can's interface, channel and bit rates (docs/real-bus.md).

What the command line gives (--interface, --channel, --bitrate, --data-bitrate; --bus IFACE is
``--interface socketcan --channel IFACE``) goes to python-can's own configuration resolution,
``can.util.load_config``, which fills in the rest in python-can's order: ``can.rc``, the environment
(CAN_INTERFACE, CAN_CHANNEL, CAN_BITRATE, CAN_CONFIG as JSON, with a ``_CONTEXT`` suffix for
--can-context), then the config files (/etc/can.conf, ~/can.conf, ~/.can, ~/.canrc on Linux; can.ini
on Windows), section ``[default]`` or ``[CONTEXT]``. Every key it returns beyond those four is passed
to ``can.Bus`` unchanged (e.g. pcan's ``f_clock_mhz``/``nom_brp``... or kvaser's ``sjw``). Only when
no source names an interface does this module choose one: SocketCAN on vcan0, the harness's
default before it spoke any other interface.

The agent daemon (tbm-agent) speaks SocketCAN only (firmware/port/linux), so on every other interface
the agents must be on that bus already (--attach: drive controllers, MCU boards, PIL images).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

SOCKETCAN = "socketcan"
DEFAULT_CHANNEL = "vcan0"
#: Interfaces whose bit rates the operating system sets (`ip link`), not the bus's constructor.
KERNEL_BITRATE = (SOCKETCAN,)
#: The keys python-can's pcan interface needs for CAN FD (its PcanBus docstring): a clock and both
#: phases' prescaler and segments, or a ``timing`` (can.BitTimingFd); ``bitrate`` covers classic only.
PCAN_FD_KEYS = ("nom_brp", "nom_tseg1", "nom_tseg2", "nom_sjw", "data_brp", "data_tseg1", "data_tseg2", "data_sjw")
#: Interfaces that take CAN FD bit rates as a can.BitTimingFd (``timing``): pcan needs one (or the keys above),
#: kvaser has presets only for some data rates (its BITRATE_FD: 0.5, 1, 2, 4, 8 Mbit/s; not 5). For them an FD
#: run with a --bitrate and no timing of its own gets one computed by python-can (BitTimingFd.from_sample_point)
#: at the clock both accept and the sample points of docs/real-bus.md.
TIMING_FD_INTERFACES = ("pcan", "kvaser")
FD_CLOCK_HZ = 80_000_000
NOMINAL_SAMPLE_POINT_PCT = 80.0
DATA_SAMPLE_POINT_PCT = 75.0
#: The keys this module owns (the rest of python-can's configuration is passed through as is).
_OWN = ("interface", "channel", "bitrate", "data_bitrate", "fd")


def valid_interfaces() -> list[str]:
    import can
    return sorted(can.VALID_INTERFACES)


@dataclass(frozen=True)
class CanInterface:
    """A resolved CAN interface: what ``can.Bus`` gets, and where it came from."""

    interface: str = SOCKETCAN
    channel: Any = DEFAULT_CHANNEL          # python-can's type: a str, or an int for kvaser's channel 0
    bitrate: int | None = None              # nominal, bit/s (None: the interface's or the kernel's)
    data_bitrate: int | None = None         # CAN FD data phase, bit/s
    options: dict[str, Any] = field(default_factory=dict)   # python-can's other keys, passed through
    origin: dict[str, str] = field(default_factory=dict)    # interface/channel -> "option", "python-can config"

    @property
    def socketcan(self) -> bool:
        return self.interface == SOCKETCAN

    @property
    def name(self) -> str:
        """For messages: ``vcan0`` on SocketCAN (the network interface), else ``INTERFACE CHANNEL``."""
        if self.socketcan:
            return str(self.channel)
        if self.channel is None:
            return f"{self.interface} (its default channel)"
        return f"{self.interface} {self.channel}"

    def summary(self, fd: bool) -> dict[str, Any]:
        """The summary's ``can`` block."""
        kernel = self.interface in KERNEL_BITRATE
        return {"interface": self.interface, "channel": None if self.channel is None else str(self.channel),
                "fd": bool(fd), "bitrate": None if kernel else self.bitrate,
                "data_bitrate": None if kernel or not fd else self.data_bitrate,
                "bitrate_set_by": "kernel (ip link)" if kernel else ("tbm-hil run" if self.bitrate else "interface"),
                "config": dict(self.origin)}


def _origin(given: dict[str, Any], key: str, cfg: dict[str, Any]) -> str:
    if key in given:
        return "option"
    return "python-can config" if cfg.get(key) is not None else "default"


def _positive_int(name: str, v: Any) -> int:
    """A bit rate from python-can's configuration (an int, or a string it could not cast), bit/s."""
    if isinstance(v, bool) or not isinstance(v, (int, str)):
        raise ValueError(f"{name} {v!r} (python-can's configuration): not a bit rate in bit/s")
    try:
        out = int(v)
    except ValueError:
        raise ValueError(f"{name} {v!r} (python-can's configuration): not a bit rate in bit/s") from None
    if out <= 0:
        raise ValueError(f"{name} {v!r} (python-can's configuration): not a bit rate in bit/s")
    return out


def resolve(interface: str | None = None, channel: str | None = None, bitrate: int | None = None,
            data_bitrate: int | None = None, context: str | None = None) -> CanInterface:
    """The interface from the options, completed by python-can's configuration (ValueError: one line)."""
    import can
    from can.util import load_config
    if interface is not None and interface not in can.VALID_INTERFACES:
        raise ValueError(f"--interface {interface!r}: not a python-can interface; choose from "
                         f"{', '.join(valid_interfaces())}")
    given = {k: v for k, v in (("interface", interface), ("channel", channel), ("bitrate", bitrate),
                               ("data_bitrate", data_bitrate)) if v is not None}
    try:
        cfg = dict(load_config(config=dict(given), context=context))
    except can.CanInterfaceNotImplementedError as e:
        if '"None"' not in str(e):     # python-can: 'Unknown interface type "<name>"'
            raise ValueError(f"python-can's configuration (CAN_INTERFACE, CAN_CONFIG, ~/.canrc): {e}; choose from "
                             f"{', '.join(valid_interfaces())}") from None
        # no source names an interface: SocketCAN, the rest still from python-can's configuration
        cfg = dict(load_config(config={**given, "interface": SOCKETCAN}, context=context))
        cfg["_default_interface"] = True
    except (ValueError, TypeError) as e:   # e.g. a bad port, CAN_CONFIG that is not JSON
        raise ValueError(f"python-can's configuration: {e}") from None
    origin = {k: _origin(given, k, cfg) for k in ("interface", "channel")}
    if cfg.pop("_default_interface", False):
        origin["interface"] = "default"
    ch = cfg.get("channel")
    if ch is None and cfg["interface"] == SOCKETCAN:
        ch = DEFAULT_CHANNEL
        origin["channel"] = "default"
    br = cfg.get("bitrate")
    dbr = cfg.get("data_bitrate")
    return CanInterface(interface=str(cfg["interface"]), channel=ch,
                        bitrate=None if br is None else _positive_int("--bitrate", br),
                        data_bitrate=None if dbr is None else _positive_int("--data-bitrate", dbr),
                        options={k: v for k, v in cfg.items() if k not in _OWN}, origin=origin)


def check(ci: CanInterface, fd: bool, given: set[str]) -> None:
    """What can be said before the bus opens (ValueError: one line). ``given``: the options on the command line
    (interface, channel, bitrate, data_bitrate)."""
    if "data_bitrate" in given and not fd:
        raise ValueError(f"--data-bitrate {ci.data_bitrate}: the run's bus is classic CAN, which has no data phase; "
                         "add --fd (or use a machine file with an FD bus)")
    if ci.interface in KERNEL_BITRATE and given & {"bitrate", "data_bitrate"}:
        opt = "--bitrate" if "bitrate" in given else "--data-bitrate"
        raise ValueError(f"{opt}: on socketcan the kernel sets the bit rates, not tbm-hil: "
                         f"`ip link set {ci.channel} type can bitrate {ci.bitrate or 1000000}"
                         f"{' dbitrate ' + str(ci.data_bitrate or 5000000) + ' fd on' if fd else ''}` "
                         "(docs/real-bus.md)")
    if ci.socketcan:
        ch = str(ci.channel)
        if not ch or len(ch) > 15 or "/" in ch:
            raise ValueError(f"--channel {ch!r}: not a network interface name (1..15 characters)")
    if ci.interface == "pcan" and fd and ci.bitrate is None and not _own_fd_timing(ci):
        raise ValueError("--interface pcan with --fd: python-can's pcan interface needs the CAN FD bit timing: give "
                         f"--bitrate and --data-bitrate, or f_clock_mhz and {', '.join(PCAN_FD_KEYS)} in python-can's "
                         "config file (docs/real-bus.md)")
    fd_timing(ci, fd)     # an impossible pair of rates fails here


def _own_fd_timing(ci: CanInterface) -> bool:
    """Whether python-can's configuration carries an FD bit timing of its own (a timing, or pcan's keys)."""
    o = set(ci.options)
    return "timing" in o or (bool({"f_clock", "f_clock_mhz"} & o) and set(PCAN_FD_KEYS) <= o)


def fd_timing(ci: CanInterface, fd: bool) -> Any:
    """The can.BitTimingFd an FD run passes to pcan / kvaser (TIMING_FD_INTERFACES), or None (ValueError: the
    rates have no timing at FD_CLOCK_HZ)."""
    if not fd or ci.interface not in TIMING_FD_INTERFACES or ci.bitrate is None or _own_fd_timing(ci):
        return None
    import can
    data = ci.data_bitrate if ci.data_bitrate is not None else ci.bitrate
    try:
        return can.BitTimingFd.from_sample_point(f_clock=FD_CLOCK_HZ, nom_bitrate=ci.bitrate,
                                                 nom_sample_point=NOMINAL_SAMPLE_POINT_PCT, data_bitrate=data,
                                                 data_sample_point=DATA_SAMPLE_POINT_PCT)
    except ValueError as e:
        raise ValueError(f"--bitrate {ci.bitrate} --data-bitrate {data} on {ci.interface}: no bit timing at "
                         f"{FD_CLOCK_HZ / 1e6:g} MHz with sample points {NOMINAL_SAMPLE_POINT_PCT:g} % / "
                         f"{DATA_SAMPLE_POINT_PCT:g} % ({e}); give a timing in python-can's config file") from None


def bus_kwargs(ci: CanInterface, fd: bool) -> dict[str, Any]:
    """The keyword arguments of ``can.Bus`` (python-can's configuration already applied: ignore_config)."""
    kw: dict[str, Any] = {**ci.options, "interface": ci.interface, "channel": ci.channel, "fd": bool(fd)}
    timing = fd_timing(ci, fd)
    if timing is not None:
        kw["timing"] = timing
    elif ci.interface not in KERNEL_BITRATE:
        if ci.bitrate is not None:
            kw["bitrate"] = ci.bitrate
        if fd and ci.data_bitrate is not None:   # a classic run has no data phase: not passed on
            kw["data_bitrate"] = ci.data_bitrate
    if kw["channel"] is None:
        del kw["channel"]
    return kw


def open_bus(ci: CanInterface, fd: bool) -> Any:
    """The python-can bus (OSError / can.CanError propagate)."""
    import can
    bus: Any = can.Bus(ignore_config=True, **bus_kwargs(ci, fd))
    if ci.interface == "slcan" and fd and ci.bitrate is not None and ci.data_bitrate is not None:
        # python-can's slcan takes the data bit rate only through set_bitrate (or a timing object)
        bus.set_bitrate(ci.bitrate, ci.data_bitrate)
    return bus


def kernel_timestamps(bus: Any) -> bool:
    """Whether a received message's timestamp is the system's clock at reception (SocketCAN: the kernel's
    receive time, Unix seconds). Other interfaces stamp with their device's clock, mapped to the epoch at
    open (pcan, kvaser) or not at all; the harness then uses its own clock at reception."""
    try:
        from can.interfaces.socketcan import SocketcanBus
    except ImportError:    # pragma: no cover - python-can without socketcan support (not Linux)
        return False
    return isinstance(bus, SocketcanBus)
