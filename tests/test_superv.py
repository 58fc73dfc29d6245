# SPDX-License-Identifier: Apache-2.0
"""The machine's supervisor in the harness (tbm_superv.h through the binding) and a failed drive
taken over by the others (run-time torque limits), in the simulation loop."""

from __future__ import annotations

import numpy as np

from tbmhil.output.trace import summarize
from tbmhil.simulation.loop import SimConfig, run_sim


def test_clean_run_has_no_trips_and_no_violations() -> None:
    s = summarize(run_sim(SimConfig(scenario="set3", duration_s=5.0)))
    assert s["trips"] == [] and s["violations"] == 0 and s["ref_clamped"] == 0


def test_overload_trips_with_a_low_rated_torque() -> None:
    """T_N = 900 N m: 0.8 T_N = 720 N m is below the ~771 N m per motor that 90 kN m needs, so
    every motor trips OVERLOAD once 5 s have passed above it (latched: one trip each)."""
    s = summarize(run_sim(SimConfig(scenario="set3", duration_s=8.0, rated_torque_Nm=900.0)))
    causes = {t["cause"] for t in s["trips"]}
    assert len(s["trips"]) == 4 and sorted(t["motor"] for t in s["trips"]) == [1, 2, 3, 4]
    assert all(5.0 < t["at_s"] <= 8.0 for t in s["trips"] if "0.8" in t["cause"]) and causes
    assert s["violations"] == 0


def test_failed_drive_is_taken_over() -> None:
    """Motor 2 fails at 5 s (its limit 0 on every agent): its setpoint is 0 from then on, the
    other three carry the load within their limits in equal shares, no violation, no speed offset."""
    t = run_sim(SimConfig(scenario="set3", duration_s=20.0, load_period_s=1000.0, drive_fail=[(2, 5.0)]))
    k = 501
    assert np.all(t.torque_set[k:, 1] == 0.0)
    others = t.torque_set[:, [0, 2, 3]]
    before = float(np.mean(t.torque_set[300:500].sum(axis=1)))   # four motors, constant load
    after = float(np.mean(others[-200:].sum(axis=1)))             # the three left
    assert after > 0.9 * before > 0.0, (before, after)
    assert np.all(others <= t.torque_max_Nm[[0, 2, 3]] + 1e-3)
    s = summarize(t)
    assert s["violations"] == 0
    # the three share equally and hold the speed: the sharing mean leaves the failed motor out
    # (TBM_AGENT_SHARE_MIN_FRACTION; with it in the mean, omega_m stayed ~3 % below the reference)
    assert float(np.ptp(others[-1])) < 1.0, others[-1]
    assert abs(float(np.mean(t.omega_m[-200:] - t.omega_m_ref[-200:]))) < 0.005 * float(t.omega_m_ref[-1])
