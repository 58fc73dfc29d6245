# SPDX-License-Identifier: Apache-2.0
"""Trace outputs of the HIL rig: summary JSON, CSV and rerun .rrd.

The closed loop produces one :class:`Trace` per run. This module turns it into
- a summary dict (:func:`summarize`, :func:`write_summary`),
- a plain CSV, one row per sample (:func:`write_csv`, :func:`read_csv`),
- a rerun recording with a dashboard blueprint (:func:`write_rrd`).

Units: s, rad/s, N m. Pinion speeds omega_p,i are on the pinion shaft; the
motor-side cutterhead speed is mean_i omega_p,i / i_m,i (rad/s, cutterhead).
"""

from __future__ import annotations

import json
import math
import re
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, TextIO

import numpy as np

from .. import _schema as schema

__all__ = [
    "Trace",
    "Progress",
    "omega_motor_side",
    "summarize",
    "write_summary",
    "csv_header",
    "write_csv",
    "read_csv",
    "write_rrd",
    "summary_markdown",
    "extra_entity",
    "TIMELINE",
    "WALL_TIMELINE",
    "SUMMARY_SCHEMA_VERSION",
    "summary_schema_path",
    "tool_info",
]

#: Name of the rerun timeline (duration, seconds of simulated time).
TIMELINE = "sim_time"
#: Name of the rerun timeline of the wall clock (timestamp), for realtime runs (Trace.wall_time_s).
WALL_TIMELINE = "wall_time"

#: Version of the summary's layout, hil/src/tbmhil/schemas/summary.schema.json (bump it when a field changes
#: meaning or type, or a required one goes).
SUMMARY_SCHEMA_VERSION = 1

# Names allowed for `Trace.extra` columns: safe as a CSV header cell and as an entity path part.
_EXTRA_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\-]*$")


@dataclass
class Trace:
    """One closed-loop run, K samples, n motors (all arrays are coerced to numpy on construction)."""

    meta: dict[str, Any]  # scenario, coordination, iterations, motors, agents, plant, seed, Ts_s, duration_s, ...
    t_s: np.ndarray  # (K,) s, sample times
    omega_m_ref: np.ndarray  # (K,) rad/s, cutterhead speed reference
    omega_m: np.ndarray  # (K,) rad/s, measured cutterhead speed at sample k
    omega_p: np.ndarray  # (K, n) rad/s, pinion speeds
    i_m: np.ndarray  # (n,) gear ratio pinion -> cutterhead, per pinion
    torque_set: np.ndarray  # (K, n) N m, setpoints decided at sample k
    torque_drive: np.ndarray  # (K, n) N m, drive torque (regulatory layer output) at sample k
    torque_min_Nm: np.ndarray  # (n,) N m
    torque_max_Nm: np.ndarray  # (n,) N m
    load_Nm: np.ndarray  # (K,) N m, load torque T_L on the cutterhead
    iterations_used: np.ndarray  # (K,) int, coordination iterations used
    qp_residual: np.ndarray  # (K,) max QP projected-gradient residual over agents
    solve_time_us: np.ndarray  # (K,) us, controller compute per sample (wall clock, informative only)
    extra: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (K,) more per-sample columns
    # (K,) Unix time, s, at which each sample started (realtime runs over a real bus: the SYNC's send time, the
    # clock of the CAN logs' timestamps); None: no wall clock (sim, lockstep, the loopback bus's virtual time)
    wall_time_s: np.ndarray | None = None

    def __post_init__(self) -> None:
        f = np.float64
        self.t_s = np.asarray(self.t_s, dtype=f)
        if self.t_s.ndim != 1 or self.t_s.size == 0:
            raise ValueError(f"t_s must be a non-empty (K,) array, got shape {self.t_s.shape}")
        K = self.t_s.shape[0]
        self.omega_p = np.asarray(self.omega_p, dtype=f)
        if self.omega_p.ndim != 2 or self.omega_p.shape[0] != K or self.omega_p.shape[1] < 1:
            raise ValueError(f"omega_p must be (K={K}, n), got shape {self.omega_p.shape}")
        n = self.omega_p.shape[1]
        for name in ("omega_m_ref", "omega_m", "load_Nm", "qp_residual", "solve_time_us"):
            setattr(self, name, _column(getattr(self, name), name, (K,)))
        it = np.asarray(self.iterations_used)
        if it.shape != (K,):
            raise ValueError(f"iterations_used must have shape {(K,)}, got {it.shape}")
        if it.dtype.kind == "f" and not np.all(np.isfinite(it) & (it == np.round(it))):
            raise ValueError("iterations_used must hold integers")
        self.iterations_used = it.astype(np.int64)
        for name in ("torque_set", "torque_drive"):
            setattr(self, name, _column(getattr(self, name), name, (K, n)))
        for name in ("i_m", "torque_min_Nm", "torque_max_Nm"):
            setattr(self, name, _column(getattr(self, name), name, (n,)))
        if np.any(self.i_m == 0.0):
            raise ValueError("i_m must be non-zero")
        self.meta = dict(self.meta)
        extra: dict[str, np.ndarray] = {}
        for key, col in self.extra.items():
            if not _EXTRA_NAME.match(key) or key in _fixed_names(n):
                raise ValueError(f"bad extra column name {key!r} (letters, digits, _ . -; no clash with fixed columns)")
            extra[key] = _column(col, f"extra[{key!r}]", (K,))
        self.extra = extra
        if self.wall_time_s is not None:
            self.wall_time_s = _column(self.wall_time_s, "wall_time_s", (K,))

    @property
    def steps(self) -> int:
        """Number of samples K."""
        return int(self.t_s.shape[0])

    @property
    def n_motors(self) -> int:
        """Number of motors / pinions n."""
        return int(self.omega_p.shape[1])


