# SPDX-License-Identifier: Apache-2.0
"""CiA 402 drives (firmware/include/tbm/tbm_cia402.h, hil/src/tbmhil/bus/cia402.py): the shipped EDS
loads in canopen with the PDO mapping the C module packs; a simulated drive (canopen LocalNode)
walks its power state machine on the C controller's RPDOs and on SDO writes from a canopen master
over python-can's virtual bus; its torque is the plant's drive model (the same lag); a drive fault
reaches the C supervisor; `tbm-hil run --drives cia402` end to end on the loopback bus, with and
without a drive fault."""

from __future__ import annotations

import ctypes as C
import tomllib
import uuid
from pathlib import Path
from typing import Any, cast

import canopen
import cantools
import numpy as np
import pytest

from tbmhil import _resources, _schema
from tbmhil.bus import cia402
from tbmhil.bus.harness import BusConfig, run_bus, validate_run
from tbmhil.control import native
from tbmhil.output.trace import summarize
from tbmhil.simulation.faults import parse_fault
from tbmhil.simulation.loop import SimConfig, build_sim
from tbmhil.simulation.plant import Plant

EDS = str(_resources.drive_eds_path())
BASE = 0x20
RATED_MNM = 1_875_000


class _Controller:
    """The C library's view of one drive (tbm_cia402_drive_t), packing the RPDO an agent sends."""

    def __init__(self, lib: native.Lib, node_id: int, T_max: float = 1500.0) -> None:
        self.lib = lib
        self.d = lib.Cia402Drive()
        lib.check(lib.dll.tbm_cia402_drive_init(C.byref(self.d), node_id, RATED_MNM / 1000.0, 0.0, T_max), "init")
        self.f = lib.CanFrame()

    def rpdo(self, torque_Nm: float) -> tuple[int, bytes]:
        assert self.lib.dll.tbm_cia402_pack_rpdo(C.byref(self.d), torque_Nm, 1, C.byref(self.f)) == 1
        return int(self.f.id), bytes(self.f.data[: self.f.len])

    def tpdo(self, can_id: int, data: bytes) -> None:
        f = self.lib.CanFrame()
        f.id, f.len = can_id, len(data)
        for i, b in enumerate(data):
            f.data[i] = b
        assert self.lib.dll.tbm_cia402_on_tpdo(C.byref(self.d), C.byref(f)) == 1

    @property
    def state(self) -> str:
        return str(self.lib.dll.tbm_cia402_state_str(int(self.d.state)).decode())


def _bank(lib: native.Lib, n: int = 2) -> tuple[cia402.DriveBank, list[tuple[int, bytes]]]:
    sent: list[tuple[int, bytes]] = []
    bank = cia402.DriveBank(n, BASE, RATED_MNM, [1500.0] * n, lambda i, d: sent.append((i, d)), lib)
    return bank, sent


# -- the EDS ---------------------------------------------------------------------------------------


def test_eds_loads_in_canopen_with_the_mapping_the_c_module_packs(lib: native.Lib) -> None:
    od: Any = canopen.import_od(EDS, node_id=0x25)   # Any: canopen types its entries as a union
    for index, dtype in ((0x6040, canopen.objectdictionary.UNSIGNED16), (0x6041, canopen.objectdictionary.UNSIGNED16),
                         (0x6060, canopen.objectdictionary.INTEGER8), (0x6061, canopen.objectdictionary.INTEGER8),
                         (0x6071, canopen.objectdictionary.INTEGER16), (0x6076, canopen.objectdictionary.UNSIGNED32),
                         (0x6077, canopen.objectdictionary.INTEGER16), (0x606C, canopen.objectdictionary.INTEGER32)):
        assert od[index].data_type == dtype, hex(index)
    node: Any = canopen.LocalNode(0x25, od)
    net = cia402.DriveNetwork(lambda i, d: None)
    net.add_node(node)
    node.rpdo.read(from_od=True)
    node.tpdo.read(from_od=True)
    r, t = node.rpdo[1], node.tpdo[1]
    assert [v.index for v in r.map] == [0x6040, 0x6071, 0x6060]
    assert [v.index for v in t.map] == [0x6041, 0x6077, 0x606C]
    assert r.cob_id == lib.dll.tbm_cia402_rpdo_id(0x25) == 0x225
    assert t.cob_id == lib.dll.tbm_cia402_tpdo_id(0x25) == 0x1A5
    assert t.trans_type == 1            # on every SYNC
    ctl = _Controller(lib, 0x25)
    cob, data = ctl.rpdo(0.0)
    assert cob == r.cob_id and len(data) == r.length // 8
    assert t.length // 8 == 8
    assert node.sdo[0x6076].raw == RATED_MNM


