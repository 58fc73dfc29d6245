# SPDX-License-Identifier: Apache-2.0
"""HIL test scenarios: reference speed, load torque and (open loop) motor torques per sample.

`make_scenario(name, params=..., ...)` builds a reproducible `Scenario` (numpy Generator seeded
with `seed`). Names:

- step:     constant load 90 kN m; reference 4.0 rad/s, 4.2 rad/s from 20 % and 4.1 rad/s from
            60 % of the duration (default 30 s); starts at the linear equilibrium at 4.0 rad/s.
- openloop: constant torque on every motor (default 900 N m) and constant load (default 0), from
            rest: the design's Figs 4-5 (T_L = 0, 500 kN m, 1500 kN m) and Fig 6 (100 kN m,
            linear vs nonlinear plant). Default 60 s (slow mode tau ~ 9.3 s).
- set1:     operation profile from a CSV file (default: the shipped profiles/set1.csv, a
            synthetic boring profile made by tools/make_set1_profile.py); default duration = the
            profile's length.
- set2:     reference steps and ramps (<= 0.2 rad/s^2) within 0..7 rad/s, constant load
            90 kN m, plant k_t,i and c_t,i perturbed at random by +-1 % (seeded); default 60 s.
- set3:     constant reference 4.0 rad/s, random load 90 kN m * [1 + 0.25 (2 U - 1)] redrawn
            every `load_period_s` (default 0.5 s); default 30 s.

Loads scale with the motor count: every load (the defaults, the `load_Nm` argument and the CSV
column) is given for the n = 4 reference machine and multiplied by n/4, so a machine with more
motors sees a proportional load and keeps the same speeds and per-motor torques.

Sample convention: reference_rad_s[k] and load_Nm[k] hold during sample k, i.e. over
[k Ts, (k + 1) Ts).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _schema
from ..params import MeshNonlinearity, PlantParams
from .plant import DRIVE_STALE_TIMEOUT_S, Plant, steady_state_omega_m

FloatArray = NDArray[np.float64]

SCENARIOS = ("step", "openloop", "set1", "set2", "set3")
OMEGA_MAX_RAD_S = 7.0  # cutterhead speed range of the scenarios (0 <= omega_m <= 7 rad/s)
REFERENCE_MOTORS = 4  # loads are specified for this motor count and scaled by n / 4
# the sample times the controller accepts (the setting Ts_s of the schema)
TS_MIN_S, TS_MAX_S = next((s.min, s.max) for s in _schema.SETTINGS if s.name == "Ts_s")
MAX_STEPS = 10_000_000
NOMINAL_LOAD_NM = 90e3
SET3_LOAD_PERIOD_S = 0.5
SET3_LOAD_SPREAD = 0.25
SET2_PERTURBATION = 0.01
DEFAULT_PROFILE = Path(__file__).with_name("profiles") / "set1.csv"
PROFILE_COLUMNS = ("t_s", "omega_ref_rad_s", "load_Nm")

_DEFAULT_DURATION_S = {"step": 30.0, "openloop": 60.0, "set2": 60.0, "set3": 30.0}


@dataclass(frozen=True, eq=False)
class Scenario:
    """One HIL run. Arrays have `steps` entries; entry k holds during sample k.

    params: the nominal parameters (the controller's model); plant_params: what the plant
    simulates (equal to params except set2, where k_t and c_t are perturbed; stored, not a
    callable, so that a run is reproducible and inspectable). torque_Nm: (steps, n) open-loop
    motor torques (openloop only, else None). The plant starts from rest (from_rest) or from
    Plant.reset_equilibrium(initial_omega_m_rad_s, initial_load_Nm). load_scale = n / 4 has
    already been applied to load_Nm and initial_load_Nm. load_period_s: the load redraw period
    used (set3 only, else None).
    """

    name: str
    Ts_s: float
    steps: int
    seed: int
    reference_rad_s: FloatArray
    load_Nm: FloatArray
    params: PlantParams
    plant_params: PlantParams
    initial_omega_m_rad_s: float
    initial_load_Nm: float
    from_rest: bool
    load_scale: float
    description: str
    torque_Nm: FloatArray | None = None
    load_period_s: float | None = None

    @property
    def duration_s(self) -> float:
        return self.steps * self.Ts_s

    @property
    def time_s(self) -> FloatArray:
        """Start time of each sample (s)."""
        return np.arange(self.steps, dtype=np.float64) * np.float64(self.Ts_s)

    def init_plant(self, plant: Plant) -> None:
        """Put `plant` in this scenario's initial state."""
        if self.from_rest:
            plant.reset()
        else:
            plant.reset_equilibrium(self.initial_omega_m_rad_s, self.initial_load_Nm)

    def make_plant(
        self, *, nonlinear: MeshNonlinearity | None = None, drive_tau_s: float = 0.002, substeps: int = 20,
        drive_stale_timeout_s: float = DRIVE_STALE_TIMEOUT_S,
    ) -> Plant:
        """A Plant on plant_params at Ts_s, already in the initial state."""
        plant = Plant(self.plant_params, self.Ts_s, nonlinear=nonlinear, drive_tau_s=drive_tau_s, substeps=substeps,
                      drive_stale_timeout_s=drive_stale_timeout_s)
        self.init_plant(plant)
        return plant


# ---------------------------------------------------------------------------- helpers
def _check_finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def _torque_limits(n: int) -> tuple[float, float]:
    """The drives' torque limits, N m: the library's default drive parameters (Table 1)."""
    from ..control.native import default_params  # the library's; imported late (control: a later layer)
    p = default_params(n)
    return float(np.max(p.T_min_Nm)), float(np.min(p.T_max_Nm))


def _load(value: float | None, default: float) -> float:
    if value is None:
        return default
    v = _check_finite("load_Nm", value)
    if v < 0.0:
        raise ValueError(f"load_Nm must be >= 0 (the load opposes the rotation), got {v}")
    return v


def rate_limited(t_s: FloatArray, start: float, events: Sequence[tuple[float, float, float]]) -> FloatArray:
    """Reference that starts at `start` and, from each event (t_event, target, slope), moves toward
    target at `slope` (rad/s^2; math.inf for a step) until the next event. Events sorted by time."""
    out = np.full(t_s.shape, float(start))
    value = float(start)
    bounds = [e[0] for e in events] + [math.inf]
    for (t0, target, slope), t1 in zip(events, bounds[1:]):
        m = (t_s >= t0) & (t_s < t1)
        dist = target - value
        if math.isinf(slope):
            seg = np.full(int(np.count_nonzero(m)), target)
            end = target
        else:
            seg = value + math.copysign(1.0, dist) * np.minimum(slope * (t_s[m] - t0), abs(dist))
            end = value + math.copysign(1.0, dist) * min(slope * (t1 - t0), abs(dist)) if math.isfinite(t1) else target
        out[m] = seg
        value = end
    return out


def load_profile(path: str | Path) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Read an operation profile CSV: '#' comment lines, then a header row naming the columns
    t_s (s), omega_ref_rad_s (rad/s), load_Nm (N m, for n = 4 motors) in any order (extra columns
    are ignored), then one row per time point. Time must start at 0 and increase strictly; values
    must be finite, 0 <= omega <= 7 rad/s, load >= 0. Raises ValueError naming the problem."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"profile {p}: cannot read: {exc}") from exc
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"profile {p}: no header row")
    rows = list(csv.reader([ln for _, ln in lines]))
    header = [h.strip() for h in rows[0]]
    missing = [c for c in PROFILE_COLUMNS if c not in header]
    if missing:
        raise ValueError(f"profile {p}: missing column(s) {', '.join(missing)} (header: {', '.join(header)})")
    cols = [header.index(c) for c in PROFILE_COLUMNS]
    data = np.empty((len(rows) - 1, 3))
    for r, ((lineno, _), row) in enumerate(zip(lines[1:], rows[1:])):
        for j, (c, name) in enumerate(zip(cols, PROFILE_COLUMNS)):
            try:
                v = float(row[c])
            except (IndexError, ValueError):
                raise ValueError(f"profile {p} line {lineno}: column {name}: not a number: {row!r}") from None
            if not math.isfinite(v):
                raise ValueError(f"profile {p} line {lineno}: column {name}: value is {v} (NaN/inf not allowed)")
            data[r, j] = v
    if data.shape[0] < 2:
        raise ValueError(f"profile {p}: needs at least 2 data rows, got {data.shape[0]}")
    t, om, ld = data[:, 0], data[:, 1], data[:, 2]
    if t[0] != 0.0:
        raise ValueError(f"profile {p}: time must start at t_s = 0, starts at {t[0]}")
    bad = np.nonzero(np.diff(t) <= 0.0)[0]
    if bad.size:
        i = int(bad[0]) + 1
        raise ValueError(f"profile {p} line {lines[i + 1][0]}: time not strictly increasing ({t[i - 1]} -> {t[i]})")
    i_bad = np.nonzero((om < 0.0) | (om > OMEGA_MAX_RAD_S))[0]
    if i_bad.size:
        i = int(i_bad[0])
        raise ValueError(f"profile {p} line {lines[i + 1][0]}: omega_ref_rad_s = {om[i]} outside 0..{OMEGA_MAX_RAD_S}")
    i_bad = np.nonzero(ld < 0.0)[0]
    if i_bad.size:
        i = int(i_bad[0])
        raise ValueError(f"profile {p} line {lines[i + 1][0]}: load_Nm = {ld[i]} is negative")
    return t, om, ld


