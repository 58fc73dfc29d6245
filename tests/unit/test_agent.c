/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Unit tests of tbm_agent.h and tbm_coord.h: settings, the agents' online steps and the
 * in-process coordination of the four modes, on n = 4 motors with Table 1 parameters.
 *
 * The plant of the closed-loop tests is the library's own discrete linear model in double
 * (tbm_model_build), started at the equilibrium of docs/controller.md.
 */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "unity.h"
#include "linear_plant.h"
#include "tbm/tbm.h"
#include "tbm_test_data.h"
/* White box: the agent module's own test reads its private cache and workspace. */
#include "../../firmware/src/tbm_agent_impl.h"

#define CACHE(a) ((a)->cache)
#define WORK(a) ((const tbm_agent_work_t *)(const void *)(a)->work.bytes)

#define N_MOT 4
#define W0 4.0       /* rad/s */
#define LOAD 90e3    /* N m */

/* Big structs are static: tbm_agent_build_t is several MB on the host build. */
static tbm_params_t params;
static tbm_agent_build_t build;
static tbm_agent_t pool[6];
static tbm_agent_cache_mem_t pool_cache[6];
static tbm_coord_t engine;
static tbm_coord_t coord_b;
static tbm_model_t plant;
static tbm_model_work_t plant_work;
static tbm_real_t Ubuf[TBM_MAX_NU];
static tbm_real_t Uout[TBM_MAX_NU];

void setUp(void)
{
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_params_default(&params, N_MOT));
}
void tearDown(void) {}

/* ---- helpers -------------------------------------------------------------------------------- */

static void settings(tbm_agent_settings_t *s, int n_agents, tbm_mode_t mode)
{
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(s, N_MOT, n_agents, mode));
}

static tbm_agent_cache_mem_t *cache_of(tbm_agent_t *a)
{
    return &pool_cache[a - pool];
}

static tbm_err_t init_agent(tbm_agent_t *a, int id, const tbm_agent_settings_t *s)
{
    return tbm_agent_init(a, cache_of(a), id, &params, s, &build);
}

/*
 * The oracle: Algorithm 1 written out over the agent API with exact sequences (no protocol, no
 * quantisation), as the design states it. The library runs Algorithm 1 only in the bus nodes
 * (tbm_coord = nodes on a loopback bus); this test-local copy is the reference the exact
 * properties of the agents are checked with, and the engine against it within the protocol's
 * quantisation (test_engine_equals_the_oracle_within_quantisation).
 */
typedef struct {
    int M, n;
    tbm_agent_t *agent[TBM_MAX_AGENTS];
    tbm_real_t U[TBM_MAX_NU];
    tbm_real_t U_next[TBM_MAX_NU];
} oracle_t;

static oracle_t coord[2];

/* Initialise s->n_agents agents from `agents` and attach them to oracle c. */
static void make_controller(oracle_t *c, tbm_agent_t *agents, const tbm_agent_settings_t *s)
{
    int i;
    memset(c, 0, sizeof(*c));
    for (i = 0; i < s->n_agents; ++i) {
        TEST_ASSERT_EQUAL_INT(TBM_OK, init_agent(&agents[i], i, s));
        c->agent[i] = &agents[i];
    }
    c->M = s->n_agents;
    c->n = params.n_motors;
}

/* The engine (tbm_coord) over the same agents. */
static void make_engine(tbm_agent_t *agents, const tbm_agent_settings_t *s)
{
    tbm_agent_t *ptr[TBM_MAX_AGENTS];
    int i;
    for (i = 0; i < s->n_agents; ++i) {
        TEST_ASSERT_EQUAL_INT(TBM_OK, init_agent(&agents[i], i, s));
        ptr[i] = &agents[i];
    }
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_init(&engine, ptr, s->n_agents, TBM_BUS_CLASSIC));
}

static tbm_err_t oracle_reset(oracle_t *c, const tbm_meas_t *m)
{
    int i;
    for (i = 0; i < c->M; ++i) {
        const tbm_err_t err = tbm_agent_reset(c->agent[i], m);
        if (err != TBM_OK) {
            return err;
        }
    }
    return TBM_OK;
}

static tbm_err_t oracle_step(oracle_t *c, const tbm_meas_t *m, tbm_real_t *T, tbm_coord_info_t *info)
{
    const tbm_mode_t mode = c->agent[0]->settings.mode;
    const int jacobi = mode == TBM_MODE_PARALLEL || mode == TBM_MODE_DECENTRALIZED;
    tbm_coord_info_t out;
    tbm_real_t own[TBM_MAX_MOTORS];
    int i, j, p;
    memset(&out, 0, sizeof(out));
    for (i = 0; i < c->M; ++i) {
        const tbm_agent_cache_t *ca = CACHE(c->agent[i]);
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_begin(c->agent[i], m));
        memcpy(c->U + ca->offset, c->agent[i]->sol.z, (size_t)ca->n_z * sizeof(tbm_real_t));
    }
    for (p = 1; p <= c->agent[0]->settings.max_iterations; ++p) {
        tbm_real_t dmax = 0;
        for (i = 0; i < c->M; ++i) {
            tbm_agent_t *a = c->agent[i];
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_iterate(a, c->U, (jacobi ? c->U_next : c->U) + CACHE(a)->offset));
            dmax = a->sol.delta_Nm > dmax ? a->sol.delta_Nm : dmax;
            out.qp_residual = a->sol.qp_residual > out.qp_residual ? a->sol.qp_residual : out.qp_residual;
        }
        if (jacobi) {
            memcpy(c->U, c->U_next, sizeof(c->U));
        }
        out.iterations_used = p;
        out.conv_residual_Nm = dmax;
        if (dmax <= (tbm_real_t)c->agent[0]->settings.conv_tol_Nm) {
            out.converged = 1;
            break;
        }
    }
    for (i = 0; i < c->M; ++i) {
        const tbm_agent_cache_t *ca = CACHE(c->agent[i]);
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_first_torques(c->agent[i], own));
        for (j = 0; j < ca->n_own; ++j) {
            T[ca->own_motor[j]] = own[j];
        }
    }
    for (i = 0; i < c->M; ++i) {
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_commit(c->agent[i], T));
    }
    if (info != NULL) {
        *info = out;
    }
    return TBM_OK;
}

static void build_plant(void)
{
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_model_build(&plant, &params, 0.01, &plant_work));
}

/* The fixed measurement set: [0] the equilibrium at W0 with reference W0; [1] a perturbed state
 * (speeds off by up to 1 %) with a reference step to 4.6 rad/s. */
static void meas_set(tbm_meas_t *m)
{
    static const double dp[N_MOT] = {0.02, -0.01, 0.01, 0.03};
    double x[TBM_MAX_NX];
    int i;
    lp_equilibrium(&params, W0, LOAD, x);
    lp_measure(params.n_motors, x, LOAD, W0, &m[0]);
    for (i = 0; i < N_MOT; ++i) {
        x[TBM_X_OMEGA_P(N_MOT, i)] += 5.0 * dp[i];
    }
    x[TBM_X_OMEGA_M(N_MOT)] += 0.05;
    lp_measure(params.n_motors, x, LOAD, 4.6, &m[1]);
}

/* ---- settings ------------------------------------------------------------------------------- */

static void test_settings_defaults(void)
{
    static const int blocks[10] = {1, 2, 4, 8, 16, 32, 48, 64, 64, 61};
    tbm_agent_settings_t s;
    int i;
    settings(&s, 2, TBM_MODE_SEQUENTIAL);
    TEST_ASSERT_EQUAL_INT(TBM_MODE_SEQUENTIAL, s.mode);
    TEST_ASSERT_EQUAL_INT(2, s.n_agents);
    TEST_ASSERT_EQUAL_INT(0, s.agent_of_motor[0]);
    TEST_ASSERT_EQUAL_INT(0, s.agent_of_motor[1]);
    TEST_ASSERT_EQUAL_INT(1, s.agent_of_motor[2]);
    TEST_ASSERT_EQUAL_INT(1, s.agent_of_motor[3]);
    TEST_ASSERT_TRUE(s.Ts_s == 0.01);
    TEST_ASSERT_EQUAL_INT(300, s.horizon);
    TEST_ASSERT_EQUAL_INT(10, s.n_blocks);
    TEST_ASSERT_EQUAL_INT_ARRAY(blocks, s.block_len, 10);
    TEST_ASSERT_TRUE(s.q_track == 1.0 && s.r_du == 10.0 && s.w_share == 1.0 && s.w_sync == 0.0);
    TEST_ASSERT_EQUAL_INT(0, s.terminal_cost);
    TEST_ASSERT_TRUE(s.correction_gain == 1.0 && s.correction_motor_side == 1.0);
    TEST_ASSERT_TRUE(s.qp_accuracy == 1e-4);
    TEST_ASSERT_EQUAL_INT(0, s.qp_iterations);
    TEST_ASSERT_EQUAL_INT(0, s.qp_online);
    TEST_ASSERT_EQUAL_INT(1000, s.qp_max_iterations);
    TEST_ASSERT_EQUAL_INT(3, s.max_iterations);
    TEST_ASSERT_TRUE(s.conv_tol_Nm == 0.1);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_check(&s, N_MOT));
    /* centralized is one agent whatever is asked */
    settings(&s, 3, TBM_MODE_CENTRALIZED);
    TEST_ASSERT_EQUAL_INT(1, s.n_agents);
    for (i = 0; i < N_MOT; ++i) {
        TEST_ASSERT_EQUAL_INT(0, s.agent_of_motor[i]);
    }
    /* nearly equal contiguous groups: 5 motors, 2 agents -> 3 + 2 */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, 5, 2, TBM_MODE_PARALLEL));
    TEST_ASSERT_TRUE(s.agent_of_motor[2] == 0 && s.agent_of_motor[3] == 1 && s.agent_of_motor[4] == 1);
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_agent_settings_default(&s, 0, 1, TBM_MODE_SEQUENTIAL));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_agent_settings_default(&s, TBM_MAX_MOTORS + 1, 1, TBM_MODE_SEQUENTIAL));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_agent_settings_default(&s, 4, 0, TBM_MODE_SEQUENTIAL));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_PARTITION, tbm_agent_settings_default(&s, 4, 5, TBM_MODE_SEQUENTIAL));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_MODE, tbm_agent_settings_default(&s, 4, 2, TBM_MODE_COUNT_));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_agent_settings_default(NULL, 4, 2, TBM_MODE_SEQUENTIAL));
    TEST_ASSERT_EQUAL_STRING("sequential", tbm_mode_str(TBM_MODE_SEQUENTIAL));
    TEST_ASSERT_EQUAL_STRING("centralized", tbm_mode_str(TBM_MODE_CENTRALIZED));
    TEST_ASSERT_EQUAL_STRING("unknown", tbm_mode_str(TBM_MODE_COUNT_));
}

