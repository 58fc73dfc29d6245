# SPDX-License-Identifier: Apache-2.0
"""Bus faults on vcan0 with tbm-agent processes (bus/harness.py SocketCanFaults): a real dead node.

kill-agent:2@0.5+0.5 SIGKILLs agent 2's process at 0.5 s and starts it again at 1.0 s with its command line.
A new process is off the bus until the next CONFIG with its hash (every proto_config_period = 100 samples),
so the run lasts until 10 samples after the first CONFIG the restarted process can hear: in the VM (Ts =
100 ms, as the realtime test of test_bus_run.py) that is the CONFIG of sample 100, natively (Ts = 10 ms) the
one of sample 200 (the process is started in the slack just before CONFIG(100), too late for it).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tbmhil.bus.harness import BusConfig, run_bus
from tbmhil.control import native
from tbmhil.output.trace import summarize
from tbmhil.simulation.faults import parse_fault
from tbmhil.simulation.loop import SimConfig

pytestmark = pytest.mark.hil

#: samples after the kill within which the live agent says so (issue 9: "detect it within 2 samples")
DETECT_SAMPLES = 2


def _samples(col: Any) -> list[int]:
    return [int(k) for k in np.nonzero(np.asarray(col) != 0)[0]]


def test_kill_agent_is_detected_the_live_agent_goes_on_and_the_killed_one_rejoins(in_vm: bool, hil_out: Path,
                                                                                  report: dict[str, Any]) -> None:
    Ts = 0.1 if in_vm else 0.01
    period = int(native.limits()["proto_config_period"])
    k_kill, k_restart = int(round(0.5 / Ts)), int(round(1.0 / Ts))
    k_config = (k_restart // period + 1) * period          # the first CONFIG after the restart's slack
    steps = k_config + 10
    spec = "kill-agent:2@0.5+0.5"
    cfg = SimConfig(scenario="set3", duration_s=steps * Ts, Ts_s=Ts, plant="linear", motors=4, agents=2,
                    iterations=3, faults=[parse_fault(spec)])
    out = hil_out / "kill-agent"
    out.mkdir(parents=True, exist_ok=True)
    result = run_bus(cfg, BusConfig(fd=True, timing="realtime", logs=[str(out / "kill-agent.asc")],
                                    agent_log_dir=str(out)))
    t = result.trace
    s = summarize(t)
    entry = s["fault_injection"][0]
    # what happened, written before the checks (the VM run is slow; a failure must say where)
    seen = {"samples_without_setpoint": entry.get("samples_without_setpoint"),
            "no_setpoint_samples": {m: _samples(t.extra[f"drive.no_setpoint.m{m}"]) for m in range(1, 5)},
            "deadline_miss_samples": _samples(t.extra["bus.deadline_miss"]),
            "deadline_misses_by_agent": s["deadline_misses_by_agent"], "overruns": s["overruns"],
            "late_frames": s["late_frames"], "agent_status": s["agent_status"], "fault_list": s["fault_list"],
            "frames_rejected": s["frames_rejected"], "socketcan_faults": s.get("socketcan_faults"),
            "fault_injection": s["fault_injection"], "agent_exit_codes": s["agent_exit_codes"],
            "round_trip_us": s["round_trip_us"], "wall_time_s": s["wall_time_s"]}
    (out / "seen.json").write_text(json.dumps(seen, indent=1, default=str) + "\n")
    assert result.agent_failures == [], result.agent_failures
    assert result.agent_exit_codes == {1: 0, 2: 0}, result.agent_exit_codes   # the restarted one too, at SIGTERM
    assert s["violations"] == 0 and s["constraint_violations"] == 0
    sc = s["socketcan_faults"]
    assert sc["counts"]["killed"] == 1 and sc["counts"]["restarted"] == 1, sc
    assert [(a["action"], a["sample"]) for a in sc["actions"]] == [("kill", k_kill), ("restart", k_restart)]
    assert len(s["fault_injection"]) == 1
    assert entry["spec"] == spec and entry["injected_at_s"] == pytest.approx(k_kill * Ts)
    # the live agent 1 says so: FAULT AGENT_SILENT naming agent 2 (detail 1: 0-based id) within 2 samples
    silent = [f for f in s["fault_list"] if f["source"] == "agent 1" and f["code"] == "agent_silent"]
    assert silent and silent[0]["detail"] == 1, s["fault_list"]
    assert k_kill <= silent[0]["sample"] <= k_kill + DETECT_SAMPLES, silent
    nodes = entry["detected_by_nodes"]
    assert nodes is not None and nodes["by"].startswith("agent 1: FAULT")
    assert entry["detected_at_s"] <= k_kill * Ts + DETECT_SAMPLES * Ts + 1e-9, entry
    # ... and keeps sending its setpoints: the bug of issue 9 was none at all from the kill on. Natively every
    # sample but the ones before it declares agent 2 silent. In the VM the emulated harness misses some of the
    # live agent's setpoints anyway (overruns and late frames: docs/hil.md "Measured in the VM"): 26, 12 and 4 of
    # the 105 samples from the kill on in three runs, scattered, never more than 3 in a row; the bound is half.
    sws = entry["samples_without_setpoint"]
    after = t.steps - k_kill
    live_bound = after // 2 if in_vm else DETECT_SAMPLES
    assert sws["1"] == sws["2"] <= live_bound, sws
    # agent 2's motors go without setpoints while it is dead and until the CONFIG it can hear, then get them again
    no3, no4 = t.extra["drive.no_setpoint.m3"], t.extra["drive.no_setpoint.m4"]
    back = [k for k in range(k_restart, t.steps) if no3[k] == 0 and no4[k] == 0]
    assert back, "agent 2 never rejoined"
    assert k_config <= back[0] <= k_config + 2, (back[0], k_config)
    assert np.all(no3[k_kill:back[0]] != 0) and np.all(no4[k_kill:back[0]] != 0)
    rest = t.steps - back[0]
    fresh_after = int(np.count_nonzero((no3[back[0]:] == 0) & (no4[back[0]:] == 0)))
    assert fresh_after >= (rest // 2 if in_vm else rest - DETECT_SAMPLES), (fresh_after, rest)
    assert sws["3"] == sws["4"] >= back[0] - k_kill
    report.update(Ts_s=Ts, steps=t.steps, kill_sample=k_kill, restart_sample=k_restart,
                  agent_silent_sample=silent[0]["sample"], detected_at_s=entry["detected_at_s"],
                  detected_by=entry["detected_by"], detected_by_nodes=nodes["by"], rejoined_sample=back[0],
                  samples_without_setpoint=sws, max_abs_err_omega_m=entry["max_abs_err_omega_m"],
                  recovered_at_s=entry["recovered_at_s"], counters=entry["counters"],
                  fresh_after_rejoin=[fresh_after, rest], actions=sc["actions"],
                  deadline_misses_by_agent=s["deadline_misses_by_agent"],
                  overruns=s["overruns"])
