/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Unit tests of the limits the controller keeps whatever it is fed: the QP's box and its handling
 * of infinite data (tbm_qp.h), and the agent's torque bounds and clamps (tbm_agent.h).
 *
 * Each test pins one property down exactly (no tolerance where the library promises an exact
 * bound). They were written for the mutants of tools/mutants.toml that the closed-loop tests let
 * survive: a closed loop mostly stays inside the box, and where a clamp and the QP's box both
 * guard a limit, removing either one alone changes nothing there.
 */
#include <math.h>
#include <string.h>

#include "unity.h"
#include "linear_plant.h"
#include "tbm_test_data.h"
#include "tbm/tbm.h"

#define N_MOT 4

static tbm_params_t params;
static tbm_agent_build_t build;
static tbm_agent_t agent;
static tbm_agent_cache_mem_t cache;
static tbm_qp_cache_t qp;
static tbm_qp_setup_work_t qp_setup;
static tbm_qp_work_t qp_work;
static tbm_qp_solution_t qp_sol;
static tbm_agent_t pair[2];
static tbm_agent_cache_mem_t pair_cache[2];
static tbm_coord_t engine;
static tbm_model_t plant;
static tbm_model_work_t plant_work;

void setUp(void)
{
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_params_default(&params, N_MOT));
}
void tearDown(void) {}

/* Agent `id` of the default 2-agent sequential controller over `params`. */
static void make_agent(int id)
{
    tbm_agent_settings_t s;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, N_MOT, 2, TBM_MODE_SEQUENTIAL));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agent, &cache, id, &params, &s, &build));
}

/* Measurements of the machine at speed w against load (all pinions at w i_m), reference ref. */
static void meas(double w, double load, double ref, tbm_meas_t *m)
{
    double x[TBM_MAX_NX];
    (void)lp_equilibrium(&params, w, 0.0, x);
    lp_measure(N_MOT, x, load, ref, m);
}

/* ---- QP ------------------------------------------------------------------------------------- */

static void setup_box_qp(void)
{
    const double H[4] = {2.0, 0.5, 0.5, 1.0};
    const double lb[2] = {-1.0, -1.0};
    const double ub[2] = {1.0, 1.0};
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_setup(&qp, 2, H, lb, ub, 1e-4, &qp_setup));
}

/* An infinite linear term would drive the iterates to a bound and look like a solution (the
 * projection keeps them finite): it must be reported as non-finite, with the clamped warm start. */
static void test_qp_infinite_linear_term_is_reported(void)
{
    const tbm_real_t z0[2] = {(tbm_real_t)0.25, (tbm_real_t)7.0};
    tbm_real_t f[2];
    int sign;
    setup_box_qp();
    for (sign = -1; sign <= 1; sign += 2) {
        f[0] = (tbm_real_t)1.0;
        f[1] = (tbm_real_t)sign * (tbm_real_t)INFINITY;
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_solve(&qp, f, z0, 20, &qp_work, &qp_sol));
        TEST_ASSERT_EQUAL_INT(TBM_QP_NONFINITE, qp_sol.status);
        TEST_ASSERT_TRUE(qp_sol.z[0] == (tbm_real_t)0.25 && qp_sol.z[1] == (tbm_real_t)1.0);
    }
}

static void test_qp_infinite_bound_is_rejected(void)
{
    const double H[4] = {2.0, 0.5, 0.5, 1.0};
    const double fin[2] = {-1.0, 1.0};
    const double inf_ub[2] = {1.0, INFINITY};
    const double inf_lb[2] = {-INFINITY, -1.0};
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NUMERIC, tbm_qp_setup(&qp, 2, H, fin, inf_ub, 1e-4, &qp_setup));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NUMERIC, tbm_qp_setup(&qp, 2, H, inf_lb, fin, 1e-4, &qp_setup));
}

/* ---- agent: the QP's box -------------------------------------------------------------------- */

