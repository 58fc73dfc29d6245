# SPDX-License-Identifier: Apache-2.0
"""Tests of tbmhil.output.trace: summary, CSV round trip, rerun .rrd output, Progress."""

from __future__ import annotations

import io
import json
import math
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tbmhil.output import trace as tr
from tbmhil.output.trace import (
    Progress,
    Trace,
    csv_header,
    omega_motor_side,
    read_csv,
    summarize,
    write_csv,
    write_rrd,
    write_summary,
)

RERUN = Path(sys.executable).parent / "rerun"  # the rerun CLI installed with rerun-sdk in the venv

SUMMARY_TYPES: dict[str, type | tuple[type, ...]] = {
    "scenario": str,
    "coordination": str,
    "iterations": int,
    "motors": int,
    "agents": int,
    "steps": int,
    "rmse_omega_m": float,
    "rmse_omega_motor_side": float,
    "max_abs_err_omega_m_final20": float,
    "torque_min": float,
    "torque_max": float,
    "constraint_violations": int,
    "omega_m_final": float,
    "omega_p_final": list,
    "torque_spread_max": float,
    "mean_iterations_used": float,
    "solve_time_us": dict,
    "plant": str,
    "seed": int,
    "duration_s": float,
    "Ts_s": float,
}


def synthetic(n: int, K: int = 300, *, coordination: str = "iterative", seed: int = 1,
              extra: bool = True) -> Trace:
    """A plausible closed-loop-looking trace: ramp reference, noisy speeds, random setpoints in [0, 1500]."""
    rng = np.random.default_rng(seed)
    Ts = 0.01
    t = np.arange(K) * Ts
    ref = 0.5 * np.minimum(t / (0.5 * K * Ts), 1.0)
    om = ref + 0.01 * rng.standard_normal(K)
    i_m = np.linspace(5.0, 5.5, n)
    meta: dict[str, Any] = dict(scenario=f"synthetic_n{n}", coordination=coordination, iterations=3, motors=n,
                                agents=max(1, n // 2), plant="linear", seed=np.int64(seed), Ts_s=Ts,
                                duration_s=K * Ts, extra_meta={"k_t": np.float64(1e5), "q": (165.3,)})
    ext = {"delta_1": rng.standard_normal(K), "T_s_1": rng.standard_normal(K) * 1e3} if extra else {}
    return Trace(
        meta=meta,
        t_s=t,
        omega_m_ref=ref,
        omega_m=om,
        omega_p=om[:, None] * i_m[None, :] + 0.01 * rng.standard_normal((K, n)),
        i_m=i_m,
        torque_set=rng.uniform(0.0, 1500.0, (K, n)),
        torque_drive=rng.uniform(0.0, 1500.0, (K, n)),
        torque_min_Nm=np.zeros(n),
        torque_max_Nm=np.full(n, 1500.0),
        load_Nm=np.full(K, 2.0e5) + rng.standard_normal(K),
        iterations_used=rng.integers(1, 4, K) if coordination != "none" else np.zeros(K, dtype=int),
        qp_residual=rng.uniform(0.0, 1e-6, K),
        solve_time_us=rng.uniform(10.0, 200.0, K),
        extra=ext,
    )


def assert_plain(obj: Any) -> None:
    """Only plain JSON types (no numpy scalars) anywhere."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            assert type(k) is str
            assert_plain(v)
    elif isinstance(obj, list):
        for v in obj:
            assert_plain(v)
    else:
        assert obj is None or type(obj) in (str, int, float, bool), f"{obj!r} is {type(obj)}"


def assert_close(a: Any, b: Any, rel: float = 1e-9, where: str = "") -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), where
        for k in a:
            assert_close(a[k], b[k], rel, f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for j, (x, y) in enumerate(zip(a, b)):
            assert_close(x, y, rel, f"{where}[{j}]")
    elif isinstance(a, float):
        assert isinstance(b, float) and math.isclose(a, b, rel_tol=rel, abs_tol=0.0), f"{where}: {a} != {b}"
    else:
        assert a == b and type(a) is type(b), f"{where}: {a!r} != {b!r}"


# ------------------------------------------------------------------------------------------- summary


@pytest.mark.parametrize("n", [4, 1])
def test_summary_fields_and_types(n: int) -> None:
    s = summarize(synthetic(n))
    for key, typ in SUMMARY_TYPES.items():
        assert key in s, key
        assert isinstance(s[key], typ) and not isinstance(s[key], bool), f"{key}: {type(s[key])}"
    assert set(s["solve_time_us"]) == {"p50", "p99", "max"}
    assert all(type(v) is float for v in s["solve_time_us"].values())
    assert len(s["omega_p_final"]) == n and all(type(v) is float for v in s["omega_p_final"])
    assert s["motors"] == n and s["steps"] == 300 and s["scenario"] == f"synthetic_n{n}"
    assert_plain(s)
    json.dumps(s, allow_nan=False)
    if n == 1:
        assert s["torque_spread_max"] == 0.0


def tiny() -> Trace:
    """K = 10, n = 2 trace with hand-chosen values (see test_summary_values_by_hand)."""
    K = 10
    e = np.array([0.5, -0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0, 0.2, -0.1])  # omega_m - ref
    om = 1.0 + e
    omega_p = np.column_stack([5.0 * om, 4.0 * (om + 0.2)])  # motor side = om + 0.1
    T = np.tile([100.0, 300.0], (K, 1))
    T[2] = [0.0, 1500.0]  # exactly at the limits: fine
    T[3] = [1500.0 + 1e-4, 0.0]  # above Tmax by less than 1e-6*Tmax = 1.5e-3: not counted
    T[4] = [1500.002, 300.0]  # above by 2e-3: counted
    T[5] = [-1.0, 1500.01]  # both counted
    T[6] = [-1e-3, 300.0]  # below by less than the tolerance: not counted
    return Trace(
        meta=dict(scenario="tiny", coordination="iterative", iterations=3, motors=2, agents=2, plant="linear",
                  seed=7, Ts_s=0.01, duration_s=0.1),
        t_s=np.arange(K) * 0.01,
        omega_m_ref=np.ones(K),
        omega_m=om,
        omega_p=omega_p,
        i_m=np.array([5.0, 4.0]),
        torque_set=T,
        torque_drive=T * 0.5,
        torque_min_Nm=np.zeros(2),
        torque_max_Nm=np.full(2, 1500.0),
        load_Nm=np.zeros(K),
        iterations_used=np.array([0, 1, 2, 3, 3, 3, 3, 3, 3, 3]),
        qp_residual=np.linspace(0.0, 1e-3, K),
        solve_time_us=np.arange(10.0, 101.0, 10.0),
    )


def test_summary_values_by_hand() -> None:
    t = tiny()
    s = summarize(t)
    # squares of e: .25 + .25 + 9 + .04 + .01 = 9.55
    assert s["rmse_omega_m"] == pytest.approx(math.sqrt(9.55 / 10), rel=1e-12)
    # e + 0.1 = [.6 -.4 .1 .1 .1 .1 .1 3.1 .3 0]: .36 + .16 + 5 * .01 + 9.61 + .09 = 10.27
    assert s["rmse_omega_motor_side"] == pytest.approx(math.sqrt(10.27 / 10), rel=1e-12)
    np.testing.assert_allclose(omega_motor_side(t), t.omega_m + 0.1, rtol=1e-14)
    # last 20 % of 10 samples = samples 8, 9 -> max(|0.2|, |-0.1|); the 3.0 at sample 7 is outside the window
    assert s["final20_samples"] == 2
    assert s["max_abs_err_omega_m_final20"] == pytest.approx(0.2, rel=1e-12)
    assert s["constraint_violations"] == 3
    assert s["torque_min"] == -1.0
    assert s["torque_max"] == 1500.01
    # sample 5: mean (-1 + 1500.01) / 2 = 749.505, |-1 - 749.505| = 750.505
    assert s["torque_spread_max"] == pytest.approx(750.505, rel=1e-12)
    assert s["mean_iterations_used"] == pytest.approx(2.4, rel=1e-12)
    assert s["solve_time_us"]["p50"] == pytest.approx(55.0, rel=1e-12)
    assert s["solve_time_us"]["p99"] == pytest.approx(99.1, rel=1e-12)  # linear: 90 + 0.91 * 10
    assert s["solve_time_us"]["max"] == 100.0
    assert s["omega_m_final"] == pytest.approx(0.9, rel=1e-12)
    assert s["omega_p_final"] == pytest.approx([4.5, 4.4], rel=1e-12)
    assert (s["iterations"], s["agents"], s["motors"], s["steps"]) == (3, 2, 2, 10)
    assert (s["plant"], s["seed"], s["Ts_s"], s["duration_s"]) == ("linear", 7, 0.01, 0.1)


def test_final20_window_rounds_up() -> None:
    # K = 7: ceil(1.4) = 2 samples (5, 6); K = 11: ceil(2.2) = 3 samples (8, 9, 10)
    for K, win in ((7, 2), (11, 3), (1, 1), (5, 1)):
        e = np.zeros(K)
        e[K - win] = 0.75  # first sample inside the window
        if K - win - 1 >= 0:
            e[K - win - 1] = 5.0  # last sample before the window
        s = summarize(Trace(meta={}, t_s=np.arange(K) * 0.01, omega_m_ref=np.zeros(K), omega_m=e,
                            omega_p=np.zeros((K, 1)), i_m=np.array([5.0]), torque_set=np.zeros((K, 1)),
                            torque_drive=np.zeros((K, 1)), torque_min_Nm=np.array([0.0]),
                            torque_max_Nm=np.array([1500.0]),
                            load_Nm=np.zeros(K), iterations_used=np.zeros(K, dtype=int), qp_residual=np.zeros(K),
                            solve_time_us=np.zeros(K)))
        assert s["final20_samples"] == win
        assert s["max_abs_err_omega_m_final20"] == 0.75


def test_nan_setpoint_is_a_violation() -> None:
    t = tiny()
    t.torque_set[0, 0] = np.nan
    assert summarize(t)["constraint_violations"] == 4


def test_open_loop_summary() -> None:
    t = synthetic(4, coordination="none")
    t.iterations_used[:] = 0
    s = summarize(t)
    assert s["coordination"] == "none"
    assert s["iterations"] == 0 and s["mean_iterations_used"] == 0.0
    assert type(s["iterations"]) is int and type(s["mean_iterations_used"]) is float


def test_meta_motor_count_must_match() -> None:
    t = synthetic(4)
    t.meta["motors"] = 3
    with pytest.raises(ValueError):
        summarize(t)


def test_trace_rejects_bad_shapes() -> None:
    good = synthetic(2, K=20)
    with pytest.raises(ValueError):
        Trace(**{**good.__dict__, "torque_set": np.zeros((20, 3))})
    with pytest.raises(ValueError):
        Trace(**{**good.__dict__, "omega_m": np.zeros(19)})
    with pytest.raises(ValueError):
        Trace(**{**good.__dict__, "extra": {"t_s": np.zeros(20)}})  # clashes with a fixed column
    with pytest.raises(ValueError):
        Trace(**{**good.__dict__, "extra": {"a,b": np.zeros(20)}})


def test_write_summary_format(tmp_path: Path) -> None:
    s = summarize(synthetic(2, K=50))
    p = tmp_path / "sub" / "summary.json"
    write_summary(s, p)
    text = p.read_text()
    assert text.endswith("}\n")
    assert text == json.dumps(s, indent=2, sort_keys=True) + "\n"
    assert json.loads(text) == s


# ------------------------------------------------------------------------------------------- CSV


def test_csv_header_n3(tmp_path: Path) -> None:
    t = synthetic(3, K=5, extra=False)
    p = tmp_path / "t.csv"
    write_csv(t, p)
    lines = p.read_text().splitlines()
    assert lines[0] == (
        "t_s,omega_m_ref_rad_s,omega_m_rad_s,omega_p_1_rad_s,omega_p_2_rad_s,omega_p_3_rad_s,"
        "torque_set_1_Nm,torque_set_2_Nm,torque_set_3_Nm,torque_drive_1_Nm,torque_drive_2_Nm,torque_drive_3_Nm,"
        "load_Nm,iterations_used,qp_residual,omega_motor_side_rad_s,solve_time_us"
    )
    # every fixed column names its unit (CSV_COLUMNS), the dimensionless ones excepted
    suffix = {"s": "_s", "rad/s": "_rad_s", "N m": "_Nm", "us": "_us"}
    for name, unit, _ in tr.CSV_COLUMNS:
        assert name.endswith(suffix[unit]) if unit != "1" else name in ("iterations_used", "qp_residual"), name
    assert len(lines) == 1 + 5
    assert all(len(line.split(",")) == 17 for line in lines)
    assert csv_header(3, ["x"])[-1] == "x"


@pytest.mark.parametrize("n", [4, 1])
def test_csv_round_trip_summary(tmp_path: Path, n: int) -> None:
    t = synthetic(n)
    p = tmp_path / "t.csv"
    write_csv(t, p)
    header = p.read_text().splitlines()[0].split(",")
    assert header[-3:] == ["solve_time_us", "delta_1", "T_s_1"]
    back = read_csv(p, t.i_m, t.torque_min_Nm, t.torque_max_Nm, meta=t.meta)
    assert_close(summarize(back), summarize(t))
    np.testing.assert_array_equal(back.omega_p, t.omega_p)
    np.testing.assert_array_equal(back.iterations_used, t.iterations_used)
    assert list(back.extra) == ["delta_1", "T_s_1"]
    np.testing.assert_array_equal(back.extra["T_s_1"], t.extra["T_s_1"])
    # the stored derived column agrees with the recomputed one
    data = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
    np.testing.assert_allclose(data[:, header.index("omega_motor_side_rad_s")], omega_motor_side(t), rtol=1e-15)


def test_read_csv_refuses_the_former_unitless_header(tmp_path: Path) -> None:
    t = tiny()
    p = tmp_path / "old.csv"
    write_csv(t, p)
    lines = p.read_text().splitlines()
    lines[0] = lines[0].replace("_rad_s", "").replace("_Nm,", ",").replace("load,", "load_Nm,")
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match="header does not match"):
        read_csv(p, i_m=5.0, torque_min_Nm=0.0, torque_max_Nm=1500.0)


def test_read_csv_scalar_parameters(tmp_path: Path) -> None:
    t = tiny()
    p = tmp_path / "tiny.csv"
    write_csv(t, p)
    back = read_csv(p, i_m=[5.0, 4.0], torque_min_Nm=0.0, torque_max_Nm=1500.0)
    s = summarize(back)
    assert s["constraint_violations"] == 3 and s["motors"] == 2 and s["coordination"] == "unknown"
    assert s["rmse_omega_motor_side"] == summarize(t)["rmse_omega_motor_side"]


# ------------------------------------------------------------------------------------------- rerun

_CHUNK = re.compile(r"^Chunk\(\S+\) with (\d+) rows .* - (/\S*) - data columns: \[(.*)\]$")


def rrd_print(path: Path) -> list[tuple[int, str, str]]:
    out = subprocess.run([str(RERUN), "rrd", "print", str(path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    rows = []
    for line in out.stdout.splitlines():
        m = _CHUNK.match(line.strip())
        if m:
            rows.append((int(m.group(1)), m.group(2), m.group(3)))
    assert rows, out.stdout[:2000]
    return rows


def expected_scalar_entities(n: int, extra: list[str]) -> set[str]:
    return (
        {"/speed/omega_m", "/speed/omega_m_ref", "/speed/omega_motor_side"}
        | {f"/speed/omega_p/{i}" for i in range(1, n + 1)}
        | {f"/torque/setpoint/{i}" for i in range(1, n + 1)}
        | {f"/torque/drive/{i}" for i in range(1, n + 1)}
        | {"/torque/limit_min", "/torque/limit_max", "/load/T_L", "/solver/iterations_used",
           "/solver/qp_residual", "/solver/solve_time_us"}
        | {f"/extra/{x}" for x in extra}
    )


@pytest.mark.parametrize("n", [4, 1])
def test_write_rrd_verify_and_print(tmp_path: Path, n: int, capsys: pytest.CaptureFixture[str]) -> None:
    assert RERUN.exists(), f"rerun CLI not found at {RERUN}"
    t = synthetic(n, K=120)
    p = tmp_path / "out" / "demo.rrd"
    write_rrd(t, p)
    assert capsys.readouterr().err == ""  # short trace: no progress lines
    ver = subprocess.run([str(RERUN), "rrd", "verify", str(p)], capture_output=True, text=True, timeout=120)
    assert ver.returncode == 0, ver.stderr
    rows = rrd_print(p)
    scalar_rows: dict[str, int] = {}
    for nrows, ent, cols in rows:
        if "Scalars:scalars" in cols:
            scalar_rows[ent] = scalar_rows.get(ent, 0) + nrows
    assert set(scalar_rows) == expected_scalar_entities(n, ["delta_1", "T_s_1"])
    assert all(v == 120 for v in scalar_rows.values()), scalar_rows
    assert set(tr.entity_paths(t)) == expected_scalar_entities(n, ["delta_1", "T_s_1"]) | {"/summary"}
    styled = {ent for _, ent, cols in rows if "SeriesLines:names" in cols}
    assert styled == set(scalar_rows)
    assert any(ent == "/summary" and "TextDocument:text" in cols for _, ent, cols in rows)
    # blueprint: views and the viewport are in the file
    assert any(ent == "/viewport" for _, ent, _ in rows)
    assert sum(1 for _, ent, cols in rows if ent.startswith("/view/") and "ViewBlueprint" in cols) >= 8
    # the series are on the duration timeline sim_time
    vv = subprocess.run([str(RERUN), "rrd", "print", "-vv", "--entity", "/speed/omega_m", str(p)],
                        capture_output=True, text=True, timeout=120)
    assert vv.returncode == 0 and "index_name: sim_time" in vv.stdout and "Duration" in vv.stdout


def test_demo_main_writes_three_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert tr.main(["--out", str(tmp_path / "demo"), "--steps", "50", "--motors", "2"]) == 0
    for suffix in (".json", ".csv", ".rrd"):
        assert (tmp_path / f"demo{suffix}").stat().st_size > 0
    assert json.loads((tmp_path / "demo.json").read_text())["steps"] == 50
    assert capsys.readouterr().out.count("50 samples x 2 motors") == 3


def test_write_rrd_slices_and_per_motor_limits(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tr, "_RRD_CHUNK_ROWS", 7)  # several send_columns slices
    t = synthetic(3, K=40, extra=False)
    t.torque_max_Nm[:] = [1500.0, 1400.0, 1300.0]  # non-uniform: one line per motor on /torque/limit_max
    p = tmp_path / "sliced.rrd"
    write_rrd(t, p, progress=False)
    ver = subprocess.run([str(RERUN), "rrd", "verify", str(p)], capture_output=True, text=True, timeout=120)
    assert ver.returncode == 0, ver.stderr
    totals: dict[str, int] = {}
    for nrows, ent, cols in rrd_print(p):
        if "Scalars:scalars" in cols:
            totals[ent] = totals.get(ent, 0) + nrows
    assert set(totals) == expected_scalar_entities(3, [])
    assert all(v == 40 for v in totals.values()), totals


def test_summary_markdown_lists_fields() -> None:
    md = tr.summary_markdown(summarize(tiny()))
    assert "| constraint_violations | 3 |" in md
    assert "| solve_time_us.p99 | 99.1 |" in md


# ------------------------------------------------------------------------------------------- Progress


def test_progress_silent_for_small_totals() -> None:
    buf = io.StringIO()
    p = Progress(10, "small", stream=buf, min_interval_s=0.0)
    for k in range(11):
        p.update(k)
    p.close()
    assert buf.getvalue() == ""


def test_progress_silent_when_disabled() -> None:
    buf = io.StringIO()
    with Progress(100_000, "off", stream=buf, min_interval_s=0.0, enabled=False) as p:
        for k in range(0, 100_001, 10_000):
            p.update(k)
    assert buf.getvalue() == ""


def test_progress_prints_for_large_totals() -> None:
    buf = io.StringIO()
    with Progress(100_000, "sim", stream=buf, min_interval_s=0.0) as p:
        for k in range(10_000, 100_001, 10_000):
            p.update(k)
    lines = buf.getvalue().splitlines()
    assert len(lines) == 11  # 10 updates + the closing line
    assert lines[0].startswith("sim:") and "10.0 %" in lines[0] and "ETA" in lines[0] and "elapsed" in lines[0]
    assert "done" in lines[-1] and "100.0 %" in lines[-1]
