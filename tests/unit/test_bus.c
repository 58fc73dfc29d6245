/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Unit tests of tbm_bus.h: Algorithm 1 over a scripted CAN bus, no kernel.
 *
 * A supervisor (this test) sends SYNC and MEAS with tbm_proto, M agent nodes exchange frames
 * through an in-memory broadcast bus with a simulated clock (1 us per frame), and the setpoints
 * are collected from the SETPOINT frames. The plant is the library's discrete linear model in
 * double. The in-process coordinator (tbm_coord) runs the same nodes on its own loopback bus,
 * which delivers the frames in another order: fed the same measurements, both must give the same
 * setpoints bit for bit (the nodes' results depend on the frames' contents, not their order).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "unity.h"
#include "tbm_test_bus.h"
#include "linear_plant.h"
#include "tbm/tbm.h"

#define N_MOT 4
#define MAX_NODES 4
#define W0 4.0    /* rad/s */
#define LOAD 90e3 /* N m */

static tbm_params_t params;
static tbm_agent_build_t build;
static tbm_agent_t bus_agents[MAX_NODES];
static tbm_agent_t ref_agents[MAX_NODES];
static tbm_agent_cache_mem_t bus_caches[MAX_NODES];
static tbm_agent_cache_mem_t ref_caches[MAX_NODES];
static uint32_t bus_hash; /* the configuration hash the supervisor announces in CONFIG */
static tbm_bus_node_t nodes[MAX_NODES];
static tbm_coord_t coord;
static tbm_model_t plant;
static tbm_model_work_t plant_work;
static tbm_proto_tx_t sup_tx;
static tbm_proto_rx_t sup_rx;
static tbm_proto_rx_t meas_rx;

/* What the supervisor saw in one sample. */
typedef struct {
    tbm_real_t torque[N_MOT];
    int have[N_MOT];
    int frames;         /* frames on the bus, all senders */
    int seq_bytes;      /* payload bytes of the SEQ frames */
    int faults[TBM_FAULT_CODE_COUNT_];
    int status_frames;
    tbm_status_t status[MAX_NODES];
} sample_out_t;

/* Bus faults to inject in one sample. */
typedef struct {
    int drop_seq_of;       /* agent whose SEQ frames are lost (-1: none) */
    int meas_chunks;       /* MEAS frames sent (-1: all) */
    int corrupt_first_to;  /* node that receives the first SEQ frame with a flipped bit (-1: none) */
    int meas_late_to;      /* node that gets its MEAS frames only after the others have sent SEQ (-1: none) */
} faults_t;

static const faults_t NO_FAULTS = {-1, -1, -1, -1};

static int M;
static uint32_t now_us;
static int aggregate;                        /* seq_aggregate of the next make_controller */
static int status_every = 1;                 /* status_period of the next make_controller */
#define TRACE_SAMPLES 100
static tbm_real_t trace[TRACE_SAMPLES][N_MOT]; /* the setpoints of the last closed_loop */
static int trace_seq_bytes;                   /* its largest SEQ payload of one sample, bytes */

void setUp(void)
{
    aggregate = 0;
    status_every = 1;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_params_default(&params, N_MOT));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_model_build(&plant, &params, 0.01, &plant_work));
}
void tearDown(void) {}

static void make_controller(int n_agents, tbm_mode_t mode, tbm_bus_kind_t kind)
{
    tbm_agent_settings_t s;
    tbm_bus_settings_t bs;
    tbm_agent_t *ptrs[MAX_NODES];
    int i;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, N_MOT, n_agents, mode));
    s.seq_aggregate = aggregate;
    s.status_period = status_every;
    M = s.n_agents;
    tbm_bus_settings_default(&bs);
    bs.kind = kind;
    for (i = 0; i < M; ++i) {
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&bus_agents[i], &bus_caches[i], i, &params, &s, &build));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&ref_agents[i], &ref_caches[i], i, &params, &s, &build));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&nodes[i], &bus_agents[i], &bs));
        td_nmt_start(&nodes[i]);
        ptrs[i] = &ref_agents[i];
    }
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_init(&coord, ptrs, M, kind));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_config_hash(&params, &s, &bus_hash));
    bus_hash = tbm_proto_config_hash(bus_hash);
    tbm_proto_tx_init(&sup_tx);
    tbm_proto_rx_init(&sup_rx);
    tbm_proto_rx_init(&meas_rx);
    now_us = 1000u;
}

