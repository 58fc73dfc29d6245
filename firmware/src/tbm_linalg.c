/* SPDX-License-Identifier: Apache-2.0 */
/* Linear-algebra helpers: double precision for the initialisation, one tbm_real_t kernel online. */
#include <math.h>
#include "tbm_linalg.h"

/* Four rows per pass: each x_j is loaded once for four multiply-adds, which is what bounds the
 * count on the Cortex-M4F's FPU (one load or one multiply-add per instruction). Written so that
 * arm-none-eabi-gcc -Os keeps the pass in registers: 11 instructions per four multiply-adds
 * (5 loads, 4 vmla, compare, branch) instead of 20 for one row at a time. Each row is summed in
 * the order j = 0, 1, ... */
void tbm_la_gemv(const tbm_real_t *a, int lda, int rows, int cols, const tbm_real_t *x, const tbm_real_t *b,
                 tbm_real_t *y)
{
    const long d = lda;
    int i = 0, j;
    if (cols < 1) {
        for (i = 0; i < rows; ++i) {
            y[i] = b[i];
        }
        return;
    }
    for (; i + 4 <= rows; i += 4) {
        const tbm_real_t *ar = a + (long)i * d;
        const tbm_real_t *const end = ar + cols;
        const tbm_real_t *xp = x;
        tbm_real_t s0 = b[i], s1 = b[i + 1], s2 = b[i + 2], s3 = b[i + 3];
        do {
            const tbm_real_t xj = *xp++;
            s0 += ar[0] * xj;
            s1 += ar[d] * xj;
            s2 += ar[2 * d] * xj;
            s3 += ar[3 * d] * xj;
            ++ar;
        } while (ar != end);
        y[i] = s0;
        y[i + 1] = s1;
        y[i + 2] = s2;
        y[i + 3] = s3;
    }
    for (; i < rows; ++i) {
        const tbm_real_t *ar = a + (long)i * d;
        tbm_real_t s = b[i];
        for (j = 0; j < cols; ++j) {
            s += ar[j] * x[j];
        }
        y[i] = s;
    }
}

void tbm_la_matmul(double *out, const double *a, const double *b, int r, int k, int c)
{
    int i, j, l;
    for (i = 0; i < r; ++i) {
        double *o = out + (long)i * c;
        for (j = 0; j < c; ++j) {
            o[j] = 0.0;
        }
        for (l = 0; l < k; ++l) {
            const double ail = a[(long)i * k + l];
            const double *bl = b + (long)l * c;
            if (ail == 0.0) {
                continue;
            }
            for (j = 0; j < c; ++j) {
                o[j] += ail * bl[j];
            }
        }
    }
}

void tbm_la_matmul_tn(double *out, const double *a, const double *b, int k, int r, int c)
{
    int i, j, l;
    for (i = 0; i < r * c; ++i) {
        out[i] = 0.0;
    }
    for (l = 0; l < k; ++l) {
        const double *al = a + (long)l * r;
        const double *bl = b + (long)l * c;
        for (i = 0; i < r; ++i) {
            double *o = out + (long)i * c;
            const double ali = al[i];
            if (ali == 0.0) {
                continue;
            }
            for (j = 0; j < c; ++j) {
                o[j] += ali * bl[j];
            }
        }
    }
}

double tbm_la_norm1(const double *a, int n)
{
    double best = 0.0;
    int i, j;
    for (j = 0; j < n; ++j) {
        double s = 0.0;
        for (i = 0; i < n; ++i) {
            s += fabs(a[(long)i * n + j]);
        }
        if (s > best) {
            best = s;
        }
    }
    return best;
}

int tbm_la_cholesky(double *a, int n)
{
    int i, j, k;
    for (j = 0; j < n; ++j) {
        double d = a[(long)j * n + j];
        for (k = 0; k < j; ++k) {
            d -= a[(long)j * n + k] * a[(long)j * n + k];
        }
        if (!(d > 0.0)) {
            return -1;
        }
        d = sqrt(d);
        a[(long)j * n + j] = d;
        for (i = j + 1; i < n; ++i) {
            double s = a[(long)i * n + j];
            for (k = 0; k < j; ++k) {
                s -= a[(long)i * n + k] * a[(long)j * n + k];
            }
            a[(long)i * n + j] = s / d;
        }
    }
    return 0;
}

void tbm_la_chol_solve(const double *l, int n, double *b, int m)
{
    int i, k, c;
    for (c = 0; c < m; ++c) {
        for (i = 0; i < n; ++i) {
            double s = b[(long)i * m + c];
            for (k = 0; k < i; ++k) {
                s -= l[(long)i * n + k] * b[(long)k * m + c];
            }
            b[(long)i * m + c] = s / l[(long)i * n + i];
        }
        for (i = n - 1; i >= 0; --i) {
            double s = b[(long)i * m + c];
            for (k = i + 1; k < n; ++k) {
                s -= l[(long)k * n + i] * b[(long)k * m + c];
            }
            b[(long)i * m + c] = s / l[(long)i * n + i];
        }
    }
}

int tbm_la_finite(const double *a, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(a[i])) {
            return 0;
        }
    }
    return 1;
}
