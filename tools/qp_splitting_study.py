#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""A study, not the controller: Peaceman-Rachford splitting on the agents' box QPs, against the fast
gradient method's certificate (docs/controller.md, "What is left").

The splitting alternates the box projection with the exact prox of the quadratic,
z <- R_f R_g z with R = 2 prox - I and prox_f(v) = (I + gamma H)^-1 (v - gamma f), and with
gamma = 1/sqrt(lambda_min lambda_max) the map is a contraction of factor
delta = max |2 m - 1| over the eigenvalues m of (I + gamma H)^-1 (float-rounded, as a target would
store it): (sqrt(kappa) - 1)/(sqrt(kappa) + 1) (Giselsson and Boyd, IEEE TAC 2017). That gives two
certificates of ||u - u*||_2 <= tol for u = clamp(z): a-priori, delta^k R0 <= tol with
R0 = |I - gamma H| D from the start z0 = u_w - gamma grad f(u_w), D the box diameter; and
a-posteriori, delta / (1 - delta) ||z_k+1 - z_k|| <= tol. The QPs are every agent's QP of the last
coordination iteration of every sample of a closed loop (the C controller through the binding,
tools/bench_qp.py record); the warm start of each is the exact solution of the agent's previous QP.
Prints the iteration counts of the a-posteriori stop and the a-priori count for each tolerance.

    .venv/bin/python tools/qp_splitting_study.py --duration 40 --tol-Nm 0.0114 0.1 0.94
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_qp  # noqa: E402

T_MAX_NM = 1500.0  # the scaled torque's unit (Table 1), N m


def study(duration_s: float, tols_nm: list[float]) -> int:
    qps, origin = bench_qp.record(duration_s, 1, [("set2", 4, 2)])
    H = qps[0][0]
    n = H.shape[0]
    if any(np.abs(q[0] - H).max() > 0 for q in qps):
        print("the agents' Hessians differ: the study assumes one H", file=sys.stderr)
        return 1
    w = np.linalg.eigvalsh(H)
    gamma = 1.0 / math.sqrt(w[0] * w[-1])
    M = np.linalg.inv(np.eye(n) + gamma * H).astype(np.float32).astype(np.float64)
    M = (M + M.T) / 2
    m = np.linalg.eigvalsh(M)
    delta = max(abs(2 * m[0] - 1), abs(2 * m[-1] - 1))
    expand = max(abs(2 - 1 / m[0]), abs(2 - 1 / m[-1]))  # ||I - gamma H'||, H' the matrix M stands for
    print(f"{len(qps)} QPs (set2, n = 4, M = 2, {duration_s:g} s), n_z = {n}, kappa = {w[-1] / w[0]:.1f}, "
          f"delta = {delta:.4f}")

    def pr(f: np.ndarray, lb: np.ndarray, ub: np.ndarray, u_w: np.ndarray, tol: float,
           cap: int) -> tuple[np.ndarray, int]:
        z = u_w - gamma * (H @ u_w + f)
        q = gamma * (M @ f)
        for k in range(1, cap + 1):
            x = np.clip(z, lb, ub)
            r = 2 * x - z
            zn = 2 * (M @ r - q) - r
            step = float(np.linalg.norm(zn - z))
            z = zn
            if delta / (1 - delta) * step <= tol:
                return np.clip(z, lb, ub), k
        return np.clip(z, lb, ub), cap

    exact = [pr(f, lb, ub, np.clip(np.zeros(n), lb, ub), 1e-12, 2000)[0] for _, f, lb, ub in qps]
    print("| tolerance, N m | a-priori count | a-posteriori stop: median | p99 | max | max error, N m |")
    print("|---|---|---|---|---|---|")
    for tol_nm in tols_nm:
        tol = tol_nm / T_MAX_NM
        counts: list[int] = []
        err = 0.0
        prev: dict[int, np.ndarray] = {}
        diam = 0.0
        for (_, f, lb, ub), o, xs in zip(qps, origin, exact):
            diam = max(diam, float(np.linalg.norm(ub - lb)))
            a = int(o["agent"])
            u_w = np.clip(prev.get(a, (lb + ub) / 2), lb, ub)
            u, k = pr(f, lb, ub, u_w, tol, 1000)
            counts.append(k)
            err = max(err, float(np.abs(u - xs).max()))
            prev[a] = xs
        prior = math.ceil(math.log(expand * diam / tol) / -math.log(delta))
        c = np.array(counts)
        print(f"| {tol_nm:g} | {prior} | {np.median(c):.0f} | {np.percentile(c, 99):.0f} | {c.max()} | "
              f"{err * T_MAX_NM:.2g} |")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0, help="s of set2 (default 40: the steps at 6 and 33 s)")
    ap.add_argument("--tol-Nm", type=float, nargs="+", default=[0.0114, 0.1, 0.94],
                    help="distance tolerances, N m (default: half the SEQ quantum, 0.1, half the CiA 402 quantum)")
    args = ap.parse_args(argv)
    return study(args.duration, args.tol_Nm)


if __name__ == "__main__":
    sys.exit(main())