# -- the DBC (tools/gen_dbc.py from the schema's [[proto.cia402]], the source of tbm_cia402.c's layout) --

REPO = Path(__file__).resolve().parents[1]
SCHEMA_PDOS: list[dict[str, Any]] = tomllib.loads((REPO / "firmware" / "schema" / "tbm.toml").read_text())[
    "proto"]["cia402"]
DRIVE_BASE = int(cast(float, next(s.default for s in _schema.SETTINGS if s.name == "drive_node_id_base")))


@pytest.mark.parametrize("dbc", ["tbm_canopen.dbc", "tbm_canopen_fd.dbc"])
def test_dbc_decodes_the_c_rpdo_and_the_c_decodes_the_dbc_tpdo(lib: native.Lib, dbc: str) -> None:
    """cantools (strict) decodes the RPDO1 the C encoder (tbm_cia402_pack_rpdo) produced to the values it sent,
    and the C decoder (tbm_cia402_on_tpdo) reads a TPDO1 that cantools encoded to the same values; each
    drive's identifiers are the C module's, cyclic at Ts."""
    db = cantools.database.load_file(str(REPO / "firmware" / "proto" / dbc), strict=True)
    assert isinstance(db, cantools.database.can.Database)
    rated = RATED_MNM / 1000.0
    for m in range(_schema.MAX_MOTORS_DEFAULT):             # the drives of the DBC: one per motor
        node = DRIVE_BASE + m
        r = db.get_message_by_frame_id(int(lib.dll.tbm_cia402_rpdo_id(node)))
        t = db.get_message_by_frame_id(int(lib.dll.tbm_cia402_tpdo_id(node)))
        assert (r.name, t.name) == (f"DRIVE_RPDO1_{m}", f"DRIVE_TPDO1_{m}")
        assert (r.length, t.length) == (_schema.CIA402_RPDO_LEN, _schema.CIA402_TPDO_LEN)
        assert not r.is_fd and not t.is_fd
        assert r.cycle_time == t.cycle_time == round(1e3 * 0.01) and r.send_type == t.send_type == "Cyclic"
        assert t.senders == [f"DRIVE{m}"] and r.receivers == {f"DRIVE{m}"}
    ctl = _Controller(lib, DRIVE_BASE + 5, T_max=1500.0)
    lib.check(lib.dll.tbm_cia402_drive_init(C.byref(ctl.d), DRIVE_BASE + 5, rated, -1500.0, 1500.0), "init")
    rmsg, tmsg = db.get_message_by_name("DRIVE_RPDO1_5"), db.get_message_by_name("DRIVE_TPDO1_5")
    cases = [(0x0040, 0.0), (0x0031, 100.0), (0x0033, 100.0),            # walking up: no torque yet
             (0x0037, 812.3), (0x0037, -1234.5), (0x0037, 1500.0), (0x0037, -1e9),
             (0x0008, 500.0)]                                          # Fault: the fault reset, no torque
    for sw, torque in cases:
        # the drive's TPDO, encoded by cantools from raw values, decoded by the C module
        vel = -12345 if torque < 0 else 67890
        pm_act = int(round(torque / rated * 1000)) if abs(torque) < 1e6 else -800
        data = tmsg.encode({"Statusword": sw, "TorqueActual": pm_act, "VelocityActual": vel}, scaling=False)
        ctl.tpdo(tmsg.frame_id, data)
        assert (ctl.d.statusword, ctl.d.torque_pm, ctl.d.velocity) == (sw, pm_act, vel)
        phys = tmsg.decode(data)
        assert isinstance(phys, dict)
        c_rad_s = float(lib.dll.tbm_cia402_velocity_rad_s(C.byref(ctl.d)))
        assert float(cast(float, phys["VelocityActual"])) == pytest.approx(c_rad_s, rel=1e-6)
        # the controller's RPDO, encoded by the C module, decoded by cantools
        cob, payload = ctl.rpdo(torque)
        assert cob == rmsg.frame_id
        got = rmsg.decode(payload, decode_choices=False)
        assert isinstance(got, dict)
        enabled = bool(ctl.d.target_pm_sent)
        want_pm = int(lib.dll.tbm_cia402_torque_to_pm(torque, rated, ctl.d.lo_pm, ctl.d.hi_pm, None)) if enabled else 0
        assert got == {"Controlword": int(ctl.d.controlword), "TargetTorque": want_pm,
                       "ModesOfOperation": _schema.CIA402_MODE_CST}, (sw, torque)
    assert ctl.d.controlword == 0x0080                                 # the last case: fault reset
    assert ctl.d.saturated >= 1                                        # -1e9 N m clamped to T_min