typedef enum {
    S_OWNER_HIGH, S_OWNER_NEG, S_OWNER_EMPTY, S_NAGENTS0, S_NAGENTS_GT_N, S_CENTRAL_M2, S_TS_LOW, S_TS_HIGH, S_TS_NAN,
    S_HP0, S_HP_MAX, S_NB0, S_NB_MAX, S_BLOCK0, S_BLOCKS_GT_HP, S_QY_NEG, S_R_NAN, S_SHARE_INF, S_SYNC_NEG, S_TERM2,
    S_GAIN, S_SIDE, S_ACC0, S_ACC1, S_QPIT_NEG, S_CAP0, S_PMAX0, S_TOL_NEG, S_TOL_NAN, S_MODE
} smut_t;

static void mutate(tbm_agent_settings_t *s, smut_t m)
{
    switch (m) {
    case S_OWNER_HIGH: s->agent_of_motor[2] = 2; break;   /* M = 2: agents 0, 1 */
    case S_OWNER_NEG: s->agent_of_motor[0] = -1; break;
    case S_OWNER_EMPTY: s->agent_of_motor[2] = 0; s->agent_of_motor[3] = 0; break; /* agent 1 owns nothing */
    case S_NAGENTS0: s->n_agents = 0; break;
    case S_NAGENTS_GT_N: s->n_agents = N_MOT + 1; break;
    case S_CENTRAL_M2: s->mode = TBM_MODE_CENTRALIZED; break; /* still M = 2 */
    case S_TS_LOW: s->Ts_s = 0.0005; break;
    case S_TS_HIGH: s->Ts_s = 0.2; break;
    case S_TS_NAN: s->Ts_s = NAN; break;
    case S_HP0: s->horizon = 0; break;
    case S_HP_MAX: s->horizon = TBM_MAX_HORIZON + 1; break;
    case S_NB0: s->n_blocks = 0; break;
    case S_NB_MAX: s->n_blocks = TBM_MAX_BLOCKS + 1; break;
    case S_BLOCK0: s->block_len[3] = 0; break;
    case S_BLOCKS_GT_HP: s->horizon = 200; break; /* the blocks add up to 300 */
    case S_QY_NEG: s->q_track = -1.0; break;
    case S_R_NAN: s->r_du = NAN; break;
    case S_SHARE_INF: s->w_share = INFINITY; break;
    case S_SYNC_NEG: s->w_sync = -0.1; break;
    case S_TERM2: s->terminal_cost = 2; break;
    case S_GAIN: s->correction_gain = 1.5; break;
    case S_SIDE: s->correction_motor_side = -0.1; break;
    case S_ACC0: s->qp_accuracy = 0.0; break;
    case S_ACC1: s->qp_accuracy = 1.0; break;
    case S_QPIT_NEG: s->qp_iterations = -1; break;
    case S_CAP0: s->qp_max_iterations = 0; break;
    case S_PMAX0: s->max_iterations = 0; break;
    case S_TOL_NEG: s->conv_tol_Nm = -0.1; break;
    case S_TOL_NAN: s->conv_tol_Nm = NAN; break;
    case S_MODE: s->mode = TBM_MODE_COUNT_; break;
    }
}

static void test_settings_validation_codes(void)
{
    static const struct {
        smut_t m;
        tbm_err_t want;
        const char *what;
    } cases[] = {
        {S_OWNER_HIGH, TBM_ERR_PARTITION, "owner index >= M"},
        {S_OWNER_NEG, TBM_ERR_PARTITION, "negative owner"},
        {S_OWNER_EMPTY, TBM_ERR_PARTITION, "agent without motors"},
        {S_NAGENTS0, TBM_ERR_PARTITION, "M = 0"},
        {S_NAGENTS_GT_N, TBM_ERR_PARTITION, "M > n"},
        {S_CENTRAL_M2, TBM_ERR_PARTITION, "centralized with M = 2"},
        {S_TS_LOW, TBM_ERR_SAMPLE_TIME, "Ts 0.5 ms"},
        {S_TS_HIGH, TBM_ERR_SAMPLE_TIME, "Ts 200 ms"},
        {S_TS_NAN, TBM_ERR_SAMPLE_TIME, "Ts NaN"},
        {S_HP0, TBM_ERR_HORIZON, "horizon 0"},
        {S_HP_MAX, TBM_ERR_HORIZON, "horizon > TBM_MAX_HORIZON"},
        {S_NB0, TBM_ERR_HORIZON, "no block"},
        {S_NB_MAX, TBM_ERR_HORIZON, "blocks > TBM_MAX_BLOCKS"},
        {S_BLOCK0, TBM_ERR_HORIZON, "empty block"},
        {S_BLOCKS_GT_HP, TBM_ERR_HORIZON, "blocks longer than the horizon"},
        {S_QY_NEG, TBM_ERR_WEIGHT, "negative Qy"},
        {S_R_NAN, TBM_ERR_WEIGHT, "NaN R"},
        {S_SHARE_INF, TBM_ERR_WEIGHT, "infinite w_share"},
        {S_SYNC_NEG, TBM_ERR_WEIGHT, "negative w_sync"},
        {S_TERM2, TBM_ERR_SETTING, "terminal_cost 2"},
        {S_GAIN, TBM_ERR_SETTING, "correction gain 1.5"},
        {S_SIDE, TBM_ERR_SETTING, "correction_motor_side < 0"},
        {S_ACC0, TBM_ERR_SETTING, "qp accuracy 0"},
        {S_ACC1, TBM_ERR_SETTING, "qp accuracy 1"},
        {S_QPIT_NEG, TBM_ERR_SETTING, "qp_iterations < 0"},
        {S_CAP0, TBM_ERR_SETTING, "cap 0 with qp_iterations 0"},
        {S_PMAX0, TBM_ERR_SETTING, "p_max 0"},
        {S_TOL_NEG, TBM_ERR_SETTING, "negative eps"},
        {S_TOL_NAN, TBM_ERR_SETTING, "NaN eps"},
        {S_MODE, TBM_ERR_MODE, "unknown mode"},
    };
    tbm_agent_settings_t s;
    size_t k;
    for (k = 0; k < sizeof(cases) / sizeof(cases[0]); ++k) {
        settings(&s, 2, TBM_MODE_SEQUENTIAL);
        mutate(&s, cases[k].m);
        TEST_ASSERT_EQUAL_INT_MESSAGE(cases[k].want, tbm_agent_settings_check(&s, N_MOT), cases[k].what);
        /* tbm_agent_init validates the same way (before touching the model) */
        TEST_ASSERT_EQUAL_INT_MESSAGE(cases[k].want, init_agent(&pool[0], 0, &s), cases[k].what);
    }
    /* valid corner cases */
    settings(&s, 2, TBM_MODE_SEQUENTIAL);
    s.horizon = 300;
    s.n_blocks = 1;
    s.block_len[0] = 300;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_check(&s, N_MOT));
    settings(&s, 2, TBM_MODE_SEQUENTIAL);
    s.qp_iterations = 5;
    s.qp_max_iterations = 0; /* the cap only matters with qp_iterations = 0 */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_check(&s, N_MOT));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_agent_settings_check(&s, 0));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_agent_settings_check(NULL, N_MOT));
}

/* An agent with more decision variables than TBM_MAX_NZ: TBM_ERR_SIZE. */
static void test_settings_nz_too_large(void)
{
#if TBM_MAX_MOTORS * TBM_MAX_BLOCKS > TBM_MAX_NZ
    tbm_agent_settings_t s;
    int i;
    const int n_blocks = TBM_MAX_NZ / TBM_MAX_MOTORS + 1; /* n_z = n * n_blocks > TBM_MAX_NZ */
    TEST_ASSERT_TRUE(n_blocks <= TBM_MAX_BLOCKS);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, TBM_MAX_MOTORS, 1, TBM_MODE_CENTRALIZED));
    s.n_blocks = n_blocks;
    for (i = 0; i < n_blocks; ++i) {
        s.block_len[i] = 1;
    }
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_agent_settings_check(&s, TBM_MAX_MOTORS));
    /* one block fewer fits when the variables do */
    s.n_blocks = TBM_MAX_NZ / TBM_MAX_MOTORS;
    if (s.n_blocks >= 1) {
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_check(&s, TBM_MAX_MOTORS));
    }
#else
    TEST_IGNORE_MESSAGE("TBM_MAX_NZ >= TBM_MAX_MOTORS * TBM_MAX_BLOCKS: no agent can exceed it");
#endif
}

