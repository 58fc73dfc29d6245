# SPDX-License-Identifier: Apache-2.0
"""Simulated CiA 402 drives for `tbm-hil run --drives cia402`, built on the `canopen` package.

Each motor's drive is one :class:`canopen.LocalNode` created from the EDS the project ships
(firmware/proto/tbm_drive.eds, :func:`tbmhil._resources.drive_eds_path`), node-ID
``drive_node_id_base + motor`` (0-based motor). The agents (tbm_cia402.h, in C) send each drive its
RPDO1 (controlword 0x6040, target torque 0x6071 in per mille of 0x6076, modes of operation 0x6060)
once per sample; canopen's PDO machinery unpacks it into the node's object dictionary, and
:class:`SimDrive` runs the device side of the CiA 402 power state machine on the controlword. On
every SYNC the drive sends its TPDO1 (statusword 0x6041, torque actual value 0x6077, velocity
actual value 0x606C in 0.001 rad/s of the motor shaft) through canopen's TPDO map.

The torque the drive makes is the plant's business: :meth:`SimDrive.command_Nm` is the target
torque in Operation enabled with mode 10 (else 0 N m), which the harness hands to the plant as the
drive's setpoint, so that the drive's torque lag is the plant's existing drive model
(simulation/plant.py, tau_d), not a second one here. 0x6077 and 0x606C come from the plant's state
(torque_drive, q * omega_p). A drive fault (:meth:`SimDrive.set_fault`) goes through Fault
reaction active to Fault (torque 0) and stays there while its cause lasts; a fault reset (rising
edge of controlword bit 7) then brings it back to Switch on disabled.

The supervisor's view is the C library's (tbm_cia402.h through the ctypes binding): a
:class:`DriveMonitor` per motor decodes the TPDOs the drives send, exactly as an agent does, and
reports each fault episode (the statusword's fault bit) to the machine's supervisor
(tbm_superv_drive_fault, simulation/loop.py).

The drives never own a bus: :class:`DriveNetwork` is a canopen Network whose frames go out through
the harness's send function (logged and counted with the rest), and the harness feeds it the RPDOs
it receives (:meth:`DriveBank.on_frame`).
"""

from __future__ import annotations

import ctypes as C
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence, cast

import canopen

from .. import _resources, _schema
from ..control import native

#: 0x6060 value of cyclic synchronous torque (the schema's [[proto.cia402]], TBM_CIA402_MODE_CST)
MODE_CST = _schema.CIA402_MODE_CST
#: rad/s of the motor shaft per unit of 0x606C (TBM_CIA402_VELOCITY_UNIT_RAD_S: 1 / TBM_CIA402_TPDO_VELOCITY_PER_UNIT)
VELOCITY_UNIT_RAD_S = 1.0 / _schema.CIA402_TPDO_VELOCITY_PER_UNIT
#: 0x6076 when the setting drive_rated_torque_mNm is 0 (TBM_CIA402_RATED_DEFAULT_MNM), mN m
RATED_DEFAULT_MNM = 1_875_000
#: statusword of each device state (CiA 402; bits 0-3, 5, 6; bit 4 voltage enabled in the powered states)
STATUSWORD = {
    "not_ready_to_switch_on": 0x0000,
    "switch_on_disabled": 0x0040,
    "ready_to_switch_on": 0x0031,
    "switched_on": 0x0033,
    "operation_enabled": 0x0037,
    "quick_stop_active": 0x0017,
    "fault_reaction_active": 0x001F,
    "fault": 0x0008,
}


def rated_torque_mNm(settings: Any) -> int:
    """0x6076 of every drive from the controller settings (mN m)."""
    v = int(settings.drive_rated_torque_mNm)
    return v if v > 0 else RATED_DEFAULT_MNM


class DriveNetwork(canopen.Network):
    """A canopen Network without a bus of its own: frames go out through ``send(can_id, data)``, frames
    come in through :meth:`canopen.Network.notify` (canopen's documented hook for a custom backend)."""

    def __init__(self, send: Callable[[int, bytes], None]) -> None:
        super().__init__()
        self._send = send

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        if remote:
            raise ValueError("DriveNetwork: remote frames are not used")
        self._send(int(can_id), bytes(data))