/* The supervisor's view of one frame on the bus. */
static void observe(const tbm_can_frame_t *f, uint16_t k, sample_out_t *out)
{
    tbm_msg_t msg;
    int i, per;
    out->frames++;
    if (tbm_proto_plan_find(&sup_tx.plan, f->id, f->fd, NULL, NULL) == TBM_MSG_SEQ) {
        out->seq_bytes += f->len;
    }
    if (tbm_proto_decode(&sup_rx, f, k, &msg) != TBM_RX_OK) {
        return;
    }
    if (msg.type == TBM_MSG_SETPOINT) {
        /* agent a's own motors in ascending order; contiguous default partition */
        const int own = N_MOT / M;
        per = msg.fd ? TBM_PROTO_VALUES_FD : TBM_PROTO_VALUES_CLASSIC;
        for (i = 0; i < per && (int)msg.chunk * per + i < own; ++i) {
            const int mot = msg.source * own + (int)msg.chunk * per + i;
            out->torque[mot] = msg.values[i];
            out->have[mot] = 1;
        }
    } else if (msg.type == TBM_MSG_FAULT && msg.code < TBM_FAULT_CODE_COUNT_) {
        out->faults[msg.code]++;
    } else if (msg.type == TBM_MSG_STATUS) {
        out->status_frames++;
    }
}

static int is_seq(uint32_t id)
{
    return tbm_proto_plan_find(&sup_tx.plan, id, 0, NULL, NULL) == TBM_MSG_SEQ;
}

/* Deliver f to every node but `from` (-1: the supervisor sent it). */
static void broadcast(const tbm_can_frame_t *f, int from, const faults_t *fl, int *corrupted)
{
    int i;
    for (i = 0; i < M; ++i) {
        tbm_can_frame_t g = *f;
        if (i == from || (from < 0 && fl->meas_late_to == i && f->id == tbm_proto_id(&sup_tx, TBM_MSG_MEAS, TBM_BUS_CLASSIC, 0))) {
            continue;
        }
        if (fl->corrupt_first_to == i && !*corrupted && is_seq(f->id)) {
            g.data[4] ^= 0x01u;
            *corrupted = 1;
        }
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[i], &g, now_us));
    }
    now_us += 1u;
}

/* One sample over the scripted bus; returns the decoded measurement the supervisor sent. */
static tbm_meas_t bus_sample(uint16_t k, const tbm_meas_t *m, const faults_t *fl, sample_out_t *out)
{
    tbm_can_frame_t frames[TBM_PROTO_MAX_FRAMES];
    tbm_can_frame_t f;
    tbm_meas_asm_t a;
    tbm_msg_t msg;
    int count, i, guard, busy, corrupted = 0;
    const tbm_bus_kind_t kind = nodes[0].set.kind;

    memset(out, 0, sizeof(*out));
    if (k % TBM_PROTO_CONFIG_PERIOD == 0u) {
        TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_config(&sup_tx, k, bus_hash, frames));
        observe(&frames[0], k, out);
        broadcast(&frames[0], -1, fl, &corrupted);
    }
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&sup_tx, k, k == 0 ? TBM_SYNC_FLAG_RESET : 0u, frames));
    observe(&frames[0], k, out);
    broadcast(&frames[0], -1, fl, &corrupted);
    count = tbm_proto_pack_meas(&sup_tx, kind, k, m, N_MOT, frames, TBM_PROTO_MAX_FRAMES);
    TEST_ASSERT_TRUE(count > 0);
    /* the measurement the agents will see (quantised), for the in-process reference */
    tbm_proto_meas_begin(&a, (uint8_t)(k & 0xFFu), N_MOT);
    for (i = 0; i < count; ++i) {
        TEST_ASSERT_EQUAL_INT(TBM_RX_OK, tbm_proto_decode(&meas_rx, &frames[i], k, &msg));
        (void)tbm_proto_meas_add(&a, &msg);
        if (fl->meas_chunks < 0 || i < fl->meas_chunks) {
            observe(&frames[i], k, out);
            broadcast(&frames[i], -1, fl, &corrupted);
        }
    }
    if (fl->meas_late_to >= 0) {
        /* the others solve and send first; the late node holds their SEQ before its MEAS */
        for (i = 0; i < M; ++i) {
            while (i != fl->meas_late_to && tbm_bus_pop(&nodes[i], &f)) {
                observe(&f, k, out);
                broadcast(&f, i, fl, &corrupted);
            }
        }
        for (i = 0; i < count; ++i) {
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[fl->meas_late_to], &frames[i], now_us));
        }
    }
    for (guard = 0; guard < 10000; ++guard) {
        busy = 0;
        for (i = 0; i < M; ++i) {
            while (tbm_bus_pop(&nodes[i], &f)) {
                busy = 1;
                observe(&f, k, out);
                if (fl->drop_seq_of == i && is_seq(f.id)) {
                    continue; /* lost on the way */
                }
                broadcast(&f, i, fl, &corrupted);
            }
        }
        if (busy) {
            continue;
        }
        for (i = 0; i < M; ++i) {
            if (nodes[i].state != TBM_BUS_IDLE) {
                busy = 1;
            }
        }
        if (!busy) {
            break;
        }
        /* everybody waits: let the clock run to the next deadline */
        now_us += 25000u;
        for (i = 0; i < M; ++i) {
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&nodes[i], now_us));
        }
    }
    TEST_ASSERT_TRUE(guard < 10000);
    for (i = 0; i < M; ++i) {
        out->status[i] = nodes[i].status;
        /* the controller's sequences and setpoints stay inside the frames' ranges */
        TEST_ASSERT_EQUAL_UINT32(0u, nodes[i].tx.saturated);
    }
    return a.meas;
}

