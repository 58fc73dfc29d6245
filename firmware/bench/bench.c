/* SPDX-License-Identifier: Apache-2.0 */
/*
 * firmware/bench/bench.c -- instruction counts of the controller on an emulated Cortex-M4F.
 *
 * Runs on QEMU's mps2-an386 under -icount shift=0 (`make count`), linked with the cross libtbm.a of
 * `make cross` (same flags). It builds the n = 4, M = 2 SEQUENTIAL controller with the default
 * settings and closes the loop over a linear plant (the library's ZOH model of Table 1 with k_t
 * and c_t of each motor perturbed by a fixed +-1 %, in double) on the set2 reference of
 * hil/tbmhil/scenarios.py (60 s at Ts = 10 ms: steps and ramps within 3..6 rad/s, 90 kN m load;
 * the torques reach their limits 0 and T_max). Every sample runs all p_max coordination iterations
 * (no early stop), so every sample is a worst case for the coordination: agent 1 iter 1, agent 2
 * iter 1, ..., agent 2 iter 3.
 *
 * It runs the loop twice: with the default settings (every solve runs the a-priori count) and
 * with qp_online = 1 (each solve stops at the count its warm start certifies, tbm_qp.h).
 * Counted, in instructions (SysTick ticks times the calibrated instructions per tick):
 *   (a) one tbm_qp_solve of agent 0's QP from the box centre at the agent's iteration count;
 *   (b) tbm_agent_begin, tbm_agent_iterate and tbm_agent_commit of each call, max over the run;
 *   (c) the sample's critical path when every agent is its own controller: max over the agents of
 *       begin, plus the M p_max iterates in sequence, plus max over the agents of commit;
 *       and the same calls on one core (sum of everything).
 * A counted call includes the counter reads (the empty region is counted too, printed as the
 * overhead; it is not subtracted). Resolution: one tick per counted call.
 *
 * Uses the agent's public API only (tbm_agent_info for the layout, the solution for the sequence
 * and the last solve's iteration count, tbm_agent_last_qp for the QP of (a)).
 */
#include <stdint.h>
#include <string.h>

#include "bench_hw.h"
#include "tbm/tbm_agent.h"
#include "tbm/tbm_model.h"
#include "tbm/tbm_qp.h"
#include "tbm/tbm_settings.h"

/* The machine: n = 4 motors over M = 2 agents; BENCH_DEFS='-DBENCH_MOTORS=8' counts agents of 4
 * motors (n_z = 40: the partition of docs/protocol.md, "Critical path"), the load scaled with n so
 * that each motor carries what it carries at n = 4. */
#ifndef BENCH_MOTORS
#define BENCH_MOTORS 4
#endif
#ifndef BENCH_AGENTS
#define BENCH_AGENTS 2
#endif
#define N_MOTORS BENCH_MOTORS
#define N_AGENTS BENCH_AGENTS
#define TS_S 0.01
#define DURATION_S 60.0
#define STEPS 6000
#define LOAD_NM (90e3 * (double)N_MOTORS / 4.0)
#define W0_RAD_S 4.0
#define ITER_HIST 1001   /* QP iteration counts 0..1000 */

/* Settings other than the defaults, for what-if counts: make count BENCH_DEFS='-DBENCH_QP_ACCURACY=1e-6'
 * (the certificate's eps), -DBENCH_QP_ITERATIONS=47 (a fixed count instead of the certified one),
 * -DBENCH_HORIZON=100 (Hp; the blocks follow it, tbm_settings_default_blocks). */
#ifndef BENCH_QP_ACCURACY
#define BENCH_QP_ACCURACY 0.0 /* 0: the default */
#endif
#ifndef BENCH_HORIZON
#define BENCH_HORIZON 0 /* 0: the default; else Hp, samples (the default blocks follow it) */
#endif
#ifndef BENCH_QP_ITERATIONS
#define BENCH_QP_ITERATIONS -1 /* -1: the default */
#endif

/* set2 of hil/tbmhil/scenarios.py: from t = frac * duration, move toward target at slope
 * (rad/s^2; 0 = step). */
typedef struct {
    double frac;
    double target_rad_s;
    double slope_rad_s2;
} ref_event_t;

