#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Conditioning of one agent's QP Hessian and the fast gradient method's a-priori iteration count.

For each weight set, builds agent 0 of the default n = 4, M = 2 sequential controller through the
binding and prints: condition number lambda_max/lambda_min of its Hessian (torques scaled to
[0, 1]), L/mu of the metric the solver runs in (identity, Jacobi or the block metric, tbm_qp.h),
the a-priori iteration count for the configured accuracy, and the most iterations a solve
runs (capped by qp_max_iterations; a certified solve stops earlier when its warm start allows, see
tbm_qp.h). Usage: python3 tools/qp_conditioning.py [--accuracy 1e-4]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "hil" / "src"))
from tbmhil.control import native  # noqa: E402

CASES = (
    # (r_du, w_share, horizon, terminal_cost)
    (1e-3, 0.0, 300, 0),
    (1e-3, 1.0, 300, 0),
    (10.0, 0.0, 300, 0),
    (10.0, 1.0, 300, 0),
    (10.0, 1.0, 100, 0),
    (10.0, 1.0, 500, 0),
    (10.0, 1.0, 1000, 0),
    (10.0, 1.0, 300, 1),
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--accuracy", type=float, default=1e-4, help="relative accuracy eps (default 1e-4)")
    ap.add_argument("--motors", type=int, default=4)
    ap.add_argument("--agents", type=int, default=2)
    args = ap.parse_args(argv)
    params = native.default_params(args.motors)
    print("| r_du | w_share | Hp | terminal | n_z | condition | L/mu of the solver's metric | a-priori iterations | "
          "most iterations per solve |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r_du, w_share, hp, term in CASES:
        s = native.default_settings(args.motors, args.agents, "sequential", r_du=r_du, w_share=w_share,
                                    horizon=hp, terminal_cost=term, qp_accuracy=args.accuracy)
        f = native.Agent(params, s, 0).facts()
        print(f"| {r_du:g} | {w_share:g} | {hp} | {term} | {f.n_z} | {f.condition:.3g} | {f.L / f.mu:.3g} | "
              f"{f.bound_iterations} | "
              f"{f.qp_iterations}{'' if f.certified else ' (capped: not certified)'} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