/* Every decision variable gets the box [T_min / T_max, 1] of its own motor, and the solution
 * stays in it when the optimum lies below (speed far above the reference, no load). */
static void test_agent_qp_box_is_each_motors_own(void)
{
    static const double tmin[N_MOT] = {0.0, 200.0, 50.0, 0.0};
    static const double tmax[N_MOT] = {1500.0, 1400.0, 1200.0, 1000.0};
    tbm_real_t lb[TBM_MAX_NZ], ub[TBM_MAX_NZ], U[TBM_MAX_NU], T[TBM_MAX_MOTORS];
    tbm_agent_info_t info;
    tbm_meas_t m;
    int id, i, r;
    for (i = 0; i < N_MOT; ++i) {
        params.motor[i].T_min_Nm = tmin[i];
        params.motor[i].T_max_Nm = tmax[i];
    }
    for (id = 0; id < 2; ++id) {
        make_agent(id);
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_info(&agent, &info));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_last_qp(&agent, NULL, NULL, lb, ub));
        for (r = 0; r < info.n_z; ++r) {
            const int mot = info.own_motor[r % info.n_own]; /* block-major, own motors ascending */
            TEST_ASSERT_TRUE(lb[r] == (tbm_real_t)(tmin[mot] / tmax[mot]));
            TEST_ASSERT_TRUE(ub[r] == (tbm_real_t)1.0);
        }
        meas(6.0, 0.0, 1.0, &m);
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_begin(&agent, &m));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_rest_sequences(&agent, U));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_iterate(&agent, U, U + info.offset));
        for (r = 0; r < info.n_z; ++r) {
            TEST_ASSERT_TRUE(agent.sol.z[r] >= lb[r] && agent.sol.z[r] <= ub[r]);
        }
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_first_torques(&agent, T));
        for (i = 0; i < info.n_own; ++i) {
            const int mot = info.own_motor[i];
            TEST_ASSERT_TRUE(T[i] >= (tbm_real_t)tmin[mot] && T[i] <= (tbm_real_t)tmax[mot]);
        }
    }
}

/* ---- agent: torques out of the scaled sequence ---------------------------------------------- */

/* A T_min whose scaled value (T_min / T_max in tbm_real_t) times T_max rounds to just below T_min
 * in this precision: there, only the clamp keeps the setpoint at T_min. */
static double t_min_that_rounds_down(double tmax)
{
    int t;
    for (t = 1; t < (int)tmax; ++t) {
        const tbm_real_t z = (tbm_real_t)((double)t / tmax);
        if (z * (tbm_real_t)tmax < (tbm_real_t)t) {
            return (double)t;
        }
    }
    TEST_FAIL_MESSAGE("no T_min rounds down in this precision");
    return 0.0;
}

static void test_first_torques_never_below_t_min_after_rounding(void)
{
    const double tmax = 1500.0;
    const double tmin = t_min_that_rounds_down(tmax);
    tbm_real_t T[TBM_MAX_MOTORS], U[TBM_MAX_NU];
    tbm_agent_info_t info;
    tbm_meas_t m;
    int i;
    for (i = 0; i < N_MOT; ++i) {
        params.motor[i].T_min_Nm = tmin;
        params.motor[i].T_max_Nm = tmax;
    }
    make_agent(0);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_info(&agent, &info));
    /* at rest without load the bumpless start sits at T_min: z = T_min / T_max exactly as the box */
    meas(0.0, 0.0, 0.0, &m);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_reset(&agent, &m));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_first_torques(&agent, T));
    for (i = 0; i < info.n_own; ++i) {
        TEST_ASSERT_TRUE(T[i] == (tbm_real_t)tmin);
    }
    /* and after a solve that ends at the lower bound */
    meas(6.0, 0.0, 1.0, &m);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_begin(&agent, &m));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_rest_sequences(&agent, U));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_iterate(&agent, U, U + info.offset));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_first_torques(&agent, T));
    for (i = 0; i < info.n_own; ++i) {
        TEST_ASSERT_TRUE(T[i] >= (tbm_real_t)tmin && T[i] <= (tbm_real_t)tmax);
    }
}

