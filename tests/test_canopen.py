# SPDX-License-Identifier: Apache-2.0
"""The CANopen profile (docs/protocol.md, section 1) without SocketCAN: the whole frame stream of a
loopback run against the CiA 301 identifier rules (every identifier in its sender's own ranges,
well-formed NMT, SYNC, heartbeat and EMCY frames), a CANopen master (the `canopen` package) fed
with that stream over python-can's virtual bus, the identifier plan from the settings (machine
file, --set) and the legacy plan. tests/hil/test_canopen_master.py does the same on vcan."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest

from canopen_rules import check_canopen_stream
from tbmhil.bus import protocol
from tbmhil.bus.canlog import read_log
from tbmhil.bus.harness import BusConfig, run_bus
from tbmhil.control import native
from tbmhil.simulation.faults import parse_fault
from tbmhil.simulation.loop import SimConfig, run_sim


def _loopback(tmp_path: Path, fd: bool, faults: list[str] | None = None, **settings: Any) -> tuple[Any, Any,
                                                                                                     list[protocol.Frame]]:
    cfg = SimConfig(scenario="step", plant="linear", duration_s=0.5, fd=fd,
                    faults=[parse_fault(x) for x in faults or []], controller=dict(settings))
    log = tmp_path / "run.log"
    r = run_bus(cfg, BusConfig(fd=fd, loopback=True, timing="realtime", candump=str(log)))
    frames = [protocol.Frame.from_can(m) for m in read_log(log)]
    s = native.default_settings(cfg.motors, 2, cfg.coordination, Ts_s=cfg.Ts_s, max_iterations=cfg.iterations,
                                **cfg.overrides())
    return r, native.id_plan(s, "fd" if fd else "classic", 2, cfg.motors), frames


@pytest.mark.parametrize("fd", [False, True], ids=["classic", "fd"])
def test_loopback_stream_keeps_the_canopen_id_rules(tmp_path: Path, fd: bool) -> None:
    r, plan, frames = _loopback(tmp_path, fd)
    counts = check_canopen_stream(frames, plan, 2)
    K = 50
    assert counts["sync"] == K               # one CiA 301 SYNC per sample
    assert counts["nmt"] >= 1                # the start before the first CONFIG
    if fd:
        # (the loopback's classic bus at 500 kbit/s is overloaded at n = 4, docs/protocol.md section 4:
        # there the lowest priorities, boot-up and heartbeat, starve)
        assert counts["bootup"] == 2         # each node once
        assert counts["heartbeat"] >= 2 * 4  # 100 ms heartbeats over 0.5 s
    faults = sum(1 for f in frames if (hit := native.plan_find(plan, f.id, f.fd)) and hit[0] in ("fault", "trip")
                 and hit[1] != native.SUPERVISOR)
    # an EMCY with every FAULT of a node (on the overloaded classic bus the FAULT PDOs, lower in
    # priority than the EMCYs, may still be queued when the run ends)
    assert counts["emcy"] >= faults and (counts["emcy"] > 0) == (faults > 0)
    if fd:
        # on the overloaded classic bus the faults are the load's. On FD: no fault, and the in-process
        # sim's setpoints
        assert counts["emcy"] == 0
        ref = run_sim(SimConfig(scenario="step", plant="linear", duration_s=0.5, fd=fd))
        assert np.array_equal(r.trace.torque_set, ref.torque_set)


def test_cia402_drives_keep_the_canopen_id_rules(tmp_path: Path) -> None:
    """--drives cia402 under the CANopen plan: the drives (node-IDs drive_node_id_base + motor, default
    32..35) are in the plan, apart from the supervisor's (1) and the agents' (2, 3) node-IDs; the agents'
    RPDO1 to them and their TPDO1 lie in each drive's own range, every other frame in its sender's."""
    r, plan, frames = _loopback(tmp_path, True, drives=1)
    base = int(native.SETTINGS["drive_node_id_base"].default)  # type: ignore[arg-type]
    assert (int(plan.drive_node_id), int(plan.n_drives)) == (base, 4)
    counts = check_canopen_stream(frames, plan, 2)
    rpdo = {native.plan_drive_id(plan, m, False) for m in range(4)}
    tpdo = {native.plan_drive_id(plan, m, True) for m in range(4)}
    assert rpdo == {0x200 + base + m for m in range(4)} and tpdo == {0x180 + base + m for m in range(4)}
    ids = [f.id for f in frames]
    assert all(ids.count(i) >= 40 for i in rpdo | tpdo)     # every motor's RPDO and TPDO, ~50 samples
    assert counts["drive_pdo"] == sum(1 for i in ids if i in rpdo | tpdo)
    assert r.trace.meta is not None
    # a drive on an agent's node-ID is refused before the run
    s = native.default_settings(4, 2, "sequential", drives=1, drive_node_id_base=2)
    with pytest.raises(native.TbmError):
        native.id_plan(s, "fd", 2, 4)


def test_a_canopen_master_sees_well_formed_nodes(tmp_path: Path) -> None:
    """The stream of a run with a dead agent, replayed to a `canopen` master on python-can's virtual
    bus: both nodes' heartbeats (boot-up, then operational), the survivor's EMCY for the silent agent
    decoded by canopen's EmcyConsumer to the schema's CiA 301 code with the project's code inside."""
    canopen = pytest.importorskip("canopen")
    _r, plan, frames = _loopback(tmp_path, True, ["kill-agent:2@0.2"])
    counts = check_canopen_stream(frames, plan, 2)
    assert counts["emcy"] >= 1
    channel = f"tbm-canopen-{time.monotonic_ns()}"
    net = canopen.Network()
    net.connect(interface="virtual", channel=channel, receive_own_messages=False)
    tx = can.Bus(interface="virtual", channel=channel)
    try:
        nodes = {}
        for a in range(2):
            nid = native.canopen_node_id(plan, a)
            nodes[a] = net.add_node(canopen.RemoteNode(nid, canopen.ObjectDictionary()))
        states: dict[int, list[int]] = {0: [], 1: []}    # the heartbeats' state codes
        for a, nd in nodes.items():
            nd.nmt.add_heartbeat_callback(lambda st, a=a: states[a].append(int(st)))
        for f in frames:
            tx.send(f.to_can())
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and (not nodes[0].emcy.log or len(states[1]) < 2):
            time.sleep(0.01)
        assert nodes[0].nmt.state == "OPERATIONAL"
        assert states[0][0] == 0 and 0x05 in states[0]            # boot-up, then operational
        assert states[1][0] == 0 and 0x05 in states[1]            # the dead one too, until it died
        silent = native.FAULT_CODES.index("agent_silent")
        want_code, want_reg = native.fault_emcy(silent)
        got = [e for e in nodes[0].emcy.log if e.data[0] == silent]
        assert got, [str(e) for e in nodes[0].emcy.log]
        e = got[0]
        assert (e.code, e.register) == (want_code, want_reg) == (0x8130, 0x11)
        assert int.from_bytes(e.data[2:4], "little") == 1        # detail: agent index 1 (the dead one)
        assert not nodes[1].emcy.log
    finally:
        tx.shutdown()
        net.disconnect()


