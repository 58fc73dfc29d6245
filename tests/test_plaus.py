# SPDX-License-Identifier: Apache-2.0
"""Plausibility of the measurements (issue 9, section 4): a one-sample glitch of any measured
signal changes the closed loop's RMSE by less than 1 %, through the binding, on set2 and set3.

The glitches go in where the controller reads the measurements (meas-glitch faults,
faults.glitch: the same Fault as `--fault meas-glitch:SIGNAL:VALUE@T`); the plant is untouched.
Two controllers: the in-process one (tbm_coord, the agents' bus nodes) that `tbm-hil sim` runs,
and one agent driven through the agent API directly (no codec between: a 1e20 N m load reaches
tbm_agent_begin as it is), where the same glitch with the checks switched off is shown to do real
damage, so the test can fail.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from numpy.typing import ArrayLike

from tbmhil.control import native
from tbmhil.simulation.faults import Fault, glitch
from tbmhil.simulation.loop import SimConfig, StepResult, build_sim, prepare, run_loop

DURATION_S = 30.0
API_DURATION_S = 20.0   # the agent API loop runs in Python: shorter
GLITCH_AT_S = 10.0
GLITCHES = [("load", 1e20), ("omega_m", 50.0), ("omega_p_2", 1e3), ("omega_m", 6.0), ("load", 3e5),
            ("omega_p_1", 25.0)]
# Every check as good as off: the limits far beyond any value.
OFF = {"plaus_omega_m_max_rad_s": 1e30, "plaus_load_max_Nm": 1e30, "plaus_rate_factor": 1e30,
       "plaus_cross_tol_rad_s": 1e30}


def rmse(t: Any) -> float:
    return float(np.sqrt(np.mean((t.omega_m - t.omega_m_ref) ** 2)))


class ApiController:
    """One centralized agent through the agent API: begin, iterate, first torques, commit."""

    def __init__(self, cfg: SimConfig, drive: native.DriveParams, lib: native.Lib) -> None:
        s = native.default_settings(cfg.motors, 1, "centralized", lib, Ts_s=cfg.Ts_s, **cfg.controller)
        self.a = native.Agent(drive, s, 0, lib)

    def reset(self, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float) -> None:
        self.a.reset(omega_p, omega_m, load_Nm, ref)

    def step(self, k: int, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float) -> StepResult:
        self.a.begin(omega_p, omega_m, load_Nm, ref)
        self.a.iterate(self.a.sequence)
        u = self.a.first_torques()
        self.a.commit(u)
        return StepResult(u)


def run_api(scenario: str, glitches: list[Fault], controller: dict[str, Any]) -> tuple[Any, Any]:
    cfg = SimConfig(scenario=scenario, duration_s=API_DURATION_S, faults=glitches, controller=controller)
    lib, drive, scen, plant = prepare(cfg)
    ctrl = ApiController(cfg, drive, lib)
    return run_loop(cfg, drive, scen, plant, ctrl, {}), ctrl


@pytest.fixture(scope="module")
def base_sim() -> dict[str, float]:
    out = {}
    for sc in ("set2", "set3"):
        cfg = SimConfig(scenario=sc, duration_s=DURATION_S)
        d, scen, plant, ctrl, meta = build_sim(cfg)
        out[sc] = rmse(run_loop(cfg, d, scen, plant, ctrl, meta))
        assert ctrl is not None
        assert all(a.plaus()["rejected_total"] == 0 for a in ctrl.c.agents)   # no false alarm
    return out


@pytest.mark.parametrize("scenario", ["set2", "set3"])
@pytest.mark.parametrize("signal,value", GLITCHES)
def test_one_sample_glitch_in_the_sim_loop(base_sim: dict[str, float], scenario: str, signal: str,
                                           value: float) -> None:
    cfg = SimConfig(scenario=scenario, duration_s=DURATION_S, faults=[glitch(signal, value, GLITCH_AT_S)])
    d, scen, plant, ctrl, meta = build_sim(cfg)
    r = rmse(run_loop(cfg, d, scen, plant, ctrl, meta))
    assert abs(r - base_sim[scenario]) < 0.01 * base_sim[scenario], (r, base_sim[scenario])


@pytest.mark.parametrize("scenario", ["set2", "set3"])
def test_glitches_through_the_agent_api(scenario: str) -> None:
    """The ω_m sensor in use (correction_motor_side = 0) so that an ω_m glitch matters too."""
    ctl = {"correction_motor_side": 0.0}
    base, _ = run_api(scenario, [], ctl)
    b = rmse(base)
    for signal, value in GLITCHES:
        t, ctrl = run_api(scenario, [glitch(signal, value, GLITCH_AT_S)], ctl)
        assert abs(rmse(t) - b) < 0.01 * b, (signal, value, rmse(t), b)
        st = ctrl.a.plaus()
        # beyond the range: always caught (a value within it only if it is off the rates)
        caught = (signal, value) in {("load", 1e20), ("omega_m", 50.0), ("omega_p_2", 1e3)}
        assert (st["rejected_total"] >= 1 or not caught) and st["fault_events"] == 0 and not st["fault"], (signal, st)
    # the same load glitch without the checks: the cutterhead stalls (what issue 9 found)
    t, _ = run_api(scenario, [glitch("load", 1e20, GLITCH_AT_S)], {**ctl, **OFF})
    assert rmse(t) > 2.0 * b
    k = int(GLITCH_AT_S / 0.01)
    assert float(np.min(t.omega_m[k:])) < 0.5 * float(t.omega_m_ref[k])


def test_a_stuck_sensor_raises_the_fault_after_k() -> None:
    """ω_m stuck at 50 rad/s from 10 s on: held every sample, the fault raised once after k = 3."""
    glitches = [glitch("omega_m", 50.0, GLITCH_AT_S + 0.01 * i) for i in range(5)]
    t, ctrl = run_api("set3", glitches, {"correction_motor_side": 0.0})
    st = ctrl.a.plaus()
    assert st["rejected"]["omega_m"] == 5 and st["fault_events"] == 1 and not st["fault"]
    cfg = SimConfig(scenario="set3", duration_s=GLITCH_AT_S + 0.04, faults=glitches[:4])
    d, scen, plant, c2, meta = build_sim(cfg)
    run_loop(cfg, d, scen, plant, c2, meta)
    assert c2 is not None
    assert all(a.plaus()["fault"] and a.plaus()["fault_signal"] == "omega_m" for a in c2.c.agents)