/* The other agents' sequences come from the bus: whatever they hold, every motor's applied torque
 * stays within its limits, and the own motors get the agent's own first torques. */
static void test_applied_torques_clamp_the_others_and_keep_the_own(void)
{
    tbm_real_t U[TBM_MAX_NU], T[TBM_MAX_MOTORS], own[TBM_MAX_MOTORS];
    tbm_agent_info_t info;
    tbm_meas_t m;
    int i;
    params.motor[3].T_min_Nm = 100.0;
    params.motor[2].T_max_Nm = 1200.0;
    make_agent(0);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_info(&agent, &info));
    meas(4.0, 90e3, 4.0, &m);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_reset(&agent, &m));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_first_torques(&agent, own));
    for (i = 0; i < info.n_u; ++i) {
        U[i] = (tbm_real_t)0.123; /* the own slice too: it must not be used */
    }
    /* agent 1 owns motors 2 and 3; the first block of its slice holds their first torques */
    U[info.agent_offset[1] + 0] = (tbm_real_t)1.7;
    U[info.agent_offset[1] + 1] = (tbm_real_t)-0.4;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_applied_torques(&agent, U, T));
    TEST_ASSERT_TRUE(T[2] == (tbm_real_t)1200.0);
    TEST_ASSERT_TRUE(T[3] == (tbm_real_t)100.0);
    for (i = 0; i < info.n_own; ++i) {
        TEST_ASSERT_TRUE(T[info.own_motor[i]] == own[i]);
    }
    /* in range, the others' torques are their scaled values times T_max */
    U[info.agent_offset[1] + 0] = (tbm_real_t)0.5;
    U[info.agent_offset[1] + 1] = (tbm_real_t)0.5;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_applied_torques(&agent, U, T));
    TEST_ASSERT_TRUE(T[2] == (tbm_real_t)0.5 * (tbm_real_t)1200.0);
    TEST_ASSERT_TRUE(T[3] == (tbm_real_t)0.5 * (tbm_real_t)1500.0);
}

/* The bumpless start holds the measured speed against the measured load with equal torques,
 * within every motor's limits: at most the smallest T_max, at least the largest T_min. */
static void test_reset_torque_within_every_motors_limits(void)
{
    tbm_real_t T[TBM_MAX_MOTORS];
    tbm_agent_info_t info;
    tbm_meas_t m;
    int i;
    params.motor[1].T_min_Nm = 200.0;
    params.motor[2].T_max_Nm = 1200.0;
    make_agent(1);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_info(&agent, &info));
    meas(4.0, 1e7, 4.0, &m); /* 100 times the load the drives can hold */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_reset(&agent, &m));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_last_torques(&agent, T));
    for (i = 0; i < N_MOT; ++i) {
        TEST_ASSERT_TRUE(T[i] == (tbm_real_t)1200.0);
    }
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_first_torques(&agent, T));
    for (i = 0; i < info.n_own; ++i) {
        TEST_ASSERT_TRUE(T[i] <= (tbm_real_t)params.motor[info.own_motor[i]].T_max_Nm);
    }
    meas(0.0, 0.0, 0.0, &m); /* at rest: no torque needed */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_reset(&agent, &m));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_last_torques(&agent, T));
    for (i = 0; i < N_MOT; ++i) {
        TEST_ASSERT_TRUE(T[i] == (tbm_real_t)200.0);
    }
}

/* ---- agent: NaN, commit and skip ------------------------------------------------------------ */