static void test_init_and_coord_init_errors(void)
{
    tbm_agent_settings_t s, s2;
    tbm_agent_t *ptr[2];
    settings(&s, 2, TBM_MODE_SEQUENTIAL);
    TEST_ASSERT_EQUAL_INT(TBM_ERR_PARTITION, init_agent(&pool[0], 2, &s));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_PARTITION, init_agent(&pool[0], -1, &s));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_agent_init(&pool[0], cache_of(&pool[0]), 0, &params, &s, NULL));
    params.motor[1].k_t = -1.0;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_PARAM, init_agent(&pool[0], 0, &s));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_params_default(&params, N_MOT));
    params.motor[1].T_max_Nm = -1.0;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_LIMITS, init_agent(&pool[0], 0, &s));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_params_default(&params, 3)); /* settings are for 4 motors */
    s.agent_of_motor[3] = 7; /* ignored for 3 motors */
    TEST_ASSERT_EQUAL_INT(TBM_OK, init_agent(&pool[0], 0, &s));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_params_default(&params, N_MOT));

    settings(&s, 2, TBM_MODE_SEQUENTIAL);
    TEST_ASSERT_EQUAL_INT(TBM_OK, init_agent(&pool[0], 0, &s));
    TEST_ASSERT_EQUAL_INT(TBM_OK, init_agent(&pool[1], 1, &s));
    ptr[0] = &pool[0];
    ptr[1] = &pool[1];
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_init(&engine, ptr, 2, TBM_BUS_CLASSIC));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_coord_init(&engine, ptr, 2, (tbm_bus_kind_t)2));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_PARTITION, tbm_coord_init(&engine, ptr, 1, TBM_BUS_CLASSIC)); /* M = 2 settings */
    ptr[0] = &pool[1];
    ptr[1] = &pool[0];
    TEST_ASSERT_EQUAL_INT(TBM_ERR_PARTITION, tbm_coord_init(&engine, ptr, 2, TBM_BUS_CLASSIC)); /* ids out of order */
    settings(&s2, 2, TBM_MODE_PARALLEL);
    TEST_ASSERT_EQUAL_INT(TBM_OK, init_agent(&pool[2], 1, &s2));
    ptr[0] = &pool[0];
    ptr[1] = &pool[2];
    TEST_ASSERT_EQUAL_INT(TBM_ERR_CONFIG, tbm_coord_init(&engine, ptr, 2, TBM_BUS_CLASSIC)); /* mixed modes */
    memset(&pool[2], 0, sizeof(pool[2]));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, tbm_coord_init(&engine, ptr, 2, TBM_BUS_CLASSIC)); /* not initialised */
    ptr[1] = NULL;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_coord_init(&engine, ptr, 2, TBM_BUS_CLASSIC));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_coord_init(&engine, ptr, 0, TBM_BUS_CLASSIC));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_coord_init(&engine, ptr, TBM_BUS_MAX_AGENTS + 1, TBM_BUS_CLASSIC));
}

/* ---- call order and non-finite data ----------------------------------------------------------- */

/*
 * Hc U through the block sums (tbm_agent.c, hc_kron): with equal motors (the default) the coupling
 * map depends only on the blocks, for agents 0 and 1 of n = 4, M = 2, sequential and parallel; the
 * gradient f of the QP equals the dense Hc U of the same (stored) map up to the rounding of the two
 * sums (float 1e-4 of max |f|, double 1e-10); unequal motors (one k_t off by 1 %) fall back to dense.
 * The own Hessian is structured as well (tbm_qp.h: kron_m = the own motors per block).
 */
static void test_coupling_through_block_sums(void)
{
    static tbm_real_t f1[TBM_MAX_NZ], f2[TBM_MAX_NZ];
    const double tol = TBM_USE_DOUBLE ? 1e-10 : 1e-4;
    tbm_agent_settings_t s;
    tbm_meas_t m[2];
    int mode, id, i;
    meas_set(m);
    for (mode = 0; mode < 2; ++mode) {
        for (id = 0; id < 2; ++id) {
            tbm_agent_t *a = &pool[0];
            tbm_agent_cache_t *c;
            double fmax = 0.0, e = 0.0;
            settings(&s, 2, mode == 0 ? TBM_MODE_SEQUENTIAL : TBM_MODE_PARALLEL);
            TEST_ASSERT_EQUAL_INT(TBM_OK, init_agent(a, id, &s));
            c = (tbm_agent_cache_t *)(void *)cache_of(a)->bytes;
            TEST_ASSERT_EQUAL_INT(1, c->hc_kron);
            TEST_ASSERT_EQUAL_INT(2, c->qp.kron_m);
            TEST_ASSERT_EQUAL_INT(1, c->qp.kron_bw);
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_begin(a, &m[0]));
            for (i = 0; i < c->n_u; ++i) {
                Ubuf[i] = (tbm_real_t)(0.3 + 0.05 * (double)(i % 7));
            }
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_iterate(a, Ubuf, Uout));
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_last_qp(a, NULL, f1, NULL, NULL));
            c->hc_kron = 0; /* the dense product of the same map */
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_iterate(a, Ubuf, Uout));
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_last_qp(a, NULL, f2, NULL, NULL));
            for (i = 0; i < c->n_z; ++i) {
                fmax = fabs((double)f2[i]) > fmax ? fabs((double)f2[i]) : fmax;
                e = fabs((double)f1[i] - (double)f2[i]) > e ? fabs((double)f1[i] - (double)f2[i]) : e;
            }
            TEST_ASSERT_TRUE(fmax > 0.0);
            TEST_ASSERT_TRUE_MESSAGE(e <= tol * fmax, td_msg("mode %d agent %d: |f_kron - f_dense| = %.3g", mode, id, e));
        }
    }
    params.motor[3].k_t *= 1.01;
    settings(&s, 2, TBM_MODE_SEQUENTIAL);
    TEST_ASSERT_EQUAL_INT(TBM_OK, init_agent(&pool[0], 0, &s));
    TEST_ASSERT_EQUAL_INT(0, ((tbm_agent_cache_t *)(void *)cache_of(&pool[0])->bytes)->hc_kron);
}

static void test_out_of_order_calls(void)
{
    tbm_agent_settings_t s;
    tbm_agent_info_t info;
    tbm_meas_t m[2];
    tbm_real_t T[N_MOT];
    tbm_agent_t *a = &pool[0];
    int i;
    meas_set(m);
    for (i = 0; i < N_MOT; ++i) {
        T[i] = (tbm_real_t)700;
    }
    /* never initialised */
    memset(a, 0, sizeof(*a));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, tbm_agent_reset(a, &m[0]));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, tbm_agent_begin(a, &m[0]));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, tbm_agent_iterate(a, Ubuf, Uout));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, tbm_agent_commit(a, T));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, tbm_agent_first_torques(a, T));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, tbm_agent_info(a, &info));
    /* initialised: no iterate / commit / torques before a sample has begun */
    settings(&s, 2, TBM_MODE_SEQUENTIAL);
    TEST_ASSERT_EQUAL_INT(TBM_OK, init_agent(a, 0, &s));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_info(a, &info));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, tbm_agent_iterate(a, Ubuf, Uout));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, tbm_agent_commit(a, T));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, tbm_agent_first_torques(a, T));
    /* begin (with the implicit bumpless reset), iterate, commit */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_begin(a, &m[0]));
    memset(Ubuf, 0, sizeof(Ubuf));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_iterate(a, Ubuf, Uout));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_first_torques(a, T));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_commit(a, T));
    /* after commit: the sample is over */
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, tbm_agent_iterate(a, Ubuf, Uout));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, tbm_agent_commit(a, T));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_first_torques(a, T));
    /* NULL arguments */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_begin(a, &m[0]));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_agent_iterate(a, NULL, Uout)); /* SEQUENTIAL needs U */
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_agent_iterate(a, Ubuf, NULL));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_agent_commit(a, NULL));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_agent_begin(a, NULL));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_agent_reset(NULL, &m[0]));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_coord_step(NULL, &m[0], T, NULL));
}

static void test_nonfinite_measurement(void)
{
    tbm_agent_settings_t s;
    tbm_meas_t m[2], bad;
    tbm_real_t T[N_MOT];
    int field;
    meas_set(m);
    settings(&s, 2, TBM_MODE_SEQUENTIAL);
    make_engine(pool, &s);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_step(&engine, &m[0], T, NULL));
    for (field = 0; field < 4; ++field) {
        bad = m[0];
        switch (field) {
        case 0: bad.omega_p_rad_s[2] = (tbm_real_t)NAN; break;
        case 1: bad.omega_m_rad_s = (tbm_real_t)INFINITY; break;
        case 2: bad.load_Nm = (tbm_real_t)NAN; break;
        default: bad.omega_ref_rad_s = (tbm_real_t)-INFINITY; break;
        }
        /* the engine refuses it before the codec would send it as 0 */
        TEST_ASSERT_EQUAL_INT_MESSAGE(TBM_ERR_NUMERIC, tbm_coord_step(&engine, &bad, T, NULL), td_msg("field %d", field));
        TEST_ASSERT_EQUAL_INT(TBM_ERR_NUMERIC, tbm_agent_reset(&pool[1], &bad));
        TEST_ASSERT_EQUAL_INT(TBM_ERR_NUMERIC, tbm_agent_begin(&pool[1], &bad));
    }
    /* the controller still works after the rejected samples */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_step(&engine, &m[0], T, NULL));
    /* a non-finite applied torque is rejected by commit */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_begin(&pool[0], &m[0]));
    T[1] = (tbm_real_t)NAN;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NUMERIC, tbm_agent_commit(&pool[0], T));
}

/* ---- warm start ------------------------------------------------------------------------------- */

