# SPDX-License-Identifier: Apache-2.0
"""`tbm-hil sim`: one scenario closed loop with the controller in this process."""

from __future__ import annotations

import argparse
from typing import Any

from .common import (
    EXIT_OK,
    add_scenario_options,
    check_output_paths,
    checked,
    finish_live,
    open_live,
    print_summary,
    sim_config,
    write_outputs,
)


def add_parser(sub: Any) -> None:
    s = sub.add_parser("sim", help="run a scenario closed loop in one process",
                       description="Run one scenario with the controller in this process.")
    add_scenario_options(s)
    s.set_defaults(func=cmd_sim)


def cmd_sim(args: argparse.Namespace) -> int:
    from ..output.trace import summarize
    from ..simulation.loop import build_sim, run_loop
    cfg = sim_config(args)
    check_output_paths(args)            # before the run: a bad path fails in a second, not after it
    drive, scen, plant, ctrl, meta = checked(build_sim, cfg)
    live = open_live(args)              # --spawn / --connect / --serve: streamed while the loop runs
    try:
        trace = run_loop(cfg, drive, scen, plant, ctrl, meta, live=live)
    except BaseException:
        if live is not None:
            live.close(wait=False)
        raise
    summary = summarize(trace)
    write_outputs(trace, args, summary)
    if not args.quiet:
        print_summary(summary)
    finish_live(live, trace, summary)
    return EXIT_OK
