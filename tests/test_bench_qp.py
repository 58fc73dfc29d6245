# SPDX-License-Identifier: Apache-2.0
"""A smoke test of `make bench` (tools/bench_qp.py) on a handful of QPs: recorded from a short closed
loop, solved by the project's solver timed in C (firmware/bench/host/qp_time.c) and by scipy's BVLS,
the only peer the test environment has (the others live in the bench venv). It checks the files and
the measures, never a time: the project's solutions within the box and within 1e-4 of the
reference, and the reference no worse than any candidate."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tools"))

import bench_qp  # noqa: E402

QP_TIME = REPO / "build" / "bench" / "host" / "qp_time"


def test_qp_file_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    qps = []
    for n in (1, 3, 7):
        a = rng.standard_normal((n, n))
        qps.append((a @ a.T + np.eye(n), rng.standard_normal(n), -np.ones(n), np.ones(n)))
    p = tmp_path / "q.bin"
    bench_qp.write_qps(p, qps)
    back = bench_qp.read_qps(p)
    assert len(back) == 3
    for x, y in zip(qps, back):
        for a, b in zip(x, y):
            assert np.array_equal(a, b)


def test_bench_smoke(tmp_path: Path) -> None:
    r = subprocess.run(["make", "--no-print-directory", "-C", str(REPO), "-s", str(QP_TIME.relative_to(REPO))],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    qps = tmp_path / "qps.bin"
    assert bench_qp.main(["record", "--out", str(qps), "--duration", "0.05", "--stride", "1", "--only", "n4"]) == 0
    recorded = bench_qp.read_qps(qps)
    assert len(recorded) == 2 * 5 * 2          # set2 and set3, 5 samples, 2 agents
    assert {len(q[1]) for q in recorded} == {20}
    tbm = tmp_path / "tbm.bin"
    r = subprocess.run([str(QP_TIME), str(qps), str(tbm), "2"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "qp.json"
    assert bench_qp.main(["solve", "--qps", str(qps), "--tbm", str(tbm), "--out", str(out),
                          "--peers", "scipy-bvls", "--repeats", "1"]) == 0
    res = json.loads(out.read_text())
    assert set(res) == {"tbm", "scipy-bvls", "_meta"}
    for name in ("tbm", "scipy-bvls"):
        assert set(res[name]) >= {"median_us", "p99_us", "worst_subopt", "max_violation", "failures"}
        assert res[name]["failures"] == 0
        assert res[name]["worst_subopt"] >= -1e-12      # J* is the least objective of all candidates
    assert res["tbm"]["max_violation"] == 0.0
    assert res["tbm"]["worst_subopt"] <= 1e-4
    assert res["_meta"]["qps"] == len(recorded)
    assert "| tbm |" in bench_qp.table(res)
