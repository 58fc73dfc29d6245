/* SPDX-License-Identifier: Apache-2.0 */
/* Fast gradient method for dense box QPs with a certified iteration count (a priori or online). */
#include <float.h>
#include <math.h>
#include <string.h>
#include "tbm/tbm_qp.h"
#include "tbm_linalg.h"

#if TBM_USE_DOUBLE
#define TBM_QP_UNIT_ROUNDOFF (DBL_EPSILON / 2.0)
#define TBM_QP_REAL_MAX (DBL_MAX / 4.0)
#else
#define TBM_QP_UNIT_ROUNDOFF ((double)FLT_EPSILON / 2.0)
#define TBM_QP_REAL_MAX ((double)FLT_MAX / 4.0)
#endif

/* Structured product (tbm_qp.h): what the double sums that built H may leave of rounding, relative
 * to max |H|: a few thousand terms (K eps_d, K up to the horizon times the cost terms per step)
 * with a margin; far below tbm_real_t's own rounding in the float build. */
#define TBM_QP_BUILD_ROUNDING 1e-11

/* Cyclic Jacobi sweeps; a symmetric matrix of order <= a few hundred converges in < 20. */
#define JACOBI_MAX_SWEEPS 60

/* Eigenvalue extremes of the symmetric n x n matrix a (destroyed) by cyclic Jacobi rotations;
 * returns the Frobenius norm of what is left off the diagonal, which bounds the error of the
 * diagonal as eigenvalues (Weyl) if the sweeps stop before convergence. */
static double jacobi_extremes(double *a, int n, double *lmin, double *lmax)
{
    double off_left = 0.0;
    int sweep, p, q, k;
    for (sweep = 0; sweep < JACOBI_MAX_SWEEPS; ++sweep) {
        double off = 0.0;
        double diag = 0.0;
        for (p = 0; p < n; ++p) {
            diag += a[p * n + p] * a[p * n + p];
            for (q = p + 1; q < n; ++q) {
                off += a[p * n + q] * a[p * n + q];
            }
        }
        off_left = off;
        if (off <= 1e-32 * diag) {
            break;
        }
        for (p = 0; p < n; ++p) {
            for (q = p + 1; q < n; ++q) {
                const double apq = a[p * n + q];
                double theta, t, c, s;
                if (apq == 0.0) {
                    continue;
                }
                theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
                t = 1.0 / (fabs(theta) + sqrt(theta * theta + 1.0));
                if (theta < 0.0) {
                    t = -t;
                }
                c = 1.0 / sqrt(t * t + 1.0);
                s = t * c;
                for (k = 0; k < n; ++k) {
                    const double akp = a[k * n + p];
                    const double akq = a[k * n + q];
                    a[k * n + p] = c * akp - s * akq;
                    a[k * n + q] = s * akp + c * akq;
                }
                for (k = 0; k < n; ++k) {
                    const double apk = a[p * n + k];
                    const double aqk = a[q * n + k];
                    a[p * n + k] = c * apk - s * aqk;
                    a[q * n + k] = s * apk + c * aqk;
                }
            }
        }
    }
    *lmin = a[0];
    *lmax = a[0];
    for (p = 1; p < n; ++p) {
        if (a[p * n + p] < *lmin) {
            *lmin = a[p * n + p];
        }
        if (a[p * n + p] > *lmax) {
            *lmax = a[p * n + p];
        }
    }
    return sqrt(2.0 * off_left);
}

long tbm_qp_iteration_bound(double L, double mu, double eps)
{
    double rate, k;
    if (!(L > 0.0) || !(mu > 0.0) || !(mu <= L) || !(eps > 0.0) || !(eps < 1.0) || !isfinite(L)) {
        return -1;
    }
    rate = 1.0 - sqrt(mu / L);
    if (rate <= 0.0) {
        return 1;
    }
    if (rate >= 1.0) {
        return 2147483647L; /* mu/L below the double resolution: the bound does not fit */
    }
    k = ceil(log(eps) / log(rate));
    if (!(k < 2147483647.0)) {
        return 2147483647L;
    }
    return k < 0.0 ? 0L : (long)k;
}

/* Certificate of the stored matrix in the variables w = T^-1 z, T block diagonal with blocks of
 * mb variables, T_b = t1_b I + t2_b 1 1' (mb = 1: T = diag(t1); t1 NULL: the identity), i.e. of
 * T fl(H) T with fl(H) the symmetric part of H rounded to tbm_real_t. */
typedef struct {
    double L;      /* upper bound of lambda_max(T fl(H) T) */
    double mu;     /* lower bound of lambda_min(T fl(H) T); <= 0: not certified */
    double lmin;   /* Jacobi eigenvalues of T H T in double */
    double lmax;
} cert_t;

typedef struct {
    int mb;            /* block size of T */
    const double *t1;  /* per block; NULL: T = I */
    const double *t2;  /* per block; NULL: 0 */
} transform_t;

/* Entry (i, j) of the matrix the solver uses, exactly: the structured Hs when c->kron_m (tbm_qp.h),
 * else the symmetric part of H rounded to tbm_real_t. */
static double stored_entry(const tbm_qp_cache_t *c, const double *H, int n, int i, int j)
{
    if (c->kron_m > 0) {
        const int m = c->kron_m;
        const int bc = (i / m) * c->kron_nb + j / m;
        const double a = (double)c->kron_a[bc];
        return (i % m) == (j % m) ? a + (double)c->kron_b[bc] : a;
    }
    return (double)(tbm_real_t)(0.5 * (H[i * n + j] + H[j * n + i]));
}

/* T_ik of the transform (zero outside i's block). */
static double t_entry(const transform_t *t, int i, int k)
{
    const int b = i / t->mb;
    if (t->t1 == NULL) {
        return i == k ? 1.0 : 0.0;
    }
    if (k / t->mb != b) {
        return 0.0;
    }
    return (i == k ? t->t1[b] : 0.0) + (t->t2 == NULL ? 0.0 : t->t2[b]);
}