def _column(a: Any, name: str, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    return arr


# --------------------------------------------------------------------------------------------- derived


def omega_motor_side(trace: Trace) -> np.ndarray:
    """Cutterhead speed seen from the motors, mean_i omega_p,i / i_m,i (K,), rad/s."""
    return np.asarray(np.mean(trace.omega_p / trace.i_m[np.newaxis, :], axis=1))


def _final_window(K: int) -> int:
    """Number of samples in the 'last 20 %' window: ceil(K / 5), at least 1 (integer arithmetic)."""
    return max(1, -(-K // 5))


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _plain(obj: Any) -> Any:
    """Convert numpy scalars/arrays, tuples and paths to plain JSON-serialisable Python types."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    return obj


def summary_schema_path() -> Path:
    """The JSON Schema of the summary (shipped in the package)."""
    return Path(__file__).resolve().parents[1] / "schemas" / "summary.schema.json"


_TOOL: dict[str, Any] = {}


def tool_info() -> dict[str, Any]:
    """What wrote a summary: {name, version, git_commit} (git_commit None outside a git checkout)."""
    if not _TOOL:
        from .._resources import git_commit
        from .._version import __version__
        _TOOL.update(name="tbmhil", version=__version__, git_commit=git_commit())
    return dict(_TOOL)


def summarize(trace: Trace) -> dict[str, Any]:
    """Summary of one run as plain Python types (speeds rad/s, torques N m, times us).

    All meta entries are copied first; the computed fields below override meta keys of the same name.
    Open-loop runs (meta coordination 'none') report iterations = mean_iterations_used = 0.
    Non-finite values (a diverged run) stay NaN/inf floats.
    """
    meta = trace.meta
    K, n = trace.steps, trace.n_motors
    if "motors" in meta and int(meta["motors"]) != n:
        raise ValueError(f"meta motors={meta['motors']} but the trace has {n} pinion columns")
    coordination = str(meta.get("coordination", "unknown"))
    open_loop = coordination == "none"

    err_m = trace.omega_m - trace.omega_m_ref
    err_ms = omega_motor_side(trace) - trace.omega_m_ref
    w = _final_window(K)

    T = trace.torque_set
    tmin = trace.torque_min_Nm[np.newaxis, :]
    tmax = trace.torque_max_Nm[np.newaxis, :]
    # Tolerance of the limit check: 1e-6 * Tmax (largest |torque_max_Nm| over motors), so float rounding at an
    # active limit is not a violation. Counted per setpoint entry (sample k, motor i); a non-finite setpoint
    # (NaN) is counted as a violation as well.
    tol = 1e-6 * float(np.max(np.abs(trace.torque_max_Nm)))
    inside = (T >= tmin - tol) & (T <= tmax + tol)
    violations = int(np.count_nonzero(~inside))
    # issue 9's invariant: setpoints outside [0, T_max] or non-finite (must always be 0)
    in_range = np.isfinite(T) & (T >= -tol) & (T <= tmax + tol)
    violations_0_tmax = int(np.count_nonzero(~in_range))
    spread = np.abs(T - np.mean(T, axis=1, keepdims=True))

    st = trace.solve_time_us
    computed: dict[str, Any] = {
        "schema_version": SUMMARY_SCHEMA_VERSION,
        "tool": tool_info(),
        "scenario": str(meta.get("scenario", "")),
        "coordination": coordination,
        "iterations": 0 if open_loop else int(meta.get("iterations", 0)),
        "motors": n,
        "agents": None if meta.get("agents") is None else int(meta["agents"]),
        "steps": K,
        "rmse_omega_m": _rms(err_m),
        "rmse_omega_motor_side": _rms(err_ms),
        "final20_samples": w,
        "max_abs_err_omega_m_final20": float(np.max(np.abs(err_m[K - w :]))),
        "torque_min": float(np.min(T)),
        "torque_max": float(np.max(T)),
        "constraint_violations": violations,
        "violations": violations_0_tmax,
        "trips": list(meta.get("supervisor_trips", [])) + [
            _bus_trip(f, float(meta.get("Ts_s", 0.01))) for f in meta.get("fault_list", []) if f.get("type") == "trip"],
        "omega_m_final": float(trace.omega_m[-1]),
        "omega_m_ref_final": float(trace.omega_m_ref[-1]),
        "omega_p_final": [float(v) for v in trace.omega_p[-1, :]],
        "torque_spread_max": float(np.max(spread)),
        "mean_iterations_used": 0.0 if open_loop else float(np.mean(trace.iterations_used)),
        "qp_residual_max": float(np.max(trace.qp_residual)),
        "solve_time_us": {
            "p50": float(np.percentile(st, 50.0)),
            "p99": float(np.percentile(st, 99.0)),
            "max": float(np.max(st)),
        },
    }
    computed.update(_bus_fields(trace))
    summary: dict[str, Any] = _plain(meta)
    summary.update(computed)
    return summary


def _bus_trip(f: dict[str, Any], Ts_s: float) -> dict[str, Any]:
    """A TRIP frame the harness received as a summary trip: a node's trip rule (code drive_torque,
    tbm_bus.h) names the motor (0-based, detail >> 8) and the cause (tbm_trip_cause_t, detail & 0xFF);
    any other TRIP keeps its code as the cause and its detail as the motor. `source` says who."""
    code, detail = str(f.get("code", "")), int(f.get("detail", 0))
    motor, cause = detail, code
    if code == "drive_torque":
        c = detail & 0xFF
        motor = (detail >> 8) + 1
        cause = schema.TRIP_CAUSE_NAMES[c] if c < len(schema.TRIP_CAUSE_NAMES) else str(c)
    return {"motor": motor, "cause": cause, "at_s": float(f.get("sample", 0)) * Ts_s, "source": f.get("source")}


def _bus_fields(trace: Trace) -> dict[str, Any]:
    """Summary fields of a run over the bus, from its ``bus.*`` extra columns (none for other runs):
    round_trip_us {p50, p99, max} over the samples whose setpoints all arrived (SYNC -> last SETPOINT
    frame), deadline_misses (samples with a missing setpoint) and frames_per_sample {mean, max}."""
    out: dict[str, Any] = {}
    rt = trace.extra.get("bus.round_trip_us")
    if rt is not None:
        ok = rt[np.isfinite(rt)]
        out["round_trip_us"] = ({"p50": float(np.percentile(ok, 50.0)), "p99": float(np.percentile(ok, 99.0)),
                                 "max": float(np.max(ok))} if ok.size else {"p50": None, "p99": None, "max": None})
        out["round_trip_samples"] = int(ok.size)
    miss = trace.extra.get("bus.deadline_miss")
    if miss is not None:
        out["deadline_misses"] = int(np.count_nonzero(miss))
    fps = trace.extra.get("bus.frames_per_sample")
    if fps is not None:
        out["frames_per_sample"] = {"mean": float(np.mean(fps)), "max": float(np.max(fps))}
    return out


def write_summary(summary: dict[str, Any], path: str | Path) -> None:
    """Write the summary as JSON (indent 2, sorted keys, trailing newline)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(_plain(summary), indent=2, sort_keys=True) + "\n", encoding="utf-8")


# --------------------------------------------------------------------------------------------- CSV


#: The CSV's fixed columns: (name, or its pattern with {i} the 1-based motor; unit; meaning). The unit is the
#: name's suffix (_s, _rad_s, _Nm, _us); iterations_used is a count, qp_residual the projected-gradient residual
#: of the scaled QP (dimensionless). Extra columns keep the names their producers give them.
CSV_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("t_s", "s", "sample time t_k = k Ts"),
    ("omega_m_ref_rad_s", "rad/s", "cutterhead speed reference"),
    ("omega_m_rad_s", "rad/s", "measured cutterhead speed"),
    ("omega_p_{i}_rad_s", "rad/s", "pinion speed of motor i"),
    ("torque_set_{i}_Nm", "N m", "torque setpoint of motor i decided at sample k"),
    ("torque_drive_{i}_Nm", "N m", "drive torque of motor i"),
    ("load_Nm", "N m", "load torque T_L on the cutterhead"),
    ("iterations_used", "1", "coordination iterations used"),
    ("qp_residual", "1", "largest QP projected-gradient residual over the agents"),
    ("omega_motor_side_rad_s", "rad/s", "motor-side cutterhead speed mean_i omega_p,i / i_m,i"),
    ("solve_time_us", "us", "controller compute per sample (wall clock, informative only)"),
)