/*
 * tbm_agent_begin shifts the previous sequence by one sample: new block b (starting at sample
 * s_b) takes the old value at sample s_b + 1 (the last block keeps its own). By hand:
 *   default blocks 1,2,4,8,16,32,48,64,64,61: s_b + 1 = 1,2,4,8,16,32,64,112,176,240
 *       lie in old blocks 1,1,2,3,4,5,6,7,8,9
 *   blocks 1,1,1,2 (horizon 10, last block 3..9): s_b + 1 = 1,2,3,4 -> old blocks 1,2,3,3
 */
static void check_shift(const tbm_agent_settings_t *s, const int *src)
{
    tbm_meas_t m[2];
    tbm_real_t old[TBM_MAX_NZ];
    tbm_agent_t *a = &pool[0];
    int b, i, no;
    meas_set(m);
    TEST_ASSERT_EQUAL_INT(TBM_OK, init_agent(a, 1, s));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_reset(a, &m[0]));
    no = CACHE(a)->n_own;
    TEST_ASSERT_EQUAL_INT(2, no);
    for (b = 0; b < s->n_blocks; ++b) {
        for (i = 0; i < no; ++i) {
            old[b * no + i] = (tbm_real_t)(0.05 * (b + 1) + 0.001 * i);
            a->sol.z[b * no + i] = old[b * no + i];
        }
    }
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_begin(a, &m[0]));
    for (b = 0; b < s->n_blocks; ++b) {
        for (i = 0; i < no; ++i) {
            TEST_ASSERT_TRUE_MESSAGE(a->sol.z[b * no + i] == old[src[b] * no + i],
                                     td_msg("block %d motor %d: %g, want old block %d", b, i, (double)a->sol.z[b * no + i],
                                            src[b]));
        }
    }
}

static void test_warm_start_shift(void)
{
    static const int src_default[10] = {1, 1, 2, 3, 4, 5, 6, 7, 8, 9};
    static const int src_short[4] = {1, 2, 3, 3};
    tbm_agent_settings_t s;
    settings(&s, 2, TBM_MODE_SEQUENTIAL);
    check_shift(&s, src_default);
    s.horizon = 10;
    s.n_blocks = 4;
    s.block_len[0] = s.block_len[1] = s.block_len[2] = 1;
    s.block_len[3] = 2;
    check_shift(&s, src_short);
}

/* Bumpless reset: model at the equilibrium of docs/controller.md, u(k-1) and the warm start at its
 * torque; the first step at that equilibrium (reference = speed) then applies the same torque.
 * Tolerance: float 0.01 N m (the QP floor ~ cond 33 x u 6e-8 x T_max 1500 = 3e-3 N m); double
 * 1e-6 N m (warm start exactly at the unconstrained optimum). */
static void test_reset_is_bumpless(void)
{
    tbm_agent_settings_t s;
    tbm_meas_t m[2];
    tbm_real_t T[N_MOT];
    double x[TBM_MAX_NX];
    const double tol = TBM_USE_DOUBLE ? 1e-6 : 1e-2;
    double u;
    int i, mode;
    meas_set(m);
    u = lp_equilibrium(&params, W0, LOAD, x);
    for (mode = 0; mode < (int)TBM_MODE_COUNT_; ++mode) {
        settings(&s, mode == TBM_MODE_CENTRALIZED ? 1 : 2, (tbm_mode_t)mode);
        make_controller(&coord[0], pool, &s);
        TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_reset(&coord[0], &m[0]));
        if (mode != TBM_MODE_DECENTRALIZED) { /* a decentralized model sees only its own motors */
            for (i = 0; i < CACHE(&pool[0])->n_x; ++i) {
                TEST_ASSERT_DOUBLE_WITHIN(1e-5 * (fabs(x[i]) + 1e-3), x[i], (double)WORK(&pool[0])->x_pred[i]);
            }
        }
        TEST_ASSERT_DOUBLE_WITHIN(1e-4, u, (double)WORK(&pool[0])->u_prev_Nm[0]);
        TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_step(&coord[0], &m[0], T, NULL));
        for (i = 0; i < N_MOT; ++i) {
            TEST_ASSERT_DOUBLE_WITHIN_MESSAGE(tol, u, (double)T[i], td_msg("%s motor %d", tbm_mode_str((tbm_mode_t)mode), i));
        }
    }
}

/* ---- modes against each other ----------------------------------------------------------------- */

/* Two samples (reset at m[0], then m[0] and m[1]); torques of both samples into T (2 x n). */
static void run_meas_set(oracle_t *c, tbm_real_t *T, tbm_coord_info_t *info)
{
    tbm_meas_t m[2];
    meas_set(m);
    TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_reset(c, &m[0]));
    TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_step(c, &m[0], T, &info[0]));
    TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_step(c, &m[1], T + N_MOT, &info[1]));
}

/*
 * Algorithm 1 with p_max = 200 and eps = 0 is block coordinate descent on the centralised
 * (convex, box-separable) objective, so it converges to the centralised optimum. Both solve their
 * QPs to eps = 1e-10. Tolerance: double 1e-6 N m (measured ~1e-12); float 0.01 N m: the float
 * QP floor is ~ cond(H) 33 x u 6e-8 x T_max 1500 = 3e-3 N m (measured 6e-4).
 */
static void test_sequential_converges_to_centralized(void)
{
    tbm_agent_settings_t sc, ss;
    tbm_real_t Tc[2 * N_MOT], Ts[2 * N_MOT];
    tbm_coord_info_t ic[2], is[2];
    const double tol = TBM_USE_DOUBLE ? 1e-6 : 1e-2;
    double dmax = 0.0;
    int i;
    settings(&sc, 1, TBM_MODE_CENTRALIZED);
    sc.qp_accuracy = 1e-10;
    sc.qp_max_iterations = 100000;
    settings(&ss, 2, TBM_MODE_SEQUENTIAL);
    ss.qp_accuracy = 1e-10;
    ss.qp_max_iterations = 100000;
    ss.max_iterations = 200;
    ss.conv_tol_Nm = 0.0;
    make_controller(&coord[0], &pool[0], &sc);
    make_controller(&coord[1], &pool[1], &ss);
    run_meas_set(&coord[0], Tc, ic);
    run_meas_set(&coord[1], Ts, is);
    for (i = 0; i < 2 * N_MOT; ++i) {
        const double d = fabs((double)Tc[i] - (double)Ts[i]);
        dmax = d > dmax ? d : dmax;
        TEST_ASSERT_DOUBLE_WITHIN_MESSAGE(tol, (double)Tc[i], (double)Ts[i], td_msg("torque %d", i));
    }
    printf("sequential (p_max 200) vs centralized: max |dT| = %.3g N m; iterations used %d, %d\n", dmax,
           is[0].iterations_used, is[1].iterations_used);
    /* the step sample moves the torques (the comparison is not of two constants) */
    TEST_ASSERT_TRUE((double)Tc[N_MOT] - (double)Tc[0] > 50.0);
    TEST_ASSERT_TRUE(is[1].iterations_used >= 2 && is[1].iterations_used <= 200);
    /* one agent: the second iteration only confirms the first (change <= eps = 0.1 N m) */
    TEST_ASSERT_TRUE(ic[1].iterations_used <= 2 && ic[1].converged);
}

/* SEQUENTIAL with M = 1 is CENTRALIZED: bit-identical torques over a closed loop. */
static void test_sequential_one_agent_equals_centralized(void)
{
    tbm_agent_settings_t sc, ss;
    tbm_real_t Tc[N_MOT], Ts[N_MOT];
    tbm_meas_t m;
    double x[TBM_MAX_NX];
    int k, i;
    build_plant();
    settings(&sc, 1, TBM_MODE_CENTRALIZED);
    settings(&ss, 1, TBM_MODE_SEQUENTIAL);
    make_controller(&coord[0], &pool[0], &sc);
    make_controller(&coord[1], &pool[1], &ss);
    lp_equilibrium(&params, W0, LOAD, x);
    lp_measure(params.n_motors, x, LOAD, W0, &m);
    TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_reset(&coord[0], &m));
    TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_reset(&coord[1], &m));
    for (k = 0; k < 40; ++k) {
        lp_measure(params.n_motors, x, LOAD, k < 5 ? W0 : 4.6, &m);
        TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_step(&coord[0], &m, Tc, NULL));
        TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_step(&coord[1], &m, Ts, NULL));
        for (i = 0; i < N_MOT; ++i) {
            TEST_ASSERT_TRUE_MESSAGE(Tc[i] == Ts[i], td_msg("k=%d motor %d: %.9g vs %.9g", k, i, (double)Tc[i], (double)Ts[i]));
        }
        lp_step(&plant, x, Tc, LOAD);
    }
}

/* PARALLEL and DECENTRALIZED run on the measurement set and give torques within the limits,
 * PARALLEL close to SEQUENTIAL (same objective; Jacobi with the default p_max 3). */