static void certify(const double *H, int n, const transform_t *t, const tbm_qp_cache_t *c,
                    tbm_qp_setup_work_t *work, cert_t *out)
{
    double gersh = 0.0, frob2 = 0.0, round2 = 0.0, off, norm, L;
    int i, j, k, l;
    for (i = 0; i < n; ++i) {
        const int i0 = (i / t->mb) * t->mb;
        double row = 0.0;
        for (j = 0; j < n; ++j) {
            const int j0 = (j / t->mb) * t->mb;
            double hs = 0.0, hr = 0.0;
            for (k = i0; k < i0 + t->mb; ++k) {
                const double tik = t_entry(t, i, k);
                if (tik == 0.0) {
                    continue;
                }
                for (l = j0; l < j0 + t->mb; ++l) {
                    const double w = tik * t_entry(t, j, l);
                    if (w != 0.0) {
                        hs += w * (0.5 * (H[k * n + l] + H[l * n + k]));
                        hr += w * stored_entry(c, H, n, k, l);
                    }
                }
            }
            row += fabs(hr);
            frob2 += hr * hr;
            round2 += (hr - hs) * (hr - hs);
            work->a[i * n + j] = hs;
        }
        if (row > gersh) {
            gersh = row;
        }
    }
    off = jacobi_extremes(work->a, n, &out->lmin, &out->lmax);
    /* Upper bound of lambda_max: Gershgorin and Frobenius both bound it (the small relative
     * margin covers the rounding of these sums), and so does Jacobi's value for the double
     * matrix plus the rounding perturbation and the Jacobi error (Weyl), which is the tight one:
     * the iteration count depends on mu/L. */
    norm = sqrt(frob2);
    if (gersh < norm) {
        norm = gersh;
    }
    norm *= 1.0 + 1e-12 * (double)n;
    L = out->lmax + sqrt(round2) + off + 1e-13 * (double)n * norm;
    out->L = norm < L ? norm : L;
    /* Lower bound of lambda_min (Weyl): Jacobi's value minus the same perturbations. */
    out->mu = out->lmin - sqrt(round2) - off - 1e-13 * (double)n * norm;
    if (!(out->L > 0.0) || !isfinite(out->L)) {
        out->mu = 0.0;
    }
}

/* Structured product (tbm_qp.h): the largest block size m >= 2 (a divisor of n with N = n / m <=
 * TBM_MAX_BLOCKS) for which H = A (x) 1 1' + B (x) I_m within the rounding tolerance, stored in
 * c->kron_* if it is cheaper than the n^2 multiply-adds of the dense product (a larger m has fewer
 * blocks, so the first one found is the cheapest); c->kron_m = 0: dense. */
static void detect_kron(tbm_qp_cache_t *c, const double *H, int n, double hmax)
{
    const double u = TBM_QP_UNIT_ROUNDOFF;
    const double build_tol = TBM_QP_BUILD_ROUNDING * hmax;
    int m;
    for (m = n; m >= 2; --m) {
        const int nb = n / m;
        int b, cb, i, j, bw = 0, ok = 1;
        if (nb * m != n || nb > TBM_MAX_BLOCKS) {
            continue;
        }
        /* the factors from the first two variables of each block pair, rounded */
        for (b = 0; b < nb; ++b) {
            for (cb = 0; cb < nb; ++cb) {
                const int r = b * m, q = cb * m;
                const double a = 0.5 * (H[r * n + q + 1] + H[(q + 1) * n + r]);
                const double d = 0.5 * (H[r * n + q] + H[q * n + r]);
                const int dist = b > cb ? b - cb : cb - b;
                c->kron_a[b * nb + cb] = (tbm_real_t)a;
                /* a B entry within the build's rounding is a zero (it sets the bandwidth) */
                c->kron_b[b * nb + cb] = fabs(d - a) <= build_tol ? (tbm_real_t)0 : (tbm_real_t)(d - a);
                if (c->kron_b[b * nb + cb] != (tbm_real_t)0 && dist > bw) {
                    bw = dist;
                }
            }
        }
        c->kron_m = m;
        c->kron_nb = nb;
        c->kron_bw = bw;
        for (i = 0; i < n && ok; ++i) {
            for (j = 0; j < n; ++j) {
                const int bc = (i / m) * nb + j / m;
                const double hij = 0.5 * (H[i * n + j] + H[j * n + i]);
                const double tol = 2.0 * u * (fabs((double)c->kron_a[bc]) + fabs((double)c->kron_b[bc])) + build_tol;
                if (!(fabs(stored_entry(c, H, n, i, j) - hij) <= tol)) {
                    ok = 0;
                    break;
                }
            }
        }
        if (ok && (long)nb * nb + (long)(2 * bw + 2) * n < (long)n * n) {
            return;
        }
    }
    c->kron_m = 0;
    c->kron_nb = 0;
    c->kron_bw = 0;
    memset(c->kron_a, 0, sizeof(c->kron_a));
    memset(c->kron_b, 0, sizeof(c->kron_b));
}

/* Block metric (tbm_qp.h): P_b = delta_b I + gamma_b 1 1' with delta_b = B_bb, gamma_b = A_bb of
 * the structured product; certified into *out and taken (returns 1) when 2 <= m <=
 * TBM_QP_METRIC_MAX_M, P is positive definite and its a-priori count, weighted by the cost of its
 * projection, is below the count of *diag (the diagonal metric's certificate). */
static int setup_block_metric(const tbm_qp_cache_t *c, const double *H, int n, double accuracy, const cert_t *diag,
                              tbm_qp_setup_work_t *work, double *delta, double *gamma, cert_t *out)
{
    const int m = c->kron_m;
    double t1[TBM_MAX_BLOCKS];
    double t2[TBM_MAX_BLOCKS];
    transform_t t;
    long k_blk, k_diag;
    int b;
    if (m < 2 || m > TBM_QP_METRIC_MAX_M) {
        return 0;
    }
    for (b = 0; b < c->kron_nb; ++b) {
        const int r = b * m;
        /* the double H's block diagonal in sum/difference coordinates */
        gamma[b] = 0.5 * (H[r * n + r + 1] + H[(r + 1) * n + r]);
        delta[b] = H[r * n + r] - gamma[b];
        if (!(delta[b] > 0.0) || !(delta[b] + (double)m * gamma[b] > 0.0)) {
            return 0;
        }
        /* T_b = P_b^(-1/2) = delta^(-1/2) (I - 1 1'/m) + (delta + m gamma)^(-1/2) 1 1'/m */
        t1[b] = 1.0 / sqrt(delta[b]);
        t2[b] = (1.0 / sqrt(delta[b] + (double)m * gamma[b]) - t1[b]) / (double)m;
    }
    t.mb = m;
    t.t1 = t1;
    t.t2 = t2;
    certify(H, n, &t, c, work, out);
    if (!(out->mu > 0.0)) {
        return 0;
    }
    k_blk = tbm_qp_iteration_bound(out->L, out->mu < out->L ? out->mu : out->L, accuracy);
    k_diag = tbm_qp_iteration_bound(diag->L, diag->mu < diag->L ? diag->mu : diag->L, accuracy);
    return k_blk >= 0 && k_diag >= 0 &&
           (double)k_blk * TBM_QP_METRIC_COST_NUM < (double)k_diag * TBM_QP_METRIC_COST_DEN;
}

