# SPDX-License-Identifier: Apache-2.0
"""`tbm-hil run --interface ...` (tbmhil.bus.canif): any python-can interface, natively (no VM).

The closed loop runs on python-can's ``virtual`` interface: the "agents already on the bus" of --attach
are the library's own bus nodes (native.BusNode, the state machine tbm-agent runs, as bus/loopback.py
uses them), one thread each with its own python-can virtual bus on the test's channel (virtual buses on
one channel see each other's frames within a process). The CLI's main runs in this process, so the
harness's bus is on that channel too. Its setpoints must equal `tbm-hil sim`'s, as on the loopback bus
and on vcan0 (tests/hil/test_bus_run.py): the nodes and sim's coordinator are the same C code on frames
of the same codec.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any, Iterator

import can
import numpy as np
import pytest

from tbmhil.bus import canif, protocol
from tbmhil.bus.harness import LOCKSTEP_AGENT_TIMEOUT_MS, LOCKSTEP_SYNC_PERIOD_MS, BusConfig, bus_of, validate_run
from tbmhil.cli import main
from tbmhil.control import native
from tbmhil.simulation.loop import SimConfig, prepare, run_sim

UINT32_MAX = 0xFFFFFFFF
SCHEMA_PATH = Path(__file__).resolve().parents[1] / "hil" / "src" / "tbmhil" / "schemas" / "summary.schema.json"
#: the scenario of the closed-loop tests (lockstep; the linear plant, as the vcan tests)
KW: dict[str, Any] = dict(scenario="set3", duration_s=0.5, plant="linear", motors=4, agents=2, iterations=3, fd=True)
ARGS = ["--scenario", "set3", "--duration", "0.5", "--plant", "linear", "--motors", "4", "--agents", "2",
        "--iterations", "3", "--fd", "--quiet"]


@pytest.fixture(autouse=True)
def no_python_can_config(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """python-can's configuration of this machine stays out: an empty HOME, no CAN_* variables."""
    for k in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        monkeypatch.delenv(k, raising=False)
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setattr(can, "rc", {})
    # /etc/can.conf is read too; a test machine must not have one (it would decide the defaults below)
    assert not Path("/etc/can.conf").exists(), "/etc/can.conf exists: python-can's defaults differ on this machine"


class VirtualAgents:
    """M library bus nodes on python-can's virtual interface, channel ``channel``, each in its own thread."""

    def __init__(self, channel: str, cfg: SimConfig) -> None:
        lib, drive, _, _ = prepare(cfg)
        M = cfg.agents
        settings = native.default_settings(cfg.motors, M, cfg.coordination, lib, Ts_s=cfg.Ts_s,
                                           max_iterations=cfg.iterations, **cfg.overrides())
        build = lib.AgentBuild()
        t_us = int(LOCKSTEP_AGENT_TIMEOUT_MS * 1e3)   # what `run` gives the agents it starts in lockstep
        self.nodes = [native.BusNode(drive, settings, a, "fd" if cfg.fd else "classic", t_us, t_us, lib=lib,
                                     build=build, sync_period_us=int(LOCKSTEP_SYNC_PERIOD_MS * 1e3))
                      for a in range(M)]
        self.buses = [can.Bus(interface="virtual", channel=channel, ignore_config=True) for _ in range(M)]
        self.stop = threading.Event()
        self.errors: list[str] = []
        self.frames = [0] * M
        self.t0 = time.monotonic()
        self.threads = [threading.Thread(target=self._run, args=(a,), daemon=True) for a in range(M)]

    def _us(self) -> int:
        return int((time.monotonic() - self.t0) * 1e6) & UINT32_MAX

    def _run(self, a: int) -> None:
        nd, bus = self.nodes[a], self.buses[a]
        rx = set(nd.rx_ids())           # the acceptance filter (tbm_bus_rx_ids)
        deadline = float("inf")
        try:
            while not self.stop.is_set():
                m = bus.recv(timeout=min(0.05, max(0.0, deadline - time.monotonic())))
                if m is not None and not m.is_error_frame and m.arbitration_id in rx:
                    nd.on_frame(protocol.Frame.from_can(m).raw(), self._us())
                elif time.monotonic() >= deadline:
                    nd.poll(self._us())
                for raw in nd.pop():
                    bus.send(protocol.Frame(raw.id, raw.data, raw.fd).to_can())
                    self.frames[a] += 1
                d = nd.next_deadline_us(self._us())
                deadline = float("inf") if d == UINT32_MAX else time.monotonic() + d * 1e-6
        except Exception as e:   # noqa: BLE001 - reported by the test
            self.errors.append(f"agent {a + 1}: {e!r}")

    def __enter__(self) -> VirtualAgents:
        for t in self.threads:
            t.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(timeout=5.0)
        for b in self.buses:
            b.shutdown()