def test_eds_maps_the_schema_pdo_layout() -> None:
    """firmware/proto/tbm_drive.eds maps, in byte order, the objects and widths of the schema's
    [[proto.cia402]] (the layout tbm_cia402.c packs and the DBC describes)."""
    od: Any = canopen.import_od(EDS, node_id=DRIVE_BASE)
    node: Any = canopen.LocalNode(DRIVE_BASE, od)
    net = cia402.DriveNetwork(lambda i, d: None)
    net.add_node(node)
    node.rpdo.read(from_od=True)
    node.tpdo.read(from_od=True)
    bits = {"INTEGER8": 8, "INTEGER16": 16, "INTEGER32": 32, "UNSIGNED8": 8, "UNSIGNED16": 16, "UNSIGNED32": 32}
    for d in SCHEMA_PDOS:
        pdo = (node.rpdo if d["pdo"] == "RPDO" else node.tpdo)[1]
        sigs = sorted(d["signal"], key=lambda sg: int(sg["byte"]))
        assert [(v.index, v.length) for v in pdo.map] == [(int(sg["object"]), bits[sg["type"]]) for sg in sigs]
        assert [v.offset for v in pdo.map] == [8 * int(sg["byte"]) for sg in sigs]
        assert pdo.length // 8 == getattr(_schema, f"CIA402_{d['pdo']}_LEN")


# -- the simulated drive ---------------------------------------------------------------------------


def test_c_controller_walks_the_simulated_drive_to_operation_enabled(lib: native.Lib) -> None:
    bank, sent = _bank(lib, 1)
    ctl = _Controller(lib, BASE)
    states = []
    for k in range(6):
        sent.clear()
        bank.sync(k * 0.01, [0.0], [0.0])
        ctl.tpdo(*sent[0])
        states.append(ctl.state)
        bank.on_frame(*ctl.rpdo(900.0), 0.0)
    assert states[:4] == ["switch_on_disabled", "ready_to_switch_on", "switched_on", "operation_enabled"]
    d = bank.drives[0]
    assert d.rpdos == 6 and d.state == "operation_enabled"
    # the drive's object dictionary holds what the C module packed: 900 N m of 1875 is 480 per mille
    assert d.node.sdo[0x6071].raw == 480 and d.node.sdo[0x6060].raw == cia402.MODE_CST
    assert d.command_Nm() == pytest.approx(900.0)
    # the TPDO carries the drive's torque and motor speed in the EDS's units; the C side reads them back
    sent.clear()
    bank.sync(0.06, [-750.0], [-123.456])
    ctl.tpdo(*sent[0])
    assert float(lib.dll.tbm_cia402_torque_Nm(C.byref(ctl.d))) == pytest.approx(-750.0)
    assert float(lib.dll.tbm_cia402_velocity_rad_s(C.byref(ctl.d))) == pytest.approx(-123.456, abs=1e-3)


def test_mode_other_than_cst_or_not_enabled_makes_no_torque(lib: native.Lib) -> None:
    bank, _ = _bank(lib, 1)
    d = bank.drives[0]
    d.node.sdo[0x6071].raw = 500
    d.node.sdo[0x6060].raw = cia402.MODE_CST
    assert d.command_Nm() == 0.0                        # switch on disabled
    for cw in (0x06, 0x07, 0x0F):
        d.node.sdo[0x6040].raw = cw                     # an SDO write drives the state machine too
    assert d.state == "operation_enabled"
    assert d.command_Nm() == pytest.approx(500 * 1.875)
    d.node.sdo[0x6060].raw = 9                          # cyclic synchronous velocity: not ours
    assert d.command_Nm() == 0.0
    d.node.sdo[0x6060].raw = cia402.MODE_CST
    d.node.sdo[0x6040].raw = 0x02                       # quick stop
    assert d.state == "quick_stop_active" and d.command_Nm() == 0.0
    d.node.sdo[0x6040].raw = 0x00
    assert d.state == "switch_on_disabled"