/* Closed loop over the bus with a reference step; returns the largest |bus - engine| torque. */
static double closed_loop(int samples, double *max_frames)
{
    double x[TBM_MAX_NX];
    double worst = 0.0;
    sample_out_t out;
    tbm_meas_t m, q;
    tbm_real_t ref_torque[N_MOT];
    int k, i;
    (void)lp_equilibrium(&params, W0, LOAD, x);
    *max_frames = 0.0;
    trace_seq_bytes = 0;
    for (k = 0; k < samples; ++k) {
        lp_measure(N_MOT, x, LOAD, k < 20 ? W0 : W0 + 0.2, &m);
        q = bus_sample((uint16_t)k, &m, &NO_FAULTS, &out);
        (void)q;
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_step(&coord, &m, ref_torque, NULL));
        for (i = 0; i < N_MOT; ++i) {
            const double d = fabs((double)out.torque[i] - (double)ref_torque[i]);
            TEST_ASSERT_TRUE_MESSAGE(out.have[i], "a motor got no setpoint");
            TEST_ASSERT_TRUE(out.torque[i] >= 0.0f && out.torque[i] <= 1500.0f + 0.05f);
            if (d > worst) {
                worst = d;
            }
        }
        if ((double)out.frames > *max_frames) {
            *max_frames = (double)out.frames;
        }
        if (out.seq_bytes > trace_seq_bytes) {
            trace_seq_bytes = out.seq_bytes;
        }
        if (k < TRACE_SAMPLES) {
            memcpy(trace[k], out.torque, sizeof(trace[k]));
        }
        lp_step(&plant, x, out.torque, LOAD);
    }
    printf("closed loop over the bus (M = %d, %s): max |bus - engine| = %.4g N m, max %d frames/sample\n",
           M, nodes[0].set.kind == TBM_BUS_FD ? "FD" : "classic", worst, (int)*max_frames);
    return worst;
}

