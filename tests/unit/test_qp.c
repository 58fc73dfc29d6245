/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Unit tests of tbm_qp.h: the fixed-iteration fast gradient method for box QPs.
 *
 * Reference solutions: tests/data/qp_random.txt (random SPD H = M M' + diag, cond up to ~1e4) and
 * tests/data/qp_loop.txt (QPs recorded from the n = 4, M = 2 closed loop, with and without
 * active bounds), exact minimisers from bounded least squares (tools/gen_vectors.py, KKT verified
 * to 1e-10). All stored H, f, lb, ub values are float32 numbers, so the float build solves exactly
 * the stored QP and only its arithmetic differs.
 *
 * Tolerances. The certificate of tbm_qp.h is, for exact arithmetic and the scaled variables
 * zs = z / s (s = 1 when cache.scaled is 0),
 *     f(z_k) - f* <= eps L/2 D^2,  and strong convexity gives ||zs - zs*||^2 <= 2 (f - f*) / mu,
 * so ||z_k - z*||_2 <= s_max sqrt(eps L D^2 / mu). The accuracy test picks eps per QP so that
 * this is TOL_CERT (1e-4 float, 1e-8 double) and runs the bound's iteration count. On top of that
 * comes the rounding of the iteration itself: the gradient H z + f is computed with an error of
 * about u lambda_max(H) ||z|| (u = unit roundoff of tbm_real_t), which moves the fixed point by up
 * to u kappa_z ||z||, kappa_z = max(L, lambda_max(H)) s_max^2 / mu (= L/mu unscaled); the rounding
 * allowance is 4 u kappa_z max(1, ||z*||_2). Measured (float): 1.5e-7 .. 7.7e-5 (the latter for
 * cond(H) = 9.3e3, n = 64); double: <= 1e-13.
 */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "unity.h"
#include "tbm/tbm.h"
#include "tbm_test_data.h"

#if TBM_USE_DOUBLE
#define UNIT_ROUNDOFF (DBL_EPSILON / 2.0)
#define TOL_CERT 1e-8
#else
#define UNIT_ROUNDOFF ((double)FLT_EPSILON / 2.0)
#define TOL_CERT 1e-4
#endif

#define QP_MAX 64 /* largest stored QP */
#if TBM_MAX_NZ < QP_MAX
#error "test_qp needs TBM_MAX_NZ >= 64"
#endif

typedef struct {
    int n;
    int n_active;
    double cond;
    double fstar;
    double lmin; /* eigenvalues of H (numpy eigvalsh) */
    double lmax;
    double H[QP_MAX * QP_MAX];
    double f[QP_MAX];
    double lb[QP_MAX];
    double ub[QP_MAX];
    double z[QP_MAX];
} qp_case_t;

static qp_case_t qp;
static tbm_qp_cache_t cache;
static tbm_qp_setup_work_t setup_work;
static tbm_qp_work_t qp_work;
static tbm_qp_solution_t sol;
static tbm_real_t f_r[TBM_MAX_NZ];
static tbm_real_t z0_r[TBM_MAX_NZ];
static double big[(TBM_MAX_NZ + 1) * 4];

static const char *const qp_files[] = {"qp_random.txt", "qp_loop.txt"};

void setUp(void) {}
void tearDown(void) {}

static int qp_count(const char *file)
{
    const double c = td_scalar(file, "count");
    TEST_ASSERT_TRUE_MESSAGE(c >= 1.0, td_msg("%s: count", file));
    return (int)c;
}

static void load_qp(const char *file, int k)
{
    double info[6];
    int n, r, c, i;
    TEST_ASSERT_EQUAL_INT_MESSAGE(6, td_readf(file, info, 6, NULL, NULL, "qp%d.info", k), file);
    n = (int)info[0];
    TEST_ASSERT_TRUE(n >= 1 && n <= QP_MAX);
    qp.n = n;
    qp.n_active = (int)info[1];
    qp.cond = info[2];
    qp.fstar = info[3];
    qp.lmin = info[4];
    qp.lmax = info[5];
    TEST_ASSERT_EQUAL_INT(n * n, td_readf(file, qp.H, QP_MAX * QP_MAX, &r, &c, "qp%d.H", k));
    TEST_ASSERT_EQUAL_INT(n, td_readf(file, qp.f, QP_MAX, NULL, NULL, "qp%d.f", k));
    TEST_ASSERT_EQUAL_INT(n, td_readf(file, qp.lb, QP_MAX, NULL, NULL, "qp%d.lb", k));
    TEST_ASSERT_EQUAL_INT(n, td_readf(file, qp.ub, QP_MAX, NULL, NULL, "qp%d.ub", k));
    TEST_ASSERT_EQUAL_INT(n, td_readf(file, qp.z, QP_MAX, NULL, NULL, "qp%d.z", k));
    for (i = 0; i < n; ++i) {
        f_r[i] = (tbm_real_t)qp.f[i];
    }
}

static void setup_qp(double accuracy)
{
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_setup(&cache, qp.n, qp.H, qp.lb, qp.ub, accuracy, &setup_work));
}

static void solve(const tbm_real_t *z0, int iterations)
{
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_solve(&cache, f_r, z0, iterations, &qp_work, &sol));
}

static double err2(void)
{
    double s = 0.0;
    int i;
    for (i = 0; i < qp.n; ++i) {
        const double d = (double)sol.z[i] - qp.z[i];
        s += d * d;
    }
    return sqrt(s);
}

static double norm2(const double *v, int n)
{
    double s = 0.0;
    int i;
    for (i = 0; i < n; ++i) {
        s += v[i] * v[i];
    }
    return sqrt(s);
}

/* f(z) - f* = 1/2 dz' H dz + g*' dz with dz = z - z*, g* = H z* + f (no cancellation of f*). */
static double gap(const tbm_real_t *z)
{
    const int n = qp.n;
    double quad = 0.0, lin = 0.0;
    int i, j;
    for (i = 0; i < n; ++i) {
        const double di = (double)z[i] - qp.z[i];
        double gi = qp.f[i], hd = 0.0;
        for (j = 0; j < n; ++j) {
            gi += qp.H[i * n + j] * qp.z[j];
            hd += qp.H[i * n + j] * ((double)z[j] - qp.z[j]);
        }
        quad += di * hd;
        lin += gi * di;
    }
    return 0.5 * quad + lin;
}

/* Natural residual ||z - clamp(z - (H z + f))||_inf in double. */
static double residual_double(const tbm_real_t *z)
{
    const int n = qp.n;
    double res = 0.0;
    int i, j;
    for (i = 0; i < n; ++i) {
        double g = qp.f[i], t, r;
        for (j = 0; j < n; ++j) {
            g += qp.H[i * n + j] * (double)z[j];
        }
        t = (double)z[i] - g;
        t = t < qp.lb[i] ? qp.lb[i] : (t > qp.ub[i] ? qp.ub[i] : t);
        r = fabs((double)z[i] - t);
        res = r > res ? r : res;
    }
    return res;
}

/* Rounding scale of one gradient evaluation: n u (max row sum |H| ||z*||_inf + ||f||_inf). */
static double gradient_rounding(void)
{
    double rows = 0.0;
    int i, j;
    for (i = 0; i < qp.n; ++i) {
        double s = 0.0;
        for (j = 0; j < qp.n; ++j) {
            s += fabs(qp.H[i * qp.n + j]);
        }
        rows = s > rows ? s : rows;
    }
    return 4.0 * (double)qp.n * UNIT_ROUNDOFF *
           (rows * (1.0 + td_max_abs(qp.z, qp.n)) + td_max_abs(qp.f, qp.n));
}

/* Scale s_i of the cache's variables: 1/sqrt(H_ii) (Jacobi) when cache.scaled, else 1. */
static double scale_of(int i)
{
    return cache.scaled ? 1.0 / sqrt(qp.H[i * qp.n + i]) : 1.0;
}

static double scale_max2(void)
{
    double m = 0.0;
    int i;
    for (i = 0; i < qp.n; ++i) {
        const double s = scale_of(i);
        m = s * s > m ? s * s : m;
    }
    return m;
}

/* kappa_z of the file comment: how far the iteration's rounding moves its fixed point in z. */
static double kappa_z(void)
{
    return (cache.L > cache.lambda_max ? cache.L : cache.lambda_max) * scale_max2() / cache.mu;
}

static double step_max(void)
{
    double m = 0.0;
    int i;
    for (i = 0; i < qp.n; ++i) {
        m = (double)cache.step[i] > m ? (double)cache.step[i] : m;
    }
    return m;
}

/* ---- accuracy against the exact solutions ---------------------------------------------------- */

