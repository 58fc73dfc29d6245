/* SPDX-License-Identifier: Apache-2.0 */
/* Unit tests of the supervisor's trip rule and output limit (tbm_superv.h). */
#include <math.h>
#include <string.h>

#include "unity.h"
#include "tbm/tbm.h"

#define N_MOT 4
#define TS 10000u /* us */

static tbm_params_t params;
static tbm_superv_config_t cfg;
static tbm_superv_t st;

void setUp(void)
{
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_params_default(&params, N_MOT));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_superv_config_default(&cfg, &params));
    tbm_superv_init(&st);
}
void tearDown(void) {}

static void fill(tbm_real_t *T, double v)
{
    int i;
    for (i = 0; i < N_MOT; ++i) {
        T[i] = (tbm_real_t)v;
    }
}

static void test_defaults_are_the_designs(void)
{
    TEST_ASSERT_TRUE(cfg.T_N_Nm[2] == (tbm_real_t)1875.0);
    TEST_ASSERT_TRUE(cfg.overload_Nm[2] == (tbm_real_t)1500.0);
    TEST_ASSERT_TRUE(cfg.T_max_Nm[2] == (tbm_real_t)1500.0);
    TEST_ASSERT_TRUE(cfg.omega_max_rad_s == (tbm_real_t)7.0 && cfg.omega_min_rad_s == (tbm_real_t)0.0);
    TEST_ASSERT_EQUAL_INT(TBM_ERR_PARAM, tbm_superv_set_rated(&cfg, 0, (tbm_real_t)-1.0));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_superv_set_rated(&cfg, N_MOT, (tbm_real_t)1000.0));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_superv_set_rated(&cfg, 1, (tbm_real_t)1000.0));
    TEST_ASSERT_TRUE(cfg.overload_Nm[1] == (tbm_real_t)800.0);
    TEST_ASSERT_EQUAL_INT(TBM_ERR_PARAM, tbm_superv_set_rated(&cfg, 1, (tbm_real_t)INFINITY));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_PARAM, tbm_superv_set_rated(&cfg, 1, (tbm_real_t)0.0));
    TEST_ASSERT_EQUAL_UINT32(5000000u, cfg.overload_time_us);
}

/* The node's configuration: n motors with their limits, no double parameters. */
static void test_config_init_checks_its_limits(void)
{
    tbm_real_t tmax[2] = {(tbm_real_t)1500.0, (tbm_real_t)1200.0};
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_superv_config_init(&cfg, 2, tmax));
    TEST_ASSERT_EQUAL_INT(2, cfg.n_motors);
    TEST_ASSERT_TRUE(cfg.T_max_Nm[1] == (tbm_real_t)1200.0 && cfg.T_N_Nm[1] == (tbm_real_t)1875.0);
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_superv_config_init(&cfg, 0, tmax));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_superv_config_init(&cfg, TBM_MAX_MOTORS + 1, tmax));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_superv_config_init(&cfg, 2, NULL));
    tmax[1] = (tbm_real_t)0.0;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_LIMITS, tbm_superv_config_init(&cfg, 2, tmax));
    tmax[1] = (tbm_real_t)NAN;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_LIMITS, tbm_superv_config_init(&cfg, 2, tmax));
}

/* At T_max = 0.8 T_N exactly for a minute: no trip (the rule is "exceeds"). */
static void test_full_torque_never_trips(void)
{
    tbm_real_t T[N_MOT];
    int k;
    fill(T, 1500.0);
    for (k = 0; k < 6000; ++k) {
        TEST_ASSERT_EQUAL_INT(0, tbm_superv_step(&st, &cfg, (uint32_t)k * TS, TS, T, (tbm_real_t)4.0));
    }
    TEST_ASSERT_EQUAL_INT(0, st.tripped);
}

/* Above 0.8 T_N: trips once the time above exceeds 5 s, not before; a sample at or below
 * restarts the count. */
