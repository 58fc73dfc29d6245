# SPDX-License-Identifier: Apache-2.0
"""The closed loop over vcan0 with tbm-agent processes (tbmhil.bus.harness.run_bus), against `tbm-hil sim`.

Short runs (2-3 s of simulated time) and the linear plant where the nonlinearity does not matter:
in the virtme-ng VM a sample costs ~50 ms (FD) to ~200 ms (classic) of emulated Python.
"""

from __future__ import annotations

import re
import stat
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tbmhil.bus import busload, protocol
from tbmhil.bus.agents import agent_path
from tbmhil.bus.canlog import read_log
from tbmhil.bus.harness import BusConfig, BusError, run_bus
from tbmhil.output.trace import summarize
from tbmhil.simulation.loop import SimConfig, run_sim

pytestmark = pytest.mark.hil

REPO_ROOT = Path(__file__).resolve().parents[2]
DBC = REPO_ROOT / "firmware" / "proto" / "tbm_canopen.dbc"   # the default (CANopen) plan, classic CAN

# `tbm-hil sim` runs the agents' bus nodes on the library's loopback bus (tbm_coord.h), on frames packed
# by the same codec as the harness's and the agents': in lockstep, the setpoints must be identical.


def _cfg(**kw: Any) -> SimConfig:
    base: dict[str, Any] = dict(scenario="set3", duration_s=2.0, plant="linear", motors=4, agents=2, iterations=3)
    base.update(kw)
    return SimConfig(**base)


def _assert_clean(result: Any) -> dict[str, Any]:
    assert result.agent_failures == [], result.agent_failures
    assert all(rc == 0 for rc in result.agent_exit_codes.values()), result.agent_exit_codes
    s = summarize(result.trace)
    assert s["constraint_violations"] == 0
    assert s["frames_rejected"]["total"] == 0, s["frames_rejected"]
    # nothing went out clamped: not the harness's measurements, not the agents' sequences or setpoints
    assert s["meas_saturated"] == 0, s["meas_saturated"]
    assert all(a["saturated"] == 0 for a in s["agent_status"].values()), s["agent_status"]
    return s


def _assert_identical(t: Any, ref: Any) -> None:
    d = np.abs(t.torque_set - ref.torque_set)
    assert np.array_equal(t.torque_set, ref.torque_set), \
        f"max |T_bus - T_sim| = {d.max():.4g} N m at sample {int(np.argmax(d.max(1)))}"
    assert np.array_equal(t.omega_m, ref.omega_m)


@pytest.mark.parametrize("scenario,fd", [("set3", True), ("set3", False), ("set2", True)],
                         ids=["set3-fd", "set3-classic", "set2-fd"])
