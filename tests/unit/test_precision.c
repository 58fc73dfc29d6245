/*
 * Float and double builds agree: this build runs the closed loop defined in
 * tools/gen_vectors.py (module docstring; record `loop` of tests/data/precision_loop.txt holds its
 * constants) and compares its torque trace with the trace of the DOUBLE build stored there
 * (made through the ctypes binding, hil/tbmhil/native.py, with the identical loop).
 *
 * Loop: n = 4, Table 1, Ts = 10 ms, default settings for M = 2 SEQUENTIAL agents; plant = the
 * discrete model of tbm_model_build in double from the equilibrium at w0 = 4 rad/s against
 * T_L = 90 kN m; reset with that measurement and reference w0; then K = 500 samples of
 * (measure, tbm_coord_step, x = A x + B T + E T_L) with the reference stepping to w1 = 4.6 rad/s
 * at k_step = 50. The step drives the torques to T_max, so the trace covers saturation.
 *
 * Tolerances:
 *  - double build: 1e-6 N m. Same code and compiler flags as the reference; only the plant's
 *    matrix-vector products are summed in a different order (numpy), ~1e-16 relative.
 *  - float build: 0.1 N m (0.0067 % of T_max). Per solve the float QP has a floor of about
 *    cond(H) 33 x u 6e-8 x T_max 1500 = 3e-3 N m; the closed loop is stable and does not amplify it.
 *    Measured at generation (tools/gen_vectors.py prints it): 9.2e-3 N m, so 0.1 N m leaves
 *    a ~10x margin for other compilers' rounding, while any real divergence of the float
 *    arithmetic (e.g. a lost digit in the gradient map) shows up as >= 1 N m.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "unity.h"
#include "linear_plant.h"
#include "tbm/tbm.h"
#include "tbm_test_data.h"

#define DATA "precision_loop.txt"
#define K_MAX 2000

static tbm_params_t params;
static tbm_agent_build_t build;
static tbm_agent_t agents[TBM_MAX_AGENTS];
static tbm_coord_t coord;
static tbm_model_t plant;
static tbm_model_work_t plant_work;
static double ref_trace[K_MAX * TBM_MAX_MOTORS];

void setUp(void) {}
void tearDown(void) {}

static void test_trace_matches_double_reference(void)
{
    double loop[7];
    double x[TBM_MAX_NX];
    tbm_agent_settings_t s;
    tbm_agent_t *ptr[TBM_MAX_AGENTS];
    tbm_meas_t m;
    tbm_real_t T[TBM_MAX_MOTORS];
    int n, M, K, k_step, rows = 0, cols = 0, i, k, kmax = 0;
    double w0, w1, load, dmax = 0.0, sq = 0.0, tmax = 0.0;
    const double tol = TBM_USE_DOUBLE ? 1e-6 : 0.1;

    TEST_ASSERT_EQUAL_INT(7, td_read(DATA, "loop", loop, 7, NULL, NULL));
    n = (int)loop[0];
    M = (int)loop[1];
    K = (int)loop[2];
    k_step = (int)loop[3];
    w0 = loop[4];
    w1 = loop[5];
    load = loop[6];
    TEST_ASSERT_TRUE(K > k_step + 200 && K <= K_MAX && n >= 1 && n <= TBM_MAX_MOTORS);
    TEST_ASSERT_EQUAL_INT(K * n, td_read(DATA, "torque", ref_trace, K_MAX * TBM_MAX_MOTORS, &rows, &cols));
    TEST_ASSERT_EQUAL_INT(K, rows);

    /* controller and plant */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_params_default(&params, n));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, n, M, TBM_MODE_SEQUENTIAL));
    for (i = 0; i < M; ++i) {
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agents[i], i, &params, &s, &build));
        ptr[i] = &agents[i];
    }
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_init(&coord, ptr, M));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_model_build(&plant, &params, s.Ts_s, &plant_work));

    /* x(0): equilibrium with equal torques at w0 against the load, theta_m = 0 */
    (void)lp_equilibrium(&params, w0, load, x);

    for (k = -1; k < K; ++k) {
        lp_measure(n, x, load, k < k_step ? w0 : w1, &m);
        if (k < 0) {
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_reset(&coord, &m));
            continue;
        }
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_step(&coord, &m, T, NULL));
        lp_step(&plant, x, T, load);
        for (i = 0; i < n; ++i) {
            const double d = fabs((double)T[i] - ref_trace[k * n + i]);
            sq += d * d;
            if (d > dmax) {
                dmax = d;
                kmax = k;
            }
            tmax = ref_trace[k * n + i] > tmax ? ref_trace[k * n + i] : tmax;
        }
    }
    printf("%s build vs double reference over %d samples x %d motors: max |dT| = %.3g N m (at k = %d), "
           "rms %.3g N m; tolerance %.1g N m\n",
           TBM_USE_DOUBLE ? "double" : "float", K, n, dmax, kmax, sqrt(sq / (double)(K * n)), tol);
    /* the reference is not trivial: it steps up and saturates */
    TEST_ASSERT_TRUE(tmax == 1500.0);
    TEST_ASSERT_TRUE(ref_trace[(k_step + 200) * n] - ref_trace[0] > 50.0);
    TEST_ASSERT_TRUE_MESSAGE(dmax <= tol, td_msg("max |T - T_double| = %.3g N m at k = %d > %.1g", dmax, kmax, tol));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_trace_matches_double_reference);
    return UNITY_END();
}