def test_a_canopen_master_drives_the_drive_by_sdo_over_a_virtual_bus() -> None:
    channel = f"tbm-cia402-{uuid.uuid4().hex[:8]}"
    slave_net, master_net = canopen.Network(), canopen.Network()
    slave_net.connect(interface="virtual", channel=channel, receive_own_messages=False)
    master_net.connect(interface="virtual", channel=channel, receive_own_messages=False)
    try:
        drive = cia402.SimDrive(slave_net, 0x30, RATED_MNM)
        remote = master_net.add_node(0x30, EDS)
        remote.sdo.RESPONSE_TIMEOUT = 10.0   # a loaded host: the server thread may be slow to answer
        assert remote.sdo[0x6041].raw == cia402.STATUSWORD["switch_on_disabled"]
        assert remote.sdo[0x6076].raw == RATED_MNM
        for cw, want in ((0x06, "ready_to_switch_on"), (0x07, "switched_on"), (0x0F, "operation_enabled")):
            remote.sdo[0x6040].raw = cw
            assert drive.state == want
            assert remote.sdo[0x6041].raw == cia402.STATUSWORD[want]
        remote.sdo[0x6060].raw = cia402.MODE_CST
        remote.sdo[0x6071].raw = -100
        assert drive.command_Nm() == pytest.approx(-187.5)
    finally:
        slave_net.disconnect()
        master_net.disconnect()


def test_drive_torque_lag_is_the_plants_drive_model(lib: native.Lib, p4: object) -> None:
    """The same setpoints through the simulated drives (RPDO -> command) and straight into the plant
    give the same drive torques: the lag is the plant's, not a second model."""
    n = 4
    bank, sent = _bank(lib, n)
    ctls = [_Controller(lib, BASE + i) for i in range(n)]
    a, b = Plant(p4, 0.01), Plant(p4, 0.01)   # type: ignore[arg-type]
    a.reset_equilibrium(4.0, 9e4)
    b.reset_equilibrium(4.0, 9e4)
    torques = np.array([700.0, 800.0, 900.0, 1000.0])
    for k in range(20):
        sent.clear()
        bank.sync(k * 0.01, a.torque_drive, np.asarray(a.params.q) * a.omega_p)
        for (cob, data), c in zip(sent, ctls):
            c.tpdo(cob, data)
        for i, c in enumerate(ctls):
            bank.on_frame(*c.rpdo(float(torques[i] if k < 10 else torques[i] / 2)), 0.0)
        u = np.array(bank.commands())
        a.step(u, 9e4)
        b.step(u, 9e4)
        assert np.array_equal(a.torque_drive, b.torque_drive)
        if k >= 3:   # enabled: the commands are the setpoints, to a per mille of T_N
            assert np.allclose(u, torques if k < 10 else torques / 2, atol=1.875 / 2 + 1e-9)
        else:
            assert np.all(u == 0.0)
    # the TPDO's 0x6077 is the plant's lagged torque, per mille of T_N
    sent.clear()
    bank.sync(0.2, a.torque_drive, np.asarray(a.params.q) * a.omega_p)
    for (cob, data), c, T in zip(sent, ctls, a.torque_drive):
        c.tpdo(cob, data)
        assert float(lib.dll.tbm_cia402_torque_Nm(C.byref(c.d))) == pytest.approx(T, abs=1.875 / 2 + 1e-6)


def test_drive_fault_reaches_the_supervisor_and_a_reset_clears_it_once_the_cause_is_gone(
        lib: native.Lib, drive4: native.DriveParams) -> None:
    bank, sent = _bank(lib, 4)
    ctls = [_Controller(lib, BASE + i) for i in range(4)]
    superv = native.Supervisor(drive4, lib)

    def sample(k: int) -> None:
        sent.clear()
        bank.sync(k * 0.01, [500.0] * 4, [10.0] * 4)
        for (cob, data), c in zip(sent, ctls):
            c.tpdo(cob, data)
        for c in ctls:
            bank.on_frame(*c.rpdo(500.0), 0.0)
        for m, t in [(f.motor, f.at_s) for f in bank.take_faults()]:
            superv.drive_fault(m, t)

    for k in range(4):
        sample(k)
    assert all(d.state == "operation_enabled" for d in bank.drives)
    bank.drives[2].set_fault(True)
    assert bank.drives[2].command_Nm() == 0.0           # fault reaction: no torque
    for k in range(4, 8):
        sample(k)
    assert bank.monitors[2].state == "fault" and ctls[2].state == "fault"
    assert superv.trips == [{"motor": 3, "cause": "drive fault", "at_s": pytest.approx(0.04)}]
    assert [f.reason for f in bank.faults] == ["statusword"]
    assert bank.drives[2].fault_resets == 0             # resets while the cause lasts do not clear it
    bank.drives[2].set_fault(False)
    lib.dll.tbm_cia402_clear_faults(C.byref(ctls[2].d))  # the operator's reset: resets allowed again
    for k in range(8, 16):
        sample(k)
    assert bank.drives[2].fault_resets == 1 and bank.drives[2].state == "operation_enabled"
    assert bank.summary()["states"] == {str(i): "operation_enabled" for i in range(1, 5)}