static void check_accuracy(const char *file)
{
    const int count = qp_count(file);
    int k;
    for (k = 0; k < count; ++k) {
        double D2, eps, e, tol, zn;
        long bound;
        load_qp(file, k);
        setup_qp(1e-4);
        D2 = cache.diam2;
        /* eps with s_max sqrt(eps L D^2 / mu) = TOL_CERT */
        eps = TOL_CERT * TOL_CERT * cache.mu / (cache.L * D2 * scale_max2());
        if (eps >= 0.5) {
            eps = 0.5;
        }
        bound = tbm_qp_iteration_bound(cache.L, cache.mu, eps);
        TEST_ASSERT_TRUE(bound >= 1 && bound < 1000000L);
        setup_qp(eps);
        TEST_ASSERT_EQUAL_INT((int)bound, cache.bound_iterations);
        solve(NULL, cache.bound_iterations);
        TEST_ASSERT_EQUAL_INT(TBM_QP_CERTIFIED, sol.status);
        TEST_ASSERT_EQUAL_INT(cache.bound_iterations, sol.iterations);
        e = err2();
        zn = norm2(qp.z, qp.n);
        tol = TOL_CERT + 4.0 * UNIT_ROUNDOFF * kappa_z() * (zn > 1.0 ? zn : 1.0);
        printf("%s qp%d: n=%2d active=%2d L/mu=%9.3g iterations=%5ld ||z-z*||_2=%.2e (tol %.1e) residual=%.2e\n",
               file, k, qp.n, qp.n_active, cache.L / cache.mu, bound, e, tol, (double)sol.residual);
        TEST_ASSERT_TRUE_MESSAGE(e <= tol, td_msg("%s qp%d: ||z - z*|| = %.3g > %.3g", file, k, e, tol));
        /* the active set is found: bound variables of z* are exactly on the bound in z */
        if (qp.n_active > 0) {
            int i, hit = 0;
            for (i = 0; i < qp.n; ++i) {
                if (qp.z[i] == qp.lb[i] || qp.z[i] == qp.ub[i]) {
                    hit += (double)sol.z[i] == qp.z[i];
                }
            }
            TEST_ASSERT_EQUAL_INT_MESSAGE(qp.n_active, hit, td_msg("%s qp%d: active bounds hit", file, k));
        }
        /* the reported residual is the natural residual at the returned z */
        TEST_ASSERT_DOUBLE_WITHIN(gradient_rounding() + 4.0 * UNIT_ROUNDOFF, residual_double(sol.z),
                                  (double)sol.residual);
    }
}

static void test_random_qps_match_exact(void) { check_accuracy(qp_files[0]); }
static void test_loop_qps_match_exact(void) { check_accuracy(qp_files[1]); }

/* The recorded loop QPs cover both regimes. */
static void test_loop_qps_have_active_and_inactive_cases(void)
{
    const int count = qp_count(qp_files[1]);
    int k, none = 0, some = 0;
    for (k = 0; k < count; ++k) {
        load_qp(qp_files[1], k);
        none += qp.n_active == 0;
        some += qp.n_active > 0;
    }
    TEST_ASSERT_TRUE(none >= 2);
    TEST_ASSERT_TRUE(some >= 2);
}

/*
 * The certificate itself: at k = tbm_qp_iteration_bound(L, mu, eps) iterations,
 * f(z_k) - f* <= eps L/2 D^2, from the box centre and from the corner lb (the bound holds for any
 * feasible start). Slack: the float iteration stalls at ||dz|| ~ u (L/mu) ||z|| (see the top),
 * which adds up to L/2 ||dz||^2 to the gap; plus 1e-15 relative for evaluating the gap in double.
 */
static void test_certificate_holds(void)
{
    static const double eps_list[] = {1e-2, 1e-4, 1e-6
#if TBM_USE_DOUBLE
                                      , 1e-10, 1e-13
#endif
    };
    int fi, k;
    size_t e;
    for (fi = 0; fi < 2; ++fi) {
        const int count = qp_count(qp_files[fi]);
        for (k = 0; k < count; ++k) {
            load_qp(qp_files[fi], k);
            for (e = 0; e < sizeof(eps_list) / sizeof(eps_list[0]); ++e) {
                const double eps = eps_list[e];
                double bound, g, slack, dz;
                int start, i;
                setup_qp(eps);
                bound = eps * cache.L / 2.0 * cache.diam2;
                dz = 4.0 * UNIT_ROUNDOFF * kappa_z() * (1.0 + norm2(qp.z, qp.n));
                slack = 0.5 * (cache.L > cache.lambda_max ? cache.L : cache.lambda_max) * scale_max2() * dz * dz +
                        1e-15 * (fabs(qp.fstar) + 1.0);
                for (start = 0; start < 2; ++start) {
                    for (i = 0; i < qp.n; ++i) {
                        z0_r[i] = (tbm_real_t)qp.lb[i];
                    }
                    solve(start == 0 ? NULL : z0_r, cache.bound_iterations);
                    g = gap(sol.z);
                    TEST_ASSERT_TRUE_MESSAGE(g >= -slack, td_msg("%s qp%d: f(z) < f*: %.3g", qp_files[fi], k, g));
                    TEST_ASSERT_TRUE_MESSAGE(g <= bound + slack,
                                             td_msg("%s qp%d eps %g start %d: f - f* = %.3g > eps L/2 D^2 = %.3g",
                                                    qp_files[fi], k, eps, start, g, bound));
                }
            }
        }
    }
}

/* ---- warm start and residual ----------------------------------------------------------------- */

/* Starting at the exact solution: it stays there (one gradient step of ~0 length, 0 iterations;
 * and the full bound). Tolerance: one gradient rounding times the largest step plus the rounding
 * of z* itself. */
static void test_warm_start_at_solution_stays(void)
{
    int fi, k, i;
    for (fi = 0; fi < 2; ++fi) {
        const int count = qp_count(qp_files[fi]);
        for (k = 0; k < count; ++k) {
            double tol0, e;
            load_qp(qp_files[fi], k);
            setup_qp(1e-6);
            for (i = 0; i < qp.n; ++i) {
                z0_r[i] = (tbm_real_t)qp.z[i];
            }
            tol0 = 2.0 * gradient_rounding() * step_max() + 2.0 * UNIT_ROUNDOFF * (1.0 + td_max_abs(qp.z, qp.n));
            solve(z0_r, 0);
            for (i = 0; i < qp.n; ++i) {
                TEST_ASSERT_DOUBLE_WITHIN_MESSAGE(tol0 + 2.0 * UNIT_ROUNDOFF * kappa_z(), qp.z[i],
                                                  (double)sol.z[i], td_msg("%s qp%d z[%d], 0 iterations", qp_files[fi], k, i));
            }
            /* residual ~0 at the solution */
            TEST_ASSERT_TRUE_MESSAGE((double)sol.residual <= 2.0 * gradient_rounding(),
                                     td_msg("%s qp%d: residual %.3g at z*", qp_files[fi], k, (double)sol.residual));
            solve(z0_r, cache.bound_iterations);
            e = err2();
            TEST_ASSERT_TRUE_MESSAGE(e <= 4.0 * UNIT_ROUNDOFF * kappa_z() * (1.0 + norm2(qp.z, qp.n)),
                                     td_msg("%s qp%d: drifted %.3g from z*", qp_files[fi], k, e));
        }
    }
}

/* Residual: ~0 at the exact solution (z0 = z*, 0 iterations: one gradient step of ~zero length),
 * large away from it (box centre, 0 iterations), three orders apart at least; and the reported
 * value always equals the natural residual computed here in double (up to gradient rounding). */
static void test_residual_zero_at_solution_large_away(void)
{
    int fi, k, i;
    for (fi = 0; fi < 2; ++fi) {
        const int count = qp_count(qp_files[fi]);
        for (k = 0; k < count; ++k) {
            double r_star, r_far;
            load_qp(qp_files[fi], k);
            if (qp.n == 1) {
                continue; /* one gradient step solves a scalar QP exactly */
            }
            setup_qp(1e-6);
            for (i = 0; i < qp.n; ++i) {
                z0_r[i] = (tbm_real_t)qp.z[i];
            }
            solve(z0_r, 0);
            r_star = (double)sol.residual;
            solve(NULL, 0);
            r_far = (double)sol.residual;
            printf("%s qp%d: residual at z* %.2e, one step from the centre %.2e\n", qp_files[fi], k, r_star, r_far);
            TEST_ASSERT_TRUE(r_star <= 2.0 * gradient_rounding());
            TEST_ASSERT_TRUE_MESSAGE(r_far > 1e-2, td_msg("%s qp%d: residual %.3g after one step", qp_files[fi], k, r_far));
            TEST_ASSERT_TRUE_MESSAGE(r_far > 1000.0 * r_star,
                                     td_msg("%s qp%d: residual %.3g away vs %.3g at z*", qp_files[fi], k, r_far, r_star));
            TEST_ASSERT_DOUBLE_WITHIN(gradient_rounding() + 4.0 * UNIT_ROUNDOFF, residual_double(sol.z), r_far);
            TEST_ASSERT_EQUAL_INT(TBM_QP_UNCERTIFIED, sol.status);
        }
    }
}

/*
 * Warm start from a point 1e-3 away from z* (every coordinate, clamped) against the cold start
 * (box centre) at a fixed small count of 10 iterations: smaller residual and smaller f - f* (the
 * certified quantity; the Euclidean error of the non-monotone accelerated iterates is not ordered
 * at a fixed count: with the Jacobi-scaled iteration one stored QP ends 1.37e-3 from z* cold and
 * 1.56e-3 warm, at f - f* of 1e-5 and 3e-6); and the cold start has not reached the warm start's
 * residual in any of its first 10 iterations.
 */