static void test_parallel_and_decentralized_run(void)
{
    tbm_agent_settings_t s;
    tbm_real_t T[3][2 * N_MOT];
    tbm_coord_info_t info[2];
    static const tbm_mode_t modes[3] = {TBM_MODE_SEQUENTIAL, TBM_MODE_PARALLEL, TBM_MODE_DECENTRALIZED};
    int j, i;
    for (j = 0; j < 3; ++j) {
        settings(&s, 2, modes[j]);
        make_controller(&coord[0], pool, &s);
        run_meas_set(&coord[0], T[j], info);
        for (i = 0; i < 2 * N_MOT; ++i) {
            TEST_ASSERT_TRUE(isfinite(T[j][i]) && T[j][i] >= (tbm_real_t)0 && T[j][i] <= (tbm_real_t)1500);
        }
        TEST_ASSERT_TRUE(info[1].iterations_used >= 1 && info[1].iterations_used <= s.max_iterations);
        TEST_ASSERT_TRUE(!info[1].converged || info[1].conv_residual_Nm <= (tbm_real_t)s.conv_tol_Nm);
        TEST_ASSERT_TRUE(info[1].converged || info[1].iterations_used == s.max_iterations);
        printf("%s: torques after the step %.2f %.2f %.2f %.2f N m, %d iterations\n", tbm_mode_str(modes[j]),
               (double)T[j][4], (double)T[j][5], (double)T[j][6], (double)T[j][7], info[1].iterations_used);
    }
    /* the reference step raises every torque in every mode */
    for (j = 0; j < 3; ++j) {
        for (i = 0; i < N_MOT; ++i) {
            TEST_ASSERT_TRUE(T[j][N_MOT + i] > T[j][i] + (tbm_real_t)10);
        }
    }
}

/*
 * Limits: 150 samples of the closed loop on the linear model for each mode with R = 1e-3 and a
 * big reference programme (4 -> 6 rad/s at k = 5, -> 1 rad/s at k = 70): every applied torque
 * stays in [T_min, T_max] = [0, 1500] N m exactly (the QP clamps scaled torques to [0, 1] and
 * 1500 z is monotone in z), and both limits are reached (the test saturates).
 */
static void test_limits_met_in_closed_loop_all_modes(void)
{
    int mode;
    build_plant();
    for (mode = 0; mode < (int)TBM_MODE_COUNT_; ++mode) {
        tbm_agent_settings_t s;
        tbm_real_t T[N_MOT];
        tbm_meas_t m;
        double x[TBM_MAX_NX];
        int k, i, at_max = 0, at_min = 0;
        settings(&s, mode == TBM_MODE_CENTRALIZED ? 1 : 2, (tbm_mode_t)mode);
        s.r_du = 1e-3;
        make_controller(&coord[0], pool, &s);
        lp_equilibrium(&params, W0, LOAD, x);
        lp_measure(params.n_motors, x, LOAD, W0, &m);
        TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_reset(&coord[0], &m));
        for (k = 0; k < 150; ++k) {
            lp_measure(params.n_motors, x, LOAD, k < 5 ? W0 : (k < 70 ? 6.0 : 1.0), &m);
            TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_step(&coord[0], &m, T, NULL));
            for (i = 0; i < N_MOT; ++i) {
                TEST_ASSERT_TRUE_MESSAGE(T[i] >= (tbm_real_t)0 && T[i] <= (tbm_real_t)1500,
                                         td_msg("%s k=%d motor %d: %.9g N m", tbm_mode_str((tbm_mode_t)mode), k, i,
                                                (double)T[i]));
                at_max += T[i] == (tbm_real_t)1500;
                at_min += T[i] == (tbm_real_t)0;
            }
            lp_step(&plant, x, T, LOAD);
        }
        TEST_ASSERT_TRUE_MESSAGE(at_max > 0 && at_min > 0,
                                 td_msg("%s: limits never reached (%d at max, %d at min)", tbm_mode_str((tbm_mode_t)mode),
                                        at_max, at_min));
    }
}

/* Per-motor limits: T_min = 100 N m and different T_max per motor (scaling u = T / T_max per
 * motor); the same saturating programme keeps every motor within its own [T_min, T_max]. */
static void test_per_motor_limits_met(void)
{
    static const double tmax[N_MOT] = {1400.0, 1500.0, 1500.0, 1600.0};
    tbm_agent_settings_t s;
    tbm_real_t T[N_MOT];
    tbm_meas_t m;
    double x[TBM_MAX_NX];
    int k, i, at_max[N_MOT] = {0}, at_min = 0;
    for (i = 0; i < N_MOT; ++i) {
        params.motor[i].T_min_Nm = 100.0;
        params.motor[i].T_max_Nm = tmax[i];
    }
    build_plant();
    settings(&s, 2, TBM_MODE_SEQUENTIAL);
    s.r_du = 1e-3;
    make_controller(&coord[0], pool, &s);
    lp_equilibrium(&params, W0, LOAD, x);
    lp_measure(params.n_motors, x, LOAD, W0, &m);
    TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_reset(&coord[0], &m));
    for (k = 0; k < 150; ++k) {
        lp_measure(params.n_motors, x, LOAD, k < 5 ? W0 : (k < 70 ? 6.0 : 1.0), &m);
        TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_step(&coord[0], &m, T, NULL));
        for (i = 0; i < N_MOT; ++i) {
            /* T = T_max z with z in [T_min/T_max, 1]: at most one rounding outside, hence 1e-4 N m */
            TEST_ASSERT_TRUE_MESSAGE((double)T[i] >= 100.0 - 1e-4 && (double)T[i] <= tmax[i] + 1e-4,
                                     td_msg("k=%d motor %d: %.9g N m", k, i, (double)T[i]));
            at_max[i] += fabs((double)T[i] - tmax[i]) <= 1e-4;
            at_min += fabs((double)T[i] - 100.0) <= 1e-4;
        }
        lp_step(&plant, x, T, LOAD);
    }
    for (i = 0; i < N_MOT; ++i) {
        TEST_ASSERT_TRUE_MESSAGE(at_max[i] > 0, td_msg("motor %d never at its T_max", i));
    }
    TEST_ASSERT_TRUE(at_min > 0);
}

/* Agents minimising different objectives (another horizon and block layout of the same count)
 * have different configuration hashes: the engine refuses them, as a node on the bus would. */
static void test_coord_init_rejects_mixed_horizon_or_blocks(void)
{
    tbm_agent_settings_t s0, s1;
    tbm_agent_t *ptr[2];
    settings(&s0, 2, TBM_MODE_SEQUENTIAL);
    s1 = s0;
    s1.horizon = 250;
    s1.block_len[9] = 11; /* blocks still fit: 239 + 11 = 250 */
    TEST_ASSERT_EQUAL_INT(TBM_OK, init_agent(&pool[0], 0, &s0));
    TEST_ASSERT_EQUAL_INT(TBM_OK, init_agent(&pool[1], 1, &s1));
    ptr[0] = &pool[0];
    ptr[1] = &pool[1];
    TEST_ASSERT_EQUAL_INT_MESSAGE(TBM_ERR_CONFIG, tbm_coord_init(&engine, ptr, 2, TBM_BUS_CLASSIC),
                                  "agents with different horizons / block layouts accepted");
}

/*
 * The engine (the nodes over the protocol's codec) against the oracle (exact sequences): the same
 * closed loop with a reference step, both fed the measurements of the oracle's plant. They differ
 * only by the quantisation of the frames: measurements (omega_m 1e-3 rad/s, omega_p 2e-3 rad/s,
 * T_L 500 N m per bit), sequences (T_max / 65535) and setpoints (0.05 N m). The bound of
 * docs/protocol.md for the first torques is 1.16 N m; measured far below it.
 */
static void test_engine_equals_the_oracle_within_quantisation(void)
{
    static const tbm_mode_t modes[3] = {TBM_MODE_SEQUENTIAL, TBM_MODE_PARALLEL, TBM_MODE_DECENTRALIZED};
    int j;
    build_plant();
    for (j = 0; j < 3; ++j) {
        tbm_agent_settings_t s;
        tbm_real_t To[N_MOT], Te[N_MOT];
        tbm_coord_info_t info;
        tbm_meas_t m;
        double x[TBM_MAX_NX];
        double worst = 0.0;
        int k, i;
        settings(&s, 2, modes[j]);
        make_controller(&coord[0], &pool[0], &s);
        make_engine(&pool[2], &s);
        lp_equilibrium(&params, W0, LOAD, x);
        lp_measure(params.n_motors, x, LOAD, W0, &m);
        TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_reset(&coord[0], &m));
        for (k = 0; k < 60; ++k) {
            lp_measure(params.n_motors, x, LOAD, k < 5 ? W0 : 4.2, &m);
            TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_step(&coord[0], &m, To, NULL));
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_step(&engine, &m, Te, &info));
            TEST_ASSERT_TRUE(info.iterations_used >= 1 && info.iterations_used <= s.max_iterations);
            for (i = 0; i < N_MOT; ++i) {
                const double d = fabs((double)To[i] - (double)Te[i]);
                worst = d > worst ? d : worst;
            }
            lp_step(&plant, x, To, LOAD);
        }
        printf("%s: engine vs oracle, max |dT| = %.3g N m\n", tbm_mode_str(modes[j]), worst);
        TEST_ASSERT_TRUE_MESSAGE(worst <= 1.16, tbm_mode_str(modes[j]));
        TEST_ASSERT_TRUE(worst > 0.0); /* the codec does quantise: the comparison is not of one path */
    }
}

/* ---- iteration counts and info ------------------------------------------------------------------ */