tbm_err_t tbm_qp_setup(tbm_qp_cache_t *c, int n, const double *H, const double *lb, const double *ub,
                       double accuracy, tbm_qp_setup_work_t *work)
{
    int i, j;
    double hmax = 0.0;
    double s[TBM_MAX_NZ];
    cert_t plain, jac, blk, *use;
    double sl, sm;
    double delta[TBM_MAX_BLOCKS];
    double gamma[TBM_MAX_BLOCKS];
    int jac_ok = 1, blk_ok;
    long bound;

    if (c == NULL || H == NULL || lb == NULL || ub == NULL || work == NULL) {
        return TBM_ERR_NULL;
    }
    if (n < 1 || n > TBM_MAX_NZ) {
        return TBM_ERR_SIZE;
    }
    if (!(accuracy > 0.0 && accuracy < 1.0)) {
        return TBM_ERR_SETTING;
    }
    for (i = 0; i < n * n; ++i) {
        if (!isfinite(H[i])) {
            return TBM_ERR_NUMERIC;
        }
        if (fabs(H[i]) > hmax) {
            hmax = fabs(H[i]);
        }
    }
    for (i = 0; i < n; ++i) {
        if (!isfinite(lb[i]) || !isfinite(ub[i])) {
            return TBM_ERR_NUMERIC;
        }
        if (lb[i] > ub[i]) {
            return TBM_ERR_LIMITS;
        }
        for (j = i + 1; j < n; ++j) {
            if (fabs(H[i * n + j] - H[j * n + i]) > 1e-9 * hmax) {
                return TBM_ERR_NOT_CONVEX;
            }
        }
    }
    memset(c, 0, sizeof(*c));
    detect_kron(c, H, n, hmax);
    {
        const transform_t ident = {1, NULL, NULL};
        certify(H, n, &ident, c, work, &plain);
    }
    if (!(plain.mu > 0.0)) {
        return TBM_ERR_NOT_CONVEX;
    }
    /* Jacobi scaling s_i = 1 / sqrt(H_ii): the box stays a box, lb_i / s_i <= zs_i <= ub_i / s_i. */
    for (i = 0; i < n; ++i) {
        const double d = H[i * n + i];
        jac_ok = jac_ok && d > 0.0;
        s[i] = d > 0.0 ? 1.0 / sqrt(d) : 1.0;
    }
    if (jac_ok) {
        const transform_t diag = {1, s, NULL};
        certify(H, n, &diag, c, work, &jac);
        /* kept only where it lowers the count: mu/L is what the count depends on */
        jac_ok = jac.mu > 0.0 && jac.mu * plain.L > plain.mu * jac.L;
    }
    if (!jac_ok) {
        for (i = 0; i < n; ++i) {
            s[i] = 1.0;
        }
    }
    use = jac_ok ? &jac : &plain;
    blk_ok = setup_block_metric(c, H, n, accuracy, use, work, delta, gamma, &blk);
    if (blk_ok) {
        use = &blk;
    }
    if (use->mu > use->L) {
        use->mu = use->L;
    }
    c->n = n;
    c->scaled = jac_ok && !blk_ok;
    c->diam2 = 0.0;
    c->L = use->L;
    c->mu = use->mu;
    for (i = 0; i < n; ++i) {
        c->lb[i] = (tbm_real_t)lb[i];
        c->ub[i] = (tbm_real_t)ub[i];
        if (!blk_ok) {
            /* D^2 of the scaled box */
            c->diam2 += (ub[i] - lb[i]) * (ub[i] - lb[i]) / (s[i] * s[i]);
        }
        /* Projected step of the scaled problem, written in z: z = P(y - s_i^2 / L g_i). */
        c->step[i] = (tbm_real_t)(s[i] * s[i] / c->L);
        c->metric[i] = (tbm_real_t)(1.0 / (s[i] * s[i]));
        for (j = 0; j < n; ++j) {
            /* Store the symmetric part (structured: Hs, rounded once more on the diagonal); the
             * bounds refer to the matrix the products use. */
            c->H[i * n + j] = (tbm_real_t)stored_entry(c, H, n, i, j);
        }
    }
    if (blk_ok) {
        const int m = c->kron_m;
        int b;
        c->metric_m = m;
        for (b = 0; b < c->kron_nb; ++b) {
            /* D^2: the largest ||x||_P^2 over |x_i| <= w_i is delta |w|^2 + gamma (sum w)^2 for
             * gamma >= 0 (all x_i = w_i); for gamma < 0 delta |w|^2 bounds it from above. */
            double w2 = 0.0, ws = 0.0;
            for (i = b * m; i < (b + 1) * m; ++i) {
                w2 += (ub[i] - lb[i]) * (ub[i] - lb[i]);
                ws += ub[i] - lb[i];
            }
            c->diam2 += delta[b] * w2 + (gamma[b] > 0.0 ? gamma[b] * ws * ws : 0.0);
            c->pm_step[b] = (tbm_real_t)(1.0 / (delta[b] * c->L));
            c->pm_k[b] = (tbm_real_t)(gamma[b] / (delta[b] + (double)m * gamma[b]));
            c->pm_r[b] = (tbm_real_t)(gamma[b] / delta[b]);
            c->pm_delta[b] = (tbm_real_t)delta[b];
            c->pm_gamma[b] = (tbm_real_t)gamma[b];
        }
    }
    sl = sqrt(c->L);
    sm = sqrt(c->mu);
    c->lambda_min = plain.lmin;
    c->lambda_max = plain.lmax;
    c->beta = (tbm_real_t)((sl - sm) / (sl + sm));
    c->accuracy = accuracy;
    bound = tbm_qp_iteration_bound(c->L, c->mu, accuracy);
    c->bound_iterations = bound > 2147483647L ? 2147483647 : (int)bound;
    /* Online count (tbm_qp.h): k accelerated iterations certify eps when
     * d2 <= T_k = eps mu D^2 / (2 (L - mu)) / (1 - sqrt(mu/L))^k. Stored rounded down, so that
     * the comparison in tbm_real_t never certifies more than the exact one: t0 and the growth
     * factor shrunk by 4 (n + 4) u, which exceeds the rounding of d2's n + 1 terms and of the
     * products t0 growth^k (one rounding each, covered by the shrunk growth). */
    if (c->mu < c->L) {
        const double shrink = 1.0 - 4.0 * (double)(n + 4) * TBM_QP_UNIT_ROUNDOFF;
        double t0 = accuracy * c->mu * c->diam2 / (2.0 * (c->L - c->mu)) * shrink;
        const double rate = 1.0 - sqrt(c->mu / c->L);
        double growth = rate > 0.0 ? shrink / rate : 1.0;
        t0 = t0 < TBM_QP_REAL_MAX ? t0 : TBM_QP_REAL_MAX;
        growth = growth < TBM_QP_REAL_MAX ? growth : TBM_QP_REAL_MAX;
        c->online_t0 = (tbm_real_t)t0;
        c->online_growth = (tbm_real_t)growth;
    } else {
        /* mu = L: the a-priori count (one iteration) is as good */
        c->online_t0 = (tbm_real_t)0;
        c->online_growth = (tbm_real_t)1;
    }
    return TBM_OK;
}