static void test_warm_start_beats_cold_start(void)
{
    const int k_fixed = 10;
    int fi, k, i, j;
    for (fi = 0; fi < 2; ++fi) {
        const int count = qp_count(qp_files[fi]);
        for (k = 0; k < count; ++k) {
            double r_warm, e_warm, r_cold, e_cold;
            int first = -1;
            load_qp(qp_files[fi], k);
            if (qp.n < 5) {
                continue;
            }
            setup_qp(1e-6);
            for (i = 0; i < qp.n; ++i) {
                double v = qp.z[i] + ((i % 2) ? 1e-3 : -1e-3);
                v = v < qp.lb[i] ? qp.lb[i] : (v > qp.ub[i] ? qp.ub[i] : v);
                z0_r[i] = (tbm_real_t)v;
            }
            solve(z0_r, k_fixed);
            r_warm = (double)sol.residual;
            e_warm = gap(sol.z);
            solve(NULL, k_fixed);
            r_cold = (double)sol.residual;
            e_cold = gap(sol.z);
            TEST_ASSERT_TRUE_MESSAGE(r_warm < r_cold, td_msg("%s qp%d: residual warm %.3g >= cold %.3g", qp_files[fi], k,
                                                             r_warm, r_cold));
            TEST_ASSERT_TRUE_MESSAGE(e_warm < e_cold, td_msg("%s qp%d: f - f* warm %.3g >= cold %.3g", qp_files[fi], k,
                                                             e_warm, e_cold));
            for (j = 0; j <= k_fixed; ++j) {
                solve(NULL, j);
                TEST_ASSERT_TRUE((double)sol.residual > r_warm);
            }
            for (j = k_fixed + 1; j <= cache.bound_iterations && first < 0; ++j) {
                solve(NULL, j);
                if ((double)sol.residual <= r_warm) {
                    first = j;
                }
            }
            printf("%s qp%d: residual after %d iterations: warm %.2e, cold %.2e; cold reaches warm's at %d\n",
                   qp_files[fi], k, k_fixed, r_warm, r_cold, first);
        }
    }
}

/* ---- iteration bound -------------------------------------------------------------------------- */

static void test_iteration_bound_formula(void)
{
    /* ceil(ln eps / ln(1 - sqrt(mu/L))), by hand:
     *   L=4,   mu=1, eps=1e-3: ln 1e-3 / ln 0.5  =  6.9078 / 0.69315 =    9.97 -> 10
     *   L=100, mu=1, eps=1e-4: ln 1e-4 / ln 0.9  =  9.2103 / 0.10536 =   87.42 -> 88
     *   L=1e4, mu=1, eps=1e-6: ln 1e-6 / ln 0.99 = 13.8155 / 0.010050 = 1374.6 -> 1375
     *   L=9,   mu=1, eps=0.5:  ln 0.5 / ln(2/3)  =  0.69315 / 0.40547 =   1.71 -> 2
     *   L=2,   mu=0.5 (ratio 1/4, rate 0.5), eps=1e-9: 20.723 / 0.69315 = 29.9 -> 30
     *   L=mu:  rate 0 -> one iteration (documented: the bound is met after the first) */
    TEST_ASSERT_EQUAL_INT(10, (int)tbm_qp_iteration_bound(4.0, 1.0, 1e-3));
    TEST_ASSERT_EQUAL_INT(88, (int)tbm_qp_iteration_bound(100.0, 1.0, 1e-4));
    TEST_ASSERT_EQUAL_INT(1375, (int)tbm_qp_iteration_bound(1e4, 1.0, 1e-6));
    TEST_ASSERT_EQUAL_INT(2, (int)tbm_qp_iteration_bound(9.0, 1.0, 0.5));
    TEST_ASSERT_EQUAL_INT(30, (int)tbm_qp_iteration_bound(2.0, 0.5, 1e-9));
    TEST_ASSERT_EQUAL_INT(1, (int)tbm_qp_iteration_bound(3.0, 3.0, 1e-4));
    /* scale invariance: only mu/L matters */
    TEST_ASSERT_EQUAL_INT(88, (int)tbm_qp_iteration_bound(100e6, 1e6, 1e-4));
    /* saturation: ln 1e-4 / ln(1 - 1e-12) = 9.2e12 does not fit in 32 bits */
    TEST_ASSERT_TRUE(tbm_qp_iteration_bound(1.0, 1e-24, 1e-4) == 2147483647L);
    /* invalid arguments */
    TEST_ASSERT_TRUE(tbm_qp_iteration_bound(0.0, 1.0, 1e-4) == -1L);
    TEST_ASSERT_TRUE(tbm_qp_iteration_bound(-1.0, -2.0, 1e-4) == -1L);
    TEST_ASSERT_TRUE(tbm_qp_iteration_bound(1.0, 0.0, 1e-4) == -1L);
    TEST_ASSERT_TRUE(tbm_qp_iteration_bound(1.0, 2.0, 1e-4) == -1L); /* mu > L */
    TEST_ASSERT_TRUE(tbm_qp_iteration_bound(4.0, 1.0, 0.0) == -1L);
    TEST_ASSERT_TRUE(tbm_qp_iteration_bound(4.0, 1.0, 1.0) == -1L);
    TEST_ASSERT_TRUE(tbm_qp_iteration_bound(INFINITY, 1.0, 1e-4) == -1L);
    TEST_ASSERT_TRUE(tbm_qp_iteration_bound(NAN, 1.0, 1e-4) == -1L);
    TEST_ASSERT_TRUE(tbm_qp_iteration_bound(4.0, NAN, 1e-4) == -1L);
    TEST_ASSERT_TRUE(tbm_qp_iteration_bound(4.0, 1.0, NAN) == -1L);
}

/*
 * Library bug (tbm_qp.c, tbm_qp_iteration_bound): for mu/L below ~3e-33, 1 - sqrt(mu/L) rounds
 * to 1.0, log(rate) = 0 and ln(eps)/0 = -inf; ceil(-inf) passes the saturation test
 * `!(k < 2147483647.0)` and `k < 0.0 ? 0L` returns 0 iterations, although the header promises
 * INT32 saturation (2147483647) when the bound does not fit. The true bound here is ~9e20.
 */
static void test_iteration_bound_saturates_for_tiny_mu_over_L(void)
{
    TEST_ASSERT_EQUAL_INT_MESSAGE(2147483647, (int)tbm_qp_iteration_bound(1.0, 1e-40, 1e-4),
                                  "bound for mu/L = 1e-40 must saturate, not be 0");
}