static void test_qp_iterations_follow_the_bound(void)
{
    tbm_agent_settings_t s;
    tbm_agent_info_t info;
    tbm_meas_t m[2];
    tbm_real_t T[N_MOT];
    long b4 = 0;
    int i;
    meas_set(m);
    /* default accuracy: the bound (55 for n = 4, M = 2) is below the cap of 1000 */
    settings(&s, 2, TBM_MODE_SEQUENTIAL);
    make_controller(&coord[0], pool, &s);
    for (i = 0; i < 2; ++i) {
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_info(&pool[i], &info));
        TEST_ASSERT_TRUE(info.bound_iterations > 0 && info.bound_iterations < s.qp_max_iterations);
        TEST_ASSERT_EQUAL_INT((int)info.bound_iterations, info.qp_iterations);
        TEST_ASSERT_EQUAL_INT(1, info.certified);
        b4 = info.bound_iterations;
    }
    TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_reset(&coord[0], &m[0]));
    TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_step(&coord[0], &m[1], T, NULL));
    TEST_ASSERT_EQUAL_INT(CACHE(&pool[0])->qp.bound_iterations, WORK(&pool[0])->qp_sol.iterations);
    TEST_ASSERT_EQUAL_INT(TBM_QP_CERTIFIED, pool[0].sol.qp_status);
    /* qp_online: the count the warm start certifies, at most the bound (tbm_qp.h) */
    s.qp_online = 1;
    make_controller(&coord[0], pool, &s);
    TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_reset(&coord[0], &m[0]));
    TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_step(&coord[0], &m[1], T, NULL));
    for (i = 0; i < 2; ++i) {
        TEST_ASSERT_TRUE(WORK(&pool[i])->qp_sol.iterations <= CACHE(&pool[i])->qp.bound_iterations);
        TEST_ASSERT_EQUAL_INT(TBM_QP_CERTIFIED, pool[i].sol.qp_status);
    }
    printf("test_qp_iterations_follow_the_bound: online, the last solves ran %d and %d of %d iterations\n",
           WORK(&pool[0])->qp_sol.iterations, WORK(&pool[1])->qp_sol.iterations, CACHE(&pool[0])->qp.bound_iterations);
    /* ... and stops at a cap below what its warm start needs (this sample's need, printed above, is
     * above 5), uncertified */
    s.qp_max_iterations = 5;
    make_controller(&coord[0], pool, &s);
    TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_reset(&coord[0], &m[0]));
    TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_step(&coord[0], &m[1], T, NULL));
    TEST_ASSERT_EQUAL_INT(5, WORK(&pool[1])->qp_sol.iterations);
    TEST_ASSERT_EQUAL_INT(TBM_QP_UNCERTIFIED, pool[1].sol.qp_status);
    s.qp_online = 2;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_agent_settings_check(&s, N_MOT));
    s.qp_online = 0;
    /* the cap wins when it is lower */
    s.qp_max_iterations = 20;
    make_controller(&coord[0], pool, &s);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_info(&pool[0], &info));
    TEST_ASSERT_EQUAL_INT(20, info.qp_iterations);
    TEST_ASSERT_EQUAL_INT(0, info.certified);
    TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_reset(&coord[0], &m[0]));
    TEST_ASSERT_EQUAL_INT(TBM_OK, oracle_step(&coord[0], &m[1], T, NULL));
    TEST_ASSERT_EQUAL_INT(20, WORK(&pool[1])->qp_sol.iterations);
    TEST_ASSERT_EQUAL_INT(TBM_QP_UNCERTIFIED, pool[1].sol.qp_status);
    /* a fixed count overrides the bound */
    s.qp_iterations = 7;
    make_controller(&coord[0], pool, &s);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_info(&pool[0], &info));
    TEST_ASSERT_EQUAL_INT(7, info.qp_iterations);
    /* a tighter accuracy raises the bound: b(1e-4) = ceil(x) -> b(1e-8) = ceil(2x) in [2 b - 1, 2 b] */
    settings(&s, 2, TBM_MODE_SEQUENTIAL);
    s.qp_accuracy = 1e-8;
    make_controller(&coord[0], pool, &s);
    {
        tbm_agent_info_t i8;
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_info(&pool[0], &i8));
        TEST_ASSERT_EQUAL_INT((int)tbm_qp_iteration_bound(i8.L, i8.mu, 1e-8), (int)i8.bound_iterations);
        TEST_ASSERT_TRUE(i8.bound_iterations >= 2 * b4 - 1 && i8.bound_iterations <= 2 * b4);
    }
}

/* ---- a cache made elsewhere (tools/gen_cache.py writes the bytes of a cache as const data) ------- */

static tbm_agent_cache_mem_t copied[2];

/*
 * Agents attached to byte copies of caches that tbm_agent_init made (as a target image attaches
 * the generated ones) run the closed loop exactly as the agents that own the caches: bit for bit
 * through the engine. A cache of another layout, or bytes that are no cache, are refused.
 */
static void test_attached_copy_of_a_cache_runs_identically(void)
{
    tbm_agent_settings_t s;
    tbm_agent_t *ptr[2];
    tbm_real_t Tb[N_MOT], Ta[N_MOT];
    tbm_meas_t m;
    double x[TBM_MAX_NX];
    tbm_agent_cache_t *c;
    tbm_coord_t *e2 = &coord_b;
    int k, i;
    build_plant();
    settings(&s, 2, TBM_MODE_SEQUENTIAL);
    make_engine(pool, &s); /* pool[0..1] built (tbm_agent_init) */
    memcpy(copied, pool_cache, sizeof(copied));
    for (i = 0; i < 2; ++i) {
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_attach_mem(&pool[2 + i], &copied[i]));
        TEST_ASSERT_EQUAL_INT(TBM_AGENT_BUILT, tbm_agent_state(&pool[2 + i]));
        TEST_ASSERT_EQUAL_MEMORY(&pool[i].settings, &pool[2 + i].settings, sizeof(s));
        ptr[i] = &pool[2 + i];
    }
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_init(e2, ptr, 2, TBM_BUS_CLASSIC));
    lp_equilibrium(&params, W0, LOAD, x);
    for (k = 0; k < 40; ++k) {
        lp_measure(params.n_motors, x, LOAD, k < 5 ? W0 : 4.6, &m);
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_step(&engine, &m, Tb, NULL));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_step(e2, &m, Ta, NULL));
        TEST_ASSERT_EQUAL_MEMORY(Tb, Ta, sizeof(Tb));
        lp_step(&plant, x, Tb, LOAD);
    }
    /* another build's layout */
    c = (tbm_agent_cache_t *)(void *)copied[0].bytes;
    c->layout ^= 1u;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_CONFIG, tbm_agent_attach_mem(&pool[2], &copied[0]));
    TEST_ASSERT_EQUAL_INT(TBM_AGENT_NONE, tbm_agent_state(&pool[2]));
    c->layout ^= 1u;
    /* the right layout word on memory that is no cache of this agent */
    c->id = 7;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_CONFIG, tbm_agent_attach_mem(&pool[2], &copied[0]));
    c->id = 0;
    c->qp.n = c->n_z + 1;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_CONFIG, tbm_agent_attach_mem(&pool[2], &copied[0]));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_agent_attach_mem(&pool[2], NULL));
    memset(&copied[1], 0, sizeof(copied[1]));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_CONFIG, tbm_agent_attach_mem(&pool[2], &copied[1]));
}

static void test_agent_info(void)
{
    tbm_agent_settings_t s;
    tbm_agent_info_t info;
    int mode;
    for (mode = 0; mode < (int)TBM_MODE_COUNT_; ++mode) {
        const int M = mode == TBM_MODE_CENTRALIZED ? 1 : 2;
        int i, a;
        settings(&s, M, (tbm_mode_t)mode);
        make_controller(&coord[0], pool, &s);
        for (a = 0; a < M; ++a) {
            const tbm_qp_cache_t *q = &CACHE(&pool[a])->qp;
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_info(&pool[a], &info));
            TEST_ASSERT_EQUAL_INT((N_MOT / M) * 10, info.n_z);
            TEST_ASSERT_EQUAL_INT(info.n_z, CACHE(&pool[a])->n_z);
            TEST_ASSERT_EQUAL_INT(N_MOT * 10, CACHE(&pool[a])->n_u);
            TEST_ASSERT_EQUAL_INT(a * info.n_z, CACHE(&pool[a])->offset);
            /* L and mu bracket the spectrum of the scaled Hessian S H S (tbm_qp.h), lambda_min and
             * lambda_max that of H; the diagonals lie within them */
            TEST_ASSERT_TRUE(info.mu > 0.0 && info.mu <= info.L);
            for (i = 0; i < info.n_z; ++i) {
                const double h = (double)q->H[i * info.n_z + i];
                const double hs = h / (double)q->metric[i];
                TEST_ASSERT_TRUE(h <= q->lambda_max * (1.0 + 1e-6) && h >= q->lambda_min * (1.0 - 1e-6));
                TEST_ASSERT_TRUE(hs <= info.L * (1.0 + 1e-6) && hs >= info.mu * (1.0 - 1e-6));
            }
            TEST_ASSERT_DOUBLE_WITHIN(1e-12 * info.condition, q->lambda_max / q->lambda_min, info.condition);
            TEST_ASSERT_TRUE(info.condition >= 1.0);
            TEST_ASSERT_EQUAL_INT((int)tbm_qp_iteration_bound(info.L, info.mu, 1e-4), (int)info.bound_iterations);
            TEST_ASSERT_EQUAL_INT(info.qp_iterations >= info.bound_iterations, info.certified);
        }
    }
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_agent_info(&pool[0], NULL));
}

/* ---- the QP is the documented objective -------------------------------------------------------- */

static tbm_model_t pred_model;

/* What the prediction of one sample needs (all double). */
typedef struct {
    double x0[TBM_MAX_NX];        /* model state after begin */
    double load;                  /* T_L, N m */
    double ref;                   /* omega_ref, rad/s */
    double d_p[TBM_MAX_MOTORS];   /* output corrections (31) of the pinion speeds */
    double d_m;                   /* output correction of omega_m */
    double uprev[TBM_MAX_MOTORS]; /* u(k-1), N m */
    const double *P;              /* terminal weight (n_x x n_x) or NULL */
    double x_ss[TBM_MAX_NX];      /* terminal target */
} pred_t;

/*
 * The objective of tbm_agent.h, evaluated by simulating the prediction in double over the global
 * sequence U (scaled torques, the agents' layout): tracking, input moves, torque sharing,
 * motor-speed sync and the terminal cost. Motors that the agent does not see (DECENTRALIZED) have
 * no input and take no part in the means.
 */