/* A NaN torque from the bus (another agent's sequence) maps to the lower limit, never through. */
static void test_applied_torques_map_nan_to_the_lower_limit(void)
{
    tbm_real_t U[TBM_MAX_NU], T[TBM_MAX_MOTORS];
    tbm_agent_info_t info;
    tbm_meas_t m;
    int i;
    params.motor[2].T_min_Nm = 40.0;
    make_agent(0);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_info(&agent, &info));
    meas(4.0, 90e3, 4.0, &m);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_reset(&agent, &m));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_rest_sequences(&agent, U));
    for (i = info.agent_offset[1]; i < info.agent_offset[2]; ++i) {
        U[i] = (tbm_real_t)NAN;
    }
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_applied_torques(&agent, U, T));
    TEST_ASSERT_TRUE(T[2] == (tbm_real_t)40.0);
    TEST_ASSERT_TRUE(T[3] == (tbm_real_t)0.0);
}

/* commit rejects a torque outside [T_min, T_max] (and a NaN) and leaves the sample open; skip
 * clamps it and ends the sample. */
static void test_commit_rejects_and_skip_clamps_out_of_limits(void)
{
    tbm_real_t T[TBM_MAX_MOTORS], last[TBM_MAX_MOTORS];
    tbm_meas_t m;
    int i, bad;
    params.motor[1].T_min_Nm = 100.0;
    make_agent(0);
    meas(4.0, 90e3, 4.0, &m);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_begin(&agent, &m));
    for (bad = 0; bad < 3; ++bad) {
        for (i = 0; i < N_MOT; ++i) {
            T[i] = (tbm_real_t)700.0;
        }
        T[1] = bad == 0 ? (tbm_real_t)1500.5 : (bad == 1 ? (tbm_real_t)99.5 : (tbm_real_t)-1.0);
        TEST_ASSERT_EQUAL_INT(TBM_ERR_LIMITS, tbm_agent_commit(&agent, T));
        TEST_ASSERT_EQUAL_INT(TBM_AGENT_IN_SAMPLE, tbm_agent_state(&agent));
    }
    T[1] = (tbm_real_t)NAN;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NUMERIC, tbm_agent_commit(&agent, T));
    /* the limits themselves are accepted */
    T[1] = (tbm_real_t)1500.0;
    T[2] = (tbm_real_t)0.0;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_commit(&agent, T));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_begin(&agent, &m));
    T[1] = (tbm_real_t)NAN;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NUMERIC, tbm_agent_skip(&agent, T));
    T[1] = (tbm_real_t)1e6;
    T[2] = (tbm_real_t)-5.0;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_skip(&agent, T));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_last_torques(&agent, last));
    TEST_ASSERT_TRUE(last[1] == (tbm_real_t)1500.0);
    TEST_ASSERT_TRUE(last[2] == (tbm_real_t)0.0);
    TEST_ASSERT_TRUE(last[0] == (tbm_real_t)700.0);
}

/* ---- agent: run-time torque limits ---------------------------------------------------------- */