/* 1 if a (n x n, symmetric, destroyed) minus t I is positive definite (Cholesky succeeds). */
static int shifted_pd(double *a, int n, double t)
{
    int i, j, k;
    for (i = 0; i < n; ++i) {
        a[i * n + i] -= t;
    }
    for (j = 0; j < n; ++j) {
        double d = a[j * n + j];
        for (k = 0; k < j; ++k) {
            d -= a[j * n + k] * a[j * n + k];
        }
        if (!(d > 0.0)) {
            return 0;
        }
        d = sqrt(d);
        a[j * n + j] = d;
        for (i = j + 1; i < n; ++i) {
            double v = a[i * n + j];
            for (k = 0; k < j; ++k) {
                v -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = v / d;
        }
    }
    return 1;
}

/* Extreme eigenvalues of the symmetric m (n x n) by bisection on the definiteness of m - t I
 * and t I - m: an eigenvalue method independent of the solver's Jacobi sweeps. */
static double sh_scratch[QP_MAX * QP_MAX];
static void eig_bisect(const double *m, int n, double *lmin, double *lmax)
{
    double g = 0.0, lo, hi;
    int i, j, it, side;
    *lmin = 0.0;
    *lmax = 0.0;
    for (i = 0; i < n; ++i) {
        double r = 0.0;
        for (j = 0; j < n; ++j) {
            r += fabs(m[i * n + j]);
        }
        g = r > g ? r : g;
    }
    for (side = 0; side < 2; ++side) {
        lo = -g;
        hi = g;
        for (it = 0; it < 200; ++it) {
            const double t = 0.5 * (lo + hi);
            int pd;
            for (i = 0; i < n * n; ++i) {
                sh_scratch[i] = side == 0 ? m[i] : -m[i];
            }
            /* side 0: m - t I > 0 <=> t < lambda_min; side 1: -m - t I > 0 <=> -t > lambda_max */
            pd = shifted_pd(sh_scratch, n, t);
            if (pd) {
                lo = t;
            } else {
                hi = t;
            }
        }
        if (side == 0) {
            *lmin = lo;
        } else {
            *lmax = -lo;
        }
    }
}

/* Entry (i, j) of the matrix the solver uses, by the documented construction (tbm_qp.h): with
 * the structured product of block size m = cache.kron_m, fl(A_bc) + [k = l] fl(B_bc) from
 * A_bc = H(bm, cm + 1), B_bc = H(bm, cm) - A_bc of the symmetric H; else fl(H_ij). */
static double stored_h(int i, int j)
{
    const int n = qp.n, m = cache.kron_m;
    if (m > 0) {
        const int b = i / m, c = j / m;
        const double a = qp.H[(b * m) * n + c * m + 1];
        const double d = qp.H[(b * m) * n + c * m];
        const double ar = (double)(tbm_real_t)a;
        return (i % m) == (j % m) ? ar + (double)(tbm_real_t)(d - a) : ar;
    }
    return (double)(tbm_real_t)qp.H[i * n + j];
}

/* The documented certificate of the stored matrix scaled by s (NULL: identity). */
static double scaled_m[QP_MAX * QP_MAX];
static void documented_certificate(const double *s, double *L, double *mu)
{
    const int n = qp.n;
    double gersh = 0.0, frob2 = 0.0, round2 = 0.0, B, lmin, lmax;
    int i, j;
    for (i = 0; i < n; ++i) {
        double row = 0.0;
        for (j = 0; j < n; ++j) {
            const double sij = s == NULL ? 1.0 : s[i] * s[j];
            const double h = stored_h(i, j);
            row += fabs(sij * h);
            frob2 += sij * h * sij * h;
            round2 += sij * (h - qp.H[i * n + j]) * sij * (h - qp.H[i * n + j]);
            scaled_m[i * n + j] = sij * qp.H[i * n + j];
        }
        gersh = row > gersh ? row : gersh;
    }
    eig_bisect(scaled_m, n, &lmin, &lmax);
    B = sqrt(frob2) < gersh ? sqrt(frob2) : gersh;
    B *= 1.0 + 1e-12 * (double)n;
    *L = lmax + sqrt(round2) + 1e-13 * (double)n * B;
    *L = *L < B ? *L : B;
    *mu = lmin - sqrt(round2) - 1e-13 * (double)n * B;
}

/*
 * The cache follows the documented construction, for every stored QP:
 *  - lambda_min, lambda_max (Jacobi on the double H) equal numpy's eigenvalues to 1e-10 relative
 *    (Jacobi is accurate to a few ulps of ||H||; 1e-10 allows for cond 1e4);
 *  - for both scalings, s = 1 and s_i = 1/sqrt(H_ii), with M = S H S, S fl(H) S its stored form
 *    and B = min(Gershgorin, Frobenius) of S fl(H) S (times 1 + 1e-12 n):
 *      L = min(lambda_max(M) + ||S (fl(H) - H) S||_F + 1e-13 n B, B) >= lambda_max (Weyl),
 *      mu = lambda_min(M) - ||S (fl(H) - H) S||_F - 1e-13 n B <= lambda_min (Weyl),
 *    with the eigenvalues of M from bisection on Cholesky here (1e-9 relative agreement);
 *  - the cache holds the scaling with the larger mu/L (cache.scaled), the identity on a tie;
 *  - step_i = s_i^2 / L, metric_i = 1 / s_i^2 and beta = (sqrt L - sqrt mu) / (sqrt L + sqrt mu)
 *    rounded to tbm_real_t, D^2 = sum (ub - lb)^2 / s_i^2;
 *  - bound_iterations = tbm_qp_iteration_bound(L, mu, eps) and the status follows it.
 */
static void test_cache_follows_documented_construction(void)
{
    static double s[QP_MAX];
    int fi, k, i, n_scaled = 0, n_total = 0;
    for (fi = 0; fi < 2; ++fi) {
        const int count = qp_count(qp_files[fi]);
        for (k = 0; k < count; ++k) {
            double L1, mu1, Ls, mus, L, mu, sl, sm, tol;
            int pick_scaled, tie;
            load_qp(qp_files[fi], k);
            setup_qp(1e-5);
            TEST_ASSERT_DOUBLE_WITHIN(1e-10 * qp.lmax, qp.lmin, cache.lambda_min);
            TEST_ASSERT_DOUBLE_WITHIN(1e-10 * qp.lmax, qp.lmax, cache.lambda_max);
            for (i = 0; i < qp.n; ++i) {
                s[i] = 1.0 / sqrt(qp.H[i * qp.n + i]);
            }
            documented_certificate(NULL, &L1, &mu1);
            documented_certificate(s, &Ls, &mus);
            pick_scaled = mus * L1 > mu1 * Ls;
            tie = fabs(mus * L1 - mu1 * Ls) <= 1e-8 * mu1 * Ls;
            if (!tie) {
                TEST_ASSERT_EQUAL_INT_MESSAGE(pick_scaled, cache.scaled, td_msg("%s qp%d: scaling choice", qp_files[fi], k));
            }
            L = cache.scaled ? Ls : L1;
            mu = cache.scaled ? mus : mu1;
            mu = mu > L ? L : mu;
            tol = 1e-9 * L;
            TEST_ASSERT_DOUBLE_WITHIN_MESSAGE(tol, L, cache.L, td_msg("%s qp%d: L", qp_files[fi], k));
            TEST_ASSERT_DOUBLE_WITHIN_MESSAGE(tol, mu, cache.mu, td_msg("%s qp%d: mu", qp_files[fi], k));
            TEST_ASSERT_TRUE(cache.mu > 0.0 && cache.mu <= cache.L);
            if (!cache.scaled) {
                TEST_ASSERT_TRUE(cache.L >= cache.lambda_max && cache.mu <= cache.lambda_min);
            }
            n_scaled += cache.scaled;
            ++n_total;
            sl = sqrt(cache.L);
            sm = sqrt(cache.mu);
            for (i = 0; i < qp.n; ++i) {
                const double si = scale_of(i);
                TEST_ASSERT_TRUE(cache.step[i] == (tbm_real_t)(si * si / cache.L));
                TEST_ASSERT_TRUE(cache.metric[i] == (tbm_real_t)(1.0 / (si * si)));
            }
            TEST_ASSERT_TRUE(cache.beta == (tbm_real_t)((sl - sm) / (sl + sm)));
            TEST_ASSERT_TRUE(cache.accuracy == 1e-5);
            {
                double d2 = 0.0;
                for (i = 0; i < qp.n; ++i) {
                    const double si = scale_of(i);
                    d2 += (qp.ub[i] - qp.lb[i]) * (qp.ub[i] - qp.lb[i]) / (si * si);
                }
                TEST_ASSERT_DOUBLE_WITHIN(1e-14 * d2, d2, cache.diam2);
            }
            TEST_ASSERT_EQUAL_INT((int)tbm_qp_iteration_bound(cache.L, cache.mu, 1e-5), cache.bound_iterations);
            if (cache.bound_iterations > 1) {
                solve(NULL, cache.bound_iterations - 1);
                TEST_ASSERT_EQUAL_INT(TBM_QP_UNCERTIFIED, sol.status);
            }
            solve(NULL, cache.bound_iterations);
            TEST_ASSERT_EQUAL_INT(TBM_QP_CERTIFIED, sol.status);
        }
    }
    printf("Jacobi scaling kept for %d of %d stored QPs\n", n_scaled, n_total);
    TEST_ASSERT_NOT_NULL(tbm_qp_status_str(TBM_QP_CERTIFIED));
    TEST_ASSERT_EQUAL_STRING("unknown status", tbm_qp_status_str(TBM_QP_STATUS_COUNT_));
}

/*
 * The iterates are those of the documented scheme: z_0 = P(y_0 - S^2 g(y_0)/L) from the clamped
 * warm start y_0, then z_{j+1} = P(y_j - S^2 g(y_j)/L), y_{j+1} = z_{j+1} + beta (z_{j+1} - z_j), here
 * recomputed in double with the cache's step and beta. After 3 and 25 iterations from the box
 * centre the solver's z equals this reference up to rounding: double 1e-12, float 1e-4 (a few
 * hundred roundings of O(1) values in a contracting iteration).
 */
static void test_iterates_follow_the_scheme(void)
{
    static const int counts[2] = {3, 25};
    static double y[QP_MAX], zp[QP_MAX], g[QP_MAX], zr[QP_MAX];
    const double tol = TBM_USE_DOUBLE ? 1e-12 : 1e-4;
    int fi, k, c, i, j, it;
    for (fi = 0; fi < 2; ++fi) {
        const int count = qp_count(qp_files[fi]);
        for (k = 0; k < count; ++k) {
            load_qp(qp_files[fi], k);
            setup_qp(1e-6);
            for (c = 0; c < 2; ++c) {
                const double beta = (double)cache.beta;
                double e;
                for (i = 0; i < qp.n; ++i) {
                    y[i] = 0.5 * (qp.lb[i] + qp.ub[i]);
                }
                for (it = 0; it <= counts[c]; ++it) {
                    for (i = 0; i < qp.n; ++i) {
                        double s = qp.f[i];
                        for (j = 0; j < qp.n; ++j) {
                            s += stored_h(i, j) * y[j];
                        }
                        g[i] = s;
                    }
                    for (i = 0; i < qp.n; ++i) {
                        double z = y[i] - (double)cache.step[i] * g[i];
                        z = z < qp.lb[i] ? qp.lb[i] : (z > qp.ub[i] ? qp.ub[i] : z);
                        y[i] = it == 0 ? z : z + beta * (z - zp[i]);
                        zp[i] = z;
                        zr[i] = z;
                    }
                }
                solve(NULL, counts[c]);
                e = 0.0;
                for (i = 0; i < qp.n; ++i) {
                    const double d = fabs((double)sol.z[i] - zr[i]);
                    e = d > e ? d : e;
                }
                TEST_ASSERT_TRUE_MESSAGE(e <= tol, td_msg("%s qp%d: after %d iterations max |z - z_ref| = %.3g",
                                                          qp_files[fi], k, counts[c], e));
            }
        }
    }
}

/* ---- online count from the warm start (tbm_qp_solve_certified) -------------------------------- */

/* Deterministic pseudo-random numbers in [-1, 1) (LCG; the tests need no statistics, only spread). */
static unsigned long lcg_state = 12345UL;
static double lcg_uniform(void)
{
    lcg_state = (lcg_state * 1103515245UL + 12345UL) & 0x7fffffffUL;
    return 2.0 * (double)lcg_state / 2147483648.0 - 1.0;
}

/* Warm start kind w for the current QP into z0_r: 0 box centre, 1 corner lb, 2 random in the box,
 * 3.. z* plus a random offset of size 10^-(w-2) per coordinate (clamped). */
#define WARM_KINDS 9
static void warm_start(int w)
{
    int i;
    for (i = 0; i < qp.n; ++i) {
        double v;
        if (w == 0) {
            v = 0.5 * (qp.lb[i] + qp.ub[i]);
        } else if (w == 1) {
            v = qp.lb[i];
        } else if (w == 2) {
            v = qp.lb[i] + 0.5 * (lcg_uniform() + 1.0) * (qp.ub[i] - qp.lb[i]);
        } else {
            v = qp.z[i] + pow(10.0, -(double)(w - 2)) * lcg_uniform();
        }
        v = v < qp.lb[i] ? qp.lb[i] : (v > qp.ub[i] ? qp.ub[i] : v);
        z0_r[i] = (tbm_real_t)v;
    }
}

/* The documented online count, in double from the stored QP: y0 = z0 (feasible), z_0 = P(y0 - S^2
 * (H y0 + f) / L), d2 = sum (y0 - z_0)^2 / s^2, the smallest k <= bound with
 * d2 <= eps mu D^2 / (2 (L - mu)) (1 - sqrt(mu/L))^-k. Also returns the pieces of (3)-(4) of
 * tbm_qp.h: ||G||^2 = L^2 d2, f(z_0) - f* and ||y0 - z*|| (scaled). */
static double online_z0[QP_MAX];
static double online_d2;
static int documented_online_count(double eps, double *G2, double *gap0, double *dist0)
{
    const int n = qp.n;
    const double rate = 1.0 - sqrt(cache.mu / cache.L);
    double d2 = 0.0, t, r2 = 0.0;
    int i, j, k = 0;
    for (i = 0; i < n; ++i) {
        const double si = scale_of(i);
        double g = qp.f[i], z;
        for (j = 0; j < n; ++j) {
            g += qp.H[i * n + j] * (double)z0_r[j];
        }
        z = (double)z0_r[i] - si * si / cache.L * g;
        z = z < qp.lb[i] ? qp.lb[i] : (z > qp.ub[i] ? qp.ub[i] : z);
        online_z0[i] = z;
        d2 += ((double)z0_r[i] - z) * ((double)z0_r[i] - z) / (si * si);
        r2 += ((double)z0_r[i] - qp.z[i]) * ((double)z0_r[i] - qp.z[i]) / (si * si);
    }
    *G2 = cache.L * cache.L * d2;
    *dist0 = sqrt(r2);
    {
        /* gap() of the double z_0 */
        double quad = 0.0, lin = 0.0;
        for (i = 0; i < n; ++i) {
            const double di = online_z0[i] - qp.z[i];
            double gi = qp.f[i], hd = 0.0;
            for (j = 0; j < n; ++j) {
                gi += qp.H[i * n + j] * qp.z[j];
                hd += qp.H[i * n + j] * (online_z0[j] - qp.z[j]);
            }
            quad += di * hd;
            lin += gi * di;
        }
        *gap0 = 0.5 * quad + lin;
    }
    online_d2 = d2;
    t = eps * cache.mu * cache.diam2 / (2.0 * (cache.L - cache.mu));
    while (k < cache.bound_iterations && d2 > t) {
        t /= rate;
        ++k;
    }
    return k;
}

/* The count for d2 moved by the rounding of the solver's gradient at y0 (gradient_rounding() per
 * entry, times the step, in the scaled norm): dir < 0 the smallest, dir > 0 the largest. */
static int online_count_for(double eps, double d2_exact, int dir)
{
    const double rate = 1.0 - sqrt(cache.mu / cache.L);
    double es2 = 0.0, r, d2, t;
    int i, k = 0;
    for (i = 0; i < qp.n; ++i) {
        const double si = scale_of(i);
        const double e = (double)cache.step[i] * gradient_rounding();
        es2 += e * e / (si * si);
    }
    r = sqrt(d2_exact) + (dir < 0 ? -1.0 : 1.0) * sqrt(es2);
    d2 = r < 0.0 ? 0.0 : r * r;
    t = eps * cache.mu * cache.diam2 / (2.0 * (cache.L - cache.mu));
    while (k < cache.bound_iterations && d2 > t) {
        t /= rate;
        ++k;
    }
    return k;
}

/*
 * The online count certifies the same target as the a-priori count: from every warm start of
 * warm_start() (centre, corner, random, z* + 1e-1 .. 1e-6 noise) and eps in {1e-2, 1e-4, 1e-6},
 * on every stored QP: (a) the pieces of the derivation in tbm_qp.h hold in double:
 * (3) f(z_0) - f* <= ||G||^2 (1/(2 mu) - 1/(2 L)) and ||y0 - z*|| <= 2 ||G|| / mu;
 * (b) the solver runs the documented count (recomputed here in double; the solver's table is
 * rounded down, so it may ask for one more; and its d2 comes from its own rounded gradient, so
 * the count is checked within the range that rounding allows), at most the a-priori count, and says
 * CERTIFIED; (c) the result meets f - f* <= eps L/2 D^2 (slack of test_certificate_holds).
 * The warm starts near z* must exercise counts below the a-priori one.
 */
static void test_online_count_certifies(void)
{
    static const double eps_list[] = {1e-2, 1e-4, 1e-6};
    int fi, k, w, below = 0, zero = 0, cases = 0, exact = 0;
    size_t e;
    double worst_ratio = 0.0;
    for (fi = 0; fi < 2; ++fi) {
        const int count = qp_count(qp_files[fi]);
        for (k = 0; k < count; ++k) {
            load_qp(qp_files[fi], k);
            for (e = 0; e < sizeof(eps_list) / sizeof(eps_list[0]); ++e) {
                const double eps = eps_list[e];
                double target, slack, dz;
                setup_qp(eps);
                target = eps * cache.L / 2.0 * cache.diam2;
                dz = 4.0 * UNIT_ROUNDOFF * kappa_z() * (1.0 + norm2(qp.z, qp.n));
                slack = 0.5 * (cache.L > cache.lambda_max ? cache.L : cache.lambda_max) * scale_max2() * dz * dz +
                        1e-15 * (fabs(qp.fstar) + 1.0);
                for (w = 0; w < WARM_KINDS; ++w) {
                    double G2, gap0, dist0, g;
                    int want;
                    warm_start(w);
                    want = documented_online_count(eps, &G2, &gap0, &dist0);
                    TEST_ASSERT_TRUE_MESSAGE(gap0 <= G2 * (0.5 / cache.mu - 0.5 / cache.L) * (1.0 + 1e-9) + 1e-13 * (fabs(qp.fstar) + 1.0),
                                             td_msg("%s qp%d warm %d: (3) f(z_0) - f* = %.3g > %.3g", qp_files[fi], k, w,
                                                    gap0, G2 * (0.5 / cache.mu - 0.5 / cache.L)));
                    TEST_ASSERT_TRUE_MESSAGE(dist0 <= 2.0 * sqrt(G2) / cache.mu * (1.0 + 1e-9) + 1e-12,
                                             td_msg("%s qp%d warm %d: ||y0 - z*|| = %.3g > 2 ||G|| / mu = %.3g",
                                                    qp_files[fi], k, w, dist0, 2.0 * sqrt(G2) / cache.mu));
                    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_solve_certified(&cache, f_r, z0_r, 1000000, &qp_work, &sol));
                    TEST_ASSERT_EQUAL_INT(TBM_QP_CERTIFIED, sol.status);
                    TEST_ASSERT_TRUE(sol.iterations <= cache.bound_iterations);
                    {
                        const int lo = online_count_for(eps, online_d2, -1);
                        const int hi = online_count_for(eps, online_d2, 1) + 1;
                        TEST_ASSERT_TRUE_MESSAGE(sol.iterations >= lo && sol.iterations <= hi,
                                                 td_msg("%s qp%d eps %g warm %d: %d iterations, documented count %d "
                                                        "(%d..%d with the gradient's rounding)",
                                                        qp_files[fi], k, eps, w, sol.iterations, want, lo, hi));
                        exact += sol.iterations == want || sol.iterations == want + 1;
                    }
                    g = gap(sol.z);
                    TEST_ASSERT_TRUE_MESSAGE(g <= target + slack,
                                             td_msg("%s qp%d eps %g warm %d (%d iterations): f - f* = %.3g > eps L/2 D^2 = %.3g",
                                                    qp_files[fi], k, eps, w, sol.iterations, g, target));
                    if (sol.iterations < cache.bound_iterations) {
                        ++below;
                        worst_ratio = g / target > worst_ratio ? g / target : worst_ratio;
                    }
                    zero += sol.iterations == 0;
                    ++cases;
                }
            }
        }
    }
    printf("online count: %d of %d solves below the a-priori count (%d with 0 iterations); "
           "largest (f - f*) / (eps L/2 D^2) among them %.3g; %d of them ran the double-precision count "
           "(or one more)\n", below, cases, zero, worst_ratio, exact);
    TEST_ASSERT_TRUE(below >= cases / 4);
    TEST_ASSERT_TRUE(zero > 0);
}

