#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""`make bench`: the project's box-QP solver against DAQP, OSQP, quadprog and proxsuite on agent QPs
recorded from the closed loop. A benchmark, never a test: the times depend on the machine and its load.

    .venv/bin/python tools/bench_qp.py record --out build/bench/qps.bin            # tbmhil's binding
    build/bench/host/qp_time build/bench/qps.bin build/bench/tbm.bin              # the project, timed in C
    build/bench/venv/bin/python tools/bench_qp.py solve --qps build/bench/qps.bin \\
        --tbm build/bench/tbm.bin --out build/bench/qp.json                         # the peers, the table

record: closed loops of set2 and set3 at n = 4 (M = 2) and n = 16 (M = 4) in this process
(tbmhil.simulation, the C controller through the binding); after every `--stride`-th sample, each
agent's QP of its last coordination iteration (tbm_agent_last_qp: H, f, lb, ub as the solver saw
them, in tbm_real_t).

solve: each QP with every peer that is installed (the bench venv: tools/bench_requirements.txt), with
its own reported time where it reports one (DAQP, OSQP, proxsuite: their solve time; quadprog
reports none, so its time is the wall time of the Python call), and scipy's bounded least squares
(BVLS) as one more exact candidate. The reference J* of a QP is the least objective over every
candidate solution clipped to the box (all exact or tight solves); a solver's suboptimality is
(J(z) - J*) / max(|J*|, 1e-12) of its own z, its violation max(lb - z, z - ub, 0). qp.json:
{solver: {median_us, p99_us, worst_subopt, max_violation, failures, ...}}.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import struct
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

REPO = Path(__file__).resolve().parents[1]
#: (scenario, motors, agents) of `record`
CONFIGS = [("set2", 4, 2), ("set3", 4, 2), ("set2", 16, 4), ("set3", 16, 4)]

QP = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


# -- files ------------------------------------------------------------------------------------------