static double objective(const tbm_agent_t *a, const double *U, const pred_t *pr)
{
    const tbm_agent_settings_t *s = &a->settings;
    const tbm_agent_cache_t *c = CACHE(a);
    const int n = c->n_motors, nx = c->n_x, N = s->n_blocks;
    int idx[TBM_MAX_MOTORS][TBM_MAX_BLOCKS];
    double x[TBM_MAX_NX], xn[TBM_MAX_NX], u[TBM_MAX_MOTORS];
    double J = 0.0;
    int g, t, b, m, r, k, start_next, nvis = 0;
    for (g = 0; g < c->n_u; ++g) {
        idx[c->u_motor[g]][c->u_block[g]] = g;
    }
    for (m = 0; m < n; ++m) {
        nvis += c->visible[m];
    }
    memcpy(x, pr->x0, (size_t)nx * sizeof(double));
    b = 0;
    start_next = s->block_len[0];
    for (t = 0; t < s->horizon; ++t) {
        double w, mean = 0.0;
        if (t >= start_next && b < N - 1) {
            ++b;
            start_next += s->block_len[b];
        }
        for (m = 0; m < n; ++m) {
            u[m] = c->visible[m] ? (double)c->T_max_Nm[m] * U[idx[m][b]] : 0.0;
        }
        for (r = 0; r < nx; ++r) {
            double acc = pred_model.E[r] * pr->load;
            for (k = 0; k < nx; ++k) {
                acc += pred_model.A[r * nx + k] * x[k];
            }
            for (k = 0; k < n; ++k) {
                acc += pred_model.B[r * n + k] * u[k];
            }
            xn[r] = acc;
        }
        memcpy(x, xn, (size_t)nx * sizeof(double));
        w = x[TBM_X_OMEGA_M(n)] + pr->d_m - pr->ref;
        J += s->q_track * w * w;
        for (m = 0; m < n; ++m) {
            mean += c->visible[m] ? (x[TBM_X_OMEGA_P(n, m)] + pr->d_p[m]) / c->i_m[m] : 0.0;
        }
        mean /= (double)nvis;
        for (m = 0; m < n; ++m) {
            if (c->visible[m]) {
                const double d = (x[TBM_X_OMEGA_P(n, m)] + pr->d_p[m]) / c->i_m[m] - mean;
                J += s->w_sync * d * d;
            }
        }
    }
    if (pr->P != NULL) {
        for (r = 0; r < nx; ++r) {
            for (k = 0; k < nx; ++k) {
                J += (x[r] - pr->x_ss[r]) * pr->P[r * nx + k] * (x[k] - pr->x_ss[k]);
            }
        }
    }
    for (b = 0; b < N; ++b) {
        double mean = 0.0;
        for (m = 0; m < n; ++m) {
            mean += c->visible[m] ? U[idx[m][b]] : 0.0;
        }
        mean /= (double)nvis;
        for (m = 0; m < n; ++m) {
            double prev, d;
            if (!c->visible[m]) {
                continue;
            }
            prev = b == 0 ? pr->uprev[m] / (double)c->T_max_Nm[m] : U[idx[m][b - 1]];
            d = U[idx[m][b]] - prev;
            J += s->r_du * d * d;
            d = U[idx[m][b]] - mean;
            J += s->w_share * d * d;
        }
    }
    return J;
}

/* Terminal target of (37): the model's equilibrium at w* = ref - d_m with equal torques on the
 * visible motors (docs/controller.md), theta_m = 0 (P does not see the common rotation). */
static void terminal_target(const tbm_agent_t *a, pred_t *pr)
{
    const tbm_agent_cache_t *c = CACHE(a);
    const int n = c->n_motors;
    const double w = pr->ref - pr->d_m;
    double num = 0.0, den = params.b_m, u;
    int i;
    for (i = 0; i < n; ++i) {
        const tbm_motor_params_t *m = &params.motor[i];
        const double b = m->b_d * m->q * m->q + m->b_c;
        den += c->i_m[i] * c->i_m[i] * b;
        num += c->visible[i] ? c->i_m[i] * m->q : 0.0;
    }
    u = (den * w + pr->load) / num;
    memset(pr->x_ss, 0, sizeof(pr->x_ss));
    for (i = 0; i < n; ++i) {
        const tbm_motor_params_t *m = &params.motor[i];
        const double b = m->b_d * m->q * m->q + m->b_c;
        pr->x_ss[TBM_X_THETA_P(n, i)] = ((c->visible[i] ? m->q * u : 0.0) - b * c->i_m[i] * w) / m->k_t;
        pr->x_ss[TBM_X_OMEGA_P(n, i)] = c->i_m[i] * w;
    }
    pr->x_ss[TBM_X_OMEGA_M(n)] = w;
}

/*
 * For agents of several modes and options, after begin (perturbed measurement, reference step),
 * at an arbitrary sequence U: the QP gradient H z + f0 + Hc U built from the agent's precomputed
 * maps equals the gradient of the documented objective over the own variables (central
 * differences of the simulated J, exact for a quadratic up to rounding). Terms that do not depend
 * on the own variables (moves of other agents' motors) are harmless in J. Tolerance relative to
 * the sum of the magnitudes of the gradient's terms: double 1e-8 (measured 1e-13 .. 4e-11, the
 * latter with the terminal cost, whose large P makes J large and its differences less exact),
 * float 1e-5 (the maps are rounded to float; measured 4e-8 .. 1e-7).
 */
static void test_qp_is_the_documented_objective(void)
{
    static const struct {
        tbm_mode_t mode;
        int M, agent;
        double w_sync, a_side;
        int terminal;
    } cases[] = {
        {TBM_MODE_CENTRALIZED, 1, 0, 0.0, 1.0, 0},   {TBM_MODE_SEQUENTIAL, 2, 1, 0.0, 1.0, 0},
        {TBM_MODE_DECENTRALIZED, 2, 0, 0.0, 1.0, 0}, {TBM_MODE_SEQUENTIAL, 2, 0, 0.5, 0.3, 0},
        {TBM_MODE_CENTRALIZED, 1, 0, 0.0, 1.0, 1},   {TBM_MODE_DECENTRALIZED, 2, 1, 0.2, 0.0, 1},
    };
    static double U[TBM_MAX_NU], Up[TBM_MAX_NU];
    static pred_t pr;
    const double rel = TBM_USE_DOUBLE ? 1e-8 : 1e-5;
    size_t cs;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_model_build(&pred_model, &params, 0.01, &plant_work));
    for (cs = 0; cs < sizeof(cases) / sizeof(cases[0]); ++cs) {
        tbm_agent_settings_t s;
        tbm_agent_t *ptr[2];
        tbm_meas_t m[2];
        tbm_agent_t *a;
        double gmax = 0.0, emax = 0.0, e_m = 0.0, mean_p = 0.0;
        int i, j, r, n, nz, nu, off;
        meas_set(m);
        settings(&s, cases[cs].M, cases[cs].mode);
        s.w_sync = cases[cs].w_sync;
        s.correction_motor_side = cases[cs].a_side;
        s.terminal_cost = cases[cs].terminal;
        /* the agent under test is initialised last, so build.P holds its terminal weight */
        for (i = 0; i < s.n_agents; ++i) {
            const int id = (cases[cs].agent + 1 + i) % s.n_agents;
            TEST_ASSERT_EQUAL_INT(TBM_OK, init_agent(&pool[id], id, &s));
        }
        for (i = 0; i < s.n_agents; ++i) {
            ptr[i] = &pool[i];
        }
        for (i = 0; i < s.n_agents; ++i) {
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_reset(ptr[i], &m[0]));
        }
        a = &pool[cases[cs].agent];
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_begin(a, &m[1]));
        n = CACHE(a)->n_motors;
        nz = CACHE(a)->n_z;
        nu = CACHE(a)->n_u;
        off = CACHE(a)->offset;
        memset(&pr, 0, sizeof(pr));
        for (i = 0; i < CACHE(a)->n_x; ++i) {
            pr.x0[i] = (double)WORK(a)->x_pred[i];
        }
        pr.load = (double)m[1].load_Nm;
        pr.ref = (double)m[1].omega_ref_rad_s;
        /* corrections of (31): d_p,i = e_p,i; d_m = (1 - a) e_m + a mean_i e_p,i / i_m,i (gain 1) */
        for (i = 0; i < n; ++i) {
            pr.uprev[i] = (double)WORK(a)->u_prev_Nm[i];
            pr.d_p[i] = (double)m[1].omega_p_rad_s[i] - pr.x0[TBM_X_OMEGA_P(n, i)];
            mean_p += pr.d_p[i] / (CACHE(a)->i_m[i] * (double)n);
        }
        e_m = (double)m[1].omega_m_rad_s - pr.x0[TBM_X_OMEGA_M(n)];
        pr.d_m = (1.0 - cases[cs].a_side) * e_m + cases[cs].a_side * mean_p;
        if (cases[cs].terminal) {
            pr.P = build.P;
            terminal_target(a, &pr);
        }
        for (j = 0; j < nu; ++j) {
            U[j] = 0.3 + 0.4 * fmod(0.37 * (double)j, 1.0);
        }
        for (r = 0; r < nz; ++r) {
            const double h = 0.25; /* central differences are exact for a quadratic: h only scales rounding */
            double fd, qg, scale = 0.0;
            memcpy(Up, U, (size_t)nu * sizeof(double));
            Up[off + r] = U[off + r] + h;
            fd = objective(a, Up, &pr);
            Up[off + r] = U[off + r] - h;
            fd -= objective(a, Up, &pr);
            fd /= 2.0 * h;
            qg = (double)WORK(a)->f0[r];
            for (j = 0; j < CACHE(a)->n_p; ++j) {
                scale += fabs((double)CACHE(a)->F[r * CACHE(a)->n_p + j] * (double)WORK(a)->p[j]);
            }
            for (j = 0; j < nz; ++j) {
                const double t = (double)CACHE(a)->qp.H[r * nz + j] * U[off + j];
                qg += t;
                scale += fabs(t);
            }
            if (a->settings.mode != TBM_MODE_DECENTRALIZED) {
                for (j = 0; j < nu; ++j) {
                    const double t = (double)CACHE(a)->Hc[r * nu + j] * U[j];
                    qg += t;
                    scale += fabs(t);
                }
            }
            gmax = fabs(fd) > gmax ? fabs(fd) : gmax;
            emax = fabs(qg - fd) / scale > emax ? fabs(qg - fd) / scale : emax;
            TEST_ASSERT_TRUE_MESSAGE(fabs(qg - fd) <= rel * scale,
                                     td_msg("case %d (%s agent %d) variable %d: QP gradient %.9g, objective gradient %.9g",
                                            (int)cs, tbm_mode_str(cases[cs].mode), cases[cs].agent, r, qg, fd));
        }
        printf("case %d (%s agent %d, w_sync %g, a %g, terminal %d): max |QP grad - objective grad| / term scale "
               "= %.2e (max |grad| %.3g)\n",
               (int)cs, tbm_mode_str(cases[cs].mode), cases[cs].agent, cases[cs].w_sync, cases[cs].a_side,
               cases[cs].terminal, emax, gmax);
        TEST_ASSERT_TRUE(gmax > 1.0); /* the comparison is not of zeros */
    }
}