static const ref_event_t set2_events[] = {
    {0.10, 4.5, 0.0}, {0.25, 6.0, 0.15}, {0.55, 5.0, 0.0}, {0.70, 3.0, 0.2}, {0.90, 3.5, 0.0},
};
#define N_EVENTS ((int)(sizeof(set2_events) / sizeof(set2_events[0])))

/* Plant perturbation (fixed, within set2's +-1 %): k_t and c_t factors, motor i takes entry i mod 4. */
static const double kt_factor[4] = {1.0072, 0.9913, 1.0035, 0.9951};
static const double ct_factor[4] = {0.9938, 1.0089, 0.9967, 1.0054};

static tbm_params_t params;        /* the controller's model: Table 1 */
static tbm_params_t plant_params;  /* the plant: k_t, c_t perturbed */
static tbm_agent_t agent[N_AGENTS];
static tbm_agent_cache_mem_t agent_cache[N_AGENTS];
static union {
    tbm_agent_build_t agent_build;
    tbm_model_work_t model_work;
    tbm_qp_setup_work_t qp_setup;
} scratch;
/* (a): agent 0's QP, set up again from tbm_agent_last_qp (the agent's own cache is private) */
static tbm_qp_cache_t qp_cache;
static tbm_real_t qp_H[TBM_MAX_NZ * TBM_MAX_NZ], qp_f[TBM_MAX_NZ], qp_lb[TBM_MAX_NZ], qp_ub[TBM_MAX_NZ];
static double qp_Hd[TBM_MAX_NZ * TBM_MAX_NZ], qp_lbd[TBM_MAX_NZ], qp_ubd[TBM_MAX_NZ];
static tbm_model_t plant;
static tbm_qp_work_t qp_work;
static tbm_qp_solution_t qp_sol;
static uint32_t crit_ticks[STEPS];
static uint32_t iter_hist[ITER_HIST];

/* The calls of one sample, in order: begins, iterates (p-major), commits; and each iterate's QP
 * iterations. */
#define MAX_CALLS (N_AGENTS * (2 + 8))
typedef struct {
    int n;
    uint32_t ticks[MAX_CALLS];
    int qp_iterations[MAX_CALLS];   /* -1: not a solve */
    char kind[MAX_CALLS];           /* 'b' begin, 'i' iterate, 'c' commit */
    int agent[MAX_CALLS];
} sample_calls_t;

static sample_calls_t cur_calls, worst_calls;

static void note_call(char kind, int agent_id, uint32_t ticks, int qp_iterations)
{
    if (cur_calls.n < MAX_CALLS) {
        cur_calls.kind[cur_calls.n] = kind;
        cur_calls.agent[cur_calls.n] = agent_id;
        cur_calls.ticks[cur_calls.n] = ticks;
        cur_calls.qp_iterations[cur_calls.n] = qp_iterations;
        cur_calls.n++;
    }
}

/* ---- agent accessors ---------------------------------------------------------------------- */

static tbm_agent_info_t agent_info[N_AGENTS]; /* filled after tbm_agent_init */

static int agent_offset(int i) { return agent_info[i].offset; }
static int agent_nz(int i) { return agent_info[i].n_z; }
static int agent_last_qp_iterations(const tbm_agent_t *a) { return a->sol.qp_iterations; }

/* Entries of agent i's sequence on a torque limit (block-major, own motors ascending in a block). */
static int agent_active_bounds(int i)
{
    const tbm_agent_info_t *in = &agent_info[i];
    int r, count = 0;
    for (r = 0; r < in->n_z; ++r) {
        const int m = in->own_motor[r % in->n_own];
        const tbm_real_t lb = (tbm_real_t)((double)in->T_min_Nm[m] / (double)in->T_max_Nm[m]);
        count += agent[i].sol.z[r] <= lb || agent[i].sol.z[r] >= (tbm_real_t)1;
    }
    return count;
}

static void agent_torques(int i, tbm_real_t *torque_Nm)
{
    tbm_real_t own[TBM_MAX_MOTORS];
    int j;
    (void)tbm_agent_first_torques(&agent[i], own);
    for (j = 0; j < agent_info[i].n_own; ++j) {
        torque_Nm[agent_info[i].own_motor[j]] = own[j];
    }
}