/* A NaN v comes back as is (both comparisons are false): solve() checks the iterates and
 * reports a non-finite one as TBM_QP_NONFINITE with the clamped warm start, so no NaN leaves the
 * solver, and none is hidden inside the box where the check could not see it. */
static tbm_real_t clamp(tbm_real_t v, tbm_real_t lo, tbm_real_t hi)
{
    return v < lo ? lo : (v > hi ? hi : v);
}

/* The start of t = A s (tbm_la_gemv adds to a vector). */
static const tbm_real_t zero_blocks[TBM_MAX_BLOCKS];

/* The B part of gradient_kron() for a tridiagonal B (bw = 1: the move penalty's first
 * differences, the default blocks), with t = A s given: row b's three entries loaded once for the
 * block's m outputs and the three blocks' y walked by pointer, so that no output pays the general
 * band loop's set-up and index arithmetic (about two thirds of its instructions at bw = 1 on the
 * M4F). The sums run in the general loop's order, f + t first, then the columns b - 1, b, b + 1,
 * so the result is the same to the bit. nb >= 2. */
static void gradient_tridiag(const tbm_qp_cache_t *c, const tbm_real_t *y, const tbm_real_t *f,
                             const tbm_real_t *t, tbm_real_t *g)
{
    const int m = c->kron_m;
    const int nb = c->kron_nb;
    const tbm_real_t *row = c->kron_b;  /* &B_(b, b) */
    const tbm_real_t *yc = y;           /* block b */
    const tbm_real_t *yr = y + m;       /* block b + 1 */
    const tbm_real_t *yl = y;           /* block b - 1, from b = 1 on */
    const tbm_real_t *const yend = y + m;
    tbm_real_t dg = row[0], up = row[1], lo;
    int b;
    do { /* block 0 */
        tbm_real_t a = *f++ + t[0];
        a += dg * *yc++;
        a += up * *yr++;
        *g++ = a;
    } while (yc != yend);
    for (b = 1; b < nb; ++b) {
        const tbm_real_t tb = t[b];
        const tbm_real_t *const ye = yc + m;
        row = &row[nb + 1];
        lo = row[-1];
        dg = row[0];
        if (b < nb - 1) {
            up = row[1];
            do {
                tbm_real_t a = *f++ + tb;
                a += lo * *yl++;
                a += dg * *yc++;
                a += up * *yr++;
                *g++ = a;
            } while (yc != ye);
        } else {
            do {
                tbm_real_t a = *f++ + tb;
                a += lo * *yl++;
                a += dg * *yc++;
                *g++ = a;
            } while (yc != ye);
        }
    }
}

/* gradient_tridiag() for m = 2 (two own motors per agent, the default layouts), with the
 * neighbouring blocks' y in registers: about 14 % fewer M4F instructions a solve at the defaults
 * (make count: 63 720 against 74 280 through gradient_tridiag). The same sums in the same order. */
static void gradient_tridiag2(const tbm_qp_cache_t *c, const tbm_real_t *y, const tbm_real_t *f,
                              const tbm_real_t *t, tbm_real_t *g)
{
    const int nb = c->kron_nb;
    const tbm_real_t *row = c->kron_b;  /* &B_(b, b) */
    tbm_real_t yl0 = y[0], yl1 = y[1]; /* block b - 1 */
    tbm_real_t y0 = y[2], y1 = y[3];   /* block b */
    tbm_real_t a0, a1;
    int b;
    a0 = f[0] + t[0];
    a1 = f[1] + t[0];
    a0 += row[0] * yl0;
    a1 += row[0] * yl1;
    a0 += row[1] * y0;
    a1 += row[1] * y1;
    g[0] = a0;
    g[1] = a1;
    for (b = 1; b < nb - 1; ++b) {
        const tbm_real_t yr0 = y[2 * b + 2], yr1 = y[2 * b + 3];
        row = &row[nb + 1];
        a0 = f[2 * b] + t[b];
        a1 = f[2 * b + 1] + t[b];
        a0 += row[-1] * yl0;
        a1 += row[-1] * yl1;
        a0 += row[0] * y0;
        a1 += row[0] * y1;
        a0 += row[1] * yr0;
        a1 += row[1] * yr1;
        g[2 * b] = a0;
        g[2 * b + 1] = a1;
        yl0 = y0;
        yl1 = y1;
        y0 = yr0;
        y1 = yr1;
    }
    row = &row[nb + 1];
    a0 = f[2 * b] + t[b];
    a1 = f[2 * b + 1] + t[b];
    a0 += row[-1] * yl0;
    a1 += row[-1] * yl1;
    a0 += row[0] * y0;
    a1 += row[0] * y1;
    g[2 * b] = a0;
    g[2 * b + 1] = a1;
}