static void test_sequential_bus_equals_the_engine_exactly(void)
{
    double frames;
    double d;
    make_controller(2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    d = closed_loop(60, &frames);
    TEST_ASSERT_TRUE_MESSAGE(d == 0.0, "bus torques differ from the in-process engine");
    TEST_ASSERT_TRUE(frames > 10.0);
}

static void test_sequential_bus_fd_equals_the_engine_exactly(void)
{
    double frames_fd, frames_classic;
    make_controller(2, TBM_MODE_SEQUENTIAL, TBM_BUS_FD);
    TEST_ASSERT_TRUE(closed_loop(60, &frames_fd) == 0.0);
    make_controller(2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    (void)closed_loop(60, &frames_classic);
    TEST_ASSERT_TRUE(frames_fd < frames_classic); /* one FD frame carries a whole sequence */
}

/* seq_aggregate: the SEQ frames carry the first block per motor and the later blocks' means. The
 * bus still equals the engine bit for bit (same codec on both), and against full sequences the
 * setpoints move only by the quantisation: a block sum of agent j's 2 motors is off by at most
 * 2 x 1/2 LSB (LSB = T_max / 65535 = 0.0229 N m) in either encoding, so the two differ by at most
 * 2 x 0.0229 N m per block sum; through max ||H_ii^-1 Hc_ij||_inf = 1.008 (docs/protocol.md, section
 * 7) that is 0.046 N m per iteration, 0.14 N m over p_max = 3. The closed loop may carry it from
 * sample to sample through the commit and the warm start, so the bound checked is 0.2 N m. */
static void test_aggregated_sequences(void)
{
    static tbm_real_t full[TRACE_SAMPLES][N_MOT];
    double frames, worst = 0.0;
    int full_bytes, k, i;
    const tbm_bus_kind_t kinds[2] = {TBM_BUS_FD, TBM_BUS_CLASSIC};
    int kk;
    for (kk = 0; kk < 2; ++kk) {
        aggregate = 0;
        make_controller(2, TBM_MODE_SEQUENTIAL, kinds[kk]);
        TEST_ASSERT_TRUE(closed_loop(60, &frames) == 0.0);
        memcpy(full, trace, sizeof(full));
        full_bytes = trace_seq_bytes;
        aggregate = 1;
        make_controller(2, TBM_MODE_SEQUENTIAL, kinds[kk]);
        TEST_ASSERT_TRUE_MESSAGE(closed_loop(60, &frames) == 0.0, "aggregated: bus differs from the engine");
        for (k = 0; k < 60; ++k) {
            for (i = 0; i < N_MOT; ++i) {
                const double d = fabs((double)trace[k][i] - (double)full[k][i]);
                worst = d > worst ? d : worst;
            }
        }
        /* 2 motors, 10 blocks: 11 values instead of 20 (FD: 32 instead of 48 bytes per frame) */
        TEST_ASSERT_TRUE(trace_seq_bytes < full_bytes);
        printf("aggregated %s: SEQ bytes/sample %d (full %d), max |aggregated - full| = %.4g N m\n",
               kinds[kk] == TBM_BUS_FD ? "FD" : "classic", trace_seq_bytes, full_bytes, worst);
    }
    /* here an agent's two motors carry the same torques (equal motors, equal sharing), so the means
     * are the values and the runs agree exactly; the bound is what holds in general */
    TEST_ASSERT_TRUE(worst <= 0.2);
}

/* The aggregate pack and expand: first block as given, later blocks at their mean; refused at init
 * when the coupling is not block-structured (one motor of another size). */
static void test_aggregation_needs_equal_motors(void)
{
    tbm_agent_settings_t s;
    tbm_bus_settings_t bs;
    tbm_real_t z[6] = {0.1f, 0.3f, 0.5f, 0.7f, 0.2f, 0.2f}; /* 2 motors, 3 blocks, block-major */
    tbm_real_t v[4], back[6];
    TEST_ASSERT_EQUAL_INT(6, tbm_proto_seq_values(2, 3, 0));
    TEST_ASSERT_EQUAL_INT(4, tbm_proto_seq_values(2, 3, 1));
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_seq_values(0, 3, 1));
    TEST_ASSERT_EQUAL_INT(4, tbm_proto_seq_aggregate(z, 2, 3, v));
    TEST_ASSERT_EQUAL_FLOAT(0.1f, v[0]);
    TEST_ASSERT_EQUAL_FLOAT(0.3f, v[1]);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.6f, v[2]);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.2f, v[3]);
    TEST_ASSERT_EQUAL_INT(6, tbm_proto_seq_expand(v, 2, 3, back));
    TEST_ASSERT_EQUAL_FLOAT(0.1f, back[0]);
    TEST_ASSERT_EQUAL_FLOAT(0.3f, back[1]);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.6f, back[2]);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.6f, back[3]);
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_seq_aggregate(NULL, 2, 3, v));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, N_MOT, 2, TBM_MODE_SEQUENTIAL));
    s.seq_aggregate = 1;
    tbm_bus_settings_default(&bs);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&bus_agents[0], &bus_caches[0], 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(1, tbm_agent_coupling_by_blocks(&bus_agents[0]));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&nodes[0], &bus_agents[0], &bs));
    params.motor[3].J_d *= 1.5; /* motor 3 (agent 1) of another size: agent 0 sees it apart */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&bus_agents[0], &bus_caches[0], 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(0, tbm_agent_coupling_by_blocks(&bus_agents[0]));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_bus_init(&nodes[0], &bus_agents[0], &bs));
    s.seq_aggregate = 0;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&bus_agents[0], &bus_caches[0], 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&nodes[0], &bus_agents[0], &bs));
}

/* status_period = 5: agent a sends a STATUS page in the samples k with (k + a) mod 5 = 0, so two
 * agents send 4 pages in 10 samples, never both in one sample, and the setpoints are untouched. */
static void test_status_period_spreads_the_pages(void)
{
    double x[TBM_MAX_NX];
    sample_out_t out;
    tbm_meas_t m;
    int k, pages = 0, most = 0;
    status_every = 5;
    make_controller(2, TBM_MODE_SEQUENTIAL, TBM_BUS_FD);
    (void)lp_equilibrium(&params, W0, LOAD, x);
    for (k = 0; k < 10; ++k) {
        lp_measure(N_MOT, x, LOAD, W0, &m);
        (void)bus_sample((uint16_t)k, &m, &NO_FAULTS, &out);
        pages += out.status_frames;
        most = out.status_frames > most ? out.status_frames : most;
        TEST_ASSERT_TRUE(out.have[0] && out.have[N_MOT - 1]);
        lp_step(&plant, x, out.torque, LOAD);
    }
    TEST_ASSERT_EQUAL_INT(4, pages);
    TEST_ASSERT_EQUAL_INT(1, most);
}

static void test_parallel_over_the_bus(void)
{
    double frames;
    make_controller(2, TBM_MODE_PARALLEL, TBM_BUS_CLASSIC);
    TEST_ASSERT_TRUE(closed_loop(60, &frames) == 0.0);
}