/* A cap below the certified count: exactly the cap is run, UNCERTIFIED; a cap at or above it runs
 * the certified count; 0 from far away is uncertified; a non-finite f is reported as before. */
static void test_online_count_cap(void)
{
    double G2, gap0, dist0;
    int want;
    load_qp(qp_files[1], 4); /* a loop QP with active bounds */
    TEST_ASSERT_TRUE(qp.n_active > 0);
    setup_qp(1e-4);
    warm_start(0);
    want = documented_online_count(1e-4, &G2, &gap0, &dist0);
    TEST_ASSERT_TRUE(want >= 3);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_solve_certified(&cache, f_r, z0_r, 2, &qp_work, &sol));
    TEST_ASSERT_EQUAL_INT(2, sol.iterations);
    TEST_ASSERT_EQUAL_INT(TBM_QP_UNCERTIFIED, sol.status);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_solve_certified(&cache, f_r, z0_r, 0, &qp_work, &sol));
    TEST_ASSERT_EQUAL_INT(0, sol.iterations);
    TEST_ASSERT_EQUAL_INT(TBM_QP_UNCERTIFIED, sol.status);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_solve_certified(&cache, f_r, z0_r, want + 1, &qp_work, &sol));
    TEST_ASSERT_TRUE(sol.iterations >= want && sol.iterations <= want + 1);
    TEST_ASSERT_EQUAL_INT(TBM_QP_CERTIFIED, sol.status);
    /* the same iterates as the fixed-count solve with that count */
    {
        static tbm_real_t z_online[QP_MAX];
        const int it = sol.iterations;
        int i;
        memcpy(z_online, sol.z, (size_t)qp.n * sizeof(tbm_real_t));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_solve(&cache, f_r, z0_r, it, &qp_work, &sol));
        for (i = 0; i < qp.n; ++i) {
            TEST_ASSERT_TRUE(sol.z[i] == z_online[i]);
        }
    }
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_qp_solve_certified(&cache, f_r, z0_r, -1, &qp_work, &sol));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_qp_solve_certified(&cache, NULL, z0_r, 5, &qp_work, &sol));
    f_r[0] = (tbm_real_t)NAN;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_solve_certified(&cache, f_r, z0_r, 100, &qp_work, &sol));
    TEST_ASSERT_EQUAL_INT(TBM_QP_NONFINITE, sol.status);
}