def _fixed_names(n: int) -> list[str]:
    out: list[str] = []
    for name, _unit, _what in CSV_COLUMNS:
        out += [name.format(i=i) for i in range(1, n + 1)] if "{i}" in name else [name]
    return out


def csv_header(n: int, extra_names: list[str] | tuple[str, ...] = ()) -> list[str]:
    """Column names of the CSV for n motors (1-based motor index) followed by the extra columns; every fixed
    column's name ends in its unit (CSV_COLUMNS)."""
    return _fixed_names(n) + list(extra_names)


def write_csv(trace: Trace, path: str | Path) -> None:
    """Write one row per sample; floats as Python repr (shortest exact round trip), iterations as integers."""
    K, n = trace.steps, trace.n_motors
    cols = np.column_stack(
        [trace.t_s, trace.omega_m_ref, trace.omega_m, trace.omega_p, trace.torque_set, trace.torque_drive,
         trace.load_Nm]
    ).tolist()
    tail = np.column_stack([trace.qp_residual, omega_motor_side(trace), trace.solve_time_us]
                           + list(trace.extra.values())).tolist()
    its = trace.iterations_used.tolist()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open("w", encoding="utf-8", newline="") as fh:
        fh.write(",".join(csv_header(n, list(trace.extra))) + "\n")
        for k in range(K):
            fh.write(",".join(map(repr, cols[k])) + "," + str(its[k]) + "," + ",".join(map(repr, tail[k])) + "\n")