static void test_decentralized_over_the_bus(void)
{
    double frames;
    make_controller(2, TBM_MODE_DECENTRALIZED, TBM_BUS_CLASSIC);
    TEST_ASSERT_TRUE(closed_loop(60, &frames) == 0.0);
    /* no sequences exchanged: CONFIG (sample 0), SYNC, MEAS (2 + 4 chunks), and per agent SETPOINT +
     * one STATUS page */
    TEST_ASSERT_TRUE(frames <= 1.0 + 1.0 + 6.0 + 2.0 * 2.0);
}

static void test_three_agents_sequential(void)
{
    tbm_agent_settings_t s;
    double frames;
    /* 4 motors over 3 agents is not a contiguous equal split; use 4 agents of one motor */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, N_MOT, 4, TBM_MODE_SEQUENTIAL));
    make_controller(4, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    TEST_ASSERT_TRUE(closed_loop(40, &frames) == 0.0);
}

static void test_upstream_timeout_substitutes_and_reports(void)
{
    double x[TBM_MAX_NX];
    sample_out_t out;
    tbm_meas_t m;
    faults_t fl = NO_FAULTS;
    int k;
    make_controller(2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    (void)lp_equilibrium(&params, W0, LOAD, x);
    for (k = 0; k < 5; ++k) {
        lp_measure(N_MOT, x, LOAD, W0, &m);
        (void)bus_sample((uint16_t)k, &m, &NO_FAULTS, &out);
        lp_step(&plant, x, out.torque, LOAD);
    }
    fl.drop_seq_of = 0; /* agent 1's sequences never reach agent 2 */
    lp_measure(N_MOT, x, LOAD, W0 + 0.2, &m);
    (void)bus_sample(5, &m, &fl, &out);
    TEST_ASSERT_TRUE(out.faults[TBM_FAULT_UPSTREAM_TIMEOUT] >= 1);
    TEST_ASSERT_TRUE(nodes[1].status.timeouts >= 1);
    TEST_ASSERT_TRUE(nodes[1].status.substituted >= 1);
    TEST_ASSERT_TRUE(out.have[0] && out.have[1] && out.have[2] && out.have[3]);
    /* Agent 1's alive counter ran on by the lost frames, so agent 2 rejects its next SEQ frame
     * as stale and resynchronises (tbm_proto.h, check 6): one more sample with a timeout, then
     * the bus is clean again. */
    lp_step(&plant, x, out.torque, LOAD);
    lp_measure(N_MOT, x, LOAD, W0 + 0.2, &m);
    (void)bus_sample(6, &m, &NO_FAULTS, &out);
    TEST_ASSERT_EQUAL_UINT32(1u, nodes[1].rx.rejects[TBM_RX_STALE_COUNTER]);
    TEST_ASSERT_TRUE(out.have[0] && out.have[3]);
    lp_step(&plant, x, out.torque, LOAD);
    (void)bus_sample(7, &m, &NO_FAULTS, &out);
    TEST_ASSERT_EQUAL_INT(0, out.faults[TBM_FAULT_UPSTREAM_TIMEOUT]);
    TEST_ASSERT_EQUAL_UINT32(1u, nodes[1].rx.rejects[TBM_RX_STALE_COUNTER]);
    TEST_ASSERT_TRUE(out.have[0] && out.have[3]);
}

static void test_measurement_timeout_drops_the_sample(void)
{
    double x[TBM_MAX_NX];
    sample_out_t out;
    tbm_meas_t m;
    faults_t fl = NO_FAULTS;
    make_controller(2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    (void)lp_equilibrium(&params, W0, LOAD, x);
    lp_measure(N_MOT, x, LOAD, W0, &m);
    (void)bus_sample(0, &m, &NO_FAULTS, &out);
    fl.meas_chunks = 1; /* only the first MEAS chunk arrives */
    (void)bus_sample(1, &m, &fl, &out);
    TEST_ASSERT_EQUAL_INT(2, out.faults[TBM_FAULT_MEAS_TIMEOUT]); /* one per agent */
    TEST_ASSERT_FALSE(out.have[0] || out.have[3]);
    /* the 3 lost MEAS frames advanced the counter by 4: sample 2's first MEAS frame is stale
     * (resynchronised), so sample 2 is lost too; sample 3 is complete */
    (void)bus_sample(2, &m, &NO_FAULTS, &out);
    TEST_ASSERT_EQUAL_UINT32(1u, nodes[0].rx.rejects[TBM_RX_STALE_COUNTER]);
    (void)bus_sample(3, &m, &NO_FAULTS, &out);
    TEST_ASSERT_TRUE(out.have[0] && out.have[3]);
    TEST_ASSERT_EQUAL_INT(0, out.faults[TBM_FAULT_MEAS_TIMEOUT]);
}

static void test_rejected_frame_is_counted_and_recovered(void)
{
    double x[TBM_MAX_NX];
    sample_out_t out;
    tbm_meas_t m;
    faults_t fl = NO_FAULTS;
    make_controller(2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    (void)lp_equilibrium(&params, W0, LOAD, x);
    lp_measure(N_MOT, x, LOAD, W0, &m);
    (void)bus_sample(0, &m, &NO_FAULTS, &out);
    fl.corrupt_first_to = 1;
    (void)bus_sample(1, &m, &fl, &out);
    TEST_ASSERT_EQUAL_UINT32(1u, nodes[1].rx.rejects[TBM_RX_BAD_CRC]);
    TEST_ASSERT_TRUE(out.have[0] && out.have[3]); /* the sample still ends (timeout, substitution) */
}

static void test_frames_from_a_past_sample_are_ignored(void)
{
    tbm_can_frame_t old[TBM_PROTO_MAX_FRAMES];
    double x[TBM_MAX_NX];
    sample_out_t out;
    tbm_meas_t m;
    tbm_proto_tx_t other;
    int count;
    make_controller(2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    (void)lp_equilibrium(&params, W0, LOAD, x);
    lp_measure(N_MOT, x, LOAD, W0, &m);
    (void)bus_sample(0, &m, &NO_FAULTS, &out);
    (void)bus_sample(1, &m, &NO_FAULTS, &out);
    (void)bus_sample(2, &m, &NO_FAULTS, &out);
    /* a SEQ of sample 1 replayed by a third party with its own counters */
    tbm_proto_tx_init(&other);
    {
        const uint32_t id0 = tbm_proto_id(&other, TBM_MSG_SEQ, TBM_BUS_CLASSIC, 0);
        other.counter[id0] = nodes[0].tx.counter[id0]; /* the counter node 0 would send next */
    }
    count = tbm_proto_pack_seq(&other, TBM_BUS_CLASSIC, 0, 1, 1, 0u, bus_agents[0].sol.z, nodes[0].info.n_z,
                               old, TBM_PROTO_MAX_FRAMES);
    TEST_ASSERT_TRUE(count > 0);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[1], &old[0], now_us));
    TEST_ASSERT_EQUAL_UINT32(1u, nodes[1].rx.rejects[TBM_RX_PAST_SAMPLE]);
}

static void test_sequences_before_measurements_are_kept(void)
{
    /* On a real bus a node may receive an upstream SEQ before its own last MEAS chunk (another
     * node finished collecting first): the sequence must be kept, not dropped. */
    double x[TBM_MAX_NX];
    sample_out_t out;
    tbm_meas_t m, q;
    tbm_real_t ref_torque[N_MOT];
    faults_t fl = NO_FAULTS;
    int k, i;
    make_controller(2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    (void)lp_equilibrium(&params, W0, LOAD, x);
    fl.meas_late_to = 1;
    for (k = 0; k < 30; ++k) {
        lp_measure(N_MOT, x, LOAD, k < 5 ? W0 : W0 + 0.2, &m);
        q = bus_sample((uint16_t)k, &m, &fl, &out);
        (void)q;
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_coord_step(&coord, &m, ref_torque, NULL));
        TEST_ASSERT_EQUAL_INT(0, out.faults[TBM_FAULT_UPSTREAM_TIMEOUT]);
        for (i = 0; i < N_MOT; ++i) {
            TEST_ASSERT_TRUE(out.have[i]);
            TEST_ASSERT_TRUE(out.torque[i] == ref_torque[i]);
        }
        lp_step(&plant, x, out.torque, LOAD);
    }
}

static void test_sequence_too_long_for_classic_is_rejected_at_init(void)
{
    /* 16 motors over 2 agents: 8 motors x 10 blocks = 80 values = 40 classic SEQ chunks > 32 */
    tbm_params_t p16;
    tbm_agent_settings_t s;
    tbm_bus_settings_t bs;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_params_default(&p16, 16));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, 16, 2, TBM_MODE_SEQUENTIAL));
    if (8 * s.n_blocks > TBM_MAX_NZ) {
        TEST_IGNORE_MESSAGE("this build's TBM_MAX_NZ cannot hold 80 decision variables");
    }
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&bus_agents[0], &bus_caches[0], 0, &p16, &s, &build));
    tbm_bus_settings_default(&bs);
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_bus_init(&nodes[0], &bus_agents[0], &bs));
    bs.kind = TBM_BUS_FD; /* 80 values = 3 FD chunks */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&nodes[0], &bus_agents[0], &bs));
}

