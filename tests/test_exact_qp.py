# SPDX-License-Identifier: Apache-2.0
"""The fixed-iteration closed loop against one with exact QP solutions (issue: quality unchanged).

The product runs every agent QP at the a-priori count of the fast gradient method for eps = 1e-4
(float, the MCU's precision). The reference runs the same controller in double with the count for
eps = 1e-12, and DAQP (an active-set solver, installed for the tests only) checks on the way that
its QPs are solved exactly: every 5th sample, both agents' last QP (tbm_agent_last_qp) solved by
DAQP, against the agent's own solution. Then the two closed loops' metrics must agree within 1 %,
and both keep the torque limits. The set2 reference with its first step and ramp (20 s) puts
torques on their limits.
"""

from __future__ import annotations

from typing import Any

import daqp  # type: ignore[import-not-found, unused-ignore]  # the test extra (hil/pyproject.toml)
import numpy as np
import pytest

from tbmhil.output.trace import summarize
from tbmhil.simulation.loop import SimConfig, StepResult, build_sim, run_loop

DURATION_S = 20.0
EVERY = 5


def _daqp(H: np.ndarray, f: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    n = len(f)
    x, _fval, flag, _info = daqp.solve(np.ascontiguousarray(H), np.ascontiguousarray(f), np.zeros((0, n)),
                                       np.ascontiguousarray(ub), np.ascontiguousarray(lb),
                                       np.zeros(n, dtype=np.int32))
    assert flag >= 1, f"DAQP exit flag {flag}"
    return np.asarray(x, dtype=np.float64)


class Checked:
    """The in-process controller; every EVERY-th sample each agent's QP goes to DAQP as well."""

    def __init__(self, ctrl: Any) -> None:
        self.ctrl = ctrl
        self.checked = 0
        self.active = 0
        self.worst_dz = 0.0
        self.worst_subopt = 0.0

    def reset(self, *a: Any) -> None:
        self.ctrl.reset(*a)

    def step(self, k: int, omega_p: Any, omega_m: float, load_Nm: float, ref: float) -> StepResult:
        r = self.ctrl.step(k, omega_p, omega_m, load_Nm, ref)
        if k % EVERY == 0:
            for agent in self.ctrl.c.agents:
                H, f, lb, ub = agent.current_qp()
                z = agent.sequence
                zs = _daqp(H, f, lb, ub)
                fz = 0.5 * z @ H @ z + f @ z
                fs = 0.5 * zs @ H @ zs + f @ zs
                self.worst_dz = max(self.worst_dz, float(np.max(np.abs(z - zs))))
                self.worst_subopt = max(self.worst_subopt, (fz - fs) / max(1.0, abs(fs)))
                self.active += int(np.any((zs <= lb + 1e-12) | (zs >= ub - 1e-12)))
                self.checked += 1
        return r


def _run(double: bool, controller: dict[str, Any], check: bool) -> tuple[dict[str, Any], Checked | None]:
    cfg = SimConfig(scenario="set2", duration_s=DURATION_S, double=double, controller=controller)
    drive, scen, plant, ctrl, meta = build_sim(cfg)
    assert ctrl is not None
    wrapped = Checked(ctrl) if check else None
    trace = run_loop(cfg, drive, scen, plant, wrapped or ctrl, meta)
    return summarize(trace), wrapped


@pytest.fixture(scope="module")
def runs() -> tuple[dict[str, Any], dict[str, Any], Checked]:
    fixed, _ = _run(False, {}, False)
    exact, chk = _run(True, {"qp_accuracy": 1e-12}, True)
    assert chk is not None
    return fixed, exact, chk


def test_reference_solves_its_qps_exactly(runs: tuple[dict[str, Any], dict[str, Any], Checked]) -> None:
    _, _, chk = runs
    print(f"DAQP checks: {chk.checked} QPs, {chk.active} with an active bound, max |dz| {chk.worst_dz:.2e}, "
          f"worst relative suboptimality {chk.worst_subopt:.2e}")
    assert chk.checked == 2 * int(DURATION_S / 0.01 / EVERY)
    assert chk.active >= 20, "the run must put QP bounds in play"
    assert chk.worst_dz <= 1e-6, chk.worst_dz
    assert chk.worst_subopt <= 1e-10, chk.worst_subopt


@pytest.mark.parametrize("key", ["rmse_omega_m", "rmse_omega_motor_side", "max_abs_err_omega_m_final20",
                                 "torque_spread_max", "torque_min", "torque_max", "mean_iterations_used"])
def test_fixed_iterations_match_exact_within_one_percent(runs: tuple[dict[str, Any], dict[str, Any], Checked],
                                                          key: str) -> None:
    fixed, exact, _ = runs
    a, b = float(fixed[key]), float(exact[key])
    print(f"{key}: fixed {a:.6g}, exact {b:.6g} ({(a - b) / b * 100 if b else 0.0:+.3f} %)")
    assert abs(a - b) <= 0.01 * abs(b) + 1e-9, f"{key}: fixed {a:.6g} vs exact {b:.6g}"


def test_both_keep_the_limits(runs: tuple[dict[str, Any], dict[str, Any], Checked]) -> None:
    fixed, exact, _ = runs
    for s in (fixed, exact):
        assert s["violations"] == 0
        assert s["constraint_violations"] == 0