/* ---- scenario ----------------------------------------------------------------------------- */

static double reference(double t)
{
    double value = W0_RAD_S;
    int e;
    for (e = 0; e < N_EVENTS; ++e) {
        const double t0 = set2_events[e].frac * DURATION_S;
        const double t1 = e + 1 < N_EVENTS ? set2_events[e + 1].frac * DURATION_S : 1e300;
        const double target = set2_events[e].target_rad_s;
        const double slope = set2_events[e].slope_rad_s2;
        const double dist = target - value;
        const double sign = dist < 0.0 ? -1.0 : 1.0;
        const double adist = dist * sign;
        double reach;
        if (t < t0) {
            break;
        }
        if (slope == 0.0) {
            value = target;
            continue;
        }
        reach = slope * ((t < t1 ? t : t1) - t0);
        value += sign * (reach < adist ? reach : adist);
    }
    return value;
}

/* Plant equilibrium at omega_m = w with equal torques against load (tools/gen_vectors.py). */
static void plant_equilibrium(const tbm_params_t *p, double w, double load, double *x)
{
    const int n = p->n_motors;
    double den = p->b_m, num = 0.0, u;
    int i;
    for (i = 0; i < n; ++i) {
        const tbm_motor_params_t *mp = &p->motor[i];
        const double im = p->r_m / mp->r_i;
        den += im * im * (mp->b_d * mp->q * mp->q + mp->b_c);
        num += im * mp->q;
    }
    u = (den * w + load) / num;
    for (i = 0; i < n; ++i) {
        const tbm_motor_params_t *mp = &p->motor[i];
        const double im = p->r_m / mp->r_i;
        const double b = mp->b_d * mp->q * mp->q + mp->b_c;
        x[TBM_X_THETA_P(n, i)] = (mp->q * u - b * im * w) / mp->k_t;
        x[TBM_X_OMEGA_P(n, i)] = im * w;
    }
    x[TBM_X_THETA_M(n)] = 0.0;
    x[TBM_X_OMEGA_M(n)] = w;
}

static void measure(const double *x, double t, tbm_meas_t *m)
{
    int i;
    memset(m, 0, sizeof(*m));
    for (i = 0; i < N_MOTORS; ++i) {
        m->omega_p_rad_s[i] = (tbm_real_t)x[TBM_X_OMEGA_P(N_MOTORS, i)];
    }
    m->omega_m_rad_s = (tbm_real_t)x[TBM_X_OMEGA_M(N_MOTORS)];
    m->load_Nm = (tbm_real_t)LOAD_NM;
    m->omega_ref_rad_s = (tbm_real_t)reference(t);
}

static void plant_step(double *x, const tbm_real_t *torque_Nm)
{
    double xn[TBM_MAX_NX];
    const int nx = plant.n_x;
    int i, j;
    for (i = 0; i < nx; ++i) {
        double s = plant.E[i] * LOAD_NM;
        for (j = 0; j < nx; ++j) {
            s += plant.A[i * nx + j] * x[j];
        }
        for (j = 0; j < N_MOTORS; ++j) {
            s += plant.B[i * N_MOTORS + j] * (double)torque_Nm[j];
        }
        xn[i] = s;
    }
    memcpy(x, xn, (size_t)nx * sizeof(double));
}

/* ---- output ------------------------------------------------------------------------------- */

static uint32_t ipt; /* instructions per SysTick tick */

static void fail(const char *what, int err)
{
    bench_puts("bench: FAILED: ");
    bench_puts(what);
    bench_puts(" (");
    bench_put_i32(err);
    bench_puts(")\n");
    bench_exit(1);
}

static void put_count(const char *label, uint32_t ticks)
{
    bench_puts(label);
    bench_put_u32(ticks * ipt);
    bench_puts("\n");
}

static void sort_u32(uint32_t *v, int n)
{
    /* Shell sort (gaps 3h+1): no recursion, in place. */
    int gap = 1, i, j;
    while (gap < n / 3) {
        gap = 3 * gap + 1;
    }
    for (; gap > 0; gap /= 3) {
        for (i = gap; i < n; ++i) {
            const uint32_t t = v[i];
            for (j = i; j >= gap && v[j - gap] > t; j -= gap) {
                v[j] = v[j - gap];
            }
            v[j] = t;
        }
    }
}

