/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file tbm_qp.h
 * @brief Dense box-constrained QP solver with a certified iteration count (fixed, or from the warm start).
 *
 *     minimise 1/2 z' H z + f' z   subject to   lb <= z <= ub,   z in R^n, n <= TBM_MAX_NZ
 *
 * Method: the fast gradient method for strongly convex functions (Nesterov's constant-momentum
 * scheme), projected onto the box, run on the diagonally scaled variables zs = S^-1 z,
 * S = diag(s): minimise 1/2 zs' (S H S) zs + (S f)' zs on the box [lb/s, ub/s], still a box. The
 * scaling is Jacobi's, s_i = 1/sqrt(H_ii), where it lowers the iteration count (a larger mu/L
 * below), else the identity (cache.scaled says which). Written in z, one iteration is
 *
 *     z = P(y - S^2 (H y + f) / L),   y = z + beta (z - z_prev),   P = clamp to [lb, ub],
 *
 * so the cache keeps H, lb and ub as given and the per-variable step s_i^2 / L. L is a guaranteed
 * upper bound of lambda_max and mu a guaranteed lower bound of lambda_min of S H S as stored,
 * beta = (sqrt(L) - sqrt(mu)) / (sqrt(L) + sqrt(mu)): the Jacobi eigenvalues of the double matrix,
 * widened by the Frobenius norm of its rounding to tbm_real_t and the Jacobi residual (Weyl's
 * inequality); L is also capped by the Gershgorin and Frobenius bounds. All of it is computed
 * once by tbm_qp_setup(); the iteration loop has no division and no square root, and its run
 * time depends only on n and the iteration count.
 *
 * The solve starts with one projected gradient step from the (clamped) warm start z0, then runs
 * k accelerated iterations. For that scheme, with D^2 = sum_i (ub_i - lb_i)^2 / s_i^2 the
 * squared diameter of the scaled box,
 *
 *     f(z_k) - f* <= (1 - sqrt(mu/L))^k * L/2 * D^2,
 *
 * independent of z0 and f (Nesterov 2004, Thm 2.2.3, with the initial gradient step of Richter,
 * Jones and Morari 2012; f is the same function in z and zs). tbm_qp_iteration_bound() inverts
 * it for a relative accuracy eps (f(z_k) - f* <= eps * L/2 * D^2).
 *
 * Online count (tbm_qp_solve_certified). The theorem above is, precisely, for the iterates from
 * x_0 = z_0 (the point after the initial step from the clamped warm start y0):
 *
 *     f(z_k) - f* <= (1 - sqrt(mu/L))^k * Phi0,   Phi0 = f(z_0) - f* + mu/2 ||z_0 - z*||^2,   (1)
 *
 * and the a-priori count uses Phi0 <= L/2 D^2. The warm start gives a tighter Phi0. In the scaled
 * variables let G = L (y0 - z_0) be the gradient mapping at y0 (z_0 = P(y0 - grad f(y0)/L)). For
 * f mu-strongly convex with L-Lipschitz gradient on the box Q (Nesterov 2004, 2.2.4: from the
 * descent lemma at z_0, strong convexity at y0 and the optimality of the projection),
 *
 *     f(x) >= f(z_0) + <G, x - y0> + ||G||^2 / (2L) + mu/2 ||x - y0||^2   for all x in Q.      (2)
 *
 * With x = z*, minimising the right side over x - y0 (its least value is -||G||^2 / (2 mu)):
 *
 *     f(z_0) - f* <= ||G||^2 (1/(2 mu) - 1/(2L)),                                              (3)
 *
 * and f(z_0) - f* >= mu/2 ||z_0 - z*||^2 (strong convexity at the minimiser z* over Q), so
 *
 *     Phi0 <= 2 (f(z_0) - f*) <= ||G||^2 (L - mu) / (L mu) = L (L - mu) / mu * d2,             (4)
 *
 * with d2 = ||y0 - z_0||^2 of the scaled variables = sum_i (y0_i - z_0,i)^2 / s_i^2. (Also from
 * (2): ||y0 - z*|| <= 2 ||G|| / mu.) By (1) and (4), k iterations reach the same target
 * f(z_k) - f* <= eps L/2 D^2 as the a-priori count when
 *
 *     d2 <= T_k = eps mu D^2 / (2 (L - mu)) * (1 - sqrt(mu/L))^-k.
 *
 * tbm_qp_setup() stores T_0 and the growth factor 1/(1 - sqrt(mu/L)), both rounded down; the
 * solve computes d2 during the initial step (n multiply-adds) and takes the smallest k with
 * d2 <= T_k, at most the a-priori count (Phi0 <= L/2 D^2 always holds): no logarithm online.
 * The worst case therefore stays the a-priori count; a warm start close to the new optimum needs
 * fewer. As for the a-priori count, the certificate is for exact arithmetic (the float iteration
 * stalls at its rounding floor, see tests/unit/test_qp.c).
 *
 * Structured product. With the variables ordered block-major, m per block (an agent's own motors
 * within a block of its sequence), a Hessian that treats the m variables of a block alike is
 *
 *     H = A (x) 1 1' + B (x) I_m,   A, B: N x N, N = n / m,
 *
 * i.e. the m x m block (b, c) of H is A_bc 1 1' + B_bc I. Then H y = (A s) (x) 1 + (B (x) I) y with
 * s_b = sum_k y_(b,k): N^2 + (2 bw + 1) n multiply-adds (bw the bandwidth of B) instead of n^2.
 * tbm_qp_setup() looks for it over the divisors m of n, keeps the cheapest (kron_m, else dense),
 * and the solve then uses it for every product with H. The factors are stored rounded to
 * tbm_real_t, so the matrix the solver uses is Hs = fl(A) (x) 1 1' + fl(B) (x) I (held, rounded
 * once more on the diagonal, in H as well). The structure is accepted only when every entry of Hs
 * is within 2u (|A_bc| + |B_bc|) + 1e-11 max|H| of the symmetric part of H (u the unit roundoff
 * of tbm_real_t: the two roundings of the factors; 1e-11: the rounding of the double sums of up
 * to a few thousand terms that built H, with a margin; B entries below it count as zeros), so in
 * the float build Hs is as close to H as the dense fl(H) up to a factor of a few. The
 * certificate (L, mu, the counts) is computed as before, with the perturbation of the stored
 * matrix measured as ||Hs - H||_F instead of ||fl(H) - H||_F: it refers to the matrix used.
 *
 * Block metric. A diagonal scaling cannot tell a block's sum direction (1, ..., 1) from its
 * difference directions, and the two can be scaled very differently: the tracking term acts on the
 * sum of an agent's torques and grows with the horizon's long blocks, the move and sharing
 * penalties act on the differences. With the structured product, the method can instead run in
 * the metric ||x||_P^2 = x' P x with P block diagonal, P_b = delta_b I + gamma_b 1 1' (m x m),
 * delta_b = B_bb and gamma_b = A_bb: Jacobi's scaling in the block's sum and difference
 * coordinates (P_b's eigenvalues are delta_b + m gamma_b on 1 and delta_b on the differences, the
 * diagonal of H in those coordinates). It is the method above on the variables w = P^(1/2) z
 * (Nesterov's theorem holds on any closed convex set, here P^(1/2) times the box), so L and mu
 * bound the eigenvalues of P^(-1/2) Hs P^(-1/2), D^2 = max ||z - z'||_P^2 over the box and d2 =
 * ||y0 - z_0||_P^2; written in z one step is the projection in the P norm
 *
 *     z = argmin_{lb <= z <= ub} ||z - v||_P,   v = y - P^-1 (H y + f) / L,
 *
 * with P_b^-1 = (I - k_b 1 1') / delta_b, k_b = gamma_b / (delta_b + m gamma_b). Its KKT
 * conditions give, block by block, z_i = clamp(v_i - rho, lb_i, ub_i) with rho the root of the
 * increasing piecewise-linear F(rho) = rho - (gamma_b/delta_b) sum_i (clamp(v_i - rho) - v_i)
 * (increasing because P_b is positive definite): found exactly from F at the 2m breakpoints
 * v_i - ub_i, v_i - lb_i and one linear interpolation (one division) when the unprojected v is
 * outside the box, rho = 0 when it is inside. tbm_qp_setup() takes it, for 2 <= m <=
 * TBM_QP_METRIC_MAX_M, where it lowers the a-priori count enough to pay for its projection
 * (TBM_QP_METRIC_COST below), else the diagonal (Jacobi or none) one; cache.metric_m says which.
 * At Hp = 1000 it keeps the count of Hp = 300 (docs/controller.md).
 */

/** Largest block size m of the block metric (its projection scans 2m breakpoints). */
#define TBM_QP_METRIC_MAX_M 4

/** The block metric is taken when its a-priori count times TBM_QP_METRIC_COST_NUM /
 * TBM_QP_METRIC_COST_DEN is below the diagonal metric's: the cost of one of its iterations
 * relative to a diagonal one (measured on the Cortex-M4F, docs/controller.md). */
#define TBM_QP_METRIC_COST_NUM 17
#define TBM_QP_METRIC_COST_DEN 10
#ifndef TBM_QP_H
#define TBM_QP_H

#include "tbm/tbm_types.h"

#ifdef __cplusplus
extern "C" {
#endif

/* tbm_qp_status_t (the solver status of one solve) and tbm_qp_status_str(): tbm/tbm_schema.h. */

/** Cache: what tbm_qp_setup() precomputes for one Hessian and box. */
typedef struct {
    int n;                                  /**< number of variables */
    tbm_real_t H[TBM_MAX_NZ * TBM_MAX_NZ];  /**< Hessian, row-major */
    tbm_real_t lb[TBM_MAX_NZ];              /**< lower bounds */
    tbm_real_t ub[TBM_MAX_NZ];              /**< upper bounds */
    tbm_real_t step[TBM_MAX_NZ];            /**< per-variable step s_i^2 / L */
    tbm_real_t metric[TBM_MAX_NZ];          /**< 1 / s_i^2: ||zs||^2 = sum metric_i z_i^2 */
    tbm_real_t beta;                        /**< momentum */
    int scaled;                             /**< 1: Jacobi scaling s_i = 1/sqrt(H_ii); 0: s = 1 */
    double L;                               /**< upper bound of lambda_max(S H S) */
    double mu;                              /**< lower bound of lambda_min(S H S), > 0 */
    double lambda_min;                      /**< lambda_min of the double H, unscaled (Jacobi) */
    double lambda_max;                      /**< lambda_max of the double H, unscaled (Jacobi) */
    double diam2;                           /**< D^2: the squared diameter of the box in the metric */
    double accuracy;                        /**< eps the certificate refers to */
    int bound_iterations;                   /**< a-priori iterations for accuracy (tbm_qp_iteration_bound) */
    tbm_real_t online_t0;                   /**< T_0 of the online count, rounded down */
    tbm_real_t online_growth;               /**< T_{k+1} / T_k = 1 / (1 - sqrt(mu/L)), rounded down */
    int kron_m;                             /**< structured product (below): variables per block m >= 2; 0: dense */
    int kron_nb;                            /**< structured product: blocks N = n / m */
    int kron_bw;                            /**< structured product: bandwidth of B, |b - c| <= bw where B_bc != 0 */
    tbm_real_t kron_a[TBM_MAX_BLOCKS * TBM_MAX_BLOCKS]; /**< structured product: A, N x N row-major */
    tbm_real_t kron_b[TBM_MAX_BLOCKS * TBM_MAX_BLOCKS]; /**< structured product: B, N x N row-major */
    int metric_m;                           /**< block metric (below): block size m (n / m blocks); 0: the diagonal metric of step/metric */
    tbm_real_t pm_step[TBM_MAX_BLOCKS];     /**< block metric: 1 / (delta_b L) */
    tbm_real_t pm_k[TBM_MAX_BLOCKS];        /**< block metric: gamma_b / (delta_b + m gamma_b), P_b^-1 = (I - k 1 1') / delta_b */
    tbm_real_t pm_r[TBM_MAX_BLOCKS];        /**< block metric: gamma_b / delta_b (the projection's shift) */
    tbm_real_t pm_delta[TBM_MAX_BLOCKS];    /**< block metric: delta_b of P_b = delta_b I + gamma_b 1 1' */
    tbm_real_t pm_gamma[TBM_MAX_BLOCKS];    /**< block metric: gamma_b */
} tbm_qp_cache_t;

/** Workspace of one solve (caller-owned, reused). */
typedef struct {
    tbm_real_t y[TBM_MAX_NZ];
    tbm_real_t z_prev[TBM_MAX_NZ];
    tbm_real_t g[TBM_MAX_NZ];
} tbm_qp_work_t;

/** Scratch for tbm_qp_setup(): a double copy of H for the Jacobi eigenvalue sweeps. */
typedef struct {
    double a[TBM_MAX_NZ * TBM_MAX_NZ];
} tbm_qp_setup_work_t;

/** Result of one solve. */
typedef struct {
    tbm_real_t z[TBM_MAX_NZ];   /**< solution */
    tbm_real_t residual;        /**< || z - clamp(z - (H z + f)) ||_inf, 0 at the optimum */
    int iterations;             /**< accelerated iterations run (plus one initial gradient step) */
    tbm_qp_status_t status;
} tbm_qp_solution_t;

/**
 * Precompute the cache for H (n x n, row-major, double, symmetric positive definite) and the box
 * [lb, ub]; accuracy is the eps of the certificate (0 < eps < 1). Rejects an asymmetric or
 * non-positive-definite H (TBM_ERR_NOT_CONVEX), lb > ub (TBM_ERR_LIMITS), n out of range.
 */
tbm_err_t tbm_qp_setup(tbm_qp_cache_t *c, int n, const double *H, const double *lb, const double *ub,
                       double accuracy, tbm_qp_setup_work_t *work);

/**
 * Fast-gradient iterations needed for f - f* <= eps * L/2 * D^2 when lambda_min >= mu and
 * lambda_max <= L: ceil(ln(eps) / ln(1 - sqrt(mu/L))). Returns -1 for invalid arguments and
 * INT32 saturation (2147483647) when the bound does not fit.
 */
long tbm_qp_iteration_bound(double L, double mu, double eps);

/**
 * Solve with exactly `iterations` accelerated iterations (>= 0) from warm start z0 (n values,
 * clamped into the box; NULL starts at the box centre). f has n entries. Returns TBM_OK or a
 * misuse error; the numerical outcome is in sol->status.
 */
tbm_err_t tbm_qp_solve(const tbm_qp_cache_t *c, const tbm_real_t *f, const tbm_real_t *z0, int iterations,
                       tbm_qp_work_t *work, tbm_qp_solution_t *sol);

/**
 * Solve with the iteration count the warm start certifies for the cache's accuracy (the online
 * count above: the smallest k with d2 <= T_k, at most the a-priori count), but at most
 * max_iterations (>= 0). sol->iterations is the count run; sol->status is TBM_QP_CERTIFIED when
 * it is the certified count, TBM_QP_UNCERTIFIED when max_iterations cut it. Otherwise as
 * tbm_qp_solve().
 */
tbm_err_t tbm_qp_solve_certified(const tbm_qp_cache_t *c, const tbm_real_t *f, const tbm_real_t *z0,
                                 int max_iterations, tbm_qp_work_t *work, tbm_qp_solution_t *sol);

/**
 * tbm_qp_solve() (online = 0) or tbm_qp_solve_certified() (online = 1, iterations the cap) on a
 * run-time box [lb, ub] (n values each) instead of the cache's: e.g. a motor's torque limit lowered
 * at run time (tbm_agent_set_limits). Every width ub_i - lb_i must be within the cache's width
 * (TBM_ERR_LIMITS otherwise, also for lb_i > ub_i; TBM_ERR_NUMERIC for a non-finite bound).
 *
 * Why the certificate stays valid: H, hence L, mu, the step and beta, does not depend on the box;
 * the bound f(z_k) - f* <= (1 - sqrt(mu/L))^k L/2 D'^2 holds on any box with squared scaled
 * diameter D'^2, and D'^2 <= D^2 when no width grows, so the a-priori count and the online count
 * (T_k computed with the cache's D^2; (4) does not involve the box) still certify
 * f(z_k) - f* <= eps L/2 D^2, the same absolute accuracy as on the cache's box.
 */
tbm_err_t tbm_qp_solve_box(const tbm_qp_cache_t *c, const tbm_real_t *lb, const tbm_real_t *ub, const tbm_real_t *f,
                           const tbm_real_t *z0, int iterations, int online, tbm_qp_work_t *work,
                           tbm_qp_solution_t *sol);

#ifdef __cplusplus
}
#endif

#endif /* TBM_QP_H */