# ---------------------------------------------------------------------------- factory
def make_scenario(
    name: str,
    *,
    params: PlantParams,
    duration_s: float | None = None,
    Ts_s: float = 0.01,
    seed: int = 0,
    torque_Nm: ArrayLike | None = None,
    load_Nm: float | None = None,
    load_period_s: float | None = None,
    profile_csv: str | Path | None = None,
) -> Scenario:
    """Build the scenario `name` (one of SCENARIOS) for the plant `params` (see the module doc).

    duration_s: None = the scenario's default; Ts_s in [1 ms, 100 ms]; seed >= 0; torque_Nm
    (openloop only) one value or n values within the drives' torque limits (tbm_params_default:
    0..1500 N m); load_Nm (not set1) overrides the
    scenario's constant / mean load (n = 4 value, scaled by n/4); load_period_s (set3 only) the
    load redraw period (>= Ts); profile_csv (set1 only) a profile file. Raises ValueError."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}")
    if not isinstance(params, PlantParams):
        raise ValueError(f"params must be a PlantParams, got {type(params).__name__}")
    Ts = _check_finite("Ts_s", Ts_s)
    if not (TS_MIN_S - 1e-12 <= Ts <= TS_MAX_S + 1e-12):
        raise ValueError(f"Ts_s must be within {TS_MIN_S * 1e3:g}..{TS_MAX_S * 1e3:g} ms, got {Ts * 1e3:g} ms")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    for arg, val, owner in (("torque_Nm", torque_Nm, "openloop"), ("load_period_s", load_period_s, "set3"),
                            ("profile_csv", profile_csv, "set1")):  # fmt: skip
        if val is not None and name != owner:
            raise ValueError(f"{arg} applies to scenario {owner} only, not {name}")
    if load_Nm is not None and name == "set1":
        raise ValueError("load_Nm does not apply to set1 (the load comes from the profile)")

    profile = None
    if name == "set1":
        profile = load_profile(profile_csv if profile_csv is not None else DEFAULT_PROFILE)
    if duration_s is None:
        dur = float(profile[0][-1]) if profile is not None else _DEFAULT_DURATION_S[name]
    else:
        dur = _check_finite("duration_s", duration_s)
    if dur <= 0.0:
        raise ValueError(f"duration_s must be > 0, got {dur}")
    steps = int(math.floor(dur / Ts + 1e-9))
    if steps < 1:
        raise ValueError(f"duration_s = {dur} s is shorter than one sample (Ts = {Ts} s)")
    if steps > MAX_STEPS:
        raise ValueError(f"duration_s / Ts_s = {steps} samples exceeds {MAX_STEPS}")

    n = params.n
    scale = n / REFERENCE_MOTORS
    rng = np.random.default_rng(int(seed))
    t = np.arange(steps, dtype=np.float64) * np.float64(Ts)
    plant_params = params.copy()
    torque = None
    from_rest = False
    w0 = 4.0
    period: float | None = None

    if name == "step":
        load0 = _load(load_Nm, NOMINAL_LOAD_NM)
        ref = np.full(steps, 4.0)
        ref[int(round(0.2 * steps)) :] = 4.2
        ref[int(round(0.6 * steps)) :] = 4.1
        load = np.full(steps, load0 * scale)
        desc = (f"step: load {load0 / 1e3:g} kN m (x{scale:g}); reference 4.0 rad/s, 4.2 rad/s from "
                f"{0.2 * dur:g} s, 4.1 rad/s from {0.6 * dur:g} s; starts at the equilibrium at 4.0 rad/s.")
    elif name == "openloop":
        tq = np.broadcast_to(np.asarray(900.0 if torque_Nm is None else torque_Nm, dtype=np.float64), (n,)).copy()
        t_min, t_max = _torque_limits(n)
        if not np.all(np.isfinite(tq)) or np.any(tq < t_min) or np.any(tq > t_max):
            raise ValueError(f"torque_Nm must be within {t_min:g}..{t_max:g} N m, got {tq}")
        load0 = _load(load_Nm, 0.0)
        torque = np.broadcast_to(tq, (steps, n)).copy()
        load = np.full(steps, load0 * scale)
        w_ss = steady_state_omega_m(params, tq, load0 * scale)
        ref = np.full(steps, w_ss)  # no reference in open loop: the predicted steady state, for plots
        from_rest = True
        w0 = 0.0
        desc = (f"openloop: T_e = {np.array2string(tq, separator=', ')} N m, T_L = {load0 * scale / 1e3:g} kN m, "
                f"from rest; linear steady state omega_m = {w_ss:.4f} rad/s (reference_rad_s holds it).")  # fmt: skip
    elif name == "set1":
        assert profile is not None
        tp, om, ld = profile
        if tp[-1] < dur - 1e-9:
            raise ValueError(f"profile covers 0..{tp[-1]:g} s, shorter than the requested duration {dur:g} s")
        ref = np.interp(t, tp, om)
        load = np.interp(t, tp, ld) * scale
        src = profile_csv if profile_csv is not None else "profiles/set1.csv"
        desc = f"set1: operation profile {src} (linear interpolation to Ts, load x{scale:g})."
        w0 = float(ref[0])
    elif name == "set2":
        load0 = _load(load_Nm, NOMINAL_LOAD_NM)
        plant_params = params.perturbed(rng, SET2_PERTURBATION, SET2_PERTURBATION)
        ev = [(0.10, 4.5, math.inf), (0.25, 6.0, 0.15), (0.55, 5.0, math.inf), (0.70, 3.0, 0.2), (0.90, 3.5, math.inf)]
        ref = rate_limited(t, 4.0, [(f * dur, v, s) for f, v, s in ev])
        load = np.full(steps, load0 * scale)
        desc = (f"set2: load {load0 / 1e3:g} kN m (x{scale:g}); reference 4.0 rad/s, steps to 4.5 ({0.1 * dur:g} s), "
                f"ramp 0.15 rad/s^2 to 6.0 ({0.25 * dur:g} s), step to 5.0 ({0.55 * dur:g} s), ramp -0.2 rad/s^2 "
                f"to 3.0 ({0.7 * dur:g} s), step to 3.5 ({0.9 * dur:g} s); plant k_t, c_t perturbed by +-1 % "
                f"(seed {seed}).")  # fmt: skip
    else:  # set3
        load0 = _load(load_Nm, NOMINAL_LOAD_NM)
        period = SET3_LOAD_PERIOD_S if load_period_s is None else _check_finite("load_period_s", load_period_s)
        if period <= 0.0:
            raise ValueError(f"load_period_s must be > 0, got {period}")
        if period < Ts - 1e-12:
            raise ValueError(f"load_period_s = {period} s is shorter than the sample time Ts = {Ts} s")
        idx = np.floor(t / period + 1e-9).astype(np.int64)
        draws = load0 * (1.0 + SET3_LOAD_SPREAD * (2.0 * rng.random(int(idx[-1]) + 1) - 1.0))
        load = draws[idx] * scale
        ref = np.full(steps, 4.0)
        desc = (f"set3: reference 4.0 rad/s; load {load0 / 1e3:g} kN m x [1 + 0.25 (2U - 1)] (x{scale:g}) "
                f"redrawn every {period:g} s (seed {seed}).")  # fmt: skip

    return Scenario(
        name=name,
        Ts_s=Ts,
        steps=steps,
        seed=int(seed),
        reference_rad_s=ref,
        load_Nm=load,
        params=params.copy(),
        plant_params=plant_params,
        initial_omega_m_rad_s=w0,
        initial_load_Nm=0.0 if from_rest else float(load[0]),
        from_rest=from_rest,
        load_scale=scale,
        description=desc,
        torque_Nm=torque,
        load_period_s=period,
    )