def test_plan_from_the_settings_and_its_range_checks(tmp_path: Path) -> None:
    """can_node_id / can_supervisor_node_id / bases via the settings (--set, machine [controller]):
    the stream follows them; a plan outside the rules is refused before the run."""
    _r, plan, frames = _loopback(tmp_path, True, can_node_id=40, can_supervisor_node_id=100)
    assert int(plan.node_id) == 40 and int(plan.supervisor_node_id) == 100
    check_canopen_stream(frames, plan, 2)
    assert {f.id for f in frames} >= {0x700 + 40, 0x700 + 41, 0x380 + 40, 0x280 + 100, 0x300 + 100, 0x480 + 41}
    s = native.default_settings(4, 2, "sequential", can_base_status=0x580)   # the SDO range
    with pytest.raises(native.TbmError):
        native.id_plan(s, "classic", 2)
    with pytest.raises(native.TbmError):
        native.default_settings(4, 2, "sequential", can_node_id=128)         # the setting's own range


def test_legacy_profile_stays_selectable(tmp_path: Path) -> None:
    """can_profile = 1: protocol version 2's identifiers, no NMT, heartbeat or SYNC counter frame."""
    r, plan, frames = _loopback(tmp_path, True, can_profile=1)
    assert native.CAN_PROFILES[int(plan.profile)] == "legacy"
    ids = {f.id for f in frames}
    assert 0x080 in ids and 0x1C0 in ids and 0x240 in ids and 0x141 in ids   # SYNC, MEAS_FD, SEQ_FD_0, SETPOINT_FD_1
    assert all(protocol.service(f)[0] in ("none", "sync") for f in frames)
    assert all(len(f.data) == 4 for f in frames if f.id == 0x080)             # the project's SYNC
    ref = run_sim(SimConfig(scenario="step", plant="linear", duration_s=0.5, fd=True, controller={"can_profile": 1}))
    assert np.array_equal(r.trace.torque_set, ref.torque_set)


REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("kind", ["classic", "fd"])
def test_canopen_dbc_is_the_c_plan_and_decodes_its_frames(kind: str) -> None:
    """firmware/proto/tbm_canopen{,_fd}.dbc (tools/gen_dbc.py, from the schema's TBM_CANOPEN_* limits)
    carries the identifiers of the C default plan, and decodes the C frames (strict lengths)."""
    path = REPO / "firmware" / "proto" / ("tbm_canopen_fd.dbc" if kind == "fd" else "tbm_canopen.dbc")
    db = protocol.database(str(path))
    plan = native.default_plan("canopen", kind)
    names = {m.name for m in db.messages}
    for ident, (t, src) in native.frame_classes(plan=plan).items():
        fd = kind == "fd" and t in ("meas", "seq", "setpoint")
        hit = native.plan_find(plan, ident, fd)
        if hit is None or hit[2] != fd:
            continue
        name = protocol.message_name(t, "fd" if fd else "classic", src)
        assert name in names, name
        assert db.get_message_by_name(name).frame_id == ident, name
    enc = protocol.Encoder(plan)
    frames = [enc.nmt(native.NMT_START), enc.co_sync(7), enc.sync(7), enc.config(7, 0x1234),
              *enc.meas(kind, 7, 4.0, 4.1, 9e4, [20.0] * 4), *enc.seq(kind, 3, 7, 1, [0.5] * 20),
              *enc.setpoint(kind, 15, 7, [800.0, 801.0]), enc.status(0, 7, 2, {}), enc.fault(1, 7, 9, 1),
              enc.trip(7, 7), enc.reset(7, 1),
              protocol.Frame(*native.pack_emcy(3, 9, False, 1)),
              protocol.Frame(*native.pack_heartbeat(17, "operational"))]
    for f in frames:
        m = db.get_message_by_frame_id(f.id)
        m.decode(protocol.padded(f.data, m))   # the right-sized FD frames padded to the DBC length
        if protocol.service(f)[0] == "none":
            assert m.name == protocol.message_of(f, plan)
            assert protocol.decode(f, plan).name == m.name


def test_generated_canopen_dbcs_are_not_stale() -> None:
    import subprocess
    import sys

    r = subprocess.run([sys.executable, str(REPO / "tools" / "gen_dbc.py"), "--check"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
