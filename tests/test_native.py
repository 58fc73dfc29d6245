# SPDX-License-Identifier: Apache-2.0
"""The binding: declarations match the header, and the C core agrees with independent numpy/scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import lsq_linear

from tbmhil import _schema as schema
from tbmhil.control import native
from tbmhil.simulation.plant import Plant


def test_struct_declarations_match_the_build(lib: native.Lib, lib_double: native.Lib) -> None:
    for build in (lib, lib_double):
        assert set(build.sizes) == set(native._ABI_STRUCTS) == set(schema.STRUCTS)
        for name, (py, c) in build.sizes.items():
            assert py == c, name
        # member by member: every declared member is where the C compiler put it
        assert native.check_layout(build.structs, build.c_layout) == []
        assert sum(len(m) for _, m in build.c_layout.values()) > 100
    assert not lib.double and lib_double.double
    # the real type follows the build: 4-byte floats here, 8-byte doubles there
    assert lib.QPSolution.residual.size == 4 and lib_double.QPSolution.residual.size == 8


def test_constants_are_the_librarys(lib: native.Lib, monkeypatch: pytest.MonkeyPatch) -> None:
    """The schema's fixed constants and enum counts are checked against the build at load."""
    assert lib.limits["proto_values_fd"] == native.PROTO_VALUES["fd"] == 30
    assert lib.limits["rx_class_count"] == len(native.RX_CLASSES)
    assert lib.limits["fault_code_count"] == len(native.FAULT_CODES)
    assert lib.limits["setting_count"] == len(native.SETTINGS)
    assert native.check_constants(lib.limits) == []
    monkeypatch.setitem(schema.ABI_FIXED, "fault_code_count", 7)
    n_codes = lib.limits["fault_code_count"]
    assert native.check_constants(lib.limits) == [f"fault_code_count is 7 here, {n_codes} in C"]
    monkeypatch.setitem(schema.ABI_FIXED, "proto_status_pages", 4)
    pages = schema.PROTO_STATUS_PAGES
    assert f"proto_status_pages is 4 here, {pages} in C" in native.check_constants(lib.limits)


def test_default_params_are_table1() -> None:
    p = native.default_params(3)
    assert p.plant.n == 3
    assert p.plant.J_m == 56.93 and p.plant.b_m == 0.921 and p.plant.r_m == 1.0
    assert np.all(p.plant.q == 165.3) and np.all(p.plant.k_t == 1e5) and np.all(p.T_max_Nm == 1500.0)


def test_model_modes_match_the_design(drive4: native.DriveParams) -> None:
    # tau ~ 9 s speed mode, ~0.21 Hz motor-against-motor modes (zeta ~ 0.04), ~65 Hz mesh mode (zeta ~ 0.2)
    ev = np.linalg.eigvals(native.build_model(drive4).Ac)
    ev = ev[np.abs(ev) > 1e-9]
    real = ev[np.abs(ev.imag) < 1e-9].real
    assert -1.0 / real.max() == pytest.approx(9.3, abs=0.1)
    osc = ev[ev.imag > 1e-9]
    f_hz = np.abs(osc) / (2 * math.pi)
    zeta = -osc.real / np.abs(osc)
    slow = f_hz < 1.0
    assert np.all(np.abs(f_hz[slow] - 0.21) < 0.01) and np.all(np.abs(zeta[slow] - 0.04) < 0.005)
    assert f_hz[~slow].max() == pytest.approx(66.7, abs=1.5) and zeta[~slow].max() == pytest.approx(0.21, abs=0.02)


def test_zoh_matches_scipy(drive4: native.DriveParams) -> None:
    m = native.build_model(drive4, 0.01)
    nx, n = m.A.shape[0], m.n
    aug = np.zeros((nx + n + 1, nx + n + 1))
    aug[:nx, :nx], aug[:nx, nx:nx + n], aug[:nx, nx + n:] = m.Ac, m.Bc, m.Ec
    ex = scipy.linalg.expm(aug * 0.01)
    assert np.max(np.abs(ex[:nx, :nx] - m.A)) < 1e-9
    assert np.max(np.abs(ex[:nx, nx:nx + n] - m.B)) < 1e-12 * np.max(np.abs(m.B)) * 1e3
    assert np.max(np.abs(ex[:nx, nx + n:] - m.E)) < 1e-12 * np.max(np.abs(m.E)) * 1e3