static void test_overload_trips_after_five_seconds(void)
{
    tbm_real_t T[N_MOT];
    int k, tripped_at = -1;
    fill(T, 1000.0);
    T[2] = (tbm_real_t)1600.0;
    for (k = 0; k < 400; ++k) { /* 4 s above */
        TEST_ASSERT_EQUAL_INT(0, tbm_superv_step(&st, &cfg, (uint32_t)k * TS, TS, T, (tbm_real_t)4.0));
    }
    T[2] = (tbm_real_t)1500.0; /* one sample at the threshold: the count restarts */
    TEST_ASSERT_EQUAL_INT(0, tbm_superv_step(&st, &cfg, 4000000u, TS, T, (tbm_real_t)4.0));
    T[2] = (tbm_real_t)1600.0;
    for (k = 0; k < 600 && tripped_at < 0; ++k) {
        const int n = tbm_superv_step(&st, &cfg, 4010000u + (uint32_t)k * TS, TS, T, (tbm_real_t)4.0);
        if (n > 0) {
            TEST_ASSERT_EQUAL_INT(1, n);
            tripped_at = k;
        }
    }
    /* 500 samples above are exactly 5 s (integer us): the 501st makes 5.01 s > 5 s */
    TEST_ASSERT_EQUAL_INT(500, tripped_at);
    TEST_ASSERT_EQUAL_INT(TBM_TRIP_OVERLOAD, st.cause[2]);
    TEST_ASSERT_EQUAL_INT(1, st.tripped);
    TEST_ASSERT_EQUAL_INT(TBM_TRIP_NONE, st.cause[1]);
    /* latched: no second trip, even after the torque drops */
    fill(T, 0.0);
    TEST_ASSERT_EQUAL_INT(0, tbm_superv_step(&st, &cfg, 10000000u, TS, T, (tbm_real_t)4.0));
    TEST_ASSERT_EQUAL_INT(TBM_TRIP_OVERLOAD, st.cause[2]);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_superv_reset_trip(&st, &cfg, 2));
    TEST_ASSERT_EQUAL_INT(TBM_TRIP_NONE, st.cause[2]);
    TEST_ASSERT_EQUAL_INT(0, st.tripped);
    TEST_ASSERT_EQUAL_UINT32(1u, st.trips);
}

/* Above T_N at all (or NaN): trips at that sample. */
static void test_peak_trips_at_once(void)
{
    tbm_real_t T[N_MOT];
    fill(T, 1000.0);
    T[0] = (tbm_real_t)1875.5;
    T[3] = (tbm_real_t)NAN;
    TEST_ASSERT_EQUAL_INT(2, tbm_superv_step(&st, &cfg, 1250000u, TS, T, (tbm_real_t)4.0));
    TEST_ASSERT_EQUAL_INT(TBM_TRIP_PEAK, st.cause[0]);
    TEST_ASSERT_EQUAL_INT(TBM_TRIP_PEAK, st.cause[3]);
    TEST_ASSERT_EQUAL_UINT32(1250000u, st.at_us[0]);
    fill(T, 1875.0); /* exactly T_N: no peak trip */
    tbm_superv_init(&st);
    TEST_ASSERT_EQUAL_INT(0, tbm_superv_step(&st, &cfg, 0u, TS, T, (tbm_real_t)4.0));
}

/* The time above saturates: a sum that wrapped would fall below the limit and never trip. */
static void test_time_above_saturates(void)
{
    tbm_real_t T[N_MOT];
    fill(T, 1000.0);
    T[1] = (tbm_real_t)1600.0;
    cfg.overload_time_us = UINT32_MAX - 1u;
    TEST_ASSERT_EQUAL_INT(0, tbm_superv_step(&st, &cfg, 0u, 3000000000u, T, (tbm_real_t)4.0));
    TEST_ASSERT_EQUAL_INT(1, tbm_superv_step(&st, &cfg, 1u, 3000000000u, T, (tbm_real_t)4.0));
    TEST_ASSERT_EQUAL_UINT32(UINT32_MAX, st.over_us[1]);
    TEST_ASSERT_EQUAL_INT(TBM_TRIP_OVERLOAD, st.cause[1]);
}

static void test_overspeed_trips_every_motor(void)
{
    tbm_real_t T[N_MOT];
    fill(T, 500.0);
    TEST_ASSERT_EQUAL_INT(0, tbm_superv_step(&st, &cfg, 0u, TS, T, (tbm_real_t)8.0)); /* within the margin */
    TEST_ASSERT_EQUAL_INT(N_MOT, tbm_superv_step(&st, &cfg, 10000u, TS, T, (tbm_real_t)8.01));
    TEST_ASSERT_EQUAL_INT(TBM_TRIP_OVERSPEED, st.cause[1]);
    TEST_ASSERT_EQUAL_INT(-1, tbm_superv_step(NULL, &cfg, 0u, TS, T, (tbm_real_t)4.0));
}

