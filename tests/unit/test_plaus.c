/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Unit tests of the plausibility checks (tbm_plaus.h): the derived limits, range, rate and cross
 * checks, hold-last-good, the fault after k in a row, step confirmation, and the wiring into
 * tbm_agent_begin (no implausible sample reaches the prediction) and the node's FAULT frame.
 */
#include <math.h>
#include <string.h>

#include "unity.h"
#include "linear_plant.h"
#include "tbm/tbm.h"

#define N_MOT 4
#define OM TBM_PLAUS_OMEGA_M(N_MOT)
#define LD TBM_PLAUS_LOAD(N_MOT)

static tbm_params_t params;
static tbm_plaus_settings_t ps;
static tbm_plaus_config_t cfg;
static tbm_plaus_t st;

void setUp(void)
{
    tbm_agent_settings_t s;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_params_default(&params, N_MOT));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, N_MOT, 2, TBM_MODE_SEQUENTIAL));
    ps.Ts_s = s.Ts_s;
    ps.samples = s.plaus_samples;
    ps.omega_m_max_rad_s = s.plaus_omega_m_max_rad_s;
    ps.load_max_Nm = s.plaus_load_max_Nm;
    ps.rate_factor = s.plaus_rate_factor;
    ps.load_rise_s = s.plaus_load_rise_s;
    ps.cross_tol_rad_s = s.plaus_cross_tol_rad_s;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_config_from(&cfg, &params, &ps));
    tbm_plaus_init(&st);
}
void tearDown(void) {}

static double i_m(int i)
{
    return params.r_m / params.motor[i].r_i;
}

/* The machine at speed w against load: every pinion at i_m w. */
static void signals(double w, double load, tbm_real_t *x)
{
    int i;
    for (i = 0; i < N_MOT; ++i) {
        x[i] = (tbm_real_t)(i_m(i) * w);
    }
    x[OM] = (tbm_real_t)w;
    x[LD] = (tbm_real_t)load;
}

/* The limits as tbm_plaus.h derives them, recomputed here from the parameters. */
static void test_config_is_derived_from_the_machine(void)
{
    double hold = 0.0, J = params.J_m, a_m;
    int i;
    for (i = 0; i < N_MOT; ++i) {
        const tbm_motor_params_t *mp = &params.motor[i];
        hold += i_m(i) * mp->q * mp->T_max_Nm;
        J += i_m(i) * i_m(i) * (mp->J_d * mp->q * mp->q + mp->J_c);
    }
    a_m = 3.0 * hold / J; /* load_max = 2 hold */
    TEST_ASSERT_EQUAL_INT(3, cfg.k_fault);
    TEST_ASSERT_DOUBLE_WITHIN(1e-3 * hold, 2.0 * hold, (double)cfg.max[LD]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 14.0, (double)cfg.max[OM]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-5, 14.0 * i_m(1), (double)cfg.max[1]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 4.0 * a_m * 0.01 + 1.0, (double)cfg.step[OM]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 4.0 * i_m(2) * a_m * 0.01, (double)cfg.step[2]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-2, 2.0 * hold * 0.01 / 0.05, (double)cfg.step[LD]);
    /* an explicit load range replaces the derived one */
    ps.load_max_Nm = 5e5;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_config_from(&cfg, &params, &ps));
    TEST_ASSERT_TRUE(cfg.max[LD] == (tbm_real_t)5e5);
    /* settings out of range */
    ps.samples = 0;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_plaus_config_from(&cfg, &params, &ps));
    ps.samples = 3;
    ps.rate_factor = NAN;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_plaus_config_from(&cfg, &params, &ps));
    ps.rate_factor = 4.0;
    ps.cross_tol_rad_s = 0.0;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_plaus_config_from(&cfg, &params, &ps));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_plaus_config_from(NULL, &params, &ps));
}

/* A clean run passes untouched, sample by sample. */
static void test_plausible_samples_pass_unchanged(void)
{
    tbm_real_t x[TBM_PLAUS_MAX_SIGNALS], y[TBM_PLAUS_MAX_SIGNALS];
    int k, i;
    for (k = 0; k < 200; ++k) {
        signals(4.0 + 0.001 * k, 9e4 + 10.0 * k, x);
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_filter(&st, &cfg, x, y));
        for (i = 0; i < N_MOT + 2; ++i) {
            TEST_ASSERT_TRUE(y[i] == x[i]);
        }
    }
    TEST_ASSERT_EQUAL_UINT32(0u, st.rejected_total);
    TEST_ASSERT_EQUAL_INT(0, st.fault);
}