def read_csv(
    path: str | Path,
    i_m: Any,
    torque_min_Nm: Any,
    torque_max_Nm: Any,
    meta: dict[str, Any] | None = None,
) -> Trace:
    """Read a CSV written by :func:`write_csv` back into a Trace.

    The CSV holds no gear ratios, limits or meta: pass them (i_m and limits: scalar or (n,)).
    The stored omega_motor_side_rad_s column is derived data and is not read back (recomputed from i_m).
    """
    p = Path(path)
    with p.open("r", encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    n = sum(1 for h in header if re.fullmatch(r"omega_p_\d+_rad_s", h))
    fixed = _fixed_names(n)
    if n < 1 or header[: len(fixed)] != fixed:
        raise ValueError(f"{p}: header does not match the trace CSV layout for n={n}")
    data = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2, dtype=np.float64)
    if data.shape[1] != len(header):
        raise ValueError(f"{p}: {data.shape[1]} columns in the data, {len(header)} in the header")
    col = {h: data[:, j] for j, h in enumerate(header)}

    def block(prefix: str, unit: str) -> np.ndarray:
        return np.column_stack([col[f"{prefix}_{i}_{unit}"] for i in range(1, n + 1)])

    def per_motor(v: Any) -> np.ndarray:
        return np.broadcast_to(np.asarray(v, dtype=np.float64), (n,)).copy()

    return Trace(
        meta=dict(meta or {}),
        t_s=col["t_s"],
        omega_m_ref=col["omega_m_ref_rad_s"],
        omega_m=col["omega_m_rad_s"],
        omega_p=block("omega_p", "rad_s"),
        i_m=per_motor(i_m),
        torque_set=block("torque_set", "Nm"),
        torque_drive=block("torque_drive", "Nm"),
        torque_min_Nm=per_motor(torque_min_Nm),
        torque_max_Nm=per_motor(torque_max_Nm),
        load_Nm=col["load_Nm"],
        iterations_used=col["iterations_used"],
        qp_residual=col["qp_residual"],
        solve_time_us=col["solve_time_us"],
        extra={h: col[h] for h in header[len(fixed) :]},
    )


