#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""`make faults`: every fault kind once, and the table of docs/faults.md from those runs.

Plant faults run in `tbm-hil sim` (the controller in this process); bus faults in `tbm-hil run
--loopback --fd --timing realtime` (the agents as tbm_bus nodes on the loopback bus, virtual time).
Scenario `step` for DURATION s (4.0 -> 4.2 rad/s at 20 %, -> 4.1 rad/s at 60 %), the faults at
T_FAULT; the temporary ones last 1 s. Each summary is written to OUT/<case>.json; the table is
written between the markers of docs/faults.md.

    tools/faults_table.py [--out build/faults] [--doc docs/faults.md] [--duration 10]
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path
from typing import Any

from doc_block import write_block  # tools/doc_block.py (this directory is on sys.path)

from tbmhil.bus.harness import BusConfig, run_bus
from tbmhil.control import native
from tbmhil.output.trace import summarize, write_summary
from tbmhil.simulation.faults import RECOVERY_TOL_RAD_S, parse_fault
from tbmhil.simulation.loop import SimConfig, run_sim

BEGIN, END = "<!-- faults-table:begin -->", "<!-- faults-table:end -->"
T_FAULT = 7.0


def cases() -> list[tuple[str, str]]:
    """(mode, spec): sim for the plant faults, run for the bus faults."""
    p = native.Proto()
    sp1 = p.frame_id("setpoint", "fd", 0)
    t = f"{T_FAULT:g}"
    plant = [f"drive-fail:2@{t}", f"drive-stuck:2:1800@{t}", f"drive-overshoot:2:1.5@{t}",
             f"meas-glitch:omega_m:0@{t}", f"meas-glitch:omega_p_1:0@{t}", f"meas-glitch:load:1e20@{t}",
             f"load-step:50000@{t}"]
    bus = [f"drop:0.2@{t}+1", f"drop:1:SEQ@{t}+1", f"drop:1:MEAS@{t}+1", f"drop:1:SETPOINT@{t}+1",
           f"drop:1:SYNC@{t}+1", f"delay:5@{t}+1", f"corrupt:0.05@{t}+1", f"replay:0.2@{t}+1",
           f"kill-agent:2@{t}", f"kill-agent:2@{t}+1", f"restart-agent:2@{t}", f"babble:0x000@{t}",
           f"spoof:0x{sp1:03X}@{t}", f"sync-loss@{t}+1", f"sync-jump:32767@{t}"]
    return [("sim", s) for s in plant] + [("run", s) for s in bus]


def run_case(mode: str, spec: str | None, duration: float, seed: int) -> dict[str, Any]:
    faults = [parse_fault(spec)] if spec else []
    cfg = SimConfig(scenario="step", duration_s=duration, fd=True, faults=faults, fault_seed=seed)
    if mode == "sim":
        trace = run_sim(cfg)
    else:
        trace = run_bus(cfg, BusConfig(fd=True, loopback=True, timing="realtime")).trace
    return summarize(trace)


def _f(v: Any, fmt: str = "{:.3g}") -> str:
    return "-" if v is None else fmt.format(v)


def _det(d: dict[str, Any] | None) -> str:
    return "-" if not d else f"{d['at_s']:.2f}: {d['by']}"


def verdict(e: dict[str, Any], s: dict[str, Any], base_err: float) -> str:
    if s["violations"]:
        return "FAIL: setpoints outside [0, T_max]"
    err = max(x for x in e["max_abs_err_omega_m"].values() if x is not None)
    detected = e["detected_at_s"] is not None
    if (err <= base_err + RECOVERY_TOL_RAD_S and not any(e["samples_without_setpoint"].values())
            and e["recovered_at_s"] is not None):
        return "no effect" + (", detected" if detected else "")
    rec = e["recovered_at_s"] is not None
    return f"{'detected' if detected else 'undetected'}, {'recovered' if rec else 'not recovered'}"


def row(mode: str, s: dict[str, Any], base: dict[str, Any]) -> str:
    e = s["fault_injection"][0]
    nodes, sup = e.get("detected_by_nodes"), e.get("detected_by_supervisor")
    sw = e.get("samples_without_setpoint") or {}
    err = e.get("max_abs_err_omega_m") or {"during": None, "after": None}
    counters = ", ".join(f"{k} {v}" for k, v in sorted((e.get("counters") or {}).items()))
    base_err = base["_tail_err"]
    v = verdict(e, s, base_err) if e["injected_at_s"] is not None else "never acted"
    return (f"| `{e['spec']}` | {mode} | {_f(e['injected_at_s'], '{:.3f}')} | "
            f"{_det(nodes)} | {_det(sup)} | "
            f"{' '.join(str(sw[k]) for k in sorted(sw, key=int)) or '-'} | "
            f"{_f(err['during'])} / {_f(err['after'])} | {_f(e.get('recovered_at_s'), '{:.2f}')} | "
            f"{s['violations']} | {counters or '-'} | {v} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="build/faults")
    ap.add_argument("--doc", default="docs/faults.md")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--from-json", action="store_true",
                    help="no runs: the table from the summaries already in --out (e.g. after a change of the verdict)")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    bases: dict[str, dict[str, Any]] = {}
    for mode in ("sim", "run"):
        t0 = time.perf_counter()
        if a.from_json:
            s = json.loads((out / f"baseline-{mode}.json").read_text())
        else:
            s = run_case(mode, None, a.duration, a.seed)
            write_summary(s, out / f"baseline-{mode}.json")
        bases[mode] = s
        print(f"faults: baseline {mode}: rmse {s['rmse_omega_m']:.4f} rad/s ({time.perf_counter() - t0:.1f} s)",
              file=sys.stderr)
    # the fault-free run's largest |omega_m - ref| from T_FAULT on: what a fault's error is compared with
    for mode, s in bases.items():
        tr = json.loads((out / f"baseline-{mode}.json").read_text())
        s["_tail_err"] = float(tr.get("max_abs_err_omega_m_final20", 0.0))
    rows = []
    for mode, spec in cases():
        t0 = time.perf_counter()
        name = re.sub(r"[^A-Za-z0-9_.-]+", "_", spec)
        if a.from_json:
            s = json.loads((out / f"{mode}-{name}.json").read_text())
        else:
            s = run_case(mode, spec, a.duration, a.seed)
            write_summary(s, out / f"{mode}-{name}.json")
        rows.append(row(mode, s, bases[mode]))
        print(f"faults: {mode} {spec} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    head = ("| fault | mode | injected at (s) | detected by the nodes (FAULT/TRIP) at (s) | detected by the supervisor "
            "(harness) at (s) | samples without setpoint (motors 1..4) | max \\|ω_m − ref\\| during / after (rad/s) | "
            "recovered at (s) | violations | counters moved | verdict |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|")
    base_line = (f"Fault-free runs: sim rmse {bases['sim']['rmse_omega_m']:.4f} rad/s, run rmse "
                 f"{bases['run']['rmse_omega_m']:.4f} rad/s, max |ω_m − ref| over the last 20 %: sim "
                 f"{bases['sim']['_tail_err']:.3f}, run {bases['run']['_tail_err']:.3f} rad/s; "
                 f"violations {bases['sim']['violations']} / {bases['run']['violations']}.")
    table = "\n".join([head, *rows, "", base_line])
    doc = Path(a.doc)
    if not write_block(doc, BEGIN, END, table, "faults"):
        return 1
    print(f"faults: wrote the table of {len(rows)} faults into {doc}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
