/* SPDX-License-Identifier: Apache-2.0 */
/*
 * firmware/bench/host/qp_time.c -- the project's box-QP solver timed in C on this host, for
 * `make bench` (tools/bench_qp.py). Not a test: the times are for the report only.
 *
 *   qp_time IN OUT [REPEATS]
 *
 * IN: QPs as little-endian records (int32 n, then H (n x n, row-major), f, lb, ub as float64).
 * For each QP: tbm_qp_setup at accuracy 1e-4 (the default qp_accuracy; the agent does this once
 * per Hessian, offline, so it is not timed), then tbm_qp_solve from the box centre at the a-priori
 * iteration count (what every agent solve runs with the default settings), REPEATS times (default
 * 20) between two clock_gettime(CLOCK_MONOTONIC) reads, in 5 batches; the time is the least
 * batch's mean.
 * OUT: per QP, int32 n, int32 iterations, float64 time (us), then z (n float64).
 */
#define _POSIX_C_SOURCE 200809L

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "tbm/tbm_qp.h"

#define ACCURACY 1e-4
/* Batches of REPEATS solves; the least batch counts (the machine's load only adds time). */
#define BATCHES 5

static tbm_qp_cache_t cache;
static tbm_qp_setup_work_t setup_work;
static tbm_qp_work_t work;
static tbm_qp_solution_t sol;
static double H[TBM_MAX_NZ * TBM_MAX_NZ], f[TBM_MAX_NZ], lb[TBM_MAX_NZ], ub[TBM_MAX_NZ];
static tbm_real_t fr[TBM_MAX_NZ];

static double now_us(void)
{
    struct timespec ts;
    (void)clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e6 + (double)ts.tv_nsec * 1e-3;
}

static int read_doubles(FILE *in, double *v, size_t n)
{
    return fread(v, sizeof(double), n, in) == n;
}

int main(int argc, char **argv)
{
    FILE *in, *out;
    int32_t n;
    long repeats = argc > 3 ? strtol(argv[3], NULL, 10) : 20;
    int count = 0;
    if (argc < 3 || repeats < 1) {
        fprintf(stderr, "usage: qp_time IN OUT [REPEATS]\n");
        return 2;
    }
    in = fopen(argv[1], "rb");
    out = fopen(argv[2], "wb");
    if (in == NULL || out == NULL) {
        fprintf(stderr, "qp_time: cannot open %s or %s\n", argv[1], argv[2]);
        return 2;
    }
    while (fread(&n, sizeof(n), 1u, in) == 1u) {
        const size_t nn = (size_t)n;
        double t0, t1, best;
        int32_t iters;
        long r;
        int b;
        int i;
        tbm_err_t err;
        if (n < 1 || n > TBM_MAX_NZ || !read_doubles(in, H, nn * nn) || !read_doubles(in, f, nn) ||
            !read_doubles(in, lb, nn) || !read_doubles(in, ub, nn)) {
            fprintf(stderr, "qp_time: QP %d: bad record (n = %d, this build solves 1..%d)\n", count, (int)n, TBM_MAX_NZ);
            return 2;
        }
        err = tbm_qp_setup(&cache, (int)n, H, lb, ub, ACCURACY, &setup_work);
        if (err != TBM_OK) {
            fprintf(stderr, "qp_time: QP %d: tbm_qp_setup: %s\n", count, tbm_err_str(err));
            return 1;
        }
        for (i = 0; i < n; ++i) {
            fr[i] = (tbm_real_t)f[i];
        }
        iters = (int32_t)cache.bound_iterations;
        best = 1e300;
        err = TBM_OK;
        for (b = 0; b < BATCHES; ++b) {
            t0 = now_us();
            for (r = 0; r < repeats; ++r) {
                err = tbm_qp_solve(&cache, fr, NULL, (int)iters, &work, &sol);
            }
            t1 = now_us();
            best = t1 - t0 < best ? t1 - t0 : best;
        }
        if (err != TBM_OK) {
            fprintf(stderr, "qp_time: QP %d: tbm_qp_solve: %s\n", count, tbm_err_str(err));
            return 1;
        }
        {
            const double us = best / (double)repeats;
            (void)fwrite(&n, sizeof(n), 1u, out);
            (void)fwrite(&iters, sizeof(iters), 1u, out);
            (void)fwrite(&us, sizeof(us), 1u, out);
            for (i = 0; i < n; ++i) {
                const double z = (double)sol.z[i];
                (void)fwrite(&z, sizeof(z), 1u, out);
            }
        }
        ++count;
    }
    fclose(in);
    if (fclose(out) != 0) {
        fprintf(stderr, "qp_time: cannot write %s\n", argv[2]);
        return 1;
    }
    fprintf(stderr, "qp_time: %d QPs, %ld repeats each (tbm_real_t %s)\n", count, repeats, TBM_USE_DOUBLE ? "double" : "float");
    return 0;
}