static void test_reference_clamped_and_counted(void)
{
    TEST_ASSERT_TRUE(tbm_superv_ref(&st, &cfg, (tbm_real_t)4.0) == (tbm_real_t)4.0);
    TEST_ASSERT_EQUAL_UINT32(0u, st.ref_clamped);
    TEST_ASSERT_TRUE(tbm_superv_ref(&st, &cfg, (tbm_real_t)9.0) == (tbm_real_t)7.0);
    TEST_ASSERT_TRUE(tbm_superv_ref(&st, &cfg, (tbm_real_t)-1.0) == (tbm_real_t)0.0);
    TEST_ASSERT_TRUE(tbm_superv_ref(&st, &cfg, (tbm_real_t)NAN) == (tbm_real_t)0.0);
    TEST_ASSERT_TRUE(tbm_superv_ref(&st, &cfg, (tbm_real_t)7.0) == (tbm_real_t)7.0);
    TEST_ASSERT_EQUAL_UINT32(3u, st.ref_clamped);
}

static void test_setpoint_violations_are_counted(void)
{
    tbm_real_t T[N_MOT];
    fill(T, 1500.0);
    T[1] = (tbm_real_t)0.0;
    TEST_ASSERT_EQUAL_INT(0, tbm_superv_check_setpoints(&st, &cfg, T));
    T[0] = (tbm_real_t)1500.5;
    T[1] = (tbm_real_t)-0.1;
    T[2] = (tbm_real_t)NAN;
    TEST_ASSERT_EQUAL_INT(3, tbm_superv_check_setpoints(&st, &cfg, T));
    TEST_ASSERT_EQUAL_UINT32(3u, st.violations);
}

/* A drive's fault (CiA 402 statusword) latches DRIVE_FAULT on its motor only, once, until reset. */
static void test_drive_fault_latches_on_its_motor(void)
{
    TEST_ASSERT_EQUAL_INT(1, tbm_superv_drive_fault(&st, &cfg, 1, 2500000u));
    TEST_ASSERT_EQUAL_INT(TBM_TRIP_DRIVE_FAULT, st.cause[1]);
    TEST_ASSERT_EQUAL_INT(TBM_TRIP_NONE, st.cause[0]);
    TEST_ASSERT_EQUAL_UINT32(2500000u, st.at_us[1]);
    TEST_ASSERT_EQUAL_INT(0, tbm_superv_drive_fault(&st, &cfg, 1, 3000000u)); /* latched */
    TEST_ASSERT_EQUAL_INT(1, st.tripped);
    TEST_ASSERT_EQUAL_INT(-1, tbm_superv_drive_fault(&st, &cfg, N_MOT, 3000000u));
    TEST_ASSERT_EQUAL_INT(-1, tbm_superv_drive_fault(&st, &cfg, -1, 3000000u));
    TEST_ASSERT_EQUAL_INT(-1, tbm_superv_drive_fault(NULL, &cfg, 0, 3000000u));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_superv_reset_trip(&st, &cfg, 1));
    TEST_ASSERT_EQUAL_INT(1, tbm_superv_drive_fault(&st, &cfg, 1, 4000000u));
    TEST_ASSERT_EQUAL_UINT32(2u, st.trips);
    TEST_ASSERT_EQUAL_STRING("drive fault", tbm_trip_cause_str(TBM_TRIP_DRIVE_FAULT));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_defaults_are_the_designs);
    RUN_TEST(test_full_torque_never_trips);
    RUN_TEST(test_overload_trips_after_five_seconds);
    RUN_TEST(test_peak_trips_at_once);
    RUN_TEST(test_time_above_saturates);
    RUN_TEST(test_config_init_checks_its_limits);
    RUN_TEST(test_overspeed_trips_every_motor);
    RUN_TEST(test_reference_clamped_and_counted);
    RUN_TEST(test_setpoint_violations_are_counted);
    RUN_TEST(test_drive_fault_latches_on_its_motor);
    return UNITY_END();
}