@pytest.fixture
def agents_on_virtual() -> Iterator[VirtualAgents]:
    with VirtualAgents("tbm-test-virtual", SimConfig(**KW)) as va:
        yield va
    assert va.errors == []


def _assert_equals_sim(summary_path: Path, csv_path: Path) -> dict[str, Any]:
    s = json.loads(summary_path.read_text())
    ref = run_sim(SimConfig(**KW))
    header = csv_path.read_text().splitlines()[0].split(",")
    data = np.loadtxt(csv_path, delimiter=",", skiprows=1, ndmin=2)
    cols = [i for i, h in enumerate(header) if h.startswith("torque_set")]
    assert len(cols) == KW["motors"], header
    d = np.abs(data[:, cols] - ref.torque_set)
    # lockstep: the nodes and sim's coordinator are the same C code on frames of the same codec
    assert np.array_equal(data[:, cols], ref.torque_set), f"max |T_bus - T_sim| = {d.max():.4g} N m"
    from tbmhil.output.trace import summarize
    assert s["rmse_omega_m"] == pytest.approx(summarize(ref)["rmse_omega_m"], rel=1e-12)
    assert s["frames_rejected"]["total"] == 0 and s["deadline_misses"] == 0 and s["faults"] == 0
    import jsonschema
    schema = json.loads(SCHEMA_PATH.read_text())
    errors = [e.message for e in jsonschema.validators.validator_for(schema)(schema).iter_errors(s)]
    assert errors == []          # the summary's can block included
    return s


def test_attach_on_the_virtual_interface_equals_sim(agents_on_virtual: VirtualAgents, tmp_path: Path) -> None:
    out, csv = tmp_path / "s.json", tmp_path / "t.csv"
    rc = main(["run", *ARGS, "--interface", "virtual", "--channel", "tbm-test-virtual", "--attach",
               "--bitrate", "1000000", "--data-bitrate", "2000000", "--summary", str(out), "--csv", str(csv)])
    assert rc == 0
    s = _assert_equals_sim(out, csv)
    assert s["can"] == {"interface": "virtual", "channel": "tbm-test-virtual", "fd": True, "bitrate": 1000000,
                        "data_bitrate": 2000000, "bitrate_set_by": "tbm-hil run",
                        "config": {"interface": "option", "channel": "option"}}
    assert s["transport"] == "virtual tbm-test-virtual" and s["attach"] is True
    # the bus load is computed for the rates given: 2 Mbit/s data phase, not the default 5
    assert s["bus_load_bitrate"] == "FD 1/2 Mbit/s"
    assert all(n > 0 for n in agents_on_virtual.frames)


def test_python_can_environment_decides_without_options(agents_on_virtual: VirtualAgents, tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """No --interface/--channel: CAN_INTERFACE and CAN_CHANNEL, python-can's variables, name the bus."""
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "tbm-test-virtual")
    out, csv = tmp_path / "s.json", tmp_path / "t.csv"
    assert main(["run", *ARGS, "--attach", "--summary", str(out), "--csv", str(csv)]) == 0
    s = _assert_equals_sim(out, csv)
    assert s["can"]["interface"] == "virtual" and s["can"]["channel"] == "tbm-test-virtual"
    assert s["can"]["config"] == {"interface": "python-can config", "channel": "python-can config"}
    assert s["bus_load_bitrate"] == "FD 1/5 Mbit/s"       # no bit rate anywhere: the default model