/* g = H y + f with H = A (x) 1 1' + B (x) I_m (tbm_qp.h): s_b = sum_k y_(b,k), t = A s (the
 * four-row kernel), then g_(b,k) = f_(b,k) + t_b + sum_c B_bc y_(c,k) over the band |b - c| <= bw.
 * m = 2 (two own motors per agent, the default layouts) has its own loop: both outputs of a block
 * share each B_bc load, as pointer walks that -Os keeps in registers. */
static void gradient_kron(const tbm_qp_cache_t *c, const tbm_real_t *y, const tbm_real_t *f, tbm_real_t *g)
{
    const int m = c->kron_m;
    const int nb = c->kron_nb;
    const int bw = c->kron_bw;
    tbm_real_t s[TBM_MAX_BLOCKS];
    tbm_real_t t[TBM_MAX_BLOCKS];
    int b = 0, k, j;
    if (m == 2) {
        const tbm_real_t *yp = y;
        do { /* nb >= 1 (solve() checks the cache) */
            s[b] = yp[0] + yp[1];
            yp = &yp[2];
        } while (++b < nb);
    } else {
        do {
            const tbm_real_t *yb = y + b * m;
            tbm_real_t acc = yb[0];
            for (k = 1; k < m; ++k) {
                acc += yb[k];
            }
            s[b] = acc;
        } while (++b < nb);
    }
    tbm_la_gemv(c->kron_a, nb, nb, nb, s, zero_blocks, t);
    if (bw == 1) {
        if (m == 2) {
            gradient_tridiag2(c, y, f, t, g);
        } else {
            gradient_tridiag(c, y, f, t, g);
        }
        return;
    }
    for (b = 0; b < nb; ++b) {
        const int lo = b - bw < 0 ? 0 : b - bw;
        const int hi = b + bw >= nb ? nb - 1 : b + bw;
        const tbm_real_t *bp = c->kron_b + b * nb + lo;
        const tbm_real_t *const be = c->kron_b + b * nb + hi + 1;
        if (m == 2) {
            const tbm_real_t *yp = y + 2 * lo;
            tbm_real_t a0 = f[2 * b] + t[b];
            tbm_real_t a1 = f[2 * b + 1] + t[b];
            do {
                const tbm_real_t w = *bp++;
                a0 += w * yp[0];
                a1 += w * yp[1];
                yp = &yp[2];
            } while (bp != be);
            g[2 * b] = a0;
            g[2 * b + 1] = a1;
        } else {
            for (k = 0; k < m; ++k) {
                const int i = b * m + k;
                tbm_real_t acc = f[i] + t[b];
                for (j = lo; j <= hi; ++j) {
                    acc += c->kron_b[b * nb + j] * y[j * m + k];
                }
                g[i] = acc;
            }
        }
    }
}

/* g = H y + f */
static void gradient(const tbm_qp_cache_t *c, const tbm_real_t *y, const tbm_real_t *f, tbm_real_t *g)
{
    if (c->kron_m > 0) {
        gradient_kron(c, y, f, g);
    } else {
        tbm_la_gemv(c->H, c->n, c->n, c->n, y, f, g);
    }
}

/* One projected step and the momentum, element by element: z = P(y - step g),
 * y = z + beta (z - z_prev), z_prev = z. Pointer walk with a do-while, so that -Os keeps the loop
 * in registers (n >= 1). */
static void fgm_update(const tbm_qp_cache_t *c, const tbm_real_t *lb, const tbm_real_t *ub, tbm_real_t beta,
                       const tbm_real_t *g, tbm_real_t *y, tbm_real_t *z_prev)
{
    const tbm_real_t *st = c->step;
    const tbm_real_t *lo = lb;
    const tbm_real_t *hi = ub;
    tbm_real_t *const end = y + c->n;
    do {
        const tbm_real_t z = clamp(*y - *st++ * *g++, *lo++, *hi++);
        *y = z + beta * (z - *z_prev);
        *z_prev++ = z;
    } while (++y != end);
}

/* The projected step and the momentum of one variable, fgm_update()'s expressions, given its
 * gradient a: returns the new y; z_prev takes z. */
static inline tbm_real_t fgm_one(tbm_real_t a, tbm_real_t y, tbm_real_t st, tbm_real_t lo, tbm_real_t hi,
                                 tbm_real_t beta, tbm_real_t *z_prev)
{
    const tbm_real_t z = clamp(y - st * a, lo, hi);
    const tbm_real_t yn = z + beta * (z - *z_prev);
    *z_prev = z;
    return yn;
}

/* One accelerated iteration in the diagonal metric for H = A (x) 1 1' + B (x) I_2 with a
 * tridiagonal B (m = 2, bw = 1: two own motors per agent and the move penalty's first
 * differences, the default layouts): t = A s, then one pass over the blocks that forms a block's
 * two gradient entries (gradient_tridiag2()'s sums in its order), takes the projected step and
 * the momentum (fgm_update()'s expressions) and sums the block's new y for the next t. The old y
 * of blocks b - 1, b and b + 1 are held in registers, so y is updated in place and g is never
 * stored: the iterates of gradient() then fgm_update() to the bit, without the second pass, the
 * stores and loads of g and the separate block sums. Not inlined into solve(), whose register
 * pressure would spill the pass to the stack. s: the block sums of y on entry, of the new y on
 * return. nb >= 2. */