# -- tbm-hil run --drives cia402 on the loopback bus -------------------------------------------------


def _cfg(**kw: object) -> SimConfig:
    return SimConfig(scenario="step", plant="linear", duration_s=0.5, fd=True, **kw)  # type: ignore[arg-type]


def test_run_through_cia402_drives_on_the_loopback_bus() -> None:
    cfg = _cfg(controller={"drives": 1})
    bc = BusConfig(fd=True, loopback=True, timing="realtime")
    r = run_bus(cfg, bc)
    s = summarize(r.trace)
    native_run = summarize(run_bus(_cfg(), bc).trace)
    d = s["drives"]
    K = r.trace.steps
    assert d["protocol"] == "cia402" and native_run["drives"] == {"protocol": "native"}
    assert d["states"] == {str(i): "operation_enabled" for i in range(1, 5)}
    assert d["rpdos"] == {str(i): K for i in range(1, 5)} and d["faults"] == []
    assert d["node_ids"] == {str(i): BASE + i - 1 for i in range(1, 5)}
    assert s["deadline_misses"] == 0 and s["violations"] == 0 and s["supervisor_trips"] == []
    assert s["frames_by_type"]["rx"]["setpoint"] == 0          # no SETPOINT frames: RPDOs instead
    assert np.all(r.trace.extra["bus.frames.pdo"] == 2 * 4)   # one RPDO and one TPDO per motor and sample
    T = r.trace.torque_set
    assert np.all(T[:3] == 0.0) and np.all(T[3] > 0.0)       # three samples to walk to Operation enabled
    assert np.allclose(T / 1.875, np.round(T / 1.875), atol=1e-6)   # whole per mille of T_N
    assert s["rmse_omega_m"] < 1.5 * native_run["rmse_omega_m"]
    # the own motors' speeds are the drives' 0x606C over q_i: plausible, so no FAULT at all (0x606C taken
    # as the pinion speed unconverted fails the plausibility checks within three samples)
    assert s["faults"] == 0 and s["fault_list"] == []


@pytest.mark.parametrize("duration,recovers", [(None, False), (0.03, True)])
def test_drive_fault_on_the_loopback_bus(duration: float | None, recovers: bool) -> None:
    spec = "drive-fault:2@0.2" + (f"+{duration}" if duration else "")
    cfg = _cfg(controller={"drives": 1}, faults=[parse_fault(spec)])
    r = run_bus(cfg, BusConfig(fd=True, loopback=True, timing="realtime"))
    s = summarize(r.trace)
    d = s["drives"]
    assert d["faults"][0] == {"motor": 2, "at_s": pytest.approx(0.2), "reason": "statusword"}
    assert s["supervisor_trips"][0] == {"motor": 2, "cause": "drive fault", "at_s": pytest.approx(0.2)}
    e = s["fault_injection"][0]
    assert e["detected_by_nodes"]["by"] == f"agent 1: FAULT drive (detail {1 << 8 | 1})"
    assert e["detected_by_supervisor"]["by"] == "supervisor: drive 2 fault (statusword)"
    assert (d["states"]["2"] == "operation_enabled") == recovers
    assert d["fault_resets"]["2"] == (1 if recovers else 0)
    k = 21
    assert r.trace.torque_set[k, 1] == 0.0 and np.all(r.trace.torque_set[k, [0, 2, 3]] > 0.0)


def test_drive_fault_needs_cia402_drives() -> None:
    cfg = _cfg(faults=[parse_fault("drive-fault:1@0.1")])
    with pytest.raises(ValueError, match="needs --drives cia402"):
        validate_run(cfg, BusConfig(fd=True, loopback=True, timing="realtime"), check_daemon=False)
    with pytest.raises(ValueError, match="--drives cia402"):
        build_sim(cfg)
    with pytest.raises(ValueError, match="leave 1..127"):
        validate_run(_cfg(controller={"drives": 1, "drive_node_id_base": 125}),
                     BusConfig(fd=True, loopback=True, timing="realtime"), check_daemon=False)
    # the drives' node-IDs 3..6 on agent 1's (node 3, the default CANopen plan): refused before the run
    with pytest.raises(ValueError, match="identifier plan"):
        validate_run(_cfg(controller={"drives": 1, "drive_node_id_base": 3}),
                     BusConfig(fd=True, loopback=True, timing="realtime"), check_daemon=False)
    validate_run(_cfg(controller={"drives": 1, "drive_node_id_base": 4}),
                 BusConfig(fd=True, loopback=True, timing="realtime"), check_daemon=False)