def test_python_linear_plant_equals_c_model(drive4: native.DriveParams) -> None:
    # Two independent implementations of (15)-(17): the Python plant (RK4 on the ODE, no drive
    # lag) and the C model's exact discretisation must give the same trajectory.
    m = native.build_model(drive4, 0.01)
    plant = Plant(drive4.plant, 0.01, drive_tau_s=0.0, substeps=40)
    plant.reset_equilibrium(4.0, 90e3)
    n = 4
    x = np.concatenate([plant.theta_p, [plant.theta_m], plant.omega_p, [plant.omega_m]])
    rng = np.random.default_rng(3)
    for _ in range(200):
        u = rng.uniform(600.0, 1000.0, n)
        plant.step(u, 90e3)
        x = m.A @ x + m.B @ u + m.E[:, 0] * 90e3
    assert np.max(np.abs(plant.omega_p - x[n + 1:2 * n + 1])) < 1e-6
    assert abs(plant.omega_m - x[-1]) < 1e-6


def test_solve_box_qp_matches_bvls() -> None:
    rng = np.random.default_rng(7)
    for n in (1, 6, 30):
        M = rng.normal(size=(n, n))
        H = M @ M.T + 0.5 * np.eye(n)
        f = rng.normal(size=n) * 4
        lb, ub = -np.ones(n), np.ones(n)
        R = np.linalg.cholesky(H).T
        exact = lsq_linear(R, -np.linalg.solve(R.T, f), bounds=(lb, ub), method="bvls", tol=1e-14).x
        r = native.solve_box_qp(H, f, lb, ub, 5000)
        assert np.max(np.abs(r.z - exact)) < 1e-3
        assert r.residual < 1e-4
        far = native.solve_box_qp(H, f, lb, ub, 0, x0=-exact)
        assert far.residual > 10 * r.residual or n == 1


def test_iteration_bound() -> None:
    # ceil(ln eps / ln(1 - sqrt(mu/L)))
    assert native.qp_iteration_bound(28.0, 1.0, 1e-4) == math.ceil(math.log(1e-4) / math.log(1 - math.sqrt(1 / 28)))
    assert native.qp_iteration_bound(1.0, 2.0, 1e-4) == -1


def test_expm_matches_scipy() -> None:
    rng = np.random.default_rng(11)
    a = rng.normal(size=(6, 6)) * 3
    assert np.allclose(native.expm(a), scipy.linalg.expm(a), rtol=1e-10, atol=1e-12)


def test_errors_are_raised_with_messages(drive4: native.DriveParams) -> None:
    with pytest.raises(native.TbmError, match="sample time"):
        native.build_model(drive4, 0.5)
    with pytest.raises(native.TbmError, match="positive definite"):
        native.solve_box_qp(-np.eye(3), np.zeros(3), -np.ones(3), np.ones(3), 10)
    with pytest.raises(ValueError, match="unknown coordination"):
        native.Coordinator(drive4, coordination="round-robin")


def test_agent_sample_order(drive4: native.DriveParams) -> None:
    s = native.default_settings(4, 2, "sequential")
    a = native.Agent(drive4, s, 0)
    meas = (np.full(4, 20.0), 4.0, 90e3, 4.0)
    a.begin(*meas)
    with pytest.raises(native.TbmError, match="out of order"):
        a.begin(*meas)  # a sample must end before the next begins
    u0 = a.first_torques()
    assert np.all(np.abs(u0 - 771.09) < 1.0)  # bumpless: the equilibrium torque
    a.skip(np.full(4, 771.09))  # a dropped sample still advances the model
    a.begin(*meas)
    a.iterate(np.concatenate([a.sequence, a.sequence]))
    a.commit(np.full(4, 771.09))
    with pytest.raises(native.TbmError, match="out of order"):
        a.commit(np.full(4, 771.09))


def test_qp_reports_a_non_finite_gradient() -> None:
    H = np.eye(3) * 2.0
    for bad in (np.inf, -np.inf, np.nan):
        r = native.solve_box_qp(H, np.array([0.0, bad, 0.0]), -np.ones(3), np.ones(3), 20, x0=np.zeros(3))
        assert r.status == "nonfinite"
        assert np.all(r.z == 0.0)  # the clamped warm start