static TBM_NOINLINE void fgm_iterate_tridiag2(const tbm_qp_cache_t *c, const tbm_real_t *lb, const tbm_real_t *ub,
                                              tbm_real_t beta, const tbm_real_t *f, tbm_real_t *s, tbm_real_t *y,
                                              tbm_real_t *z_prev)
{
    const int nb = c->kron_nb;
    const long rs = (long)nb + 1;      /* from B_(b, b) to B_(b + 1, b + 1) */
    const tbm_real_t *row = c->kron_b; /* &B_(b, b) */
    const tbm_real_t *st = c->step;
    tbm_real_t t[TBM_MAX_BLOCKS];
    const tbm_real_t *tp = t;
    const tbm_real_t *const ylast = y + 2 * (nb - 1); /* the last block */
    tbm_real_t yl0, yl1;               /* block b - 1 (old y) */
    tbm_real_t y0 = y[0], y1 = y[1];   /* block b (old y) */
    tbm_real_t yr0 = y[2], yr1 = y[3]; /* block b + 1 (old y) */
    tbm_real_t a0, a1, n0, n1;
    tbm_la_gemv(c->kron_a, nb, nb, nb, s, zero_blocks, t);
    a0 = *f++ + *tp;
    a1 = *f++ + *tp++;
    a0 += row[0] * y0;
    a1 += row[0] * y1;
    a0 += row[1] * yr0;
    a1 += row[1] * yr1;
    n0 = fgm_one(a0, y0, *st++, *lb++, *ub++, beta, z_prev++);
    n1 = fgm_one(a1, y1, *st++, *lb++, *ub++, beta, z_prev++);
    *y++ = n0;
    *y++ = n1;
    *s++ = n0 + n1;
    while (y != ylast) {
        const tbm_real_t tb = *tp++;
        yl0 = y0;
        yl1 = y1;
        y0 = yr0;
        y1 = yr1;
        yr0 = y[2];
        yr1 = y[3];
        row += rs;
        a0 = *f++ + tb;
        a1 = *f++ + tb;
        a0 += row[-1] * yl0;
        a1 += row[-1] * yl1;
        a0 += row[0] * y0;
        a1 += row[0] * y1;
        a0 += row[1] * yr0;
        a1 += row[1] * yr1;
        n0 = fgm_one(a0, y0, *st++, *lb++, *ub++, beta, z_prev++);
        n1 = fgm_one(a1, y1, *st++, *lb++, *ub++, beta, z_prev++);
        *y++ = n0;
        *y++ = n1;
        *s++ = n0 + n1;
    }
    row += rs;
    a0 = f[0] + *tp;
    a1 = f[1] + *tp;
    a0 += row[-1] * y0;
    a1 += row[-1] * y1;
    a0 += row[0] * yr0;
    a1 += row[0] * yr1;
    n0 = fgm_one(a0, yr0, st[0], lb[0], ub[0], beta, &z_prev[0]);
    n1 = fgm_one(a1, yr1, st[1], lb[1], ub[1], beta, &z_prev[1]);
    y[0] = n0;
    y[1] = n1;
    *s = n0 + n1;
}

/* Block metric (tbm_qp.h): with a_i = v_i - ub_i and b_i = v_i - lb_i, clamp(v_i - rho, lb_i, ub_i)
 * = v_i - clamp(rho, a_i, b_i), so F(rho) = rho + r sum_i clamp(rho, a_i, b_i): increasing
 * (1 + r m > 0: P_b positive definite), linear between its breakpoints {a_i, b_i} and of slope 1
 * outside them. root_between() takes F at the breakpoints x: lo is the largest with F <= 0, hi the
 * smallest with F > 0, adjacent, and the root lies between them (or beyond the outermost one, on
 * slope 1). A NaN v gives a NaN rho and NaN iterates, which solve() reports (clamp() above). */
static tbm_real_t root_between(const tbm_real_t *x, const tbm_real_t *fx, int count)
{
    tbm_real_t lo = (tbm_real_t)0, hi = (tbm_real_t)0, flo = (tbm_real_t)0, fhi = (tbm_real_t)0;
    int have_lo = 0, have_hi = 0, e;
    for (e = 0; e < count; ++e) {
        if (fx[e] <= (tbm_real_t)0) {
            if (!have_lo || x[e] > lo) {
                lo = x[e];
                flo = fx[e];
                have_lo = 1;
            }
        } else if (!have_hi || x[e] < hi) {
            hi = x[e];
            fhi = fx[e];
            have_hi = 1;
        }
    }
    if (!have_lo) {
        return hi - fhi;
    }
    if (!have_hi) {
        return lo - flo;
    }
    return fhi > flo ? lo - flo * (hi - lo) / (fhi - flo) : lo;
}

/* F at the 2m breakpoints, then root_between(). */
static tbm_real_t block_shift(const tbm_real_t *a, const tbm_real_t *b, int m, tbm_real_t r)
{
    tbm_real_t x[2 * TBM_QP_METRIC_MAX_M];
    tbm_real_t fx[2 * TBM_QP_METRIC_MAX_M];
    int e, j;
    for (e = 0; e < 2 * m; ++e) {
        tbm_real_t h = (tbm_real_t)0;
        x[e] = e < m ? a[e] : b[e - m];
        for (j = 0; j < m; ++j) {
            h += clamp(x[e], a[j], b[j]);
        }
        fx[e] = x[e] + r * h;
    }
    return root_between(x, fx, e); /* e = 2m: the breakpoints written (gcc -fanalyzer follows e, not 2m) */
}

/* block_shift() for m = 2, written out: clamp(a_i, a_i, b_i) = a_i, so F at each breakpoint needs
 * the other variable's clamp only. */
static tbm_real_t block_shift2(tbm_real_t a0, tbm_real_t b0, tbm_real_t a1, tbm_real_t b1, tbm_real_t r)
{
    tbm_real_t x[4];
    tbm_real_t fx[4];
    x[0] = a0;
    x[1] = b0;
    x[2] = a1;
    x[3] = b1;
    fx[0] = a0 + r * (a0 + clamp(a0, a1, b1));
    fx[1] = b0 + r * (b0 + clamp(b0, a1, b1));
    fx[2] = a1 + r * (a1 + clamp(a1, a0, b0));
    fx[3] = b1 + r * (b1 + clamp(b1, a0, b0));
    return root_between(x, fx, 4);
}

/* Block metric: z = argmin over the box of ||z - v||_P, v = y - P^-1 g / L (tbm_qp.h), block by
 * block: z_i = v_i - clamp(rho, a_i, b_i), rho = 0 when v is in the box. z may be g (each block
 * reads its g before it writes z). */