/* Instructions per tick: two spin lengths, so that the call and counter overhead cancels. */
static void calibrate(void)
{
    uint32_t t0, a, b;
    t0 = bench_counter_read();
    bench_spin(10000u);
    a = bench_counter_since(t0);
    t0 = bench_counter_read();
    bench_spin(20000u);
    b = bench_counter_since(t0);
    if (b <= a || (20000u % (b - a)) != 0u) {
        bench_puts("bench: SysTick does not count instructions (run under qemu -icount shift=0)\n");
        bench_exit(1);
    }
    ipt = 20000u / (b - a);
    bench_puts("calibration: 2 x 10000 more loop instructions (subs; bne) = ");
    bench_put_u32(b - a);
    bench_puts(" more SysTick ticks -> ");
    bench_put_u32(ipt);
    bench_puts(" instructions per tick\n");
}

/* One closed loop with the settings s (agents rebuilt), and its counts. */
static void run_config(const char *label, const tbm_agent_settings_t *s)
{
    const tbm_agent_settings_t settings = *s;
    tbm_agent_info_t info;
    tbm_meas_t meas;
    tbm_real_t U[TBM_MAX_NU];
    tbm_real_t torque[TBM_MAX_MOTORS];
    double x[TBM_MAX_NX];
    uint32_t max_begin = 0, max_iterate = 0, max_commit = 0, max_crit = 0, max_total = 0;
    uint32_t solve_ticks = 0, empty;
    uint64_t sum_crit = 0;
    int worst_k = -1, worst_active = 0, active_samples = 0, solve_done = 0, max_iters = 0, iters_count = 0;
    int k, i, p;
    tbm_err_t err;

    {
        const uint32_t t0 = bench_counter_read();
        empty = bench_counter_since(t0);
    }
    memset(iter_hist, 0, sizeof(iter_hist));
    err = TBM_OK;
    for (i = 0; i < N_AGENTS && err == TBM_OK; ++i) {
        err = tbm_agent_init(&agent[i], &agent_cache[i], i, &params, &settings, &scratch.agent_build);
        if (err == TBM_OK) {
            err = tbm_agent_info(&agent[i], &agent_info[i]);
        }
    }
    if (err != TBM_OK) {
        fail("agent init", (int)err);
    }
    (void)tbm_agent_info(&agent[0], &info);

    plant_equilibrium(&plant_params, W0_RAD_S, LOAD_NM, x);
    measure(x, 0.0, &meas);
    for (i = 0; i < N_AGENTS; ++i) {
        err = tbm_agent_reset(&agent[i], &meas);
        if (err != TBM_OK) {
            fail("reset", (int)err);
        }
    }

    for (k = 0; k < STEPS; ++k) {
        uint32_t t0, d, begin_max = 0, commit_max = 0, iter_sum = 0, total = 0;
        int active = 0;
        cur_calls.n = 0;
        measure(x, (double)k * TS_S, &meas);
        for (i = 0; i < N_AGENTS; ++i) {
            t0 = bench_counter_read();
            err = tbm_agent_begin(&agent[i], &meas);
            d = bench_counter_since(t0);
            if (err != TBM_OK) {
                fail("begin", (int)err);
            }
            begin_max = d > begin_max ? d : begin_max;
            total += d;
            note_call('b', i, d, -1);
            memcpy(U + agent_offset(i), agent[i].sol.z, (size_t)agent_nz(i) * sizeof(tbm_real_t));
        }
        for (p = 0; p < settings.max_iterations; ++p) {
            for (i = 0; i < N_AGENTS; ++i) {
                int it;
                t0 = bench_counter_read();
                err = tbm_agent_iterate(&agent[i], U, U + agent_offset(i));
                d = bench_counter_since(t0);
                if (err != TBM_OK) {
                    fail("iterate", (int)err);
                }
                max_iterate = d > max_iterate ? d : max_iterate;
                iter_sum += d;
                it = agent_last_qp_iterations(&agent[i]);
                note_call('i', i, d, it);
                iter_hist[it < 0 ? 0 : (it >= ITER_HIST ? ITER_HIST - 1 : it)]++;
                max_iters = it > max_iters ? it : max_iters;
                ++iters_count;
            }
        }
        for (i = 0; i < N_AGENTS; ++i) {
            agent_torques(i, torque);
            active += agent_active_bounds(i);
        }
        for (i = 0; i < N_AGENTS; ++i) {
            t0 = bench_counter_read();
            err = tbm_agent_commit(&agent[i], torque);
            d = bench_counter_since(t0);
            if (err != TBM_OK) {
                fail("commit", (int)err);
            }
            commit_max = d > commit_max ? d : commit_max;
            total += d;
            note_call('c', i, d, -1);
        }
        total += iter_sum;
        crit_ticks[k] = begin_max + iter_sum + commit_max;
        sum_crit += crit_ticks[k];
        max_begin = begin_max > max_begin ? begin_max : max_begin;
        max_commit = commit_max > max_commit ? commit_max : max_commit;
        max_total = total > max_total ? total : max_total;
        active_samples += active > 0;
        if (crit_ticks[k] > max_crit) {
            max_crit = crit_ticks[k];
            worst_k = k;
            worst_active = active;
            worst_calls = cur_calls;
        }
        if (!solve_done && agent_active_bounds(0) > 0) {
            /* (a): agent 0's QP of its last iterate, from the box centre, at its iteration count */
            const int nz = agent_info[0].n_z;
            (void)tbm_agent_last_qp(&agent[0], qp_H, qp_f, qp_lb, qp_ub);
            for (i = 0; i < nz * nz; ++i) {
                qp_Hd[i] = (double)qp_H[i];
            }
            for (i = 0; i < nz; ++i) {
                qp_lbd[i] = (double)qp_lb[i];
                qp_ubd[i] = (double)qp_ub[i];
            }
            err = tbm_qp_setup(&qp_cache, nz, qp_Hd, qp_lbd, qp_ubd, settings.qp_accuracy, &scratch.qp_setup);
            if (err != TBM_OK) {
                fail("qp setup", (int)err);
            }
            t0 = bench_counter_read();
            err = tbm_qp_solve(&qp_cache, qp_f, NULL, agent_info[0].qp_iterations, &qp_work, &qp_sol);
            solve_ticks = bench_counter_since(t0);
            if (err != TBM_OK) {
                fail("qp solve", (int)err);
            }
            solve_done = 1;
        }
        plant_step(x, torque);
    }

    bench_puts("== ");
    bench_puts(label);
    bench_puts("\ncontroller: n = ");
    bench_put_i32(N_MOTORS);
    bench_puts(" motors, M = ");
    bench_put_i32(N_AGENTS);
    bench_puts(" agents, sequential, p_max = ");
    bench_put_i32(settings.max_iterations);
    bench_puts(" (always all), n_z = ");
    bench_put_i32(info.n_z);
    bench_puts(" per agent, Hp = ");
    bench_put_i32(settings.horizon);
    bench_puts(", QP iterations: a-priori bound ");
    bench_put_i32((int32_t)info.bound_iterations);
    bench_puts(settings.qp_iterations == 0 && settings.qp_online ? ", certified online, at most " : ", fixed ");
    bench_put_i32(info.qp_iterations);
    bench_puts(", accuracy 1e");
    {
        int e10 = 0;
        double a = settings.qp_accuracy;
        while (a < 0.99 && e10 > -30) {
            a *= 10.0;
            --e10;
        }
        bench_put_i32(e10);
    }
    bench_puts("\n");
    bench_puts("scenario: set2 reference, 60 s, ");
    bench_put_i32(STEPS);
    bench_puts(" samples; samples with a torque on a limit: ");
    bench_put_i32(active_samples);
    bench_puts("\n");
    bench_puts("QP iterations run per solve: max ");
    bench_put_i32(max_iters);
    {
        int acc = 0, h, med = -1;
        for (h = 0; h < ITER_HIST; ++h) {
            acc += (int)iter_hist[h];
            if (med < 0 && 2 * acc >= iters_count) {
                med = h;
            }
        }
        bench_puts(", median ");
        bench_put_i32(med);
        acc = 0;
        for (h = 0; h < ITER_HIST; ++h) {
            acc += (int)iter_hist[h];
            if (100 * acc >= 99 * iters_count) {
                break;
            }
        }
        bench_puts(", p99 ");
        bench_put_i32(h);
        bench_puts(", at the a-priori count ");
        bench_put_i32(info.bound_iterations < ITER_HIST ? (int32_t)iter_hist[info.bound_iterations] : -1);
    }
    bench_puts(" over ");
    bench_put_i32(iters_count);
    bench_puts(" solves\n");
    put_count("counter overhead (empty region), instructions: ", empty);
    if (solve_done) {
        put_count("(a) qp solve, agent 0, from the box centre, instructions: ", solve_ticks);
    }
    put_count("(b) agent begin, max, instructions: ", max_begin);
    put_count("(b) agent iterate, max, instructions: ", max_iterate);
    put_count("(b) agent commit, max, instructions: ", max_commit);
    sort_u32(crit_ticks, STEPS);
    put_count("(c) sample critical path, max, instructions: ", max_crit);
    bench_puts("(c) worst sample: k = ");
    bench_put_i32(worst_k);
    bench_puts(", torques on a limit: ");
    bench_put_i32(worst_active);
    bench_puts("; its calls (agent: instructions [QP iterations]):");
    for (i = 0; i < worst_calls.n; ++i) {
        bench_puts(worst_calls.kind[i] == 'b' ? " begin " : (worst_calls.kind[i] == 'i' ? " iterate " : " commit "));
        bench_put_i32(worst_calls.agent[i] + 1);
        bench_puts(": ");
        bench_put_u32(worst_calls.ticks[i] * ipt);
        if (worst_calls.qp_iterations[i] >= 0) {
            bench_puts(" [");
            bench_put_i32(worst_calls.qp_iterations[i]);
            bench_puts("]");
        }
        bench_puts(i + 1 < worst_calls.n ? "," : "\n");
    }
    put_count("(c) sample critical path, median, instructions: ", crit_ticks[STEPS / 2]);
    put_count("(c) sample critical path, p99, instructions: ", crit_ticks[(STEPS * 99) / 100]);
    put_count("(c) sample critical path, mean, instructions: ", (uint32_t)(sum_crit / STEPS));
    put_count("(c) sample on one core (all calls), max, instructions: ", max_total);
}