/* ---- invalid inputs --------------------------------------------------------------------------- */

static void test_invalid_inputs(void)
{
    double H2[4] = {2.0, 0.5, 0.5, 1.0};
    double lb2[2] = {-1.0, -1.0};
    double ub2[2] = {1.0, 1.0};
    double asym[4] = {2.0, 0.5, 0.4, 1.0};
    double indef[4] = {1.0, 2.0, 2.0, 1.0};   /* eigenvalues 3, -1 */
    double singular[4] = {1.0, 1.0, 1.0, 1.0}; /* PSD, eigenvalue 0 */
    double negdef[4] = {-1.0, 0.0, 0.0, -2.0};
    double nanH[4] = {2.0, NAN, NAN, 1.0};
    double lb_bad[2] = {-1.0, 2.0};
    double lb_nan[2] = {-1.0, NAN};
    tbm_real_t f2[2] = {(tbm_real_t)1, (tbm_real_t)NAN};
    int i;

    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_setup(&cache, 2, H2, lb2, ub2, 1e-4, &setup_work));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NOT_CONVEX, tbm_qp_setup(&cache, 2, asym, lb2, ub2, 1e-4, &setup_work));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NOT_CONVEX, tbm_qp_setup(&cache, 2, indef, lb2, ub2, 1e-4, &setup_work));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NOT_CONVEX, tbm_qp_setup(&cache, 2, singular, lb2, ub2, 1e-4, &setup_work));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NOT_CONVEX, tbm_qp_setup(&cache, 2, negdef, lb2, ub2, 1e-4, &setup_work));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NUMERIC, tbm_qp_setup(&cache, 2, nanH, lb2, ub2, 1e-4, &setup_work));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_LIMITS, tbm_qp_setup(&cache, 2, H2, lb_bad, ub2, 1e-4, &setup_work));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NUMERIC, tbm_qp_setup(&cache, 2, H2, lb_nan, ub2, 1e-4, &setup_work));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_qp_setup(&cache, 0, H2, lb2, ub2, 1e-4, &setup_work));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_qp_setup(&cache, -3, H2, lb2, ub2, 1e-4, &setup_work));
    /* n > TBM_MAX_NZ is rejected before H is read (big holds the vectors) */
    for (i = 0; i < (int)(sizeof(big) / sizeof(big[0])); ++i) {
        big[i] = 1.0;
    }
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_qp_setup(&cache, TBM_MAX_NZ + 1, big, big, big, 1e-4, &setup_work));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_qp_setup(&cache, 2, H2, lb2, ub2, 0.0, &setup_work));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_qp_setup(&cache, 2, H2, lb2, ub2, 1.0, &setup_work));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_qp_setup(&cache, 2, H2, lb2, ub2, NAN, &setup_work));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_qp_setup(NULL, 2, H2, lb2, ub2, 1e-4, &setup_work));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_qp_setup(&cache, 2, NULL, lb2, ub2, 1e-4, &setup_work));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_qp_setup(&cache, 2, H2, lb2, ub2, 1e-4, NULL));
    /* a tiny asymmetry (below 1e-9 of max |H|, e.g. from rounding) is accepted */
    asym[2] = 0.5 + 1e-12;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_setup(&cache, 2, asym, lb2, ub2, 1e-4, &setup_work));
    /* lb == ub is a fixed variable, allowed */
    lb2[1] = 1.0;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_setup(&cache, 2, H2, lb2, ub2, 1e-4, &setup_work));

    /* solve: misuse and non-finite data */
    lb2[1] = -1.0;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_setup(&cache, 2, H2, lb2, ub2, 1e-4, &setup_work));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_qp_solve(&cache, f2, NULL, -1, &qp_work, &sol));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_qp_solve(&cache, NULL, NULL, 5, &qp_work, &sol));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_qp_solve(&cache, f2, NULL, 5, NULL, &sol));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_qp_solve(&cache, f2, NULL, 5, &qp_work, NULL));
    z0_r[0] = (tbm_real_t)0.25;
    z0_r[1] = (tbm_real_t)7; /* outside: clamped to 1 */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_solve(&cache, f2, z0_r, 5, &qp_work, &sol));
    TEST_ASSERT_EQUAL_INT(TBM_QP_NONFINITE, sol.status);
    TEST_ASSERT_TRUE(sol.z[0] == (tbm_real_t)0.25 && sol.z[1] == (tbm_real_t)1);
    TEST_ASSERT_TRUE(isfinite(sol.residual));
    memset(&cache, 0, sizeof(cache));
    f2[1] = (tbm_real_t)1;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, tbm_qp_solve(&cache, f2, NULL, 5, &qp_work, &sol));
}

/* ---- structured product ------------------------------------------------------------------------ */

/* H = A (x) 1 1' + B (x) I_m into qp (n = m nb, block-major) with A = G G' / nb + 0.1 I (G random) and
 * B of bandwidth bw (diagonal 2 + bw, off-diagonals random in [-0.5, 0.5)), which is positive definite;
 * f random, box [-1, 1] with a few bounds active. */
static void structured_qp_scaled(int m, int nb, int bw, double a_scale)
{
    static double G[TBM_MAX_BLOCKS * TBM_MAX_BLOCKS], A[TBM_MAX_BLOCKS * TBM_MAX_BLOCKS],
        B[TBM_MAX_BLOCKS * TBM_MAX_BLOCKS];
    const int n = m * nb;
    int b, c, k, i, j;
    for (i = 0; i < nb * nb; ++i) {
        G[i] = lcg_uniform();
    }
    for (b = 0; b < nb; ++b) {
        for (c = 0; c <= b; ++c) {
            double a = b == c ? 0.1 : 0.0;
            const int dist = b - c;
            for (k = 0; k < nb; ++k) {
                a += G[b * nb + k] * G[c * nb + k] / (double)nb;
            }
            A[b * nb + c] = A[c * nb + b] = a_scale * a;
            B[b * nb + c] = B[c * nb + b] = b == c ? 2.0 + (double)bw : (dist <= bw ? 0.5 * lcg_uniform() : 0.0);
        }
    }
    qp.n = n;
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) {
            const int bc = (i / m) * nb + j / m;
            qp.H[i * n + j] = A[bc] + ((i % m) == (j % m) ? B[bc] : 0.0);
        }
        qp.f[i] = 3.0 * lcg_uniform();
        f_r[i] = (tbm_real_t)qp.f[i];
        qp.lb[i] = -1.0;
        qp.ub[i] = 1.0;
    }
}

static void structured_qp(int m, int nb, int bw) { structured_qp_scaled(m, nb, bw, 1.0); }