static void block_step(const tbm_qp_cache_t *c, const tbm_real_t *lb, const tbm_real_t *ub, const tbm_real_t *y,
                       const tbm_real_t *g, tbm_real_t *z)
{
    const int m = c->metric_m;
    const int nb = c->n / m;
    int blk, i;
    for (blk = 0; blk < nb; ++blk) {
        const int o = blk * m;
        tbm_real_t v[TBM_QP_METRIC_MAX_M];
        tbm_real_t a[TBM_QP_METRIC_MAX_M];
        tbm_real_t b[TBM_QP_METRIC_MAX_M];
        tbm_real_t gs = (tbm_real_t)0, rho = (tbm_real_t)0;
        int inside = 1;
        for (i = 0; i < m; ++i) {
            gs += g[o + i];
        }
        gs *= c->pm_k[blk];
        for (i = 0; i < m; ++i) {
            v[i] = y[o + i] - c->pm_step[blk] * (g[o + i] - gs);
            a[i] = v[i] - ub[o + i];
            b[i] = v[i] - lb[o + i];
            inside = inside && a[i] <= (tbm_real_t)0 && b[i] >= (tbm_real_t)0;
        }
        if (!inside) {
            rho = block_shift(a, b, m, c->pm_r[blk]);
        }
        for (i = 0; i < m; ++i) {
            z[o + i] = clamp(v[i] - rho, lb[o + i], ub[o + i]);
        }
    }
}

/* block_step() for m = 2 (the default layouts), as a pointer walk that -Os keeps in registers. */
static void block_step2(const tbm_qp_cache_t *c, const tbm_real_t *lb, const tbm_real_t *ub, const tbm_real_t *y,
                        const tbm_real_t *g, tbm_real_t *z)
{
    const tbm_real_t *st = c->pm_step;
    const tbm_real_t *pk = c->pm_k;
    const tbm_real_t *pr = c->pm_r;
    tbm_real_t *const end = z + c->n;
    do {
        const tbm_real_t g0 = g[0], g1 = g[1];
        const tbm_real_t gs = (g0 + g1) * *pk++;
        const tbm_real_t v0 = y[0] - *st * (g0 - gs);
        const tbm_real_t v1 = y[1] - *st++ * (g1 - gs);
        const tbm_real_t a0 = v0 - ub[0], b0 = v0 - lb[0], a1 = v1 - ub[1], b1 = v1 - lb[1];
        tbm_real_t rho = (tbm_real_t)0;
        if (!(a0 <= (tbm_real_t)0 && b0 >= (tbm_real_t)0 && a1 <= (tbm_real_t)0 && b1 >= (tbm_real_t)0)) {
            rho = block_shift2(a0, b0, a1, b1, *pr);
        }
        ++pr;
        z[0] = clamp(v0 - rho, lb[0], ub[0]);
        z[1] = clamp(v1 - rho, lb[1], ub[1]);
        y = &y[2];
        g = &g[2];
        lb = &lb[2];
        ub = &ub[2];
        z = &z[2];
    } while (z != end);
}

/* Block metric: the accelerated step, z = block_step(y, g) (into g), then the momentum. */
static void fgm_update_block(const tbm_qp_cache_t *c, const tbm_real_t *lb, const tbm_real_t *ub, tbm_real_t beta,
                             tbm_real_t *g, tbm_real_t *y, tbm_real_t *z_prev)
{
    int i;
    if (c->metric_m == 2) {
        block_step2(c, lb, ub, y, g, g);
    } else {
        block_step(c, lb, ub, y, g, g);
    }
    for (i = 0; i < c->n; ++i) {
        const tbm_real_t z = g[i];
        y[i] = z + beta * (z - z_prev[i]);
        z_prev[i] = z;
    }
}

/* ||x||_P^2 of the block metric. */
static tbm_real_t block_norm2(const tbm_qp_cache_t *c, const tbm_real_t *x)
{
    const int m = c->metric_m;
    const int nb = c->n / m;
    tbm_real_t acc = (tbm_real_t)0;
    int b, i;
    for (b = 0; b < nb; ++b) {
        tbm_real_t q = (tbm_real_t)0, sum = (tbm_real_t)0;
        for (i = b * m; i < (b + 1) * m; ++i) {
            q += x[i] * x[i];
            sum += x[i];
        }
        acc += c->pm_delta[b] * q + c->pm_gamma[b] * sum * sum;
    }
    return acc;
}

/* Smallest k <= bound_iterations with d2 <= online_t0 online_growth^k (the table of
 * tbm_qp_solve_certified, one multiplication per entry); a NaN d2 gives the a-priori count. */
static int online_count(const tbm_qp_cache_t *c, tbm_real_t d2)
{
    tbm_real_t t = c->online_t0;
    int k = 0;
    while (k < c->bound_iterations && !(d2 <= t)) {
        t *= c->online_growth;
        ++k;
    }
    return k;
}

/* The solve on the box [lb, ub] (the cache's, or a run-time one no wider, tbm_qp_solve_box);
 * online: iterations is a cap and the warm start's certified count is run. */