/* One glitch of each signal (range, rate, NaN, cross): held at the last good value, counted, the
 * next good sample taken again; no fault for one sample. */
static void test_one_glitch_is_held_and_counted(void)
{
    static const double bad[6] = {1e20, 50.0, 6.0, -30.0, 0.0, 0.0};
    tbm_real_t x[TBM_PLAUS_MAX_SIGNALS], y[TBM_PLAUS_MAX_SIGNALS], good[TBM_PLAUS_MAX_SIGNALS];
    int sig, g, i;
    (void)bad[1];
    for (sig = 0; sig < N_MOT + 2; ++sig) {
        for (g = 0; g < 4; ++g) {
            unsigned char want;
            tbm_plaus_init(&st);
            signals(4.0, 9e4, good);
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_filter(&st, &cfg, good, y));
            memcpy(x, good, sizeof(x));
            switch (g) {
            case 0: x[sig] = (tbm_real_t)bad[0]; want = TBM_PLAUS_RANGE; break;            /* out of range */
            case 1: x[sig] = (tbm_real_t)NAN; want = TBM_PLAUS_RANGE; break;               /* NaN */
            case 2: x[sig] = good[sig] + (tbm_real_t)2.0 * cfg.step[sig]; want = TBM_PLAUS_RATE; break; /* jump */
            default: x[sig] = -good[sig]; want = 0; break;                                 /* sign flip */
            }
            if (g == 3) {
                if (sig == LD) {
                    continue; /* -90 kN m is within the load's rate bound (1.98 MN m per sample) */
                }
                want = TBM_PLAUS_RATE;
            }
            if (sig == OM) {
                want |= TBM_PLAUS_CROSS; /* a wrong omega_m leaves the motor-side mean too */
            }
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_filter(&st, &cfg, x, y));
            for (i = 0; i < N_MOT + 2; ++i) {
                TEST_ASSERT_TRUE_MESSAGE(y[i] == good[i], "a failing signal is held, the others pass");
            }
            TEST_ASSERT_EQUAL_UINT32(1u, st.rejected[sig]);
            TEST_ASSERT_EQUAL_UINT32(1u, st.rejected_total);
            TEST_ASSERT_EQUAL_INT(1, st.held[sig]);
            TEST_ASSERT_EQUAL_UINT8(want, st.last_cause[sig]);
            TEST_ASSERT_EQUAL_INT(0, st.fault);
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_filter(&st, &cfg, good, y));
            TEST_ASSERT_EQUAL_INT(0, st.held[sig]);
            TEST_ASSERT_TRUE(y[sig] == good[sig]);
        }
    }
}

/* A pinion glitch within the pinions' range but off the cutterhead: the pinion fails its rate
 * check; a plausible omega_m far from the pinions' mean fails the cross check alone. */
static void test_cross_check_of_omega_m(void)
{
    tbm_real_t x[TBM_PLAUS_MAX_SIGNALS], y[TBM_PLAUS_MAX_SIGNALS];
    int k;
    /* omega_m drifts slowly away from the pinions: each sample within its rate, the cross check
     * catches it once the offset exceeds the tolerance */
    signals(4.0, 9e4, x);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_filter(&st, &cfg, x, y));
    for (k = 1; k <= 20; ++k) {
        x[OM] = (tbm_real_t)(4.0 + 0.1 * k);
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_filter(&st, &cfg, x, y));
        if (k <= 10) { /* an offset up to the tolerance 1 rad/s passes */
            TEST_ASSERT_TRUE(y[OM] == x[OM]);
        } else {
            TEST_ASSERT_TRUE(y[OM] <= (tbm_real_t)5.0); /* held at the last good, 5 rad/s */
            TEST_ASSERT_EQUAL_UINT8(TBM_PLAUS_CROSS, st.last_cause[OM]);
        }
    }
    /* held 10 samples in a row (k = 11..20): the fault, naming omega_m, raised once */
    TEST_ASSERT_EQUAL_INT(1, st.fault);
    TEST_ASSERT_EQUAL_INT(OM, st.fault_signal);
    TEST_ASSERT_EQUAL_UINT32(1u, st.fault_events);
}