static void test_set_limits_validates_and_narrows_the_box(void)
{
    tbm_real_t lim[TBM_MAX_MOTORS], got[TBM_MAX_MOTORS], lb[TBM_MAX_NZ], ub[TBM_MAX_NZ];
    tbm_agent_info_t info;
    int i, r;
    params.motor[0].T_min_Nm = 100.0;
    make_agent(0);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_info(&agent, &info));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_limits(&agent, got));
    for (i = 0; i < N_MOT; ++i) {
        TEST_ASSERT_TRUE(got[i] == info.T_max_Nm[i]);
        lim[i] = info.T_max_Nm[i];
    }
    lim[1] = info.T_max_Nm[1] + (tbm_real_t)1.0;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_LIMITS, tbm_agent_set_limits(&agent, lim));
    lim[1] = (tbm_real_t)-1.0;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_LIMITS, tbm_agent_set_limits(&agent, lim));
    lim[1] = (tbm_real_t)NAN;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NUMERIC, tbm_agent_set_limits(&agent, lim));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_limits(&agent, got));
    TEST_ASSERT_TRUE(got[1] == info.T_max_Nm[1]); /* nothing changed on an error */
    lim[0] = (tbm_real_t)0.0;    /* below T_min: the box is the point 0 */
    lim[1] = (tbm_real_t)750.0;  /* half */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_set_limits(&agent, lim));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_last_qp(&agent, NULL, NULL, lb, ub));
    for (r = 0; r < info.n_z; ++r) {
        const int mot = info.own_motor[r % info.n_own];
        if (mot == 0) {
            TEST_ASSERT_TRUE(lb[r] == (tbm_real_t)0.0 && ub[r] == (tbm_real_t)0.0);
        } else {
            TEST_ASSERT_TRUE(lb[r] == (tbm_real_t)0.0 && ub[r] == (tbm_real_t)750.0 / info.T_max_Nm[1]);
        }
    }
    /* the solver works in that box: the sequence the others receive holds it, even where the
     * optimum lies beyond (far below the reference, a load the drives cannot hold) */
    {
        tbm_real_t U[TBM_MAX_NU];
        tbm_meas_t m;
        meas(1.0, 2e5, 6.0, &m);
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_begin(&agent, &m));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_rest_sequences(&agent, U));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_iterate(&agent, U, U + info.offset));
        for (r = 0; r < info.n_z; ++r) {
            TEST_ASSERT_TRUE_MESSAGE(U[info.offset + r] >= lb[r] && U[info.offset + r] <= ub[r],
                                     td_msg("r=%d z=%g", r, (double)U[info.offset + r]));
        }
    }
}

static void test_qp_solve_box_refuses_a_wider_box(void)
{
    const tbm_real_t f[2] = {(tbm_real_t)-10.0, (tbm_real_t)10.0};
    tbm_real_t lb[2] = {(tbm_real_t)-1.0, (tbm_real_t)-0.5};
    tbm_real_t ub[2] = {(tbm_real_t)1.0, (tbm_real_t)0.5};
    setup_box_qp();
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_solve_box(&qp, lb, ub, f, NULL, 50, 0, &qp_work, &qp_sol));
    TEST_ASSERT_TRUE(qp_sol.z[1] >= (tbm_real_t)-0.5 && qp_sol.z[1] <= (tbm_real_t)0.5);
    TEST_ASSERT_TRUE(qp_sol.z[1] == (tbm_real_t)-0.5); /* the optimum presses on the narrowed bound */
    ub[0] = (tbm_real_t)1.25;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_LIMITS, tbm_qp_solve_box(&qp, lb, ub, f, NULL, 50, 0, &qp_work, &qp_sol));
    ub[0] = (tbm_real_t)-1.5;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_LIMITS, tbm_qp_solve_box(&qp, lb, ub, f, NULL, 50, 0, &qp_work, &qp_sol));
    ub[0] = (tbm_real_t)NAN;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NUMERIC, tbm_qp_solve_box(&qp, lb, ub, f, NULL, 50, 0, &qp_work, &qp_sol));
    /* a shifted box of the same width is fine */
    lb[0] = (tbm_real_t)0.5;
    ub[0] = (tbm_real_t)2.5;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_solve_box(&qp, lb, ub, f, NULL, 50, 1, &qp_work, &qp_sol));
    TEST_ASSERT_TRUE(qp_sol.z[0] >= (tbm_real_t)0.5);
}

/* A drive fails (its limit set to 0 on every agent): its torque goes to 0 at once, the other
 * motors' sum rises to carry the load within their limits, and the speed returns to the
 * reference. Closed loop: the two-agent sequential controller (tbm_coord) on the linear plant. */