def test_resolution_follows_python_can(monkeypatch: pytest.MonkeyPatch) -> None:
    # nothing configured: SocketCAN on vcan0 (the harness's default)
    ci = canif.resolve()
    assert (ci.interface, ci.channel, ci.bitrate) == ("socketcan", "vcan0", None)
    assert ci.origin == {"interface": "default", "channel": "default"}
    # the config file python-can reads (~/.canrc), its [default] section and a context's section
    rc = Path.home() / ".canrc"
    rc.write_text("[default]\ninterface = kvaser\nchannel = 0\nbitrate = 500000\nsjw = 2\n"
                  "[rig]\ninterface = pcan\nchannel = PCAN_USBBUS2\n")
    ci = canif.resolve()
    assert (ci.interface, ci.channel, ci.bitrate, ci.options) == ("kvaser", 0, 500000, {"sjw": 2})
    assert canif.bus_kwargs(ci, False) == {"interface": "kvaser", "channel": 0, "bitrate": 500000, "sjw": 2,
                                           "fd": False}
    assert canif.resolve(context="rig").channel == "PCAN_USBBUS2"
    # the environment before the file, the options before both; CAN_CONFIG is JSON
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CONFIG", json.dumps({"data_bitrate": 2000000, "receive_own_messages": False}))
    ci = canif.resolve()
    assert (ci.interface, ci.channel, ci.data_bitrate) == ("virtual", 0, 2000000)
    assert ci.options == {"receive_own_messages": False, "sjw": 2}
    assert canif.bus_kwargs(ci, False).get("data_bitrate") is None     # classic: no data phase
    ci = canif.resolve("slcan", "socket://localhost:5000", 1000000)
    assert (ci.interface, ci.channel, ci.bitrate) == ("slcan", "socket://localhost:5000", 1000000)
    assert ci.origin == {"interface": "option", "channel": "option"}


def test_fd_bit_timing_for_pcan_and_kvaser() -> None:
    """FD rates on pcan / kvaser go as python-can's BitTimingFd at 80 MHz, 80 % / 75 % (docs/real-bus.md's table)."""
    for name in canif.TIMING_FD_INTERFACES:
        ci = canif.CanInterface(name, "c", 1000000, 5000000)
        kw = canif.bus_kwargs(ci, True)
        t = kw["timing"]
        assert "bitrate" not in kw and "data_bitrate" not in kw
        assert (t.f_clock, t.nom_brp, t.nom_tseg1, t.nom_tseg2, t.nom_sjw) == (80_000_000, 1, 63, 16, 16)
        assert (t.data_brp, t.data_tseg1, t.data_tseg2, t.data_sjw) == (1, 11, 4, 4)
        assert (t.nom_sample_point, t.data_sample_point) == (80.0, 75.0)
        assert "timing" not in canif.bus_kwargs(ci, False)          # classic: the bit rate as is
        assert canif.bus_kwargs(ci, False)["bitrate"] == 1000000
    # a timing of python-can's configuration wins
    own = canif.CanInterface("pcan", "c", 1000000, 5000000, options={"timing": "x"})
    assert canif.bus_kwargs(own, True)["timing"] == "x"
    canif.check(canif.CanInterface("pcan", "c", options={"f_clock_mhz": 80, **{k: 1 for k in canif.PCAN_FD_KEYS}}),
                True, set())


def test_bus_load_model_follows_the_bit_rates() -> None:
    ci = canif.CanInterface("kvaser", 0, 250000)
    assert bus_of("classic", ci).nominal_bps == 250e3 and bus_of("classic", ci).data_bps is None
    fd = bus_of("fd", canif.CanInterface("pcan", None, 500000, 2000000))
    assert (fd.nominal_bps, fd.data_bps) == (500e3, 2e6)
    # socketcan: the kernel's rates are not known here; the default model
    assert bus_of("fd", canif.CanInterface("socketcan", "can0", 500000)).name == "FD 1/5 Mbit/s"