# --------------------------------------------------------------------------------------------- progress


class Progress:
    """Progress lines on a stream: percentage, elapsed and ETA.

    ``update(k)`` takes the number of items done so far (absolute, 0..total). A line is printed at most every
    ``min_interval_s`` seconds and never before ``min_interval_s`` has elapsed, so fast jobs print nothing.
    Silent when disabled or when ``total < min_total``. ``close()`` prints a final line only if a progress
    line was printed before. Usable as a context manager.
    """

    def __init__(
        self,
        total: int,
        label: str,
        stream: TextIO | None = None,
        min_interval_s: float = 1.0,
        *,
        enabled: bool = True,
        min_total: int = 100,
    ) -> None:
        self.total = int(total)
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.min_interval_s = float(min_interval_s)
        self.active = bool(enabled) and self.total >= int(min_total) and self.total > 0
        self._t0 = time.monotonic()
        self._last = self._t0
        self._printed = False
        self._closed = False

    def update(self, k: int) -> None:
        """Report that k of total items are done."""
        if not self.active or self._closed:
            return
        now = time.monotonic()
        if now - self._last < self.min_interval_s:
            return
        self._last = now
        k = min(max(int(k), 0), self.total)
        elapsed = now - self._t0
        frac = k / self.total
        eta = elapsed * (1.0 - frac) / frac if frac > 0.0 else math.inf
        eta_s = f"{eta:.1f} s" if math.isfinite(eta) else "?"
        self._write(f"{self.label}: {100.0 * frac:5.1f} % ({k}/{self.total}) elapsed {elapsed:.1f} s, ETA {eta_s}")

    def close(self) -> None:
        """Finish; prints a 'done' line if any progress line was printed."""
        if self._closed:
            return
        self._closed = True
        if self.active and self._printed:
            elapsed = time.monotonic() - self._t0
            self._write(f"{self.label}: 100.0 % ({self.total}/{self.total}) done in {elapsed:.1f} s")

    def _write(self, line: str) -> None:
        self._printed = True
        self.stream.write(line + "\n")
        self.stream.flush()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------------------------- rerun

# Colours (RGB): reference black, measured cutterhead blue, motor-side orange, one colour per motor.
_C_REF = (20, 20, 20)
_C_OMEGA_M = (31, 119, 180)
_C_MOTOR_SIDE = (255, 127, 14)
_C_LIMIT = (200, 30, 30)
_C_LOAD = (140, 86, 75)
_PALETTE = [
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
]

#: Rows per send_columns call (also the progress granularity of write_rrd).
_RRD_CHUNK_ROWS = 10_000


def _motor_color(i: int) -> tuple[int, int, int]:
    return _PALETTE[i % len(_PALETTE)]