static void test_failed_drive_is_taken_over_by_the_others(void)
{
    tbm_agent_settings_t s;
    tbm_agent_t *ptr[2] = {&pair[0], &pair[1]};
    tbm_real_t T[TBM_MAX_MOTORS], lim[TBM_MAX_MOTORS];
    tbm_meas_t m;
    double x[TBM_MAX_NX];
    const double load = 60e3, w0 = 4.0;
    double sum_before = 0.0, sum_after = 0.0;
    int i, k;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, N_MOT, 2, TBM_MODE_SEQUENTIAL));
    for (i = 0; i < 2; ++i) {
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&pair[i], &pair_cache[i], i, &params, &s, &build));
    }
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_init(&engine, ptr, 2, TBM_BUS_CLASSIC));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_model_build(&plant, &params, s.Ts_s, &plant_work));
    (void)lp_equilibrium(&params, w0, load, x);
    for (k = 0; k < 1500; ++k) {
        if (k == 100) {
            for (i = 0; i < N_MOT; ++i) {
                lim[i] = (tbm_real_t)params.motor[i].T_max_Nm;
            }
            lim[1] = (tbm_real_t)0.0;
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_set_limits(&pair[0], lim));
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_set_limits(&pair[1], lim));
        }
        lp_measure(N_MOT, x, load, w0, &m);
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_step(&engine, &m, T, NULL));
        if (k == 99) {
            for (i = 0; i < N_MOT; ++i) {
                sum_before += (double)T[i];
            }
        }
        if (k >= 100) {
            TEST_ASSERT_TRUE_MESSAGE(T[1] == (tbm_real_t)0.0, td_msg("k=%d T1=%g", k, (double)T[1]));
        }
        for (i = 0; i < N_MOT; ++i) {
            TEST_ASSERT_TRUE(T[i] >= (tbm_real_t)0.0 && T[i] <= (tbm_real_t)params.motor[i].T_max_Nm);
        }
        lp_step(&plant, x, T, load);
    }
    for (i = 0; i < N_MOT; ++i) {
        sum_after += i == 1 ? 0.0 : (double)T[i];
    }
    /* the three left carry what the four carried, in equal shares: the sharing mean leaves the
     * failed motor out (TBM_AGENT_SHARE_MIN_FRACTION), so no speed offset remains (with the failed
     * motor in the mean: the sum 3 % low, omega_m 3.1 % below the reference) */
    TEST_ASSERT_TRUE_MESSAGE(fabs(sum_after - sum_before) < 1e-3 * sum_before,
                             td_msg("sum before %g after %g, w %g", sum_before, sum_after, x[TBM_X_OMEGA_M(N_MOT)]));
    TEST_ASSERT_TRUE(fabs((double)T[0] - (double)T[2]) < 1.0 && fabs((double)T[0] - (double)T[3]) < 1.0);
    TEST_ASSERT_TRUE_MESSAGE(fabs(x[TBM_X_OMEGA_M(N_MOT)] - w0) < 1e-3 * w0,
                             td_msg("omega_m %g", x[TBM_X_OMEGA_M(N_MOT)]));
}

/* f of agent 0 after one iteration with run-time limits `lim` minus f with the full limits, same
 * measurements, warm start and others' sequences; z0: the warm start; U: the others' sequences. */
static void share_f_difference(const tbm_real_t *lim, tbm_real_t *df, tbm_real_t *z0, tbm_real_t *U)
{
    tbm_agent_info_t info;
    tbm_real_t f_full[TBM_MAX_NZ], f_lim[TBM_MAX_NZ], out[TBM_MAX_NZ];
    tbm_meas_t m;
    int r, k;
    meas(4.0, 9e4, 4.1, &m);
    for (k = 0; k < 2; ++k) {
        make_agent(0);
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_info(&agent, &info));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_begin(&agent, &m));
        if (k == 1) { /* after begin: the same u(k-1) and warm start (a reset clamps them) */
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_set_limits(&agent, lim));
        }
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_rest_sequences(&agent, U));
        for (r = info.offset + info.n_z; r < info.n_u; ++r) {
            U[r] = (tbm_real_t)(0.3 + 0.05 * (double)r); /* unequal: the sums matter */
        }
        memcpy(z0, agent.sol.z, (size_t)info.n_z * sizeof(tbm_real_t));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_iterate(&agent, U, out));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_last_qp(&agent, NULL, k == 0 ? f_full : f_lim, NULL, NULL));
    }
    for (r = 0; r < info.n_z; ++r) {
        df[r] = f_lim[r] - f_full[r];
    }
}