# ---- settings by name: the library's table (tbm_settings.h) ----------------------------------------


def test_settings_by_name_through_the_library(lib: native.Lib) -> None:
    s = native.default_settings(4, 2, "sequential", lib, r_du=2.5, horizon=200, block_len=[1, 4, 16],
                                terminal_cost=True)
    assert (s.r_du, s.horizon, s.terminal_cost) == (2.5, 200, 1)
    assert list(s.block_len[: s.n_blocks]) == [1, 4, 16]
    # the rig's old name of the blocks is an alias of the schema's
    s2 = native.default_settings(4, 2, "sequential", lib, blocks=[2, 3])
    assert list(s2.block_len[: s2.n_blocks]) == [2, 3]
    # the library folds case and '-' (as the daemon's --set does)
    native.set_setting(s, "R-DU", 7.0, lib)
    assert s.r_du == 7.0
    with pytest.raises(ValueError, match="unknown controller setting 'no_such'"):
        native.default_settings(4, 2, "sequential", lib, no_such=1)


@pytest.mark.parametrize("key,value,message", [
    ("r_du", -1.0, r"cost weight .* r_du = -1.0 \(range >= 0\)"),
    ("horizon", 0, r"horizon = 0 \(range 1\.\.1000\)"),
    ("horizon", 1.5, r"horizon = 1.5"),
    ("qp_accuracy", 1.0, r"range 0 < value < 1"),
    ("Ts_s", 0.5, r"sample time"),
    ("block_len", [1, 0], r"entries 1\.\.1000"),
    ("terminal_cost", 2, r"terminal_cost = 2 \(range 0\.\.1\)"),
])
def test_refused_settings_name_their_range(lib: native.Lib, key: str, value: object, message: str) -> None:
    s = native.default_settings(4, 2, "sequential", lib)
    before = bytes(s)
    with pytest.raises(native.TbmError, match=message):
        native.set_setting(s, key, value, lib)
    assert bytes(s) == before    # refused: nothing changed


def test_setting_defaults_are_the_schemas(lib: native.Lib) -> None:
    """tbm_agent_settings_default sets what the schema says (the table generated from it)."""
    s = native.default_settings(4, 2, "sequential", lib)
    for meta in schema.SETTINGS:
        if meta.type == "list":
            assert tuple(getattr(s, meta.name)[: s.n_blocks]) == meta.default, meta.name
        else:
            assert getattr(s, meta.name) == meta.default, meta.name


def test_a_bus_node_takes_at_most_the_seq_frames_iterations(drive4: native.DriveParams) -> None:
    p_max = schema.PROTO_MAX_ITERATIONS
    native.Coordinator(drive4, max_iterations=p_max)
    s = native.default_settings(4, 2, "sequential", max_iterations=p_max + 1)   # an agent takes it
    assert s.max_iterations == p_max + 1
    with pytest.raises(native.TbmError, match="tbm_coord_init"):
        native.Coordinator(drive4, max_iterations=p_max + 1)                   # a bus node does not


def test_run_time_limits_through_the_binding(drive4: native.DriveParams) -> None:
    """A drive's limit set to 0 (tbm_agent_set_limits on every agent): its setpoint is 0 from the
    next step on, the others within their limits; a limit above T_max is refused (the others
    taking over in a closed loop: tests/test_faults.py)."""
    c = native.Coordinator(drive4, agents=2, coordination="sequential")
    wp = 4.0 * drive4.plant.i_m
    c.step(wp, 4.0, 90e3, 4.0)
    lim = drive4.T_max_Nm.copy()
    lim[2] = 0.0
    c.set_limits(lim)
    assert all(np.array_equal(a.limits(), lim.astype(np.float32 if not a.lib.double else np.float64)) for a in c.agents)
    for _ in range(20):
        u1, _ = c.step(wp, 4.0, 90e3, 4.0)
        assert u1[2] == 0.0
    assert np.all(u1 <= drive4.T_max_Nm) and np.all(u1 >= 0.0)
    bad = drive4.T_max_Nm.copy()
    bad[0] += 1.0
    with pytest.raises(native.TbmError, match="limits"):
        c.set_limits(bad)