static void test_torque_limits_beyond_the_setpoint_frame_are_rejected_at_init(void)
{
    /* T_N = 1875 N m of Remark 1 does not fit the SETPOINT frame (+-1638 N m): the drives would get
     * clamped setpoints, so the node refuses to start; an agent's other motors count as well
     * (their applied torques come from the sequences) */
    tbm_params_t p;
    tbm_agent_settings_t s;
    tbm_bus_settings_t bs;
    tbm_real_t lo, hi;
    tbm_proto_setpoint_range(&lo, &hi);
    tbm_bus_settings_default(&bs);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, N_MOT, 2, TBM_MODE_SEQUENTIAL));
    p = params;
    p.motor[N_MOT - 1].T_max_Nm = 1875.0;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&bus_agents[0], &bus_caches[0], 0, &p, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_LIMITS, tbm_bus_init(&nodes[0], &bus_agents[0], &bs));
    p.motor[N_MOT - 1].T_max_Nm = (double)hi;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&bus_agents[0], &bus_caches[0], 0, &p, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&nodes[0], &bus_agents[0], &bs));
}

static void test_node_settings_and_ids(void)
{
    tbm_bus_settings_t bs;
    uint32_t ids[32];
    int n, i, have_seq = 0;
    make_controller(2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    tbm_bus_settings_default(&bs);
    bs.step_timeout_us = TBM_BUS_TIMEOUT_MAX_US + 1u;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_bus_init(&nodes[0], &bus_agents[0], &bs));
    tbm_bus_settings_default(&bs);
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_bus_init(NULL, &bus_agents[0], &bs));
    n = tbm_bus_rx_ids(&nodes[1], ids, 32);
    TEST_ASSERT_TRUE(n >= 4);
    for (i = 0; i < n; ++i) {
        TEST_ASSERT_TRUE(ids[i] != tbm_proto_id(&nodes[1].tx, TBM_MSG_SEQ, TBM_BUS_CLASSIC, 1)); /* not its own */
        if (ids[i] == tbm_proto_id(&nodes[1].tx, TBM_MSG_SEQ, TBM_BUS_CLASSIC, 0)) {
            have_seq = 1;
        }
    }
    TEST_ASSERT_TRUE(have_seq);
    /* nothing to wait for but the next heartbeat (the node was started at 0 us) */
    TEST_ASSERT_EQUAL_UINT32((uint32_t)nodes[1].tx.plan.heartbeat_ms * 1000u, tbm_bus_next_deadline(&nodes[1], 0u));
}