def test_lockstep_matches_sim_bit_for_bit(scenario: str, fd: bool, hil_out: Path, report: dict[str, Any]) -> None:
    cfg = _cfg(scenario=scenario, duration_s=3.0 if fd else 2.0, fd=fd)
    kind = "fd" if fd else "classic"
    log = hil_out / f"lockstep_{scenario}_{kind}.log"
    result = run_bus(cfg, BusConfig(fd=fd, candump=str(log)))
    s = _assert_clean(result)
    ref = run_sim(_cfg(scenario=scenario, duration_s=cfg.duration_s, fd=fd))
    t = result.trace
    d = np.abs(t.torque_set - ref.torque_set)
    dw = np.abs(t.omega_m - ref.omega_m)
    report.update(kind=kind, samples=t.steps, max_torque_diff_Nm=float(d.max()),
                  rms_torque_diff_Nm=float(np.sqrt(np.mean(d ** 2))), max_omega_m_diff=float(dw.max()),
                  mean_iterations_bus=s["mean_iterations_used"],
                  mean_iterations_sim=float(np.mean(ref.iterations_used)),
                  round_trip_us=s["round_trip_us"], frames_per_sample=s["frames_per_sample"],
                  bus_load_pct=round(s["bus_load_pct"], 2), bus=s["bus_load_bitrate"], wall_time_s=s["wall_time_s"])
    _assert_identical(t, ref)
    assert s["deadline_misses"] == 0 and s["round_trip_samples"] == t.steps
    # CONFIG at sample 0 and 100, 200, ..., each after an NMT start (the CANopen plan, the default);
    # every sample the CiA 301 SYNC, the project's SYNC and MEAS (FD 1, classic 2 + n = 6 frames for n = 4)
    assert result.trace.meta["canopen"]["profile"] == "canopen"
    assert s["frames_tx"] == t.steps * (3 if fd else 8) + 2 * ((t.steps + 99) // 100)
    assert t.extra["bus.frames.setpoint"].min() == 2                # one per agent (2 motors: 1 chunk)
    assert s["faults"] == 0, s["fault_list"]                          # no agent timeout fired
    assert t.extra["bus.frames.status"].min() == 2
    # iterations from the bus equal the SEQ iterations seen; every agent reports one STATUS page per sample
    assert np.all(t.iterations_used >= 1) and np.all(t.iterations_used <= cfg.iterations)
    assert np.all(np.isfinite(t.extra["bus.compute_us.agent1"][5:]))


def test_lockstep_eight_motors_four_agents_matches_sim(report: dict[str, Any]) -> None:
    """More than two agents in sequence on a real bus: n = 8 over M = 4 agent processes (FD)."""
    cfg = _cfg(motors=8, agents=4, duration_s=1.0, fd=True)
    result = run_bus(cfg, BusConfig(fd=True))
    s = _assert_clean(result)
    ref = run_sim(_cfg(motors=8, agents=4, duration_s=1.0, fd=True))
    t = result.trace
    d = np.abs(t.torque_set - ref.torque_set)
    report.update(samples=t.steps, max_torque_diff_Nm=float(d.max()), frames_per_sample=s["frames_per_sample"],
                  round_trip_us=s["round_trip_us"], mean_iterations_bus=s["mean_iterations_used"],
                  mean_iterations_sim=float(np.mean(ref.iterations_used)), wall_time_s=s["wall_time_s"])
    assert t.torque_set.shape[1] == 8 and len(result.agent_exit_codes) == 4
    _assert_identical(t, ref)
    assert s["faults"] == 0, s["fault_list"]                 # no agent timeout fired
    assert t.extra["bus.frames.setpoint"].min() == 4          # one per agent (2 motors: 1 chunk)


# Issue 10 item 3: 32 motors, 16 agents, CAN FD, p_max = 3, the compact encoding (aggregated sequences,
# right-sized FD frames, one STATUS page per agent every 5 samples). The load is measured from the frames
# seen on vcan0 (worst-case stuffing of each frame's real length), deterministic in lockstep. The CANopen
# heartbeats are off: they follow the wall clock (can_heartbeat_ms), and in lockstep in an emulated VM a
# 10 ms sample takes seconds, so their count per sample would measure the emulation, not the protocol
# (on a real bus 16 heartbeats per 100 ms are 1.6 one-byte frames per sample, ~1 % at 1 Mbit/s).
BUSLOAD_32 = {"seq_aggregate": 1, "status_period": 5, "can_heartbeat_ms": 0}
BUSLOAD_LIMIT_PCT = 50.0


@pytest.mark.long
def test_lockstep_32_motors_16_agents_fd_bus_load(report: dict[str, Any]) -> None:
    """n = 32 over M = 16 agent processes: lockstep == sim bit for bit, the measured load <= 50 % and <= the
    model's worst case (every iteration sent)."""
    cfg = _cfg(motors=32, agents=16, duration_s=1.0, fd=True, controller=dict(BUSLOAD_32))
    result = run_bus(cfg, BusConfig(fd=True))
    s = _assert_clean(result)
    ref = run_sim(_cfg(motors=32, agents=16, duration_s=1.0, fd=True, controller=dict(BUSLOAD_32)))
    t = result.trace
    model = busload.load_pct(32, 16, 10, 3, busload.FD_1M_5M, 0.01, BUSLOAD_32["status_period"], True)
    report.update(samples=t.steps, bus_load_pct=round(s["bus_load_pct"], 2), model_worst_pct=round(model, 2),
                  frames_per_sample=s["frames_per_sample"], mean_iterations_bus=s["mean_iterations_used"],
                  mean_iterations_sim=float(np.mean(ref.iterations_used)), wall_time_s=s["wall_time_s"])
    assert t.torque_set.shape[1] == 32 and len(result.agent_exit_codes) == 16
    _assert_identical(t, ref)
    assert s["faults"] == 0, s["fault_list"]
    assert s["bus_load_bitrate"] == busload.FD_1M_5M.name
    assert 0.0 < s["bus_load_pct"] <= model
    assert s["bus_load_pct"] <= BUSLOAD_LIMIT_PCT


def test_lockstep_is_deterministic(report: dict[str, Any]) -> None:
    cfg = _cfg(duration_s=1.5, seed=7)
    a = run_bus(cfg, BusConfig(fd=True))
    b = run_bus(_cfg(duration_s=1.5, seed=7), BusConfig(fd=True))
    for r in (a, b):
        _assert_clean(r)
        assert r.trace.meta["faults"] == 0, r.trace.meta["fault_list"]   # no agent timeout fired
    assert np.array_equal(a.trace.torque_set, b.trace.torque_set)
    assert np.array_equal(a.trace.omega_m, b.trace.omega_m)
    assert np.array_equal(a.trace.iterations_used, b.trace.iterations_used)
    report.update(samples=a.trace.steps, identical=True)


@pytest.mark.parametrize("coordination", ["parallel", "decentralized", "centralized"])
def test_other_coordinations_over_the_bus(coordination: str, report: dict[str, Any]) -> None:
    cfg = _cfg(coordination=coordination, fd=True)
    result = run_bus(cfg, BusConfig(fd=True))
    s = _assert_clean(result)
    t = result.trace
    assert np.all(t.torque_set >= 0.0) and np.all(t.torque_set <= 1500.0)
    assert np.all(np.isfinite(t.omega_m))
    assert s["max_abs_err_omega_m_final20"] < 0.05, s["max_abs_err_omega_m_final20"]   # holds 4 rad/s
    ref = run_sim(_cfg(coordination=coordination, fd=True))
    d = float(np.abs(t.torque_set - ref.torque_set).max())
    report.update(max_torque_diff_Nm=d, frames_per_sample=s["frames_per_sample"], agents=s["agents"],
                  round_trip_us=s["round_trip_us"])
    _assert_identical(t, ref)
    if coordination in ("decentralized", "centralized"):
        assert t.extra["bus.frames.seq"].sum() == 0       # nothing exchanged


def test_candump_log_decodes_completely(hil_out: Path, report: dict[str, Any]) -> None:
    """Classic CAN (multiplexed MEAS chunks, every STATUS page), then `python -m cantools decode`."""
    log = hil_out / "decode_classic.log"
    result = run_bus(_cfg(duration_s=0.3), BusConfig(fd=False, candump=str(log)))
    _assert_clean(result)
    entries = read_log(log)      # python-can's CanutilsLogReader
    assert len(entries) == result.trace.meta["frames_tx"] + result.trace.meta["frames_rx"]
    times = [m.timestamp for m in entries]
    assert times == sorted(times)
    assert sum(1 for m in entries if not m.is_rx) == result.trace.meta["frames_tx"]
    db = protocol.database(str(DBC))
    names = {db.get_message_by_frame_id(m.arbitration_id).name for m in entries}
    assert {"SYNC", "MEAS", "SEQ_0", "SEQ_1", "SETPOINT_0", "SETPOINT_1", "STATUS_0", "STATUS_1", "NMT",
            "CO_SYNC"} <= names
    lines = log.read_text().splitlines()
    r = subprocess.run([sys.executable, "-m", "cantools", "decode", str(DBC)], input=log.read_text(),
                       capture_output=True, text=True, timeout=900, cwd=REPO_ROOT)
    assert r.returncode == 0, r.stderr
    out = r.stdout.splitlines()
    heads = [i for i, ln in enumerate(out) if ln.startswith("(")]
    assert len(heads) == len(lines)
    for i, line, m in zip(heads, lines, entries):
        assert out[i] == line + " ::", out[i]                 # decoded: the message follows on the next line
        assert out[i + 1] == db.get_message_by_frame_id(m.arbitration_id).name + "(", out[i + 1]
    assert "Unknown frame id" not in r.stdout
    report.update(lines=len(lines), messages=sorted(names))


def test_realtime_runs_and_counts_deadline_misses(in_vm: bool, report: dict[str, Any]) -> None:
    """Realtime at a sample time the machine can hold: 100 ms in the VM, 10 ms natively. The plant model
    runs at that Ts too; the agents' timeouts are Ts/(2 p M) and Ts/4. Wall-clock numbers are reported,
    not asserted."""
    Ts = 0.1 if in_vm else 0.01
    cfg = _cfg(duration_s=5.0 if in_vm else 3.0, Ts_s=Ts)
    result = run_bus(cfg, BusConfig(fd=True, timing="realtime"))
    assert result.agent_failures == []
    s = summarize(result.trace)
    t = result.trace
    assert s["timing"] == "realtime" and s["steps"] == t.steps
    assert isinstance(s["deadline_misses"], int) and 0 <= s["deadline_misses"] <= t.steps
    assert s["deadline_misses"] == int(np.count_nonzero(t.extra["bus.deadline_miss"]))
    assert np.all(t.torque_set >= 0.0) and np.all(t.torque_set <= 1500.0)
    report.update(Ts_s=Ts, samples=t.steps, deadline_misses=s["deadline_misses"],
                  misses_by_agent=s["deadline_misses_by_agent"], late_frames=s["late_frames"],
                  overruns=s["overruns"], round_trip_us=s["round_trip_us"],
                  agent_timeouts_ms=s["agent_timeouts_ms"], agent_status=s["agent_status"],
                  rmse_omega_motor_side=s["rmse_omega_motor_side"])


def _wrapper(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "agent-wrapper.sh"
    p.write_text("#!/bin/sh\n" + body)
    p.chmod(p.stat().st_mode | stat.S_IXUSR)
    return p


def test_nonzero_exit_at_sigterm_is_reported(tmp_path: Path) -> None:
    real = agent_path()
    wrapper = _wrapper(tmp_path, f'"{real}" "$@" &\npid=$!\ntrap \'kill -TERM $pid; wait $pid; exit 7\' TERM\n'
                                 'wait $pid\n')
    result = run_bus(_cfg(duration_s=0.2), BusConfig(fd=True, agent=str(wrapper)))
    assert result.agent_exit_codes == {1: 7, 2: 7}
    assert len(result.agent_failures) == 2 and "agent 1 exited 7" in result.agent_failures[0]


def test_agent_with_another_configuration_refuses_to_run(tmp_path: Path) -> None:
    """Agent 2 runs with another input-move weight than the harness expects: its configuration hash
    differs, so it sends FAULT CONFIG and stays off, and the run stops at once saying so."""
    real = agent_path()
    wrapper = _wrapper(tmp_path, 'id=""\nfor a in "$@"; do\n  if [ "$prev" = "--id" ]; then id=$a; fi\n'
                                 '  prev=$a\ndone\nif [ "$id" = "2" ]; then\n'
                                 f'  exec "{real}" "$@" --set r_du=20\nfi\nexec "{real}" "$@"\n')
    with pytest.raises(BusError) as e:
        run_bus(_cfg(duration_s=0.2), BusConfig(fd=True, agent=str(wrapper), wait_s=20.0))
    msg = str(e.value)
    assert "refuse the configuration (FAULT CONFIG): agent 2 has configuration hash" in msg, msg
    assert "agent 1 has" not in msg


def test_missing_setpoint_names_agent_and_sample(tmp_path: Path) -> None:
    """Agent 2 listens on classic CAN while the run is FD: it never hears MEAS_FD."""
    real = agent_path()
    wrapper = _wrapper(tmp_path, 'args=""\nid=""\nfor a in "$@"; do\n  if [ "$prev" = "--id" ]; then id=$a; fi\n'
                                 '  prev=$a\ndone\nif [ "$id" = "2" ]; then\n'
                                 f'  exec "{real}" "$@" --no-fd\nfi\nexec "{real}" "$@"\n')
    with pytest.raises(BusError) as e:
        run_bus(_cfg(duration_s=0.2), BusConfig(fd=True, agent=str(wrapper), wait_s=3.0))
    msg = str(e.value)
    assert re.search(r"agent 2 sent no complete SETPOINT.* for sample 0", msg), msg
    assert "agent 1" in msg    # the agents' logs follow the message