/* The block metric's transform T = P^(-1/2), block b: t1 I + t2 1 1' (tbm_qp.h), from the cache. */
static void block_transform(int m, int b, double *t1, double *t2)
{
    const double d = (double)cache.pm_delta[b], g = (double)cache.pm_gamma[b];
    *t1 = 1.0 / sqrt(d);
    *t2 = (1.0 / sqrt(d + (double)m * g) - *t1) / (double)m;
}

/* The P-norm projection of v onto [lb, ub] for one block, independently of the solver: bisection
 * on rho of rho - r sum_i (clamp(v_i - rho) - v_i) = 0 (increasing), 200 halvings in double. */
static void project_block_ref(const double *v, const double *lb, const double *ub, int m, double r, double *z)
{
    double lo = -1e6, hi = 1e6;
    int it, i;
    for (it = 0; it < 200; ++it) {
        const double rho = 0.5 * (lo + hi);
        double h = 0.0;
        for (i = 0; i < m; ++i) {
            const double t = v[i] - rho;
            h += (t < lb[i] ? lb[i] : (t > ub[i] ? ub[i] : t)) - v[i];
        }
        if (rho - r * h > 0.0) {
            hi = rho;
        } else {
            lo = rho;
        }
    }
    for (i = 0; i < m; ++i) {
        const double t = v[i] - 0.5 * (lo + hi);
        z[i] = t < lb[i] ? lb[i] : (t > ub[i] ? ub[i] : t);
    }
}

/*
 * The block metric (tbm_qp.h). A structured H whose sum directions (A (x) 1 1', scaled up 300x)
 * dwarf the differences (B): for m = 2, 3 and 4
 *  - it is taken (metric_m = m), and only because its a-priori count, times the cost factor, is
 *    below Jacobi's (the documented certificate with s_i = 1/sqrt(H_ii));
 *  - delta_b = B_bb, gamma_b = A_bb, and its L, mu bound the extreme eigenvalues of T Hs T
 *    (bisection), D^2 is the documented one;
 *  - the initial step (0 iterations) is the P-norm projection of v = y0 - P^-1 g(y0) / L, by the
 *    bisection above, and stays in the box exactly; from a start far outside (every block's v
 *    outside the box) as well as from the centre;
 *  - at the a-priori count for eps = 1e-6 the natural residual is at the rounding floor and the
 *    gap to a 4000-iteration solution within eps L/2 D^2.
 * At the unscaled A of test_structured_product the diagonal metric stays (metric_m = 0).
 */
static void test_block_metric(void)
{
    static const int ms[] = {2, 3, 4};
    static double zref[TBM_MAX_NZ], v[TBM_QP_METRIC_MAX_M], lbb[TBM_MAX_NZ], ubb[TBM_MAX_NZ], zb[TBM_QP_METRIC_MAX_M];
    static tbm_real_t zlong[TBM_MAX_NZ];
    const double tol = TBM_USE_DOUBLE ? 1e-9 : 2e-4;
    size_t mi;
    int i, j, k, l;
    for (mi = 0; mi < sizeof(ms) / sizeof(ms[0]); ++mi) {
        const int m = ms[mi], nb = 8, n = m * nb;
        double Ls, mus, lmin, lmax, d2 = 0.0, fz, fl, bound;
        long k_diag;
        int start;
        structured_qp_scaled(m, nb, 1, 300.0);
        setup_qp(1e-6);
        TEST_ASSERT_EQUAL_INT_MESSAGE(m, cache.kron_m, td_msg("m=%d: structure", m));
        TEST_ASSERT_EQUAL_INT_MESSAGE(m, cache.metric_m, td_msg("m=%d: block metric taken", m));
        TEST_ASSERT_EQUAL_INT(0, cache.scaled);
        for (i = 0; i < n; ++i) {
            static double s[TBM_MAX_NZ];
            s[i] = 1.0 / sqrt(qp.H[i * n + i]);
            if (i == n - 1) {
                documented_certificate(s, &Ls, &mus);
            }
        }
        k_diag = tbm_qp_iteration_bound(Ls, mus, 1e-6);
        TEST_ASSERT_TRUE_MESSAGE((long)cache.bound_iterations * TBM_QP_METRIC_COST_NUM < k_diag * TBM_QP_METRIC_COST_DEN,
                                 td_msg("m=%d: block %d vs Jacobi %ld", m, cache.bound_iterations, k_diag));
        printf("block metric m=%d: a-priori count %d, Jacobi's %ld\n", m, cache.bound_iterations, k_diag);
        for (k = 0; k < nb; ++k) {
            const int r = k * m;
            const double g = qp.H[r * n + r + 1], d = qp.H[r * n + r] - g;
            double w2 = 0.0, ws = 0.0;
            TEST_ASSERT_TRUE(cache.pm_gamma[k] == (tbm_real_t)g);
            TEST_ASSERT_TRUE(cache.pm_delta[k] == (tbm_real_t)d);
            TEST_ASSERT_TRUE(cache.pm_step[k] == (tbm_real_t)(1.0 / (d * cache.L)));
            TEST_ASSERT_TRUE(cache.pm_k[k] == (tbm_real_t)(g / (d + (double)m * g)));
            TEST_ASSERT_TRUE(cache.pm_r[k] == (tbm_real_t)(g / d));
            for (i = r; i < r + m; ++i) {
                w2 += (qp.ub[i] - qp.lb[i]) * (qp.ub[i] - qp.lb[i]);
                ws += qp.ub[i] - qp.lb[i];
            }
            d2 += d * w2 + (g > 0.0 ? g * ws * ws : 0.0);
        }
        TEST_ASSERT_DOUBLE_WITHIN(1e-12 * d2, d2, cache.diam2);
        /* T Hs T with T from the stored (rounded) delta, gamma: the certificate refers to it */
        for (i = 0; i < n; ++i) {
            for (j = 0; j < n; ++j) {
                double acc = 0.0;
                for (k = (i / m) * m; k < (i / m + 1) * m; ++k) {
                    for (l = (j / m) * m; l < (j / m + 1) * m; ++l) {
                        double a1, a2, b1, b2;
                        block_transform(m, i / m, &a1, &a2);
                        block_transform(m, j / m, &b1, &b2);
                        acc += ((i == k ? a1 : 0.0) + a2) * stored_h(k, l) * ((j == l ? b1 : 0.0) + b2);
                    }
                }
                scaled_m[i * n + j] = acc;
            }
        }
        eig_bisect(scaled_m, n, &lmin, &lmax);
        TEST_ASSERT_TRUE_MESSAGE(cache.L >= lmax * (1.0 - 4.0 * UNIT_ROUNDOFF) && cache.L <= lmax * (1.0 + 1e-3),
                                 td_msg("m=%d: L %.9g vs %.9g", m, cache.L, lmax));
        TEST_ASSERT_TRUE_MESSAGE(cache.mu <= lmin + 4.0 * UNIT_ROUNDOFF * lmax && cache.mu >= lmin - 1e-3 * lmax,
                                 td_msg("m=%d: mu %.9g vs %.9g", m, cache.mu, lmin));
        /* the initial step is the P-norm projection; from the centre and from far outside */
        for (start = 0; start < 3; ++start) {
            int outside = 0;
            for (i = 0; i < n; ++i) {
                /* 1: every v far outside (a corner) */
                z0_r[i] = start == 1 ? (tbm_real_t)(i % 2 == 0 ? 0.9 : -0.9) : (tbm_real_t)0;
                f_r[i] = (tbm_real_t)(qp.f[i] + (start == 1 ? (i % 2 == 0 ? -1e3 : 1e3) : 0.0));
            }
            if (start == 2) {
                /* from z0 = 0 the f that gives v = (1.3, 0.2, ..., 0.2) in every block: only the
                 * first variable outside, and the P projection moves the others (gamma > 0) */
                for (k = 0; k < nb; ++k) {
                    const double st = (double)cache.pm_step[k], kk = (double)cache.pm_k[k];
                    const double vs = 1.3 + 0.2 * (double)(m - 1);
                    const double gs = -vs / (st * (1.0 - (double)m * kk));
                    for (i = 0; i < m; ++i) {
                        f_r[k * m + i] = (tbm_real_t)(-(i == 0 ? 1.3 : 0.2) / st + kk * gs);
                    }
                }
            }
            solve(z0_r, 0);
            for (k = 0; k < nb; ++k) {
                double gsum = 0.0, g[TBM_QP_METRIC_MAX_M];
                for (i = 0; i < m; ++i) {
                    const int r = k * m + i;
                    g[i] = (double)f_r[r];
                    for (j = 0; j < n; ++j) {
                        g[i] += stored_h(r, j) * (double)z0_r[j];
                    }
                    gsum += g[i];
                }
                for (i = 0; i < m; ++i) {
                    const int r = k * m + i;
                    v[i] = (double)z0_r[r] -
                           (double)cache.pm_step[k] * (g[i] - (double)cache.pm_k[k] * gsum);
                    lbb[i] = qp.lb[r];
                    ubb[i] = qp.ub[r];
                }
                project_block_ref(v, lbb, ubb, m, (double)cache.pm_r[k], zb);
                for (i = 0; i < m; ++i) {
                    const int r = k * m + i;
                    /* a block whose projection is not the plain clamp */
                    const double cl = v[i] < lbb[i] ? lbb[i] : (v[i] > ubb[i] ? ubb[i] : v[i]);
                    outside += fabs(cl - zb[i]) > 1e-3;
                    TEST_ASSERT_TRUE(sol.z[r] >= (tbm_real_t)qp.lb[r] && sol.z[r] <= (tbm_real_t)qp.ub[r]);
                    TEST_ASSERT_DOUBLE_WITHIN_MESSAGE(tol * (1.0 + fabs(v[i])), zb[i], (double)sol.z[r],
                                                      td_msg("m=%d start %d block %d: P projection", m, start, k));
                }
            }
            if (start == 2) {
                TEST_ASSERT_TRUE_MESSAGE(outside >= nb / 2, td_msg("m=%d: %d coupled projections", m, outside));
            }
        }
        for (i = 0; i < n; ++i) {
            f_r[i] = (tbm_real_t)qp.f[i];
        }
        /* accuracy at the a-priori count against a long run of the same method */
        solve(NULL, 4000);
        memcpy(zlong, sol.z, sizeof(zlong));
        for (i = 0; i < n; ++i) {
            zref[i] = (double)zlong[i];
        }
        fl = 0.0;
        for (i = 0; i < n; ++i) {
            double hz = 0.0;
            for (j = 0; j < n; ++j) {
                hz += stored_h(i, j) * zref[j];
            }
            fl += 0.5 * zref[i] * hz + qp.f[i] * zref[i];
        }
        solve(NULL, cache.bound_iterations);
        TEST_ASSERT_EQUAL_INT(TBM_QP_CERTIFIED, sol.status);
        fz = 0.0;
        for (i = 0; i < n; ++i) {
            double hz = 0.0;
            for (j = 0; j < n; ++j) {
                hz += stored_h(i, j) * (double)sol.z[j];
            }
            fz += 0.5 * (double)sol.z[i] * hz + qp.f[i] * (double)sol.z[i];
        }
        bound = 1e-6 * cache.L / 2.0 * cache.diam2;
        TEST_ASSERT_TRUE_MESSAGE(fz - fl <= bound + (TBM_USE_DOUBLE ? 1e-9 : 1e-3) * (1.0 + fabs(fl)),
                                 td_msg("m=%d: f - f_long = %.3g > eps L/2 D^2 = %.3g", m, fz - fl, bound));
        TEST_ASSERT_TRUE_MESSAGE(residual_double(zlong) <= (TBM_USE_DOUBLE ? 1e-9 : 1e-3),
                                 td_msg("m=%d: long-run residual %.3g", m, residual_double(zlong)));
    }
    /* the unscaled structured QP: the diagonal metric */
    structured_qp(2, 10, 1);
    setup_qp(1e-4);
    TEST_ASSERT_EQUAL_INT(0, cache.metric_m);
    /* a block metric that does not fit n is refused */
    structured_qp_scaled(2, 8, 1, 300.0);
    setup_qp(1e-4);
    TEST_ASSERT_EQUAL_INT(2, cache.metric_m);
    cache.metric_m = 3;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, tbm_qp_solve(&cache, f_r, NULL, 5, &qp_work, &sol));
    cache.metric_m = TBM_QP_METRIC_MAX_M + 1;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, tbm_qp_solve(&cache, f_r, NULL, 5, &qp_work, &sol));
}

