/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Private linear-algebra helpers (not part of the API): double precision for the initialisation
 * code, and the one matrix-vector kernel of the online loop in tbm_real_t. Row-major matrices; no
 * aliasing between outputs and inputs unless stated.
 */
#ifndef TBM_LINALG_H
#define TBM_LINALG_H

#include "tbm/tbm_types.h"

/* Keeps a kernel out of its caller where inlining it would spill the kernel's registers (the
 * caller's own live values); a hint only, so other compilers may ignore it. */
#if defined(__GNUC__)
#define TBM_NOINLINE __attribute__((noinline))
#else
#define TBM_NOINLINE
#endif

/* y = A x + b: A has `rows` rows of `cols` entries, row r starting at a + r * lda; x has cols
 * entries, b and y have rows (y may be b). The online kernel of the QP gradient and
 * of the agent's gradient maps. */
void tbm_la_gemv(const tbm_real_t *a, int lda, int rows, int cols, const tbm_real_t *x, const tbm_real_t *b,
                 tbm_real_t *y);

/* out (r x c) = a (r x k) * b (k x c) */
void tbm_la_matmul(double *out, const double *a, const double *b, int r, int k, int c);
/* out (r x c) = a' * b with a (k x r), b (k x c) */
void tbm_la_matmul_tn(double *out, const double *a, const double *b, int k, int r, int c);
/* Max column sum of |a| (n x n). */
double tbm_la_norm1(const double *a, int n);
/* In-place Cholesky a = L L' (lower triangle kept); 0 on success, -1 if not positive definite. */
int tbm_la_cholesky(double *a, int n);
/* Solve L L' X = B in place, B n x m. */
void tbm_la_chol_solve(const double *l, int n, double *b, int m);
/* 1 if every entry of the n values is finite. */
int tbm_la_finite(const double *a, int n);

#endif /* TBM_LINALG_H */