/* k - 1 failures in a row: no fault; the k-th raises it (once); a good sample clears it. */
static void test_fault_after_k_in_a_row(void)
{
    tbm_real_t x[TBM_PLAUS_MAX_SIGNALS], y[TBM_PLAUS_MAX_SIGNALS], good[TBM_PLAUS_MAX_SIGNALS];
    int k;
    signals(4.0, 9e4, good);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_filter(&st, &cfg, good, y));
    memcpy(x, good, sizeof(x));
    x[LD] = (tbm_real_t)1e20;
    for (k = 1; k <= 6; ++k) {
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_filter(&st, &cfg, x, y));
        TEST_ASSERT_TRUE(y[LD] == good[LD]);
        TEST_ASSERT_EQUAL_INT(k >= cfg.k_fault ? 1 : 0, st.fault);
    }
    TEST_ASSERT_EQUAL_INT(LD, st.fault_signal);
    TEST_ASSERT_EQUAL_UINT32(1u, st.fault_events);
    TEST_ASSERT_EQUAL_UINT32(6u, st.rejected[LD]);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_filter(&st, &cfg, good, y));
    TEST_ASSERT_EQUAL_INT(0, st.fault);
    TEST_ASSERT_EQUAL_INT(-1, st.fault_signal);
    /* a second run raises a second event */
    for (k = 0; k < cfg.k_fault; ++k) {
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_filter(&st, &cfg, x, y));
    }
    TEST_ASSERT_EQUAL_UINT32(2u, st.fault_events);
}

/* A real load step beyond the rate bound: the first sample is held, the second (confirming it)
 * taken; no fault. A range failure is never confirmed. */
static void test_a_confirmed_step_is_taken(void)
{
    tbm_real_t x[TBM_PLAUS_MAX_SIGNALS], y[TBM_PLAUS_MAX_SIGNALS];
    signals(4.0, 9e4, x);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_filter(&st, &cfg, x, y));
    x[LD] = (tbm_real_t)9e4 + (tbm_real_t)3.0 * cfg.step[LD];
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_filter(&st, &cfg, x, y));
    TEST_ASSERT_TRUE(y[LD] == (tbm_real_t)9e4);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_filter(&st, &cfg, x, y));
    TEST_ASSERT_TRUE(y[LD] == x[LD]);
    TEST_ASSERT_EQUAL_INT(0, st.fault);
    TEST_ASSERT_EQUAL_UINT32(1u, st.rejected[LD]);
    /* out of range twice: held both times */
    x[LD] = cfg.max[LD] * (tbm_real_t)1.5;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_filter(&st, &cfg, x, y));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_filter(&st, &cfg, x, y));
    TEST_ASSERT_TRUE(y[LD] < cfg.max[LD]);
    /* a pinion just beyond its range, then just inside it (within one step of the first): the
     * second is no confirmed step, since the first was out of range (not a rate-only failure) */
    x[LD] = (tbm_real_t)9e4;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_start(&st, &cfg, x));
    x[1] = cfg.max[1] + (tbm_real_t)0.3 * cfg.step[1];
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_filter(&st, &cfg, x, y));
    x[1] = cfg.max[1] - (tbm_real_t)0.3 * cfg.step[1];
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_filter(&st, &cfg, x, y));
    TEST_ASSERT_TRUE(y[1] == st.last[1] && st.held[1] == 2);
}

/* The start clamps into the range (a NaN to 0); misuse is refused. */
static void test_start_and_misuse(void)
{
    tbm_real_t x[TBM_PLAUS_MAX_SIGNALS], y[TBM_PLAUS_MAX_SIGNALS];
    tbm_plaus_config_t bad = cfg;
    signals(4.0, 9e4, x);
    x[LD] = (tbm_real_t)1e20;
    x[OM] = (tbm_real_t)NAN;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_plaus_start(&st, &cfg, x));
    TEST_ASSERT_TRUE(st.last[LD] == cfg.max[LD]);
    TEST_ASSERT_TRUE(st.last[OM] == (tbm_real_t)0);
    bad.k_fault = 0;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_plaus_filter(&st, &bad, x, y));
    bad = cfg;
    bad.n_motors = TBM_MAX_MOTORS + 1;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_plaus_start(&st, &bad, x));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_plaus_filter(&st, &cfg, NULL, y));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_plaus_filter(NULL, &cfg, x, y));
}

/* ---- wiring: the agent and the node ------------------------------------------------------------ */