/* Solve G X = Bm in place by Gaussian elimination with partial pivoting (G k x k, Bm k x m). */
static void small_solve(double *G, double *Bm, int k, int m)
{
    int i, r, c;
    for (i = 0; i < k; ++i) {
        int piv = i;
        for (r = i + 1; r < k; ++r) {
            if (fabs(G[r * k + i]) > fabs(G[piv * k + i])) {
                piv = r;
            }
        }
        for (c = 0; c < k; ++c) {
            const double t = G[i * k + c];
            G[i * k + c] = G[piv * k + c];
            G[piv * k + c] = t;
        }
        for (c = 0; c < m; ++c) {
            const double t = Bm[i * m + c];
            Bm[i * m + c] = Bm[piv * m + c];
            Bm[piv * m + c] = t;
        }
        for (r = 0; r < k; ++r) {
            double f;
            if (r == i) {
                continue;
            }
            f = G[r * k + i] / G[i * k + i];
            for (c = 0; c < k; ++c) {
                G[r * k + c] -= f * G[i * k + c];
            }
            for (c = 0; c < m; ++c) {
                Bm[r * m + c] -= f * Bm[i * m + c];
            }
        }
    }
    for (i = 0; i < k; ++i) {
        for (c = 0; c < m; ++c) {
            Bm[i * m + c] /= G[i * k + i];
        }
    }
}

/*
 * The terminal weight P of (37) solves the discrete algebraic Riccati equation of the model with
 * the stage weights of the objective, Q = Qy on omega_m and R = r_du I + w_share (I - 1 1'/n) on
 * the scaled torques (B scaled by T_max):  P = Q + A'P A - A'P B (R + B'P B)^-1 B'P A; and it does
 * not see the common rotation (P v = 0). Tolerance 1e-9 of max |P|: the recursion stops when a
 * step changes P by < 1e-11 of max |P|; the slowest closed-loop mode can leave a residual a few
 * hundred times that step. Measured: 3e-13 (both builds: the terminal weight is computed in double).
 */
static void test_terminal_weight_solves_riccati(void)
{
    static double PA[TBM_MAX_NX * TBM_MAX_NX], APA[TBM_MAX_NX * TBM_MAX_NX], PB[TBM_MAX_NX * TBM_MAX_MOTORS];
    static double K[TBM_MAX_MOTORS * TBM_MAX_NX], G[TBM_MAX_MOTORS * TBM_MAX_MOTORS], Bs[TBM_MAX_NX * TBM_MAX_MOTORS];
    tbm_agent_settings_t s;
    const double *P = build.P;
    double pmax, res = 0.0, v[TBM_MAX_NX];
    int n, nx, i, j, k;
    settings(&s, 1, TBM_MODE_CENTRALIZED);
    s.terminal_cost = 1;
    TEST_ASSERT_EQUAL_INT(TBM_OK, init_agent(&pool[0], 0, &s));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_model_build(&pred_model, &params, s.Ts_s, &plant_work));
    n = pred_model.n_motors;
    nx = pred_model.n_x;
    for (i = 0; i < nx; ++i) {
        for (j = 0; j < n; ++j) {
            Bs[i * n + j] = pred_model.B[i * n + j] * params.motor[j].T_max_Nm;
        }
    }
    pmax = td_max_abs(P, nx * nx);
    TEST_ASSERT_TRUE(pmax > 0.0);
    /* PA = P A, APA = A' P A, PB = P B, G = R + B' P B, K = B' P A */
    for (i = 0; i < nx; ++i) {
        for (j = 0; j < nx; ++j) {
            double acc = 0.0;
            for (k = 0; k < nx; ++k) {
                acc += P[i * nx + k] * pred_model.A[k * nx + j];
            }
            PA[i * nx + j] = acc;
        }
        for (j = 0; j < n; ++j) {
            double acc = 0.0;
            for (k = 0; k < nx; ++k) {
                acc += P[i * nx + k] * Bs[k * n + j];
            }
            PB[i * n + j] = acc;
        }
    }
    for (i = 0; i < nx; ++i) {
        for (j = 0; j < nx; ++j) {
            double acc = 0.0;
            for (k = 0; k < nx; ++k) {
                acc += pred_model.A[k * nx + i] * PA[k * nx + j];
            }
            APA[i * nx + j] = acc;
        }
    }
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) {
            double acc = (i == j ? s.r_du : 0.0) + s.w_share * ((i == j ? 1.0 : 0.0) - 1.0 / (double)n);
            for (k = 0; k < nx; ++k) {
                acc += Bs[k * n + i] * PB[k * n + j];
            }
            G[i * n + j] = acc;
        }
        for (j = 0; j < nx; ++j) {
            double acc = 0.0;
            for (k = 0; k < nx; ++k) {
                acc += Bs[k * n + i] * PA[k * nx + j];
            }
            K[i * nx + j] = acc;
        }
    }
    small_solve(G, K, n, nx); /* K = G^-1 B' P A */
    for (i = 0; i < nx; ++i) {
        for (j = 0; j < nx; ++j) {
            /* (A' P B K)_ij with (A' P B)_ik = sum_l A_li PB_lk */
            double apb_k = 0.0, rhs;
            int l;
            for (k = 0; k < n; ++k) {
                double apb = 0.0;
                for (l = 0; l < nx; ++l) {
                    apb += pred_model.A[l * nx + i] * PB[l * n + k];
                }
                apb_k += apb * K[k * nx + j];
            }
            rhs = APA[i * nx + j] - apb_k;
            if (i == TBM_X_OMEGA_M(n) && j == TBM_X_OMEGA_M(n)) {
                rhs += s.q_track;
            }
            res = fabs(rhs - P[i * nx + j]) > res ? fabs(rhs - P[i * nx + j]) : res;
        }
    }
    /* P v = 0 for the common rotation */
    memset(v, 0, sizeof(v));
    for (i = 0; i < n; ++i) {
        v[TBM_X_THETA_P(n, i)] = pred_model.i_m[i];
    }
    v[TBM_X_THETA_M(n)] = 1.0;
    for (i = 0; i < nx; ++i) {
        double acc = 0.0;
        for (k = 0; k < nx; ++k) {
            acc += P[i * nx + k] * v[k];
        }
        TEST_ASSERT_DOUBLE_WITHIN(1e-9 * pmax * 5.0, 0.0, acc); /* 1e-9 x max |P| x max |v| (= i_m = 5) */
    }
    printf("terminal weight: max |Riccati residual| = %.3g of max |P| = %.3g\n", res / pmax, pmax);
    TEST_ASSERT_TRUE_MESSAGE(res <= 1e-9 * pmax, td_msg("Riccati residual %.3g of max |P| %.3g", res, pmax));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_settings_defaults);
    RUN_TEST(test_settings_validation_codes);
    RUN_TEST(test_settings_nz_too_large);
    RUN_TEST(test_init_and_coord_init_errors);
    RUN_TEST(test_out_of_order_calls);
    RUN_TEST(test_coupling_through_block_sums);
    RUN_TEST(test_nonfinite_measurement);
    RUN_TEST(test_warm_start_shift);
    RUN_TEST(test_reset_is_bumpless);
    RUN_TEST(test_sequential_converges_to_centralized);
    RUN_TEST(test_sequential_one_agent_equals_centralized);
    RUN_TEST(test_parallel_and_decentralized_run);
    RUN_TEST(test_limits_met_in_closed_loop_all_modes);
    RUN_TEST(test_per_motor_limits_met);
    RUN_TEST(test_coord_init_rejects_mixed_horizon_or_blocks);
    RUN_TEST(test_engine_equals_the_oracle_within_quantisation);
    RUN_TEST(test_qp_iterations_follow_the_bound);
    RUN_TEST(test_agent_info);
    RUN_TEST(test_attached_copy_of_a_cache_runs_identically);
    RUN_TEST(test_qp_is_the_documented_objective);
    RUN_TEST(test_terminal_weight_solves_riccati);
    return UNITY_END();
}