int main(void)
{
    tbm_agent_settings_t settings;
    tbm_err_t err;
    int i;

    bench_counter_start();
    calibrate();
    err = tbm_params_default(&params, N_MOTORS);
    if (err == TBM_OK) {
        err = tbm_agent_settings_default(&settings, N_MOTORS, N_AGENTS, TBM_MODE_SEQUENTIAL);
    }
    if (err != TBM_OK) {
        fail("defaults", (int)err);
    }
    plant_params = params;
    for (i = 0; i < N_MOTORS; ++i) {
        plant_params.motor[i].k_t *= kt_factor[i % 4];
        plant_params.motor[i].c_t *= ct_factor[i % 4];
    }
    err = tbm_model_build(&plant, &plant_params, TS_S, &scratch.model_work);
    if (err != TBM_OK) {
        fail("plant model", (int)err);
    }
    if (BENCH_QP_ACCURACY > 0.0) {
        settings.qp_accuracy = BENCH_QP_ACCURACY;
    }
    if (BENCH_QP_ITERATIONS >= 0) {
        settings.qp_iterations = BENCH_QP_ITERATIONS;
    }
    if (BENCH_HORIZON > 0) {
        err = tbm_settings_set(&settings, tbm_settings_find("horizon"), (double)BENCH_HORIZON);
        if (err != TBM_OK) {
            fail("horizon", (int)err);
        }
    }
    run_config("default settings (the a-priori count every solve)", &settings);
    if (settings.qp_iterations == 0) {
        settings.qp_online = 1;
        run_config("qp_online = 1 (each solve stops at the count its warm start certifies)", &settings);
    }
    bench_exit(0);
    return 0;
}
