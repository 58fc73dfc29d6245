/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Front end of the fuzz harness without libFuzzer (any compiler, e.g. gcc with ASan and UBSan):
 *
 *   driver --write-seeds DIR          write the seed corpus (real traffic of every configuration)
 *   driver --random N [--seed S]      run N pseudo-random inputs: mutated seeds and plain bytes
 *   driver FILE|DIR...                run the given inputs (reproduce what libFuzzer found)
 *
 * The random mode is deterministic for a given seed (a failure is reproducible by its seed and
 * input number, printed with it); it complements libFuzzer, which needs clang, with the other
 * compiler's sanitizers.
 */
#define _POSIX_C_SOURCE 200809L
#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz_bus.h"

#define MAX_INPUT 4096
#define MAX_SEEDS 64

typedef struct {
    uint8_t b[MAX_INPUT];
    size_t n;
} buf_t;

static void put(buf_t *s, uint8_t v)
{
    if (s->n < MAX_INPUT) {
        s->b[s->n++] = v;
    }
}

static void put16(buf_t *s, unsigned v)
{
    put(s, (uint8_t)(v & 0xFFu));
    put(s, (uint8_t)((v >> 8) & 0xFFu));
}

/* Measurement bytes of FZ_OP_MEAS: 112 is the exact steady-state value (fuzz_bus.c, meas_value). */
static void put_meas_values(buf_t *s, int n_values, int drift)
{
    int i;
    for (i = 0; i < n_values; ++i) {
        put(s, (uint8_t)(112 + (drift + i) % 5 - 2));
    }
}

static uint64_t rng_state;

static uint64_t rng(void)
{
    /* xorshift64* */
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * 2685821657736338717ull;
}

/* The seed inputs of configuration c: whole samples, the same built from single operations, faults,
 * and the real frames of a clean run as raw frames (what the fuzzer mutates best). */
static int make_seeds(int c, buf_t *out)
{
    int n_motors, n_z0;
    int n_values, k, count = 0;
    buf_t *s;

    fz_config_sizes(c, &n_motors, &n_z0);
    n_values = 3 + n_motors; /* exactly what FZ_OP_MEAS reads: a byte more would be an operation */
    s = &out[count++];
    s->n = 0;
    put(s, (uint8_t)c);
    for (k = 0; k < 12; ++k) {
        put(s, FZ_OP_SAMPLE);
        put(s, (uint8_t)(0x77 + (k * 37) % 32));
    }

    s = &out[count++];
    s->n = 0;
    put(s, (uint8_t)c);
    put(s, FZ_OP_CONFIG);
    for (k = 0; k < 12; ++k) {
        put(s, k == 0 ? (uint8_t)(FZ_OP_SYNC | 0x20u) : (uint8_t)FZ_OP_SYNC);
        put(s, FZ_OP_MEAS);
        put_meas_values(s, n_values, k);
        put(s, FZ_OP_PUMP);
        put(s, FZ_OP_PUMP);
        put(s, FZ_OP_TIME | 0x10u);
        put16(s, 25u);
        put(s, FZ_OP_PUMP);
    }

    s = &out[count++];
    s->n = 0;
    put(s, (uint8_t)c);
    for (k = 0; k < 4; ++k) {
        put(s, FZ_OP_SAMPLE);
        put(s, 0x77);
    }
    put(s, FZ_OP_SAMPLE | 0x20u); /* a node's frames lost for a sample */
    put(s, 0x01);
    put(s, FZ_OP_SYNC);
    put(s, FZ_OP_MEAS | 0x20u); /* one MEAS chunk missing, then the timeout */
    put_meas_values(s, n_values, 0);
    put(s, 1);
    put(s, FZ_OP_TIME | 0x10u);
    put16(s, 30u);
    put(s, FZ_OP_SAMPLE);
    put(s, 0x77);
    put(s, FZ_OP_SYNC);
    put(s, FZ_OP_MEAS);
    put_meas_values(s, n_values, 1);
    put(s, FZ_OP_FORGE); /* node 0 babbles a sequence of its own */
    put(s, 0);
    put(s, 1);
    put(s, 0x20);
    for (k = 0; k < n_z0; ++k) {
        put16(s, (unsigned)(k * 1601));
    }
    put(s, FZ_OP_PUMP | 0x20u);
    put(s, 0x13);
    put(s, FZ_OP_TIME | 0x10u);
    put16(s, 30u);
    put(s, FZ_OP_PUMP);
    put(s, FZ_OP_CONFIG | 0x10u); /* another configuration: every node off */
    put16(s, 0x1234u);
    put16(s, 0u);
    put(s, FZ_OP_SAMPLE);
    put(s, 0x77);
    put(s, FZ_OP_CONFIG); /* back on */
    put(s, FZ_OP_SAMPLE | 0x10u);
    put(s, 0x70);
    put(s, FZ_OP_REPLAY);
    put(s, 3);
    put(s, 0xFF);
    put(s, FZ_OP_MUTATE | 0x40u);
    put(s, 5);
    put(s, 0x2A);
    put(s, 0xFF);
    put(s, FZ_OP_TRIP | 0x10u);
    put(s, 2);
    put16(s, 7u);
    put(s, 1);
    put(s, FZ_OP_TRIP);
    put(s, 7);
    put16(s, 0u);
    for (k = 0; k < 3; ++k) {
        put(s, FZ_OP_SAMPLE);
        put(s, 0x78);
    }

    /* the real frames of a clean run, recorded as raw frames */
    {
        buf_t src;
        src.n = 0;
        put(&src, (uint8_t)c);
        for (k = 0; k < 4; ++k) { /* 4 samples: p_max 6 in FD fills most of MAX_INPUT */
            put(&src, FZ_OP_SAMPLE);
            put(&src, 0x77);
        }
        s = &out[count++];
        fz_record_start(s->b, MAX_INPUT);
        (void)LLVMFuzzerTestOneInput(src.b, src.n);
        s->n = fz_record_stop();
    }
    return count;
}