static tbm_agent_build_t build;
static tbm_agent_t agent;
static tbm_agent_cache_mem_t cache;

/* tbm_agent_begin never feeds the glitch to the prediction: the output error (y_err) and the
 * solution are those of the clean sample. */
static void test_agent_begin_holds_the_glitch(void)
{
    tbm_agent_settings_t s;
    tbm_meas_t m, g;
    double x[TBM_MAX_NX];
    tbm_real_t e_clean[TBM_MAX_NY];
    tbm_plaus_t ps_;
    uint32_t events;
    int signal, i;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, N_MOT, 1, TBM_MODE_CENTRALIZED));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agent, &cache, 0, &params, &s, &build));
    (void)lp_equilibrium(&params, 4.0, 9e4, x);
    lp_measure(N_MOT, x, 9e4, 4.0, &m);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_begin(&agent, &m));
    memcpy(e_clean, agent.sol.y_err, sizeof(e_clean));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_skip(&agent, (const tbm_real_t[N_MOT]){0}));
    /* skip advanced the model with zero torque: rebuild to compare like with like */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agent, &cache, 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_reset(&agent, &m));
    g = m;
    g.load_Nm = (tbm_real_t)1e20;
    g.omega_m_rad_s = (tbm_real_t)50.0;
    g.omega_p_rad_s[1] = (tbm_real_t)-1e3;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_begin(&agent, &g));
    for (i = 0; i <= N_MOT; ++i) {
        TEST_ASSERT_TRUE(agent.sol.y_err[i] == e_clean[i]);
    }
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_plaus(&agent, &ps_));
    TEST_ASSERT_EQUAL_UINT32(3u, ps_.rejected_total);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_plaus_fault(&agent, &events, &signal));
    TEST_ASSERT_EQUAL_UINT32(0u, events);
    TEST_ASSERT_EQUAL_INT(-1, signal);
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_agent_plaus(&agent, NULL));
    /* a non-finite measurement is still refused, not held */
    g.load_Nm = (tbm_real_t)NAN;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_skip(&agent, (const tbm_real_t[N_MOT]){0}));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NUMERIC, tbm_agent_begin(&agent, &g));
}

/* The node (tbm_bus.c) sends one FAULT PLAUSIBILITY per raise: a load stuck at 1e20 N m (the
 * codec saturates it to the DBC's 16.4 MN m, still beyond the range) for k samples. */
static tbm_agent_t pair[2];
static tbm_agent_cache_mem_t pair_cache[2];
static tbm_coord_t engine;

static void test_node_reports_the_fault_once(void)
{
    tbm_agent_settings_t s;
    tbm_agent_t *ptr[2] = {&pair[0], &pair[1]};
    tbm_coord_info_t info;
    tbm_real_t T[TBM_MAX_MOTORS];
    tbm_meas_t m;
    double x[TBM_MAX_NX];
    int k, faults = 0, i;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, N_MOT, 2, TBM_MODE_SEQUENTIAL));
    for (i = 0; i < 2; ++i) {
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&pair[i], &pair_cache[i], i, &params, &s, &build));
    }
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_init(&engine, ptr, 2, TBM_BUS_CLASSIC));
    (void)lp_equilibrium(&params, 4.0, 9e4, x);
    lp_measure(N_MOT, x, 9e4, 4.0, &m);
    for (k = 0; k < 12; ++k) {
        tbm_meas_t g = m;
        if (k >= 3 && k < 9) {
            g.load_Nm = (tbm_real_t)1e20;
        }
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_step(&engine, &g, T, &info));
        faults += info.faults;
        /* k = 5 is the third in a row: each node raises its fault there, once */
        TEST_ASSERT_EQUAL_INT_MESSAGE(k == 5 ? 2 : 0, info.faults, "FAULT frames in this sample");
    }
    TEST_ASSERT_EQUAL_INT(2, faults);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_config_is_derived_from_the_machine);
    RUN_TEST(test_plausible_samples_pass_unchanged);
    RUN_TEST(test_one_glitch_is_held_and_counted);
    RUN_TEST(test_cross_check_of_omega_m);
    RUN_TEST(test_fault_after_k_in_a_row);
    RUN_TEST(test_a_confirmed_step_is_taken);
    RUN_TEST(test_start_and_misuse);
    RUN_TEST(test_agent_begin_holds_the_glitch);
    RUN_TEST(test_node_reports_the_fault_once);
    return UNITY_END();
}
