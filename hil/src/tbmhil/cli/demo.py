# SPDX-License-Identifier: Apache-2.0
"""`tbm-hil demo`: the main job, set3 under random load over vcan0 with traces under out/.

The controller runs as two tbm-agent processes (4 motors, sequential, p_max = 3) on vcan0 in
lockstep; the harness sends SYNC and the measurements, steps the nonlinear plant and logs the
traffic. CAN FD by default: at p = 3 a sample needs 69 classic frames (185.5 % of a 500 kbit/s bus,
92.7 % of 1 Mbit/s at Ts = 10 ms) but 12 FD frames (18.9 % at 1/5 Mbit/s; docs/protocol.md).
Where this kernel has no SocketCAN the demo re-runs itself in a virtme-ng VM; there the default
duration is VM_DURATION_S instead of 60 s (software emulation, see docs/hil.md), and it says so.
`--in-process` runs the old one-process demo.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..output.trace import summarize, write_csv, write_rrd, write_summary
from ..simulation.loop import SimConfig, run_sim
from .common import EXIT_FAILURE, bus_or_vm, positive_float, print_summary, vm_matplotlib

DURATION_S = 60.0
#: Default duration in the VM. Measured (docs/hil.md): the 60-s demo takes about 12 minutes there (8.3 min for
#: the 6000 samples, 3.3 min for boot, imports and outputs).
VM_DURATION_S = 10.0
FILES = ("demo.rrd", "demo.log", "demo.json", "demo.csv", "demo.png")


def add_parser(sub: Any) -> None:
    d = sub.add_parser("demo", help="the main job: set3 over vcan0 with two agents, outputs under out/",
                       description="Run set3 (nonlinear plant, 4 motors, 2 tbm-agent processes, CAN FD, lockstep) "
                                   "over vcan0 and write OUT/demo.rrd, demo.log (candump), demo.json, demo.csv and "
                                   "demo.png; print the summary. Without SocketCAN here it re-runs itself in a "
                                   "virtme-ng VM, where the default duration is shorter (said on stderr).")
    d.add_argument("--out", default="out", help="output directory (default out)")
    d.add_argument("--duration", type=positive_float, default=None, metavar="S",
                   help="simulated seconds (default 60; in the VM the shorter VM default, see docs/hil.md)")
    d.add_argument("--classic", action="store_true",
                   help="classic CAN instead of FD (a 500 kbit/s bus cannot carry n = 4 at p = 3: "
                        "see docs/protocol.md)")
    d.add_argument("--in-process", action="store_true", help="the old demo: the controller in this process")
    d.add_argument("--no-vm", action="store_true", help="without SocketCAN here, fail instead of using the VM")
    d.add_argument("--vm-timeout", type=positive_float, default=3600.0, metavar="S",
                   help="kill the VM fallback after S seconds (default 3600)")
    d.add_argument("--quiet", action="store_true")
    d.set_defaults(func=run_demo)


def bus_choice(classic: bool, n: int = 4, agents: int = 2, blocks: int = 10, p: int = 3) -> str:
    """Why the demo runs CAN FD, from the bus-load model (worst-case stuffing, Ts = 10 ms)."""
    from ..bus.busload import CLASSIC_500K, FD_1M_5M, frames_per_sample, load_pct
    frames = {fd: sum(f.count for f in frames_per_sample(n, agents, blocks, p, fd)) for fd in (False, True)}
    c, f = load_pct(n, agents, blocks, p, CLASSIC_500K), load_pct(n, agents, blocks, p, FD_1M_5M)
    if classic:
        return (f"classic CAN (--classic): at p = {p}, n = {n} a sample needs {frames[False]:g} frames, {c:.1f} % of "
                f"a 500 kbit/s bus (docs/protocol.md); vcan carries it, a real bus would not")
    return (f"CAN FD: classic CAN at 500 kbit/s cannot carry n = {n}, p = {p} ({frames[False]:g} frames per sample, "
            f"{c:.1f} % of the bus); FD needs {frames[True]:g} frames per sample, {f:.1f} % at 1/5 Mbit/s "
            "(docs/protocol.md)")


def _write(trace, summary, out: Path, quiet: bool) -> None:  # type: ignore[no-untyped-def]
    from ..output.plots import plot_trace  # imported late: in the VM, MPLCONFIGDIR is set first
    write_summary(summary, out / "demo.json")
    write_csv(trace, out / "demo.csv")
    write_rrd(trace, out / "demo.rrd", progress=not quiet)
    plot_trace(trace, out / "demo.png")


def run_demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if args.in_process:
        out.mkdir(parents=True, exist_ok=True)
        trace = run_sim(SimConfig(scenario="set3", duration_s=args.duration or DURATION_S,
                                  progress=not args.quiet))
        summary = summarize(trace)
        _write(trace, summary, out, args.quiet)
        if not args.quiet:
            print_summary(summary)
            print(f"wrote {out / 'demo.rrd'} (open with: rerun {out / 'demo.rrd'}), demo.json, demo.csv, demo.png")
        return 0

    from ..bus.agents import AgentError
    from ..bus.harness import BusConfig, BusError, in_vm, run_bus

    rc = bus_or_vm(args, "vcan0", [out / f for f in FILES])
    if rc is not None:
        return rc
    vm_matplotlib()
    duration = args.duration
    if duration is None:
        duration = VM_DURATION_S if in_vm() else DURATION_S
        if in_vm():
            print(f"tbm-hil: demo: running in a virtme-ng VM (software emulation), so the default duration is "
                  f"{VM_DURATION_S:g} s instead of {DURATION_S:g} s (the 60-s demo takes about 12 minutes here, "
                  "docs/hil.md); --duration 60 runs the full demo", file=sys.stderr)
    kind = "classic" if args.classic else "fd"
    print("tbm-hil: demo: " + bus_choice(args.classic), file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    cfg = SimConfig(scenario="set3", duration_s=duration, motors=4, agents=2, iterations=3,
                    progress=not args.quiet)
    bc = BusConfig(iface="vcan0", fd=kind == "fd", timing="lockstep", candump=str(out / "demo.log"))
    try:
        result = run_bus(cfg, bc)
    except (BusError, AgentError) as e:
        print(f"tbm-hil: error: {e}", file=sys.stderr)
        return EXIT_FAILURE
    summary = summarize(result.trace)
    _write(result.trace, summary, out, args.quiet)
    if not args.quiet:
        print_summary(summary)
        dbc = "tbm_canopen_fd.dbc" if kind == "fd" else "tbm_canopen.dbc"
        print(f"wrote {out / 'demo.rrd'} (open with: rerun {out / 'demo.rrd'}), demo.log (candump; decode with "
              f"python -m cantools decode firmware/proto/{dbc} < {out / 'demo.log'}), demo.json, demo.csv, "
              "demo.png")
    for f in result.agent_failures:
        print(f"tbm-hil: error: {f}", file=sys.stderr)
    return EXIT_FAILURE if result.agent_failures else 0