class SimDrive:
    """One simulated CiA 402 drive (device side) on a canopen LocalNode."""

    def __init__(self, network: canopen.Network, node_id: int, rated_mNm: int, eds: str | Path | None = None) -> None:
        self.node_id = int(node_id)
        # Any: canopen's annotations are partial (untyped read(), SDO entries a union)
        self.node: Any = cast(Any, canopen.LocalNode(self.node_id, str(eds or _resources.drive_eds_path())))
        network.add_node(self.node)    # associates the node with the network
        self.node.sdo[0x6076].raw = int(rated_mNm)
        self.node.rpdo.read(from_od=True)
        self.node.tpdo.read(from_od=True)
        self.rpdo = self.node.rpdo[1]
        self.tpdo = self.node.tpdo[1]
        self.rpdo.add_callback(self._on_rpdo)
        self.node.add_write_callback(self._on_write)   # 0x6040 by RPDO or by SDO
        self.state = "switch_on_disabled"   # after the drive's own initialisation (not ready -> SOD)
        self._last_cw = 0
        self.fault_cause = False            # set_fault(True): the cause of a fault is present
        self.fault_resets = 0               # fault resets that cleared a fault
        self.rpdos = 0                      # RPDOs received
        self._publish_state()

    # -- object dictionary ------------------------------------------------------------------------

    def _od(self, index: int) -> int:
        return int(self.node.sdo[index].raw)

    def _set_od(self, index: int, value: int) -> None:
        self.node.sdo[index].raw = int(value)

    @property
    def rated_Nm(self) -> float:
        return self._od(0x6076) / 1000.0

    @property
    def statusword(self) -> int:
        return STATUSWORD[self.state]

    def _publish_state(self) -> None:
        self._set_od(0x6041, self.statusword)
        self._set_od(0x6061, self._od(0x6060))

    # -- the controller's RPDO ------------------------------------------------------------------

    def _on_rpdo(self, pdo: Any) -> None:
        """canopen unpacked RPDO1: into the object dictionary (the controlword acts as it is written)."""
        for var in pdo.map:
            self._set_od(var.index, int(var.raw))
        self.rpdos += 1

    def _on_write(self, index: int, subindex: int, od: Any, data: bytes) -> None:
        """A write to the object dictionary (LocalNode callback, before it is stored): the controlword
        drives the state machine, whether it came by RPDO or by SDO."""
        if index == 0x6040:
            self._controlword(int.from_bytes(data, "little"))

    def _controlword(self, cw: int) -> None:
        """The device side of the CiA 402 state machine (transitions 2-12, 15, 16 of the standard)."""
        rising_reset = bool(cw & 0x80) and not (self._last_cw & 0x80)
        self._last_cw = cw
        st = self.state
        if st == "fault":
            if rising_reset and not self.fault_cause:
                self.state = "switch_on_disabled"          # 15
                self.fault_resets += 1
        elif st == "fault_reaction_active":
            pass                                           # ends at the next SYNC (14)
        elif (cw & 0x02) == 0:
            self.state = "switch_on_disabled"              # disable voltage: 7, 9, 10, 12
        elif (cw & 0x04) == 0:
            # quick stop: from operation enabled to quick stop active (11), else switch on disabled (7, 10)
            self.state = "quick_stop_active" if st == "operation_enabled" else "switch_on_disabled"
        elif (cw & 0x87) == 0x06:                          # shutdown: 2, 6, 8
            if st in ("switch_on_disabled", "switched_on", "operation_enabled", "ready_to_switch_on"):
                self.state = "ready_to_switch_on"
        elif (cw & 0x8F) == 0x07:                          # switch on: 3; disable operation: 5
            if st in ("ready_to_switch_on", "operation_enabled", "switched_on"):
                self.state = "switched_on"
        elif (cw & 0x8F) == 0x0F:                          # enable operation: 4, 16
            if st in ("switched_on", "quick_stop_active", "operation_enabled"):
                self.state = "operation_enabled"
            elif st == "ready_to_switch_on":
                self.state = "switched_on"                 # 3 + 4 takes two steps
        self._publish_state()

    # -- the drive itself -----------------------------------------------------------------------

    def set_fault(self, present: bool) -> None:
        """The cause of a drive fault appears (True: Fault reaction active, then Fault) or goes away
        (False: a fault reset then succeeds)."""
        self.fault_cause = bool(present)
        if present and self.state not in ("fault", "fault_reaction_active"):
            self.state = "fault_reaction_active"
            self._publish_state()

    def command_Nm(self) -> float:
        """The torque the drive commands its current loop (the plant's drive model): the target
        torque in Operation enabled and cyclic synchronous torque mode, else 0 N m."""
        if self.state != "operation_enabled" or self._od(0x6060) != MODE_CST:
            return 0.0
        return self._od(0x6071) * self.rated_Nm / 1000.0

    def on_sync(self, torque_Nm: float, omega_motor_rad_s: float) -> None:
        """A SYNC: Fault reaction active ends in Fault; 0x6077 and 0x606C from the drive's torque (N m)
        and its motor's speed (rad/s); TPDO1 goes out."""
        if self.state == "fault_reaction_active":
            self.state = "fault"
            self._publish_state()
        rated = self.rated_Nm
        pm = 0 if not math.isfinite(torque_Nm) else round(torque_Nm / rated * 1000.0)
        vel = 0 if not math.isfinite(omega_motor_rad_s) else round(omega_motor_rad_s / VELOCITY_UNIT_RAD_S)
        self._set_od(0x6077, max(-32768, min(32767, pm)))
        self._set_od(0x606C, max(-2**31, min(2**31 - 1, vel)))
        for var in self.tpdo.map:
            var.raw = self._od(var.index)
        self.tpdo.transmit()