/*
 * The structured product (tbm_qp.h): an H = A (x) 1 1' + B (x) I_m is found with its block size and
 * bandwidth, the matrix the solver uses is the documented Hs, and a solve gives what the dense
 * product of the same cache gives (kron_m set to 0: the solver then multiplies by the stored H) up
 * to the rounding of the two ways of summing (double 1e-12, float 1e-4 after 40 iterations); a
 * perturbation far above the rounding tolerance falls back to dense, one at the rounding of double
 * does not; a structured cache whose block size does not divide n is refused.
 */
static void test_structured_product(void)
{
    static const int cases[][4] = {/* m, nb, bw, expected kron_m */
                                   {2, 10, 1, 2}, {2, 3, 1, 2}, {2, 10, 0, 2}, {4, 4, 3, 4}, {3, 5, 2, 3},
                                   {2, 16, 2, 2}, {4, 5, 1, 4}, {3, 4, 1, 3}};
    static tbm_qp_cache_t dense;
    static tbm_real_t z_s[TBM_MAX_NZ];
    const double tol = TBM_USE_DOUBLE ? 1e-12 : 1e-4;
    size_t ci;
    int i, j;
    for (ci = 0; ci < sizeof(cases) / sizeof(cases[0]); ++ci) {
        const int m = cases[ci][0], nb = cases[ci][1], bw = cases[ci][2];
        double e = 0.0;
        structured_qp(m, nb, bw);
        setup_qp(1e-4);
        TEST_ASSERT_EQUAL_INT_MESSAGE(cases[ci][3], cache.kron_m, td_msg("case %d: block size", (int)ci));
        TEST_ASSERT_EQUAL_INT(nb, cache.kron_nb);
        TEST_ASSERT_EQUAL_INT(bw, cache.kron_bw);
        for (i = 0; i < qp.n; ++i) {
            for (j = 0; j < qp.n; ++j) {
                TEST_ASSERT_TRUE(cache.H[i * qp.n + j] == (tbm_real_t)stored_h(i, j));
            }
        }
        dense = cache;
        dense.kron_m = 0;
        for (i = 0; i < qp.n; ++i) {
            z0_r[i] = (tbm_real_t)(0.5 * lcg_uniform());
        }
        solve(z0_r, 40);
        memcpy(z_s, sol.z, sizeof(z_s));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_qp_solve(&dense, f_r, z0_r, 40, &qp_work, &sol));
        for (i = 0; i < qp.n; ++i) {
            const double d = fabs((double)z_s[i] - (double)sol.z[i]);
            e = d > e ? d : e;
        }
        TEST_ASSERT_TRUE_MESSAGE(e <= tol, td_msg("case %d: structured vs dense max |dz| = %.3g", (int)ci, e));
    }
    /* one entry pair off by 1e-6 of max |H| (far above 2u + 64 eps_d): dense; by 1e-15: structured */
    structured_qp(2, 10, 1);
    qp.H[3 * qp.n + 8] += 1e-6;
    qp.H[8 * qp.n + 3] += 1e-6;
    setup_qp(1e-4);
    TEST_ASSERT_EQUAL_INT(0, cache.kron_m);
    solve(NULL, cache.bound_iterations);
    TEST_ASSERT_EQUAL_INT(TBM_QP_CERTIFIED, sol.status);
    structured_qp(2, 10, 1);
    qp.H[3 * qp.n + 8] *= 1.0 + 1e-15;
    qp.H[8 * qp.n + 3] = qp.H[3 * qp.n + 8];
    setup_qp(1e-4);
    TEST_ASSERT_EQUAL_INT(2, cache.kron_m);
    /* a random dense H has no structure */
    load_qp(qp_files[0], 3);
    setup_qp(1e-4);
    TEST_ASSERT_EQUAL_INT(0, cache.kron_m);
    /* a structured cache that does not fit n */
    structured_qp(2, 10, 1);
    setup_qp(1e-4);
    cache.kron_m = 3;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, tbm_qp_solve(&cache, f_r, NULL, 5, &qp_work, &sol));
    cache.kron_m = 2;
    cache.kron_bw = cache.kron_nb;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, tbm_qp_solve(&cache, f_r, NULL, 5, &qp_work, &sol));
}

/* A warm start outside the box or non-finite is clamped / replaced by the centre (certificate). */
static void test_warm_start_is_clamped(void)
{
    int i;
    load_qp(qp_files[0], 1);
    setup_qp(1e-8);
    for (i = 0; i < qp.n; ++i) {
        z0_r[i] = (i % 2) ? (tbm_real_t)1e6 : (tbm_real_t)-1e6;
    }
    z0_r[0] = (tbm_real_t)NAN;
    solve(z0_r, cache.bound_iterations);
    TEST_ASSERT_EQUAL_INT(TBM_QP_CERTIFIED, sol.status);
    TEST_ASSERT_TRUE(gap(sol.z) <= 1e-8 * cache.L / 2.0 * cache.diam2 + 1e-9);
    for (i = 0; i < qp.n; ++i) {
        TEST_ASSERT_TRUE((double)sol.z[i] >= qp.lb[i] && (double)sol.z[i] <= qp.ub[i]);
    }
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_random_qps_match_exact);
    RUN_TEST(test_loop_qps_match_exact);
    RUN_TEST(test_loop_qps_have_active_and_inactive_cases);
    RUN_TEST(test_certificate_holds);
    RUN_TEST(test_warm_start_at_solution_stays);
    RUN_TEST(test_residual_zero_at_solution_large_away);
    RUN_TEST(test_warm_start_beats_cold_start);
    RUN_TEST(test_iteration_bound_formula);
    RUN_TEST(test_iteration_bound_saturates_for_tiny_mu_over_L);
    RUN_TEST(test_cache_follows_documented_construction);
    RUN_TEST(test_iterates_follow_the_scheme);
    RUN_TEST(test_online_count_certifies);
    RUN_TEST(test_online_count_cap);
    RUN_TEST(test_invalid_inputs);
    RUN_TEST(test_warm_start_is_clamped);
    RUN_TEST(test_structured_product);
    RUN_TEST(test_block_metric);
    return UNITY_END();
}