static tbm_err_t solve(const tbm_qp_cache_t *c, const tbm_real_t *lb, const tbm_real_t *ub, const tbm_real_t *f,
                       const tbm_real_t *z0, int iterations, int online, tbm_qp_work_t *work,
                       tbm_qp_solution_t *sol)
{
    int i, k, n, need = 0;
    tbm_real_t beta, res;
    tbm_real_t d2 = (tbm_real_t)0;
    int finite = 1;

    if (c == NULL || f == NULL || work == NULL || sol == NULL) {
        return TBM_ERR_NULL;
    }
    if (c->n < 1 || c->n > TBM_MAX_NZ) {
        return TBM_ERR_STATE;
    }
    if (c->kron_m != 0 && (c->kron_m < 2 || c->kron_nb < 1 || c->kron_nb > TBM_MAX_BLOCKS ||
                           c->kron_m * c->kron_nb != c->n || c->kron_bw < 0 || c->kron_bw >= c->kron_nb)) {
        return TBM_ERR_STATE; /* a structured product that does not fit the cache's n */
    }
    if (c->metric_m != 0 && (c->metric_m < 2 || c->metric_m > TBM_QP_METRIC_MAX_M || c->n % c->metric_m != 0 ||
                             c->n / c->metric_m > TBM_MAX_BLOCKS)) {
        return TBM_ERR_STATE; /* a block metric that does not fit the cache's n */
    }
    if (iterations < 0) {
        return TBM_ERR_SETTING;
    }
    n = c->n;
    beta = c->beta;
    for (i = 0; i < n; ++i) {
        if (!isfinite(f[i])) {
            finite = 0;
        }
    }

    /* Warm start clamped into the box (the certificate needs it feasible). */
    for (i = 0; i < n; ++i) {
        const tbm_real_t mid = (tbm_real_t)0.5 * (lb[i] + ub[i]);
        const tbm_real_t v = (z0 != NULL && isfinite(z0[i])) ? z0[i] : mid;
        sol->z[i] = clamp(v, lb[i], ub[i]);
    }
    /* Initial projected gradient step: z_0 = P(y0 - S^2 g / L). */
    gradient(c, sol->z, f, work->g);
    if (c->metric_m > 0) {
        /* the block metric: z_0 into g, d2 = ||y0 - z_0||_P^2 (y as scratch) */
        if (c->metric_m == 2) {
            block_step2(c, lb, ub, sol->z, work->g, work->g);
        } else {
            block_step(c, lb, ub, sol->z, work->g, work->g);
        }
        for (i = 0; i < n; ++i) {
            work->y[i] = sol->z[i] - work->g[i];
        }
        d2 = block_norm2(c, work->y);
        memcpy(work->z_prev, work->g, (size_t)n * sizeof(tbm_real_t));
        memcpy(work->y, work->g, (size_t)n * sizeof(tbm_real_t));
    } else {
        for (i = 0; i < n; ++i) {
            const tbm_real_t z = clamp(sol->z[i] - c->step[i] * work->g[i], lb[i], ub[i]);
            const tbm_real_t d = sol->z[i] - z;
            d2 += c->metric[i] * d * d;
            work->z_prev[i] = z;
            work->y[i] = z;
        }
    }
    if (online) {
        /* ||G||^2 = L^2 d2 is the squared gradient mapping of the scaled problem at y0 (tbm_qp.h) */
        need = online_count(c, d2);
        iterations = need < iterations ? need : iterations;
    }
    /* Accelerated iterations: z = P(y - S^2 g(y) / L), y = z + beta (z - z_prev). */
    if (c->metric_m > 0) {
        for (k = 0; k < iterations; ++k) {
            gradient(c, work->y, f, work->g);
            fgm_update_block(c, lb, ub, beta, work->g, work->y, work->z_prev);
        }
    } else if (c->kron_m == 2 && c->kron_bw == 1) {
        tbm_real_t s[TBM_MAX_BLOCKS]; /* block sums of y */
        for (i = 0; i < c->kron_nb; ++i) {
            s[i] = work->y[2 * i] + work->y[2 * i + 1];
        }
        for (k = 0; k < iterations; ++k) {
            fgm_iterate_tridiag2(c, lb, ub, beta, f, s, work->y, work->z_prev);
        }
    } else {
        for (k = 0; k < iterations; ++k) {
            gradient(c, work->y, f, work->g);
            fgm_update(c, lb, ub, beta, work->g, work->y, work->z_prev);
        }
    }
    for (i = 0; i < n; ++i) {
        if (!isfinite(work->z_prev[i])) {
            finite = 0;
        }
    }
    sol->iterations = iterations;
    if (!finite) {
        /* a non-finite gradient term or iterate: sol->z still holds the clamped warm start */
        sol->residual = (tbm_real_t)0;
        sol->status = TBM_QP_NONFINITE;
        return TBM_OK;
    }
    memcpy(sol->z, work->z_prev, (size_t)n * sizeof(tbm_real_t));
    /* Natural residual ||z - P(z - grad f(z))||_inf: zero exactly at the optimum. */
    gradient(c, sol->z, f, work->g);
    res = (tbm_real_t)0;
    for (i = 0; i < n; ++i) {
        tbm_real_t r = sol->z[i] - clamp(sol->z[i] - work->g[i], lb[i], ub[i]);
        if (r < (tbm_real_t)0) {
            r = -r;
        }
        if (!(r <= res)) {
            res = r; /* also takes a NaN, which the check below turns into the status */
        }
    }
    if (!isfinite(res)) {
        sol->status = TBM_QP_NONFINITE;
        res = (tbm_real_t)0;
    } else {
        const int certified = iterations >= (online ? need : c->bound_iterations);
        sol->status = certified ? TBM_QP_CERTIFIED : TBM_QP_UNCERTIFIED;
    }
    sol->residual = res;
    return TBM_OK;
}

tbm_err_t tbm_qp_solve(const tbm_qp_cache_t *c, const tbm_real_t *f, const tbm_real_t *z0, int iterations,
                       tbm_qp_work_t *work, tbm_qp_solution_t *sol)
{
    if (c == NULL) {
        return TBM_ERR_NULL;
    }
    return solve(c, c->lb, c->ub, f, z0, iterations, 0, work, sol);
}

tbm_err_t tbm_qp_solve_certified(const tbm_qp_cache_t *c, const tbm_real_t *f, const tbm_real_t *z0,
                                 int max_iterations, tbm_qp_work_t *work, tbm_qp_solution_t *sol)
{
    if (c == NULL) {
        return TBM_ERR_NULL;
    }
    return solve(c, c->lb, c->ub, f, z0, max_iterations, 1, work, sol);
}

tbm_err_t tbm_qp_solve_box(const tbm_qp_cache_t *c, const tbm_real_t *lb, const tbm_real_t *ub, const tbm_real_t *f,
                           const tbm_real_t *z0, int iterations, int online, tbm_qp_work_t *work,
                           tbm_qp_solution_t *sol)
{
    int i;
    if (c == NULL || lb == NULL || ub == NULL) {
        return TBM_ERR_NULL;
    }
    if (c->n < 1 || c->n > TBM_MAX_NZ) {
        return TBM_ERR_STATE;
    }
    /* The certificate needs every width within the cache's (tbm_qp.h); the negated comparisons
     * also reject a NaN bound. */
    for (i = 0; i < c->n; ++i) {
        if (!(isfinite(lb[i]) && isfinite(ub[i]))) {
            return TBM_ERR_NUMERIC;
        }
        if (!(lb[i] <= ub[i]) || !(ub[i] - lb[i] <= c->ub[i] - c->lb[i])) {
            return TBM_ERR_LIMITS;
        }
    }
    return solve(c, lb, ub, f, z0, iterations, online != 0, work, sol);
}