class DriveMonitor:
    """What the supervisor (and every agent, in C) knows of one drive: tbm_cia402_drive_t fed with its
    TPDOs (tbm_cia402_on_tpdo); the fault episodes it reports."""

    def __init__(self, node_id: int, rated_Nm: float, T_max_Nm: float, lib: native.Lib | None = None) -> None:
        self.lib = lib = lib or native.load()
        self.d = lib.Cia402Drive()
        lib.check(lib.dll.tbm_cia402_drive_init(C.byref(self.d), int(node_id), float(rated_Nm), 0.0,
                                                float(T_max_Nm)), "tbm_cia402_drive_init")
        self._f = lib.CanFrame()

    def on_tpdo(self, can_id: int, data: bytes) -> str | None:
        """A TPDO on the bus: the reason (tbm_cia402_fault_str) of a fault episode it began, else None."""
        f = self._f
        f.id, f.len, f.fd = int(can_id), len(data), 0
        for i, b in enumerate(data[:8]):
            f.data[i] = b
        if int(self.lib.dll.tbm_cia402_on_tpdo(C.byref(self.d), C.byref(f))) != 1:
            return None
        why = C.c_int(0)
        if self.lib.dll.tbm_cia402_take_fault(C.byref(self.d), C.byref(why)):
            return str(self.lib.dll.tbm_cia402_fault_str(why.value).decode())
        return None

    @property
    def state(self) -> str:
        """The drive's CiA 402 state as decoded from its last statusword (tbm_cia402_state_str)."""
        return str(self.lib.dll.tbm_cia402_state_str(int(self.d.state)).decode())

    @property
    def torque_Nm(self) -> float:
        return float(self.lib.dll.tbm_cia402_torque_Nm(C.byref(self.d)))

    @property
    def velocity_rad_s(self) -> float:
        return float(self.lib.dll.tbm_cia402_velocity_rad_s(C.byref(self.d)))


@dataclass
class DriveFault:
    """A fault episode the supervisor saw (motor 0-based)."""

    motor: int
    at_s: float
    reason: str