/* One SYNC + MEAS of sample k straight to node 0 (no CONFIG); the frames it queued are counted. */
static int sync_and_meas_to_node0(uint16_t k, const tbm_meas_t *m, int *fault_code, int *fault_detail)
{
    tbm_can_frame_t frames[TBM_PROTO_MAX_FRAMES];
    tbm_can_frame_t f;
    tbm_msg_t msg;
    int count, i, sent = 0;
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&sup_tx, k, k == 0 ? TBM_SYNC_FLAG_RESET : 0u, frames));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[0], &frames[0], now_us));
    count = tbm_proto_pack_meas(&sup_tx, nodes[0].set.kind, k, m, N_MOT, frames, TBM_PROTO_MAX_FRAMES);
    for (i = 0; i < count; ++i) {
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[0], &frames[i], now_us));
    }
    while (tbm_bus_pop(&nodes[0], &f)) {
        ++sent;
        if (tbm_proto_decode(&sup_rx, &f, k, &msg) == TBM_RX_OK && msg.type == TBM_MSG_FAULT) {
            *fault_code = msg.code;
            *fault_detail = msg.detail;
        }
    }
    return sent;
}

static void config_to_node0(uint16_t k, uint32_t hash, int version)
{
    tbm_can_frame_t f;
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_config(&sup_tx, k, hash, &f));
    f.data[3] = (uint8_t)version; /* the Version signal (byte 3), then the CRC again */
    f.data[0] = tbm_proto_crc8(f.id, f.data, f.len);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[0], &f, now_us));
}