static int write_seeds(const char *dir)
{
    static buf_t seeds[8];
    int c, k, count = 0;
    char path[4096];
    for (c = 0; c < fz_config_count(); ++c) {
        count = make_seeds(c, seeds);
        for (k = 0; k < count; ++k) {
            FILE *f;
            (void)snprintf(path, sizeof(path), "%s/seed-c%d-%d", dir, c, k);
            f = fopen(path, "wb");
            if (f == NULL || fwrite(seeds[k].b, 1, seeds[k].n, f) != seeds[k].n || fclose(f) != 0) {
                fprintf(stderr, "driver: cannot write %s\n", path);
                return 1;
            }
        }
    }
    printf("driver: wrote %d seeds per configuration (%d configurations) to %s\n", count, fz_config_count(), dir);
    return 0;
}

static int run_file(const char *path)
{
    static uint8_t data[1 << 20];
    size_t n;
    FILE *f = fopen(path, "rb");
    if (f == NULL) {
        fprintf(stderr, "driver: cannot read %s\n", path);
        return 1;
    }
    n = fread(data, 1, sizeof(data), f);
    (void)fclose(f);
    (void)LLVMFuzzerTestOneInput(data, n);
    return 0;
}

static int run_path(const char *path)
{
    DIR *d = opendir(path);
    struct dirent *e;
    char sub[4096];
    int rc = 0, n = 0;
    if (d == NULL) {
        return run_file(path);
    }
    while ((e = readdir(d)) != NULL) {
        if (e->d_name[0] == '.') {
            continue;
        }
        (void)snprintf(sub, sizeof(sub), "%s/%s", path, e->d_name);
        rc |= run_file(sub);
        ++n;
    }
    (void)closedir(d);
    printf("driver: ran %d inputs from %s\n", n, path);
    return rc;
}

/* A random input: a seed with a few mutations (bytes replaced, inserted, dropped, or an operation
 * appended), or plain random bytes. */
static void random_input(const buf_t *seeds, int n_seeds, buf_t *in)
{
    const uint64_t kind = rng() % 4u;
    int k, muts;
    if (kind == 0u) {
        in->n = 1u + (size_t)(rng() % 1024u);
        for (k = 0; k < (int)in->n; ++k) {
            in->b[k] = (uint8_t)rng();
        }
        return;
    }
    *in = seeds[rng() % (uint64_t)n_seeds];
    muts = 1 + (int)(rng() % 8u);
    for (k = 0; k < muts && in->n > 1u; ++k) {
        const size_t pos = 1u + (size_t)(rng() % (in->n - 1u));
        switch (rng() % 4u) {
        case 0:
            in->b[pos] = (uint8_t)rng();
            break;
        case 1:
            in->b[pos] ^= (uint8_t)(1u << (rng() % 8u));
            break;
        case 2:
            if (in->n < MAX_INPUT) {
                memmove(&in->b[pos + 1], &in->b[pos], in->n - pos);
                in->b[pos] = (uint8_t)rng();
                in->n++;
            }
            break;
        default:
            memmove(&in->b[pos], &in->b[pos + 1], in->n - pos - 1u);
            in->n--;
            break;
        }
    }
}

static int run_random(unsigned long long count, unsigned long long seed)
{
    static buf_t seeds[MAX_SEEDS];
    static buf_t in;
    unsigned long long i;
    int c, n_seeds = 0;
    for (c = 0; c < fz_config_count() && n_seeds + 8 <= MAX_SEEDS; ++c) {
        n_seeds += make_seeds(c, &seeds[n_seeds]);
    }
    rng_state = seed * 0x9E3779B97F4A7C15ull + 1u;
    for (i = 0; i < count; ++i) {
        random_input(seeds, n_seeds, &in);
        if (getenv("FUZZ_TRACE") != NULL) {
            fprintf(stderr, "driver: input %llu of seed %llu (%zu bytes)\n", i, seed, in.n);
        }
        (void)LLVMFuzzerTestOneInput(in.b, in.n);
    }
    printf("driver: %llu random inputs (seed %llu) ran\n", count, seed);
    return 0;
}

int main(int argc, char **argv)
{
    int i, rc = 0;
    unsigned long long seed = 1u;
    (void)LLVMFuzzerInitialize(&argc, &argv);
    for (i = 1; i < argc; ++i) {
        if (strcmp(argv[i], "--seed") == 0 && i + 1 < argc) {
            seed = strtoull(argv[++i], NULL, 10);
        }
    }
    for (i = 1; i < argc; ++i) {
        if (strcmp(argv[i], "--seed") == 0) {
            ++i;
        } else if (strcmp(argv[i], "--write-seeds") == 0 && i + 1 < argc) {
            rc |= write_seeds(argv[++i]);
        } else if (strcmp(argv[i], "--random") == 0 && i + 1 < argc) {
            rc |= run_random(strtoull(argv[++i], NULL, 10), seed);
        } else if (argv[i][0] == '-') {
            fprintf(stderr, "usage: %s [--write-seeds DIR] [--seed S] [--random N] [FILE|DIR...]\n", argv[0]);
            return 2;
        } else {
            rc |= run_path(argv[i]);
        }
    }
    return rc;
}