@dataclass
class DriveBank:
    """The simulated drives of every motor, their canopen network and the supervisor's monitors.

    ``send(can_id, data)`` puts a frame on the bus (the harness's send). Motor i's drive has node-ID
    ``base + i``."""

    n: int
    base: int
    rated_mNm: int
    T_max_Nm: Sequence[float]
    send: Callable[[int, bytes], None]
    lib: native.Lib | None = None
    eds: str | Path | None = None
    drives: list[SimDrive] = field(init=False)
    monitors: list[DriveMonitor] = field(init=False)
    faults: list[DriveFault] = field(default_factory=list)
    _pending: list[DriveFault] = field(default_factory=list)
    _got: list[bool] = field(init=False)
    t_s: float = 0.0

    def __post_init__(self) -> None:
        if not 1 <= self.base <= 127 - (self.n - 1):
            raise ValueError(f"drive node-IDs {self.base}..{self.base + self.n - 1} leave 1..127")
        self.network = DriveNetwork(self._tx)
        self.drives = [SimDrive(self.network, self.base + i, self.rated_mNm, self.eds) for i in range(self.n)]
        lib = self.lib or native.load()
        self.monitors = [DriveMonitor(self.base + i, self.rated_mNm / 1000.0, float(self.T_max_Nm[i]), lib)
                         for i in range(self.n)]
        self.rpdo_ids = {int(lib.dll.tbm_cia402_rpdo_id(self.base + i)): i for i in range(self.n)}
        self.tpdo_ids = {int(lib.dll.tbm_cia402_tpdo_id(self.base + i)): i for i in range(self.n)}
        self._got = [False] * self.n

    @classmethod
    def from_settings(cls, settings: Any, n: int, T_max_Nm: Sequence[float], send: Callable[[int, bytes], None],
                      lib: native.Lib | None = None) -> DriveBank:
        return cls(n, int(settings.drive_node_id_base), rated_torque_mNm(settings), T_max_Nm, send, lib)

    def _tx(self, can_id: int, data: bytes) -> None:
        """A drive's frame: on the bus, and into the supervisor's monitor (it listens like an agent)."""
        self.send(can_id, data)
        i = self.tpdo_ids.get(can_id)
        if i is not None:
            why = self.monitors[i].on_tpdo(can_id, data)
            if why is not None:
                ev = DriveFault(i, self.t_s, why)
                self.faults.append(ev)
                self._pending.append(ev)

    def begin_sample(self) -> None:
        """A new sample: no RPDO has arrived yet."""
        self._got = [False] * self.n

    def on_frame(self, can_id: int, data: bytes, timestamp: float) -> int | None:
        """A frame from the bus: an RPDO of one of the drives (its motor, 0-based) or None."""
        i = self.rpdo_ids.get(can_id)
        if i is None:
            return None
        self.network.notify(can_id, bytearray(data), timestamp)
        self._got[i] = True
        return i

    def received(self, motor: int) -> bool:
        """Whether motor's drive received its RPDO in this sample."""
        return self._got[motor]

    def sync(self, t_s: float, torque_drive_Nm: Iterable[float], omega_motor_rad_s: Iterable[float]) -> None:
        """SYNC at t_s: every drive sends its TPDO1 with its torque (N m) and motor speed (rad/s)."""
        self.t_s = float(t_s)
        for d, T, w in zip(self.drives, torque_drive_Nm, omega_motor_rad_s):
            d.on_sync(float(T), float(w))

    def commands(self) -> list[float]:
        """Every drive's torque command (N m), the plant's setpoints."""
        return [d.command_Nm() for d in self.drives]

    def take_faults(self) -> list[DriveFault]:
        """The fault episodes since the last call (for the supervisor)."""
        out, self._pending = self._pending, []
        return out

    def summary(self) -> dict[str, Any]:
        """The summary's ``drives`` entry."""
        return {
            "protocol": "cia402",
            "node_ids": {str(i + 1): self.base + i for i in range(self.n)},
            "rated_torque_Nm": self.rated_mNm / 1000.0,
            "states": {str(i + 1): m.state for i, m in enumerate(self.monitors)},
            "faults": [{"motor": f.motor + 1, "at_s": f.at_s, "reason": f.reason} for f in self.faults],
            "fault_resets": {str(i + 1): d.fault_resets for i, d in enumerate(self.drives)},
            "rpdos": {str(i + 1): d.rpdos for i, d in enumerate(self.drives)},
        }
