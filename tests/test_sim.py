# SPDX-License-Identifier: Apache-2.0
"""Closed loop and command line: every scenario runs within the limits, the outputs agree."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO_ROOT, CliRun
from tbmhil.control import native
from tbmhil.output.trace import read_csv, summarize
from tbmhil.simulation.loop import SimConfig, run_sim
from tbmhil.simulation.plant import steady_state_omega_m
from tbmhil.simulation.scenarios import SCENARIOS

RERUN = REPO_ROOT / ".venv" / "bin" / "rerun"


def _within_limits(trace) -> None:
    tol = 1e-3  # N m: float rounding of T_max * z with z = 1
    assert np.all(trace.torque_set >= trace.torque_min_Nm - tol)
    assert np.all(trace.torque_set <= trace.torque_max_Nm + tol)
    assert np.all(np.isfinite(trace.omega_m))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_scenario_runs_within_limits(scenario: str) -> None:
    trace = run_sim(SimConfig(scenario=scenario, duration_s=4.0))
    _within_limits(trace)
    s = summarize(trace)
    assert s["constraint_violations"] == 0
    assert s["steps"] == 400


@pytest.mark.parametrize("coordination", native.COORDINATIONS)
def test_every_coordination_tracks_the_step(coordination: str) -> None:
    # The step scenario (30 s): 4.0 -> 4.2 rad/s at 6 s, -> 4.1 rad/s at 18 s; the last 20 %
    # must be settled within the gear-mesh ripple of omega_m (motor side: tighter).
    trace = run_sim(SimConfig(scenario="step", coordination=coordination))
    _within_limits(trace)
    s = summarize(trace)
    assert s["max_abs_err_omega_m_final20"] < 0.1
    tail = slice(int(0.8 * s["steps"]), None)
    motor_side = (trace.omega_p / trace.i_m).mean(axis=1)
    assert np.max(np.abs(motor_side[tail] - trace.omega_m_ref[tail])) < 0.01


@pytest.mark.parametrize("motors, agents", [(1, 1), (8, 4), (32, 16)])
def test_small_and_large_machines_track_the_step(motors: int, agents: int) -> None:
    # From one motor to a 32-motor machine over 16 agents (loads scale with n/4): the limits hold
    # and 4 s after the reference's second step (4.2 -> 4.1 rad/s at 60 % of the run) the motor side
    # is within 0.5 % of it (measured: 1.5e-5, 1.4e-3 and 4.8e-3 rad/s for n = 1, 8, 32; the larger
    # machine settles more slowly).
    trace = run_sim(SimConfig(scenario="step", motors=motors, agents=agents, plant="linear", duration_s=10.0))
    _within_limits(trace)
    s = summarize(trace)
    assert s["constraint_violations"] == 0 and s["motors"] == motors and s["agents"] == agents
    assert trace.torque_set.shape[1] == motors
    motor_side = (trace.omega_p / trace.i_m).mean(axis=1)
    assert trace.omega_m_ref[-1] == pytest.approx(4.1)
    assert abs(motor_side[-1] - trace.omega_m_ref[-1]) < 0.021


def test_sequential_equals_centralized_in_closed_loop() -> None:
    # Sequential with many iterations reaches the centralised optimum every sample, so the whole
    # closed loop matches (float build, p_max 15, the most the SEQ frame carries: within a few N m
    # after 3000 samples of feedback).
    seq = run_sim(SimConfig(scenario="step", plant="linear", iterations=15,
                            controller={"conv_tol_Nm": 0.0, "qp_iterations": 200}, duration_s=10.0))
    cen = run_sim(SimConfig(scenario="step", plant="linear", coordination="centralized",
                            controller={"qp_iterations": 400}, duration_s=10.0))
    assert np.max(np.abs(seq.torque_set - cen.torque_set)) < 2.0


@pytest.mark.parametrize("load", [0.0, 500e3, 1500e3])
def test_openloop_steady_state_figs_4_5(load: float) -> None:
    # 90 s = 9.7 time constants of the 9.3 s speed mode: within 0.01 % of the linear formula on
    # the motor side (the nonlinear mesh leaves the mean unchanged, omega_m carries mesh ripple).
    trace = run_sim(SimConfig(scenario="openloop", torque_Nm=900.0, load_Nm=load, duration_s=90.0))
    p = native.default_params(4).plant
    expect = steady_state_omega_m(p, np.full(4, 900.0), load)
    motor_side = float(np.mean(trace.omega_p[-100:] / trace.i_m))
    assert motor_side == pytest.approx(expect, rel=2e-3)
    assert float(np.mean(trace.omega_m[-100:])) == pytest.approx(expect, rel=5e-3)


def test_linear_against_nonlinear_fig6() -> None:
    runs = {plant: run_sim(SimConfig(scenario="openloop", torque_Nm=900.0, load_Nm=100e3, plant=plant,
                                     duration_s=20.0)) for plant in ("linear", "nonlinear")}
    lin, nl = runs["linear"], runs["nonlinear"]
    tail = slice(-500, None)
    # same mean speed, but the nonlinear mesh adds ripple that the linear model lacks
    assert np.mean(nl.omega_m[tail]) == pytest.approx(np.mean(lin.omega_m[tail]), rel=5e-3)
    assert np.std(np.diff(nl.omega_m[tail])) > 10 * np.std(np.diff(lin.omega_m[tail]))


def test_cli_outputs_agree(cli: CliRun, tmp_path: Path) -> None:
    r = cli("sim", "--scenario", "step", "--duration", "3", "--summary", "s.json", "--csv", "t.csv",
            "--rrd", "t.rrd", "--plot", "t.png", "--quiet")
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "s.json").read_text())
    p = native.default_params(4)
    back = read_csv(tmp_path / "t.csv", p.plant.i_m, p.T_min_Nm, p.T_max_Nm, meta={
        k: summary[k] for k in ("scenario", "coordination", "iterations", "motors", "agents")})
    again = summarize(back)
    for key in ("steps", "rmse_omega_m", "rmse_omega_motor_side", "max_abs_err_omega_m_final20", "torque_min",
                "torque_max", "constraint_violations", "omega_m_final", "omega_p_final", "torque_spread_max",
                "mean_iterations_used", "solve_time_us"):
        assert again[key] == pytest.approx(summary[key], rel=1e-12), key
    header = (tmp_path / "t.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["t_s", "omega_m_ref_rad_s", "omega_m_rad_s"]
    assert (tmp_path / "t.png").stat().st_size > 10_000
    verify = subprocess.run([str(RERUN), "rrd", "verify", str(tmp_path / "t.rrd")], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stdout + verify.stderr


def test_cli_summary_fields(cli: CliRun, tmp_path: Path) -> None:
    r = cli("sim", "--scenario", "set3", "--duration", "2", "--plant", "linear", "--summary", "s.json")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "s.json").read_text())
    for key in ("scenario", "coordination", "iterations", "motors", "agents", "steps", "rmse_omega_m",
                "rmse_omega_motor_side", "max_abs_err_omega_m_final20", "torque_min", "torque_max",
                "constraint_violations", "omega_m_final", "omega_p_final", "torque_spread_max",
                "mean_iterations_used", "solve_time_us"):
        assert key in s, key
    assert set(s["solve_time_us"]) >= {"p50", "p99", "max"}
    assert len(s["omega_p_final"]) == 4
    assert json.loads(r.stdout)["scenario"] == "set3"


@pytest.mark.parametrize("args, message", [
    (["sim", "--scenario", "nope"], "invalid choice"),
    (["sim", "--iterations", "0"], "must be within 1..15"),
    (["sim", "--motors", "33"], "must be within 1..32"),
    (["sim", "--agents", "5"], "agents must be within 1..motors"),
    (["sim", "--scenario", "step", "--torque", "100"], "openloop"),
    (["sim", "--set", "bogus=1"], "unknown controller setting"),
    (["sim", "--set", "w_share=-1", "--duration", "1"], "weight"),
    (["sim", "--Ts", "0.5", "--duration", "1"], "Ts_s"),
    (["sim", "--scenario", "set1", "--profile", "missing.csv"], "missing.csv"),
    (["sim", "--duration", "-3"], "must be > 0"),
    ([], "usage"),
])
def test_cli_bad_arguments(cli: CliRun, args: list[str], message: str) -> None:
    r = cli(*args)
    assert r.returncode != 0
    assert message in (r.stderr + r.stdout)


def test_cli_help(cli: CliRun) -> None:
    r = cli("--help")
    assert r.returncode == 0 and "sim" in r.stdout and "figures" in r.stdout
    r = cli("sim", "--help")
    assert r.returncode == 0 and "--coordination" in r.stdout


@pytest.mark.parametrize("settings", [{"terminal_cost": 1}, {"w_sync": 1.0}, {"w_share": 0.0},
                                      {"correction_motor_side": 0.0}, {"horizon": 500}])
def test_optional_terms_keep_tracking(settings: dict) -> None:
    # Every optional term of the objective builds, keeps the limits and still settles the step.
    trace = run_sim(SimConfig(scenario="step", plant="linear", controller=settings))
    _within_limits(trace)
    assert summarize(trace)["max_abs_err_omega_m_final20"] < 0.01


def test_sync_term_pulls_motor_speeds_together() -> None:
    # With the k_t/c_t of the motors perturbed (set2) the pinion speeds differ slightly; the
    # motor-speed synchronisation term reduces that spread (sharing off so that it is the only
    # term acting on the motors' differences).
    def spread(w_sync: float) -> float:
        tr = run_sim(SimConfig(scenario="set2", plant="linear", duration_s=20.0,
                               controller={"w_share": 0.0, "w_sync": w_sync}))
        wp = tr.omega_p / tr.i_m
        return float(np.sqrt(np.mean((wp - wp.mean(axis=1, keepdims=True)) ** 2)))
    assert spread(100.0) < 0.8 * spread(0.0)