def write_qps(path: Path, qps: list[QP]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as f:
        for H, q, lb, ub in qps:
            f.write(struct.pack("<i", len(q)))
            for a in (H, q, lb, ub):
                f.write(np.ascontiguousarray(a, dtype="<f8").tobytes())


def read_qps(path: Path) -> list[QP]:
    data = path.read_bytes()
    out: list[QP] = []
    pos = 0
    while pos < len(data):
        (n,) = struct.unpack_from("<i", data, pos)
        pos += 4
        arrays = []
        for size in (n * n, n, n, n):
            arrays.append(np.frombuffer(data, dtype="<f8", count=size, offset=pos).copy())
            pos += 8 * size
        out.append((arrays[0].reshape(n, n), arrays[1], arrays[2], arrays[3]))
    return out


def read_tbm(path: Path) -> list[tuple[int, float, np.ndarray]]:
    """qp_time's output: (iterations, time_us, z) per QP."""
    data = path.read_bytes()
    out = []
    pos = 0
    while pos < len(data):
        n, iters = struct.unpack_from("<ii", data, pos)
        (us,) = struct.unpack_from("<d", data, pos + 8)
        z = np.frombuffer(data, dtype="<f8", count=n, offset=pos + 16).copy()
        pos += 16 + 8 * n
        out.append((iters, us, z))
    return out


# -- record -----------------------------------------------------------------------------------------

def record(duration_s: float, stride: int, configs: list[tuple[str, int, int]]) -> tuple[list[QP], list[dict[str, Any]]]:
    """Agent QPs of closed loops (the controller through the binding), and where each came from."""
    sys.path.insert(0, str(REPO / "hil" / "src"))
    from tbmhil.simulation.loop import SimConfig, StepResult, build_sim, run_loop

    qps: list[QP] = []
    origin: list[dict[str, Any]] = []
    for scenario, motors, agents in configs:
        cfg = SimConfig(scenario=scenario, motors=motors, agents=agents, duration_s=duration_s)
        drive, scen, plant, ctrl, meta = build_sim(cfg)
        assert ctrl is not None
        inner = ctrl.step

        def step(k: int, *a: Any, _inner: Any = inner, _ctrl: Any = ctrl, _sc: str = scenario,
                 _n: int = motors) -> StepResult:
            r: StepResult = _inner(k, *a)
            if k % stride == 0:
                for ag in _ctrl.c.agents:
                    qps.append(ag.current_qp())
                    origin.append({"scenario": _sc, "motors": _n, "agent": ag.id + 1, "k": k})
            return r

        ctrl.step = step  # type: ignore[method-assign, assignment]
        run_loop(cfg, drive, scen, plant, ctrl, meta)
    return qps, origin


# -- solvers ----------------------------------------------------------------------------------------

Solved = tuple[np.ndarray | None, float, float, str]   # z, solve time (us), setup time (us), status


def solve_daqp(H: np.ndarray, f: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> Solved:
    import daqp  # type: ignore[import-not-found, unused-ignore]
    n = len(f)
    x, _fval, flag, info = daqp.solve(np.ascontiguousarray(H), np.ascontiguousarray(f), np.zeros((0, n)),
                                      np.ascontiguousarray(ub), np.ascontiguousarray(lb), np.zeros(n, dtype=np.int32))
    ok = flag >= 1
    return (np.asarray(x) if ok else None, 1e6 * float(info["solve_time"]), 1e6 * float(info["setup_time"]),
            "ok" if ok else f"exitflag {flag}")


def solve_osqp(H: np.ndarray, f: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> Solved:
    import osqp  # type: ignore[import-not-found, unused-ignore]
    from scipy import sparse
    n = len(f)
    prob = osqp.OSQP()
    prob.setup(P=sparse.triu(sparse.csc_matrix(H), format="csc"), q=f, A=sparse.identity(n, format="csc"), l=lb, u=ub,
               eps_abs=1e-8, eps_rel=1e-8, polishing=True, verbose=False, max_iter=100000)
    r = prob.solve()
    status = str(r.info.status)
    ok = status.startswith("solved")
    return (np.asarray(r.x) if ok else None, 1e6 * float(r.info.solve_time), 1e6 * float(r.info.setup_time),
            "ok" if ok else status)


def solve_proxsuite(H: np.ndarray, f: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> Solved:
    import proxsuite  # type: ignore[import-not-found, unused-ignore]
    n = len(f)
    qp = proxsuite.proxqp.dense.QP(n, 0, n)
    qp.settings.compute_timings = True
    qp.settings.eps_abs = 1e-9
    qp.settings.eps_rel = 0.0
    qp.init(H, f, None, None, np.eye(n), lb, ub)
    qp.solve()
    info = qp.results.info
    ok = str(info.status).endswith("SOLVED")
    return (np.asarray(qp.results.x) if ok else None, float(info.solve_time), float(info.setup_time),
            "ok" if ok else str(info.status))


def solve_quadprog(H: np.ndarray, f: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> Solved:
    import quadprog  # type: ignore[import-not-found, unused-ignore]
    n = len(f)
    C = np.hstack([np.eye(n), -np.eye(n)])
    b = np.concatenate([lb, -ub])
    t0 = time.perf_counter_ns()
    try:
        x = quadprog.solve_qp(H, -f, C, b, 0)[0]
    except ValueError as e:
        return None, 1e-3 * (time.perf_counter_ns() - t0), 0.0, str(e)
    return np.asarray(x), 1e-3 * (time.perf_counter_ns() - t0), 0.0, "ok"


def solve_scipy(H: np.ndarray, f: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> Solved:
    """min 1/2 z'Hz + f'z on the box as bounded least squares: ||R z + R^-T f||^2 / 2, H = R'R."""
    from scipy.optimize import lsq_linear
    R = np.linalg.cholesky(H).T
    b = -np.linalg.solve(R.T, f)
    t0 = time.perf_counter_ns()
    r = lsq_linear(R, b, bounds=(lb, ub), method="bvls", tol=1e-14, lsmr_tol=None)
    us = 1e-3 * (time.perf_counter_ns() - t0)
    return (np.asarray(r.x) if r.status >= 0 else None, us, 0.0, "ok" if r.status >= 0 else r.message)


#: median_us of a peer: its own setup_time + solve_time (each call sets up, i.e. factorises, H
#: afresh); the project's setup (tbm_qp_setup) runs once per Hessian, offline, and is not timed
PEERS: dict[str, tuple[str, Callable[..., Solved], str]] = {
    "daqp": ("daqp", solve_daqp, "its own setup_time + solve_time (C; the setup factorises H)"),
    "osqp": ("osqp", solve_osqp, "its own setup_time + solve_time (C; eps 1e-8, polished)"),
    "proxsuite": ("proxsuite", solve_proxsuite, "its own setup_time + solve_time (C++, dense, eps_abs 1e-9)"),
    "quadprog": ("quadprog", solve_quadprog, "wall time of the Python call (quadprog reports no time)"),
    "scipy-bvls": ("scipy", solve_scipy, "wall time of the Python call (reference candidate only)"),
}


def available(module: str) -> bool:
    try:
        __import__(module)
    except ImportError:
        return False
    return True


def objective(H: np.ndarray, f: np.ndarray, z: np.ndarray) -> float:
    return float(0.5 * z @ H @ z + f @ z)


def summarise(times: list[float], subopt: list[float], viol: list[float], failures: int,
              extra: dict[str, Any]) -> dict[str, Any]:
    t = np.array(times) if times else np.array([math.nan])
    return {"median_us": float(np.median(t)), "p99_us": float(np.percentile(t, 99)),
            "worst_subopt": float(max(subopt)) if subopt else math.nan,
            "max_violation": float(max(viol)) if viol else math.nan, "failures": failures, **extra}


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """File descriptor 1 to /dev/null (C libraries print there, past sys.stdout)."""
    sys.stdout.flush()
    saved = os.dup(1)
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)


def solve_all(qps: list[QP], tbm: list[tuple[int, float, np.ndarray]], peers: list[str],
              repeats: int = 3) -> dict[str, Any]:
    if len(tbm) != len(qps):
        raise SystemExit(f"bench_qp: {len(tbm)} project solutions for {len(qps)} QPs")
    sols: dict[str, list[Solved]] = {p: [] for p in peers}
    with quiet_stdout():   # OSQP prints about polishing even with verbose=False
        for H, f, lb, ub in qps:
            for p in peers:
                best: Solved | None = None
                for _ in range(repeats):   # the least time of the repeats: the machine's load only adds
                    try:
                        got = PEERS[p][1](H, f, lb, ub)
                    except Exception as e:   # a solver that raises is a failure of that solve, reported
                        got = (None, math.nan, math.nan, f"{type(e).__name__}: {e}")
                    if best is None or (got[0] is not None and got[1] + got[2] < best[1] + best[2]):
                        best = got
                assert best is not None
                sols[p].append(best)
    results: dict[str, Any] = {}
    ref: list[float] = []
    active = 0
    for i, (H, f, lb, ub) in enumerate(qps):
        found = [tbm[i][2]] + [z for z in (s[i][0] for s in sols.values()) if z is not None]
        cands = [np.clip(z, lb, ub) for z in found]
        js = [objective(H, f, z) for z in cands]
        pick = int(np.argmin(js))
        ref.append(js[pick])
        zs = cands[pick]
        active += bool(np.any((zs <= lb + 1e-9 * (1 + np.abs(lb))) | (zs >= ub - 1e-9 * (1 + np.abs(ub)))))

    def measures(zs: list[np.ndarray | None]) -> tuple[list[float], list[float], int]:
        sub, vio, fails = [], [], 0
        for i, z in enumerate(zs):
            H, f, lb, ub = qps[i]
            if z is None or not np.all(np.isfinite(z)):
                fails += 1
                continue
            sub.append((objective(H, f, z) - ref[i]) / max(abs(ref[i]), 1e-12))
            vio.append(float(max(0.0, np.max(lb - z), np.max(z - ub))))
        return sub, vio, fails

    sub, vio, fails = measures([z for _, _, z in tbm])
    results["tbm"] = summarise([us for _, us, _ in tbm], sub, vio, fails, {
        "time": "clock_gettime around tbm_qp_solve in C (firmware/bench/host/qp_time.c, float build, cold start at "
                "the a-priori count), mean of the repeats",
        "iterations": {"min": min(it for it, _, _ in tbm), "max": max(it for it, _, _ in tbm)}})
    for p in peers:
        sub, vio, fails = measures([s[0] for s in sols[p]])
        setup = [s[2] for s in sols[p] if s[0] is not None]
        statuses = sorted({s[3] for s in sols[p] if s[0] is None})
        solve = [s[1] for s in sols[p] if s[0] is not None]
        results[p] = summarise([s[1] + s[2] for s in sols[p] if s[0] is not None], sub, vio, fails,
                               {"time": PEERS[p][2], "median_solve_us": float(np.median(solve)) if solve else math.nan,
                                "median_setup_us": float(np.median(setup)) if setup else math.nan,
                                **({"failure_status": statuses} if statuses else {})})
    results["_meta"] = {"qps": len(qps), "with_active_bounds": active,
                        "n_z": sorted({len(q[1]) for q in qps}),
                        "subopt": "(J(z) - J*) / max(|J*|, 1e-12), J* the least objective of every candidate clipped to the box",
                        "machine": f"{platform.node()} {platform.machine()} {platform.processor() or ''}".strip(),
                        "python": platform.python_version(), "date": time.strftime("%Y-%m-%d"),
                        "versions": {p: _version(PEERS[p][0]) for p in peers}}
    return results


def _version(module: str) -> str:
    from importlib import metadata
    for dist in (module, {"scipy": "scipy"}.get(module, module)):
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return "?"


def table(results: dict[str, Any]) -> str:
    base = results.get("daqp", {}).get("median_us")
    lines = ["| solver | median µs | p99 µs | median / DAQP | worst subopt | max violation | failures |",
             "|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        if name.startswith("_"):
            continue
        ratio = f"{r['median_us'] / base:.2f}" if base else "–"
        lines.append(f"| {name} | {r['median_us']:.1f} | {r['p99_us']:.1f} | {ratio} | {r['worst_subopt']:.1e} | "
                     f"{r['max_violation']:.1e} | {r['failures']} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record", help="record agent QPs from closed loops (needs tbmhil and TBM_LIB)")
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--duration", type=float, default=3.0, help="s per closed loop (default 3)")
    r.add_argument("--stride", type=int, default=2, help="record every STRIDE-th sample (default 2)")
    r.add_argument("--only", choices=["n4", "all"], default="all", help="n4: only the n = 4 configurations")
    s = sub.add_parser("solve", help="solve the recorded QPs with the peers, write qp.json")
    s.add_argument("--qps", type=Path, required=True)
    s.add_argument("--tbm", type=Path, required=True, help="qp_time's output for the same QPs")
    s.add_argument("--out", type=Path, required=True)
    s.add_argument("--repeats", type=int, default=3, help="calls per QP and solver; the least time counts")
    s.add_argument("--peers", default="daqp,osqp,quadprog,proxsuite,scipy-bvls",
                   help="comma-separated; the ones not installed are left out with a note")
    args = ap.parse_args(argv)
    if args.cmd == "record":
        configs = [c for c in CONFIGS if args.only == "all" or c[1] == 4]
        qps, origin = record(args.duration, args.stride, configs)
        write_qps(args.out, qps)
        args.out.with_suffix(".json").write_text(json.dumps(origin) + "\n")
        print(f"bench_qp: {len(qps)} QPs from {len(configs)} closed loops into {args.out}")
        return 0
    peers = []
    for p in args.peers.split(","):
        if p not in PEERS:
            ap.error(f"unknown solver {p!r} (known: {', '.join(PEERS)})")
        if available(PEERS[p][0]):
            peers.append(p)
        else:
            print(f"bench_qp: {p} is not installed here (make bench installs it into build/bench/venv); left out")
    qps = read_qps(args.qps)
    results = solve_all(qps, read_tbm(args.tbm), peers, args.repeats)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    m = results["_meta"]
    print(f"bench_qp: {m['qps']} QPs (n_z {m['n_z']}, {m['with_active_bounds']} with active bounds), "
          f"{m['machine']}, {m['date']}; {args.out}")
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
