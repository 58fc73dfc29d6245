/* SPDX-License-Identifier: Apache-2.0 */
/*
 * The fuzz harness of the node's receive path (tests/fuzz/fuzz_bus.c), as the two front ends see
 * it: libFuzzer (which calls LLVMFuzzerInitialize / LLVMFuzzerTestOneInput itself) and the random
 * driver (tests/fuzz/driver.c, which calls them from its own main and writes the seed corpus).
 */
#ifndef FUZZ_BUS_H
#define FUZZ_BUS_H

#include <stddef.h>
#include <stdint.h>

/* Operations of the input language (low nibble of an op byte; the high nibble modifies them).
 * docs/quality.md describes the encoding. */
enum {
    FZ_OP_RAW = 0,     /* any frame: id, len, fd, payload (optionally with a valid CRC/counter) */
    FZ_OP_TIME = 1,    /* the clock advances; every node is polled */
    FZ_OP_SYNC = 2,    /* the supervisor's SYNC */
    FZ_OP_MEAS = 3,    /* the supervisor's measurements, values chosen by the input */
    FZ_OP_CONFIG = 4,  /* the supervisor's CONFIG, right or wrong hash/version */
    FZ_OP_PUMP = 5,    /* the nodes' queued frames go round the bus, some lost or corrupted */
    FZ_OP_PUMP1 = 6,   /* one queued frame reaches only some nodes */
    FZ_OP_FORGE = 7,   /* a node babbles: a SEQ with input-chosen values and a valid E2E */
    FZ_OP_MEASRAW = 8, /* MEAS frames whose value bytes come from the input (valid E2E) */
    FZ_OP_TRIP = 9,    /* TRIP / FAULT from the supervisor or an agent */
    FZ_OP_MUTATE = 10, /* a frame seen before, bits flipped */
    FZ_OP_REPLAY = 11, /* a frame seen before, again */
    FZ_OP_SAMPLE = 12  /* 12..15: one whole sample as the supervisor runs it (deep states) */
};

/* Counters over all inputs run in this process (printed at exit). */
typedef struct {
    unsigned long long inputs;
    unsigned long long frames;        /* tbm_bus_on_frame calls */
    unsigned long long polls;         /* tbm_bus_poll calls */
    unsigned long long solves;        /* QP solves the nodes ran */
    unsigned long long samples_done;  /* samples that ended with setpoints */
    unsigned long long samples_dropped;
    unsigned long long setpoints;     /* SETPOINT values checked */
    unsigned long long faults;        /* FAULT frames the nodes sent */
    unsigned long long config_faults;
} fz_stats_t;

int LLVMFuzzerInitialize(int *argc, char ***argv);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* Number of node configurations the first input byte selects from, and their names. */
int fz_config_count(void);
const char *fz_config_name(int cfg);
/* Motors of configuration cfg and the decision variables of its agent 0 (what FZ_OP_MEAS and
 * FZ_OP_FORGE read per value). */
void fz_config_sizes(int cfg, int *n_motors, int *n_z0);

const fz_stats_t *fz_stats(void);
/* Print the counters and the rate since LLVMFuzzerInitialize to stderr. */
void fz_print_stats(void);

/* Recording: while on, every frame delivered to the nodes is appended to buf as an FZ_OP_RAW op
 * (broadcast), each clock advance as an FZ_OP_TIME op; returns the bytes written. Used to make
 * seeds of real frames. */
void fz_record_start(uint8_t *buf, size_t cap);
size_t fz_record_stop(void);

#endif /* FUZZ_BUS_H */