/* The correction of the linear term for a motor left out of the sharing mean, against the formula
 * of share_correct: 2 w (S_vis,b / n_vis - S_in,b / n_in) on the rows of the motors still counted,
 * nothing on the row of a motor left out; a limit at or above 5 % of T_max keeps it in (no change). */
static void test_sharing_leaves_a_failed_motor_out_through_the_linear_term(void)
{
    tbm_agent_info_t info;
    tbm_real_t lim[TBM_MAX_MOTORS], df[TBM_MAX_NZ], z0[TBM_MAX_NZ], U[TBM_MAX_NU];
    int r, i, out_motor;
    make_agent(0);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_info(&agent, &info));
    for (out_motor = 1; out_motor <= 2; ++out_motor) { /* an own motor (1), another agent's (2) */
        for (i = 0; i < N_MOT; ++i) {
            lim[i] = (tbm_real_t)params.motor[i].T_max_Nm;
        }
        lim[out_motor] = (tbm_real_t)0.049 * lim[out_motor];
        share_f_difference(lim, df, z0, U);
        TEST_ASSERT_TRUE(info.n_own == 2 && info.own_motor[0] == 0 && info.agent_offset[1] == info.n_z);
        for (r = 0; r < info.n_z; ++r) {
            const int mot = info.own_motor[r % info.n_own];
            const int b = r / info.n_own;
            double s_vis = 0.0, s_in = 0.0, want;
            /* motors 0, 1 are agent 0's (z0), 2, 3 agent 1's (U); block-major within an agent */
            for (i = 0; i < N_MOT; ++i) {
                const double v = i < 2 ? (double)z0[b * info.n_own + i]
                                       : (double)U[info.agent_offset[1] + b * 2 + (i - 2)];
                s_vis += v;
                s_in += i == out_motor ? 0.0 : v;
            }
            want = mot == out_motor ? 0.0 : 2.0 * agent.settings.w_share * (s_vis / 4.0 - s_in / 3.0);
            TEST_ASSERT_TRUE(mot == out_motor || fabs(want) > 1e-3); /* the case tests something */
            TEST_ASSERT_TRUE_MESSAGE(fabs((double)df[r] - want) < 1e-5 * (1.0 + fabs(want)),
                                     td_msg("out %d r=%d df=%g want=%g", out_motor, r, (double)df[r], want));
        }
        /* at 5 % of T_max (75.75 N m here, above T_min) the motor still counts: f unchanged */
        lim[out_motor] = (tbm_real_t)0.051 * (tbm_real_t)params.motor[out_motor].T_max_Nm;
        share_f_difference(lim, df, z0, U);
        for (r = 0; r < info.n_z; ++r) {
            TEST_ASSERT_TRUE_MESSAGE(df[r] == (tbm_real_t)0, td_msg("r=%d df=%g", r, (double)df[r]));
        }
    }
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_qp_infinite_linear_term_is_reported);
    RUN_TEST(test_qp_infinite_bound_is_rejected);
    RUN_TEST(test_agent_qp_box_is_each_motors_own);
    RUN_TEST(test_first_torques_never_below_t_min_after_rounding);
    RUN_TEST(test_applied_torques_clamp_the_others_and_keep_the_own);
    RUN_TEST(test_reset_torque_within_every_motors_limits);
    RUN_TEST(test_applied_torques_map_nan_to_the_lower_limit);
    RUN_TEST(test_commit_rejects_and_skip_clamps_out_of_limits);
    RUN_TEST(test_set_limits_validates_and_narrows_the_box);
    RUN_TEST(test_qp_solve_box_refuses_a_wider_box);
    RUN_TEST(test_failed_drive_is_taken_over_by_the_others);
    RUN_TEST(test_sharing_leaves_a_failed_motor_out_through_the_linear_term);
    return UNITY_END();
}
