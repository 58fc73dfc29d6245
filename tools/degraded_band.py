#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""`make degraded`: the speed band the machine still holds in degraded operation (issue 9, section 3).

Each case is a fault at T_FAULT against the step scenario's load (90 kN m, 4 motors, 2 agents,
sequential, the nonlinear plant), at a constant reference omega_ref (a two-row profile, scenario
set1; the run starts at the equilibrium at omega_ref with all four motors). The reference is
"held" when |omega_m - omega_ref| stays within RECOVERY_TOL_RAD_S (0.1 rad/s, the band of
docs/faults.md's recovered_at_s) over the last HOLD_S of the run and omega_ref lies within the
physical limit: the linear steady state of the drives that are left at T_min and T_max
(tbmhil.simulation.plant), within 0..7 rad/s (the design's output range). Above that limit a run
can end within the band only because the speed drifts off slowly once the drives are at their
limit (the open-loop mode, tau ~ 9 s). The band is the lowest to the highest held reference of
the sweep (SPEEDS); references more than SKIP_BEYOND_RAD_S outside the limit are not run ("-").

Cases (motor 2, agent 2 = motors 3 and 4):

  none             no fault (4 motors)
  drive-fail       drive 2 loses its torque; the controller is told (its run-time limit 0 on every
                   agent, tbm_agent_set_limits: SimConfig.drive_fail) - what a node does once it
                   knows (a CiA 402 drive's fault state)
  drive-fail-blind drive 2 loses its torque; the controller is not told (today's MEAS carries no
                   drive torque): only the output correction sees it
  drive-stuck      drive 2's torque stuck at T_max (1500 N m); the controller is not told
  agent-dies       agent 2 killed (tbm-hil run --loopback, bus nodes in virtual time): its drives
                   drop the stale setpoint (0 N m after --drive-timeout), agent 1 declares it silent
                   and takes over with motors 1 and 2

    tools/degraded_band.py [--cases none,drive-fail,...] [--speeds 1,2,...] [--duration 12]
                           [--doc docs/safety.md] [--json build/degraded/band.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from doc_block import write_block  # tools/doc_block.py (this directory is on sys.path)

from tbmhil.bus.harness import BusConfig, run_bus
from tbmhil.control import native
from tbmhil.simulation.faults import RECOVERY_TOL_RAD_S, parse_fault
from tbmhil.simulation.loop import SimConfig, run_sim
from tbmhil.simulation.plant import steady_state_omega_m
from tbmhil.simulation.scenarios import NOMINAL_LOAD_NM, OMEGA_MAX_RAD_S

BEGIN, END = "<!-- degraded-band:begin -->", "<!-- degraded-band:end -->"
T_FAULT = 2.0
HOLD_S = 2.0
MOTORS, AGENTS = 4, 2
SPEEDS = [1.0, 2.0, 3.0, 3.5, 4.0, 5.0, 5.5, 6.0, 7.0]           # rad/s, within 0..7
# references this far beyond the physical limit are not run (not held; "-" in the table)
SKIP_BEYOND_RAD_S = 0.5
CASES = ("none", "drive-fail", "drive-fail-blind", "drive-stuck", "agent-dies")
DEFAULT_CASES = CASES[1:]   # "none": 4 motors hold all of 0..7 rad/s (physical limit 7.92 rad/s)
DESCRIPTION = {
    "none": "no fault: 4 motors",
    "drive-fail": "drive 2 loses its torque, the controller told (run-time limit 0)",
    "drive-fail-blind": "drive 2 loses its torque, the controller not told",
    "drive-stuck": "drive 2 stuck at T_max = 1500 N m, the controller not told",
    "agent-dies": "agent 2 dies (motors 3, 4: their drives drop the stale setpoint)",
}


def physical_band(case: str) -> tuple[float, float]:
    """(lowest, highest) omega_m the drives that are left can hold at the load: the linear steady
    state with them at T_min resp. T_max (a stuck drive at its torque, a lost one at 0), within
    0..OMEGA_MAX_RAD_S."""
    d = native.default_params(MOTORS)
    lo_t, hi_t = np.array(d.T_min_Nm, dtype=float), np.array(d.T_max_Nm, dtype=float)
    if case in ("drive-fail", "drive-fail-blind"):
        lo_t[1] = hi_t[1] = 0.0
    elif case == "drive-stuck":
        lo_t[1] = hi_t[1] = float(d.T_max_Nm[1])
    elif case == "agent-dies":
        lo_t[2:] = hi_t[2:] = 0.0
    lo = steady_state_omega_m(d.plant, lo_t, NOMINAL_LOAD_NM)
    hi = steady_state_omega_m(d.plant, hi_t, NOMINAL_LOAD_NM)
    return max(lo, 0.0), min(hi, OMEGA_MAX_RAD_S)


def run_point(case: str, w: float, duration: float, profile_dir: Path) -> dict[str, Any]:
    prof = profile_dir / f"ref-{w:g}.csv"
    prof.write_text(f"t_s,omega_ref_rad_s,load_Nm\n0,{w:g},{NOMINAL_LOAD_NM:g}\n{duration + 1:g},{w:g},"
                    f"{NOMINAL_LOAD_NM:g}\n")
    t = f"{T_FAULT:g}"
    faults = {"none": [], "drive-fail": [f"drive-fail:2@{t}"], "drive-fail-blind": [f"drive-fail:2@{t}"],
              "drive-stuck": [f"drive-stuck:2:1500@{t}"], "agent-dies": [f"kill-agent:2@{t}"]}[case]
    cfg = SimConfig(scenario="set1", profile_csv=str(prof), duration_s=duration, motors=MOTORS, agents=AGENTS,
                    plant="nonlinear", faults=[parse_fault(s) for s in faults],
                    drive_fail=[(2, T_FAULT)] if case == "drive-fail" else [])
    if case == "agent-dies":
        tr = run_bus(cfg, BusConfig(loopback=True, timing="realtime")).trace
    else:
        tr = run_sim(cfg)
    k0 = int(round((duration - HOLD_S) / cfg.Ts_s))
    err = tr.omega_m[k0:] - tr.omega_m_ref[k0:]
    return {"omega_ref": w, "held": bool(np.max(np.abs(err)) <= RECOVERY_TOL_RAD_S),
            "mean_err": float(np.mean(err)), "max_abs_err": float(np.max(np.abs(err))),
            "torque_set_final": [float(x) for x in tr.torque_set[-1]],
            "torque_drive_final": [float(x) for x in tr.torque_drive[-1]]}


def held(case: str, p: dict[str, Any]) -> bool:
    """Within 0.1 rad/s over the last HOLD_S, and within the physical limit: a reference above it
    can stay within the band for the length of a run only because the speed drifts off slowly
    (the open-loop mode, tau ~ 9 s, once the drives are at their limit)."""
    lo, hi = physical_band(case)
    return bool(p["held"]) and lo - 1e-9 <= p["omega_ref"] <= hi + 1e-9


def band(case: str, points: list[dict[str, Any]]) -> tuple[float, float] | None:
    ok = [p["omega_ref"] for p in points if held(case, p)]
    return (min(ok), max(ok)) if ok else None


def table(results: dict[str, list[dict[str, Any]]], speeds: list[float]) -> str:
    head = ("| case | held band (rad/s) | physical limit (rad/s) | mean ω_m − ref at each reference (rad/s; "
            "**bold**: held; ✗: \\|ω_m − ref\\| above 0.1 rad/s; neither: above the physical limit) |\n"
            "|---|---|---|---|")
    rows = []
    for case, pts in results.items():
        b = band(case, pts)
        lo, hi = physical_band(case)
        cells = []
        for p in pts:
            if p.get("skipped"):
                cells.append(f"{p['omega_ref']:g}: -")
                continue
            v = f"{p['omega_ref']:g}: {p['mean_err']:+.3f}"
            cells.append(f"**{v}**" if held(case, p) else v + ("" if p["held"] else " ✗"))
        rows.append(f"| {DESCRIPTION[case]} | {'none' if b is None else f'{b[0]:g} … {b[1]:g}'} | "
                    f"{lo:.2f} … {hi:.2f} | {', '.join(cells)} |")
    return "\n".join([head, *rows])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default=",".join(DEFAULT_CASES),
                    help="comma-separated, of: " + ", ".join(CASES) + " (default: all but none)")
    ap.add_argument("--speeds", default=",".join(f"{w:g}" for w in SPEEDS), help="references, rad/s")
    ap.add_argument("--duration", type=float, default=12.0, help="s per run (the fault at 2 s)")
    ap.add_argument("--doc", default=None, help="write the table between the markers of this file")
    ap.add_argument("--json", default=None, help="write every run's figures here")
    ap.add_argument("--from-json", default=None, metavar="FILE",
                    help="no runs: the table from the figures of an earlier run (its --json)")
    a = ap.parse_args()
    cases = [c for c in a.cases.split(",") if c]
    bad = [c for c in cases if c not in CASES]
    if bad:
        ap.error(f"unknown case(s) {', '.join(bad)}; choose from {', '.join(CASES)}")
    speeds = [float(x) for x in a.speeds.split(",") if x]
    if not speeds or any(not 0.0 < w <= OMEGA_MAX_RAD_S for w in speeds):
        ap.error(f"--speeds: references within (0, {OMEGA_MAX_RAD_S:g}] rad/s")
    if a.duration < T_FAULT + HOLD_S + 1.0:
        ap.error(f"--duration must be at least {T_FAULT + HOLD_S + 1.0:g} s")
    results: dict[str, list[dict[str, Any]]] = {}
    if a.from_json:
        results = json.loads(Path(a.from_json).read_text())
        cases = []
    with tempfile.TemporaryDirectory() as tmp:
        for case in cases:
            results[case] = []
            lo, hi = physical_band(case)
            for w in speeds:
                if w > hi + SKIP_BEYOND_RAD_S or w < lo - SKIP_BEYOND_RAD_S:
                    results[case].append({"omega_ref": w, "held": False, "skipped": True})
                    continue
                t0 = time.perf_counter()
                p = run_point(case, w, a.duration, Path(tmp))
                results[case].append(p)
                print(f"degraded: {case} {w:g} rad/s: {'held' if p['held'] else 'not held'} "
                      f"(mean {p['mean_err']:+.3f}, max |err| {p['max_abs_err']:.3f} rad/s; "
                      f"{time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    text = table(results, speeds)
    print(text)
    if a.json and not a.from_json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps(results, indent=1) + "\n")
    if a.doc:
        doc = Path(a.doc)
        if not write_block(doc, BEGIN, END, text, "degraded"):
            return 1
        print(f"degraded: wrote the table into {doc}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