def _usage(capsys: pytest.CaptureFixture[str], *args: str) -> str:
    assert main(["run", *ARGS, *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def test_bad_interface_options_fail_in_one_line(capsys: pytest.CaptureFixture[str],
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    err = _usage(capsys, "--interface", "nosuch", "--attach")
    assert "not a python-can interface" in err and "socketcan" in err and "virtual" in err and "pcan" in err
    err = _usage(capsys, "--interface", "socketcan", "--channel", "can0", "--bitrate", "500000")
    assert "kernel sets the bit rates" in err and "ip link set can0 type can bitrate 500000" in err
    err = _usage(capsys, "--bus", "can0", "--data-bitrate", "2000000")
    assert "ip link set can0" in err and "dbitrate 2000000 fd on" in err
    assert main(["run", *ARGS[:-2], "--quiet", "--interface", "virtual", "--attach", "--data-bitrate",
                 "2000000"]) == 2
    assert "classic CAN, which has no data phase" in capsys.readouterr().err
    err = _usage(capsys, "--interface", "pcan", "--attach")
    assert "f_clock_mhz" in err and "nom_brp" in err and "--data-bitrate" in err
    err = _usage(capsys, "--interface", "kvaser", "--attach", "--bitrate", "1000000", "--data-bitrate", "7000000")
    assert "no bit timing at 80 MHz" in err
    err = _usage(capsys, "--interface", "virtual", "--channel", "x")
    assert "tbm-agent speaks SocketCAN only" in err and "--attach" in err
    err = _usage(capsys, "--bus", "can0", "--interface", "pcan", "--attach")
    assert "--bus can0 is a SocketCAN interface" in err
    err = _usage(capsys, "--loopback", "--interface", "virtual")
    assert "--interface" in err and "its own bus" in err
    err = _usage(capsys, "--interface", "socketcan", "--channel", "socket://x:1")
    assert "not a network interface name" in err
    # an interface from python-can's configuration is refused the same way, and says where it came from
    monkeypatch.setenv("CAN_INTERFACE", "kvaser")
    err = _usage(capsys)
    assert "interface kvaser (python-can's configuration)" in err and "--attach" in err
    monkeypatch.setenv("CAN_INTERFACE", "nosuch")
    err = _usage(capsys, "--attach")
    assert "python-can's configuration" in err and "nosuch" in err and "virtual" in err
    # --loopback does not read python-can's configuration at all
    assert main(["run", "--scenario", "set3", "--duration", "0.05", "--loopback", "--quiet"]) == 0


def test_a_missing_interface_is_a_run_failure(capsys: pytest.CaptureFixture[str]) -> None:
    """The interface cannot open (python-can's error, one line, exit 1), e.g. a serial port that is not there."""
    assert main(["run", *ARGS, "--interface", "slcan", "--channel", "/nonexistent/tty", "--attach",
                 "--bitrate", "1000000"]) == 1
    err = capsys.readouterr().err
    assert "cannot open the slcan interface slcan /nonexistent/tty (FD)" in err


def test_validate_run_keeps_socketcan_checks() -> None:
    cfg = SimConfig(**KW)
    validate_run(cfg, BusConfig(iface="can0", fd=True), check_daemon=False)
    with pytest.raises(ValueError, match="not a network interface name"):
        validate_run(cfg, BusConfig(iface="a_very_long_interface_name", fd=True), check_daemon=False)
    ci = canif.CanInterface("virtual", "x", origin={"interface": "option"})
    validate_run(cfg, BusConfig(iface="x", can_if=ci, fd=True, attach=True))
    with pytest.raises(ValueError, match="SocketCAN only"):
        validate_run(cfg, BusConfig(iface="x", can_if=ci, fd=True))


def test_bus_is_the_socketcan_channel(monkeypatch: pytest.MonkeyPatch) -> None:
    """--bus IFACE = --interface socketcan --channel IFACE, whatever python-can's configuration says."""
    from tbmhil.cli import build_parser
    from tbmhil.cli.run import bus_config
    monkeypatch.setenv("CAN_INTERFACE", "kvaser")
    monkeypatch.setenv("CAN_CHANNEL", "1")
    args = build_parser().parse_args(["run", "--bus", "can0", "--fd"])
    bc = bus_config(args)
    assert bc.iface == "can0" and bc.can_interface().socketcan and bc.can_interface().channel == "can0"
    assert bc.can_interface().origin == {"interface": "option", "channel": "option"}
    args = build_parser().parse_args(["run", "--channel", "2", "--attach"])    # the interface from CAN_INTERFACE
    ci = bus_config(args).can_interface()
    assert (ci.interface, ci.channel) == ("kvaser", 2)      # python-can casts "2" as it does for its config


def test_run_help_describes_the_interface_options(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["run", "--help"])
    assert e.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    for opt in ("--interface NAME", "--channel CH", "--bitrate BPS", "--data-bitrate BPS", "--can-context NAME",
                "--bus IFACE"):
        assert opt in out, opt
    assert "CAN_INTERFACE" in out and "~/.canrc" in out and "tbm-agent speaks SocketCAN only" in out
    assert "docs/real-bus.md" in out


def test_only_socketcan_timestamps_are_the_harness_clock() -> None:
    """The harness trusts a frame's timestamp only from SocketCAN (kernel receive time); a virtual bus (or pcan,
    kvaser: device clocks) gets the harness's own clock at reception."""
    bus = can.Bus(interface="virtual", channel="tbm-test-ts", ignore_config=True, preserve_timestamps=True)
    try:
        assert not canif.kernel_timestamps(bus)
    finally:
        bus.shutdown()