static void test_node_stays_off_until_the_configuration_is_confirmed(void)
{
    double x[TBM_MAX_NX];
    tbm_meas_t m;
    tbm_can_frame_t f;
    int code = -1, detail = -1;
    make_controller(2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    (void)lp_equilibrium(&params, W0, LOAD, x);
    lp_measure(N_MOT, x, LOAD, W0, &m);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_CONFIG_UNKNOWN, tbm_bus_config_state(&nodes[0]));
    /* no CONFIG yet: the SYNC is ignored and nothing is sent */
    TEST_ASSERT_EQUAL_INT(0, sync_and_meas_to_node0(0, &m, &code, &detail));
    TEST_ASSERT_EQUAL_INT(TBM_BUS_IDLE, nodes[0].state);
    /* another configuration: FAULT CONFIG with the node's own hash, still off */
    config_to_node0(1, bus_hash ^ 1u, TBM_PROTO_VERSION);
    TEST_ASSERT_EQUAL_INT(1, tbm_bus_events(&nodes[0])->config_fault);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_CONFIG_MISMATCH, tbm_bus_config_state(&nodes[0]));
    TEST_ASSERT_EQUAL_INT(1, tbm_bus_pop(&nodes[0], &f));
    {
        tbm_msg_t msg;
        TEST_ASSERT_EQUAL_INT(TBM_RX_OK, tbm_proto_decode(&sup_rx, &f, 1, &msg));
        TEST_ASSERT_EQUAL_INT(TBM_MSG_FAULT, msg.type);
        TEST_ASSERT_EQUAL_INT(TBM_FAULT_CONFIG, msg.code);
        TEST_ASSERT_EQUAL_INT((int)(bus_hash & 0xFFFFu), msg.detail);
    }
    /* and its EMCY (CANopen node 2): CiA 301 code of CONFIG, the project's code in byte 3 */
    TEST_ASSERT_EQUAL_INT(1, tbm_bus_pop(&nodes[0], &f));
    TEST_ASSERT_EQUAL_UINT32(TBM_CO_EMCY_BASE + 2u, f.id);
    TEST_ASSERT_EQUAL_UINT8(TBM_FAULT_CONFIG, f.data[3]);
    TEST_ASSERT_EQUAL_INT(0, sync_and_meas_to_node0(1, &m, &code, &detail));
    /* the right hash from a supervisor of another protocol version does not match either */
    config_to_node0(2, bus_hash, TBM_PROTO_VERSION + 1);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_CONFIG_MISMATCH, tbm_bus_config_state(&nodes[0]));
    TEST_ASSERT_EQUAL_INT(1, tbm_bus_pop(&nodes[0], &f));   /* FAULT */
    TEST_ASSERT_EQUAL_INT(1, tbm_bus_pop(&nodes[0], &f));   /* EMCY */
    TEST_ASSERT_EQUAL_INT(0, sync_and_meas_to_node0(2, &m, &code, &detail));
    /* the node's own configuration: it runs. Its first SYNC has no Reset (a running controller):
     * it joins (holds its drives' torques and says so), then solves at once at the next SYNC */
    config_to_node0(3, bus_hash, TBM_PROTO_VERSION);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_CONFIG_OK, tbm_bus_config_state(&nodes[0]));
    TEST_ASSERT_TRUE(sync_and_meas_to_node0(3, &m, &code, &detail) > 0);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_IDLE, nodes[0].state);
    TEST_ASSERT_TRUE(sync_and_meas_to_node0(4, &m, &code, &detail) > 0);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_WAIT_ROUND, nodes[0].state);
}

static void test_engine_refuses_agents_of_different_configurations(void)
{
    tbm_agent_settings_t s;
    tbm_agent_t *ptrs[2];
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, N_MOT, 2, TBM_MODE_SEQUENTIAL));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&ref_agents[0], &ref_caches[0], 0, &params, &s, &build));
    s.r_du *= 2.0;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&ref_agents[1], &ref_caches[1], 1, &params, &s, &build));
    ptrs[0] = &ref_agents[0];
    ptrs[1] = &ref_agents[1];
    TEST_ASSERT_EQUAL_INT(TBM_ERR_CONFIG, tbm_coord_init(&coord, ptrs, 2, TBM_BUS_CLASSIC));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_sequential_bus_equals_the_engine_exactly);
    RUN_TEST(test_sequential_bus_fd_equals_the_engine_exactly);
    RUN_TEST(test_aggregated_sequences);
    RUN_TEST(test_aggregation_needs_equal_motors);
    RUN_TEST(test_status_period_spreads_the_pages);
    RUN_TEST(test_parallel_over_the_bus);
    RUN_TEST(test_decentralized_over_the_bus);
    RUN_TEST(test_three_agents_sequential);
    RUN_TEST(test_upstream_timeout_substitutes_and_reports);
    RUN_TEST(test_measurement_timeout_drops_the_sample);
    RUN_TEST(test_rejected_frame_is_counted_and_recovered);
    RUN_TEST(test_frames_from_a_past_sample_are_ignored);
    RUN_TEST(test_sequences_before_measurements_are_kept);
    RUN_TEST(test_sequence_too_long_for_classic_is_rejected_at_init);
    RUN_TEST(test_torque_limits_beyond_the_setpoint_frame_are_rejected_at_init);
    RUN_TEST(test_node_settings_and_ids);
    RUN_TEST(test_node_stays_off_until_the_configuration_is_confirmed);
    RUN_TEST(test_engine_refuses_agents_of_different_configurations);
    return UNITY_END();
}
