#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Compare the run time of `tbm-hil sim` in this checkout with another checkout (e.g. an older
commit in a git worktree), in one run on one machine, and print the ratio.

    git worktree add /tmp/old <commit> && make -C /tmp/old all
    .venv/bin/python tools/bench_sim.py --baseline /tmp/old -- --scenario set3 --duration 10

Both trees run with this interpreter, their own tbmhil package (PYTHONPATH hil/src, or hil/ before 0.2.0) and their own libraries
(TBM_LIB, TBM_LIB_DOUBLE). The runs alternate (baseline, this tree, ...) so that a change in the
machine's load affects both alike; the CPU time of the child (user + system) is the measure, with
the wall time beside it. This is a benchmark, never a test: shared machines are noisy.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# Runs tbmhil.cli with an editable install's import redirect (scikit-build-core's _editable_* finder,
# which points at the checkout the venv was made from) removed, so that PYTHONPATH picks the tree.
_BOOT = ("import runpy, sys; sys.meta_path[:] = [f for f in sys.meta_path "
         "if not type(f).__module__.startswith('_editable')]; "
         "sys.argv[0] = 'tbm-hil'; runpy.run_module('tbmhil.cli', run_name='__main__')")


def run_once(tree: Path, sim_args: list[str]) -> tuple[float, float]:
    """(cpu_s, wall_s) of one `tbm-hil sim` in tree."""
    src = tree / "hil" / "src"   # the package's place since 0.2.0 (hil/tbmhil before)
    env = dict(os.environ, PYTHONPATH=str(src if src.is_dir() else tree / "hil"),
               TBM_LIB=str(tree / "build" / "host" / "libtbm.so"),
               TBM_LIB_DOUBLE=str(tree / "build" / "host-double" / "libtbm.so"))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", _BOOT, "sim", "--quiet", *sim_args], env=env, check=True,
                   stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", type=Path, required=True, help="the other checkout (built: make all)")
    ap.add_argument("--repeats", type=int, default=5, help="runs per tree (default 5)")
    ap.add_argument("sim_args", nargs="*", help="arguments of `tbm-hil sim` (after --)")
    args = ap.parse_args(argv)
    trees = {"baseline": args.baseline.resolve(), "this": REPO}
    cpu: dict[str, list[float]] = {k: [] for k in trees}
    wall: dict[str, list[float]] = {k: [] for k in trees}
    for _ in range(args.repeats):
        for name, tree in trees.items():
            c, w = run_once(tree, args.sim_args)
            cpu[name].append(c)
            wall[name].append(w)
    for name in trees:
        print(f"{name:9s} {trees[name]}: CPU median {statistics.median(cpu[name]):.2f} s "
              f"(min {min(cpu[name]):.2f}), wall median {statistics.median(wall[name]):.2f} s")
    ratio = statistics.median(cpu["this"]) / statistics.median(cpu["baseline"])
    print(f"ratio this / baseline (median CPU time): {ratio:.2f}  [tbm-hil sim {' '.join(args.sim_args)}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