def _fmt_value(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return json.dumps(v, sort_keys=True)
    return str(v)


def summary_markdown(summary: dict[str, Any]) -> str:
    """Markdown table of a summary (nested solve_time_us flattened)."""
    lines = [f"# {summary.get('scenario', '') or 'run'}", "", "| field | value |", "| --- | --- |"]
    for key in sorted(summary):
        val = summary[key]
        if key == "solve_time_us" and isinstance(val, dict):
            for sub in sorted(val):
                lines.append(f"| solve_time_us.{sub} | {_fmt_value(val[sub])} |")
        else:
            lines.append(f"| {key} | {_fmt_value(val).replace('|', '/')} |")
    return "\n".join(lines) + "\n"


def entity_paths(trace: Trace) -> list[str]:
    """Entity paths that :func:`write_rrd` logs for this trace (motor index 1-based)."""
    n = trace.n_motors
    return (
        ["/speed/omega_m", "/speed/omega_m_ref", "/speed/omega_motor_side"]
        + [f"/speed/omega_p/{i}" for i in range(1, n + 1)]
        + [f"/torque/setpoint/{i}" for i in range(1, n + 1)]
        + [f"/torque/drive/{i}" for i in range(1, n + 1)]
        + ["/torque/limit_min", "/torque/limit_max", "/load/T_L",
           "/solver/iterations_used", "/solver/qp_residual", "/solver/solve_time_us"]
        + [extra_entity(name) for name in trace.extra]
        + ["/summary"]
    )


#: Extra columns named ``bus.<a>.<b>`` are logged under ``/bus/<a>/<b>`` (the bus view); the others under /extra.
BUS_PREFIX = "bus."


def extra_entity(name: str) -> str:
    """Entity path of an extra column: ``bus.frames.seq`` -> ``/bus/frames/seq``, ``x`` -> ``/extra/x``."""
    if name.startswith(BUS_PREFIX) and len(name) > len(BUS_PREFIX):
        return "/" + "/".join(p for p in name.split(".") if p)
    return f"/extra/{name}"


def _blueprint(trace: Trace) -> Any:
    """The dashboard of a trace (its extra columns decide the Extra and Bus views)."""
    return blueprint(list(trace.extra))


def blueprint(extra_names: list[str]) -> Any:
    """The dashboard for the fixed series and these extra columns (the live stream starts without extras)."""
    import rerun.blueprint as rrb

    def ts(name: str, contents: list[str]) -> Any:
        return rrb.TimeSeriesView(origin="/", contents=[f"+ {c}" for c in contents], name=name)

    left = rrb.Vertical(
        ts("Cutterhead speed (rad/s)", ["/speed/omega_m_ref", "/speed/omega_m", "/speed/omega_motor_side"]),
        ts("Pinion speeds (rad/s)", ["/speed/omega_p/**"]),
        ts("Torque setpoints (N m)", ["/torque/setpoint/**", "/torque/limit_min", "/torque/limit_max"]),
        ts("Drive torque (N m)", ["/torque/drive/**", "/torque/limit_max"]),
        name="Speeds and torques",
    )
    right_parts: list[Any] = [
        rrb.TextDocumentView(origin="/summary", name="Summary"),
        ts("Load T_L (N m)", ["/load/T_L"]),
        rrb.Tabs(
            ts("Iterations used", ["/solver/iterations_used"]),
            ts("QP residual", ["/solver/qp_residual"]),
            ts("Solve time (us)", ["/solver/solve_time_us"]),
            name="Solver",
        ),
    ]
    others = [x for x in extra_names if not x.startswith(BUS_PREFIX)]
    if others:
        right_parts.append(ts("Extra", ["/extra/**"]))
    bus = {extra_entity(x) for x in extra_names if x.startswith(BUS_PREFIX)}
    if bus:
        def have(prefix: str) -> bool:
            return any(e == prefix or e.startswith(prefix + "/") for e in bus)
        views = []
        for name, ent in (("Frames per sample, by type", "/bus/frames"), ("Bus load (% of Ts)", "/bus/load_pct"),
                          ("Round trip SYNC -> setpoints (us)", "/bus/round_trip_us"),
                          ("Compute per agent (us)", "/bus/compute_us"), ("Deadline misses", "/bus/deadline_miss")):
            if have(ent):
                contents = [ent + "/**"] if any(e.startswith(ent + "/") for e in bus) else [ent]
                if ent == "/bus/frames" and "/bus/frames_per_sample" in bus:
                    contents.append("/bus/frames_per_sample")
                views.append(ts(name, contents))
        rest = sorted(e for e in bus if not any(e == v or e.startswith(v + "/") for v in
                                                ("/bus/frames", "/bus/frames_per_sample", "/bus/load_pct",
                                                 "/bus/round_trip_us", "/bus/compute_us", "/bus/deadline_miss")))
        if rest:
            views.append(ts("Bus, other", rest))
        right_parts.append(rrb.Tabs(*views, name="Bus"))
    right = rrb.Vertical(*right_parts, name="Summary, load, solver")
    return rrb.Blueprint(
        rrb.Horizontal(left, right, column_shares=[3.0, 2.0]),
        rrb.TimePanel(timeline=TIMELINE),
        collapse_panels=False,
    )


Series = list[tuple[str, np.ndarray, list[str], list[tuple[int, int, int]], Any]]


def rrd_series(trace: Trace, *, fixed: bool = True, extra: bool = True) -> Series:
    """The scalar series of write_rrd: (entity path, (K,) or (K, m) values, names, colours, interpolation or
    None); ``fixed`` the speeds, torques, load and solver, ``extra`` the extra columns."""
    import rerun as rr

    K, n = trace.steps, trace.n_motors
    step = rr.components.InterpolationMode.StepAfter  # held over the sample period (zero-order hold)
    series: Series = []
    if fixed:
        series += [
            ("/speed/omega_m_ref", trace.omega_m_ref, ["omega_m_ref"], [_C_REF], None),
            ("/speed/omega_m", trace.omega_m, ["omega_m"], [_C_OMEGA_M], None),
            ("/speed/omega_motor_side", omega_motor_side(trace), ["omega_motor_side"], [_C_MOTOR_SIDE], None),
        ]
        for i in range(n):
            series.append((f"/speed/omega_p/{i + 1}", trace.omega_p[:, i], [f"omega_p,{i + 1}"],
                           [_motor_color(i)], None))
        for i in range(n):
            series.append((f"/torque/setpoint/{i + 1}", trace.torque_set[:, i], [f"T_set,{i + 1}"],
                           [_motor_color(i)], step))
        for i in range(n):
            series.append((f"/torque/drive/{i + 1}", trace.torque_drive[:, i], [f"T_e,{i + 1}"],
                           [_motor_color(i)], None))
        # Limits: one line when all motors share the limit, else one line per motor on the same entity.
        for ent, lim, nm in (("/torque/limit_min", trace.torque_min_Nm, "T_min"),
                             ("/torque/limit_max", trace.torque_max_Nm, "T_max")):
            if np.all(lim == lim[0]):
                series.append((ent, np.full(K, lim[0]), [nm], [_C_LIMIT], None))
            else:
                series.append((ent, np.tile(lim, (K, 1)), [f"{nm},{i + 1}" for i in range(n)],
                               [_motor_color(i) for i in range(n)], None))
        series += [
            ("/load/T_L", trace.load_Nm, ["T_L"], [_C_LOAD], None),
            ("/solver/iterations_used", trace.iterations_used.astype(np.float64), ["iterations_used"],
             [_C_OMEGA_M], step),
            ("/solver/qp_residual", trace.qp_residual, ["qp_residual"], [_C_MOTOR_SIDE], None),
            ("/solver/solve_time_us", trace.solve_time_us, ["solve_time_us"], [_PALETTE[2]], None),
        ]
    if extra:
        for j, (name, col) in enumerate(trace.extra.items()):
            series.append((extra_entity(name), col, [name.removeprefix(BUS_PREFIX)],
                           [_PALETTE[j % len(_PALETTE)]], step if name.startswith(BUS_PREFIX) else None))
    return series


def log_series_styles(rec: Any, series: Series) -> None:
    """The static SeriesLines of every series (names, colours, interpolation)."""
    import rerun as rr

    for ent, _vals, names, colors, interp in series:
        # rerun annotates one mode per entity; one per series (the same) is what this logs
        style = rr.SeriesLines(names=names, colors=colors,
                               interpolation_mode=None if interp is None else [interp] * len(names))  # type: ignore[arg-type]
        rec.log(ent, style, static=True)


def send_series_rows(rec: Any, trace: Trace, series: Series, k0: int, k1: int) -> None:
    """Samples k0..k1-1 of every series, columnar, on the sim_time timeline (and wall_time when the trace
    has wall-clock times)."""
    import rerun as rr

    index = [rr.TimeColumn(TIMELINE, duration=trace.t_s[k0:k1])]
    if trace.wall_time_s is not None:
        index.append(rr.TimeColumn(WALL_TIMELINE, timestamp=trace.wall_time_s[k0:k1]))
    for ent, vals, _names, _colors, _interp in series:
        part = vals[k0:k1]
        cols = rr.Scalars.columns(scalars=part.ravel())
        if part.ndim == 2:
            cols = cols.partition(np.full(k1 - k0, part.shape[1]))
        rec.send_columns(ent, indexes=index, columns=cols)


def log_summary(rec: Any, summary: dict[str, Any]) -> None:
    import rerun as rr

    rec.log("/summary", rr.TextDocument(summary_markdown(summary), media_type=rr.MediaType.MARKDOWN), static=True)


def write_rrd(trace: Trace, path: str | Path, *, progress: bool = True, app_id: str = "tbm-hil") -> None:
    """Write the trace as a rerun .rrd recording (timeline 'sim_time', seconds; 'wall_time' too when the trace
    has wall-clock times) with a dashboard blueprint.

    Series are sent columnar (rr.send_columns), in slices of at most 10 000 samples; progress lines go to
    stderr when ``progress`` and the write takes longer than a second.
    """
    import rerun as rr

    K = trace.steps
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    summary = summarize(trace)

    rec = rr.RecordingStream(app_id, recording_id=uuid.uuid4(), send_properties=True)
    rec.save(p, default_blueprint=_blueprint(trace))
    scen = str(trace.meta.get("scenario", "")) or p.stem
    rec.send_recording_name(scen)
    series = rrd_series(trace)
    log_series_styles(rec, series)
    log_summary(rec, summary)

    with Progress(K, f"write_rrd {p.name}", enabled=progress) as prog:
        for k0 in range(0, K, _RRD_CHUNK_ROWS):
            k1 = min(K, k0 + _RRD_CHUNK_ROWS)
            send_series_rows(rec, trace, series, k0, k1)
            prog.update(k1)
    rec.flush()
    rec.disconnect()


# --------------------------------------------------------------------------------------------- demo / timing


def synthetic_trace(steps: int = 6000, motors: int = 4, Ts_s: float = 0.01, seed: int = 0) -> Trace:
    """A synthetic trace for format demos and write timings (first-order speed response plus noise; NOT a plant
    simulation: use the closed loop for real runs)."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps) * Ts_s
    ref = np.where(t < 1.0, 0.0, 0.5)  # rad/s step at 1 s
    om = np.where(t < 1.0, 0.0, 0.5 * (1.0 - np.exp(-(t - 1.0) / 9.3))) + 1e-4 * rng.standard_normal(steps)
    i_m = np.full(motors, 5.0)
    T = np.clip(800.0 + 50.0 * rng.standard_normal((steps, motors)), 0.0, 1500.0)
    return Trace(
        meta=dict(scenario="synthetic", coordination="iterative", iterations=3, motors=motors,
                  agents=max(1, motors // 2), plant="synthetic", seed=seed, Ts_s=Ts_s, duration_s=steps * Ts_s),
        t_s=t, omega_m_ref=ref, omega_m=om, omega_p=om[:, None] * i_m[None, :], i_m=i_m,
        torque_set=T, torque_drive=T, torque_min_Nm=np.zeros(motors), torque_max_Nm=np.full(motors, 1500.0),
        load_Nm=np.full(steps, 1.0e5), iterations_used=rng.integers(1, 4, steps),
        qp_residual=rng.uniform(0.0, 1e-6, steps), solve_time_us=rng.uniform(20.0, 80.0, steps),
    )


def main(argv: list[str] | None = None) -> int:
    """`python -m tbmhil.output.trace [--out out/demo] [--steps 6000] [--motors 4]`: write a synthetic trace as
    OUT.json, OUT.csv and OUT.rrd and print the time each writer took."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m tbmhil.output.trace", description=main.__doc__)
    ap.add_argument("--out", default="out/demo", help="output path without suffix (default out/demo)")
    ap.add_argument("--steps", type=int, default=6000)
    ap.add_argument("--motors", type=int, default=4)
    args = ap.parse_args(argv)
    import rerun  # noqa: F401  (import outside the timing)

    trace = synthetic_trace(args.steps, args.motors)
    base = Path(args.out)
    writers: tuple[tuple[str, Callable[[Path], None]], ...] = (
        (".json", lambda p: write_summary(summarize(trace), p)), (".csv", lambda p: write_csv(trace, p)),
        (".rrd", lambda p: write_rrd(trace, p)))
    for suffix, fn in writers:
        t0 = time.perf_counter()
        fn(base.with_suffix(suffix))
        dt = time.perf_counter() - t0
        size = base.with_suffix(suffix).stat().st_size
        print(f"{base.with_suffix(suffix)}: {args.steps} samples x {args.motors} motors, {dt:.3f} s, {size} bytes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
