/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Unit tests of a bus node (tbm_bus.h) under faults, one node at a time: the timeouts at their
 * deadlines, substitution and how it is reported, a dropped sample, TRIP and a CONFIG mismatch in
 * the middle of a sample, and sequences a node must ignore (its own identifier, another sample,
 * an older iteration, chunks of two iterations, chunk padding beyond the sender's slice).
 *
 * The test is the supervisor and the other agents: it sends CONFIG, SYNC and MEAS, and forges the
 * other agents' SEQ frames with valid E2E protection. Written for the mutants of
 * tools/mutants.toml that survived test_bus.c, whose closed loops over a scripted bus see only
 * the nodes' outputs, where a fault handled late or a frame accepted wrongly often cancels out.
 */
#include <math.h>
#include <string.h>

#include "unity.h"
#include "tbm_test_bus.h"
#include "linear_plant.h"
#include "tbm/tbm.h"

#define N_MOT 4
#define MAX_NODES 4

static tbm_params_t params;
static tbm_agent_build_t build;
static tbm_agent_t agents[MAX_NODES];
static tbm_agent_cache_mem_t caches[MAX_NODES];
static tbm_bus_node_t nodes[MAX_NODES];
static tbm_agent_settings_t settings;
static tbm_bus_settings_t bus_settings;
static uint32_t hash;
static int M;
static tbm_proto_tx_t sup_tx;                /* the supervisor */
static tbm_proto_tx_t forge_tx[MAX_NODES];   /* the other agents, as this test plays them */
static tbm_proto_rx_t obs_rx[MAX_NODES];     /* what each node sends, as a receiver sees it */
static tbm_meas_t meas;

/* What a node sent since the last collect(). */
typedef struct {
    int frames, setpoints, seqs, faults;
    int fault_code[8], fault_detail[8];
    int seq_iteration, seq_flags;
    int service;   /* CANopen service frames (EMCY, heartbeat) */
} sent_t;

void setUp(void)
{
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_params_default(&params, N_MOT));
}
void tearDown(void) {}

static void make_nodes(int n_agents, tbm_mode_t mode, tbm_bus_kind_t kind)
{
    double x[TBM_MAX_NX];
    int i;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&settings, N_MOT, n_agents, mode));
    settings.conv_tol_Nm = 0.0; /* every sample runs p_max iterations: the node stays in the sample */
    M = settings.n_agents;
    tbm_bus_settings_default(&bus_settings);
    bus_settings.kind = kind;
    for (i = 0; i < M; ++i) {
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agents[i], &caches[i], i, &params, &settings, &build));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&nodes[i], &agents[i], &bus_settings));
        td_nmt_start(&nodes[i]);
        tbm_proto_tx_init(&forge_tx[i]);
        tbm_proto_rx_init(&obs_rx[i]);
    }
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_config_hash(&params, &settings, &hash));
    hash = tbm_proto_config_hash(hash);
    tbm_proto_tx_init(&sup_tx);
    (void)lp_equilibrium(&params, 4.0, 90e3, x);
    lp_measure(N_MOT, x, 90e3, 4.2, &meas); /* a reference step: the agents have work to do */
}

static void to_node(int i, const tbm_can_frame_t *f, uint32_t now)
{
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[i], f, now));
}

static void config_node(int i, uint32_t h)
{
    tbm_can_frame_t f;
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_config(&sup_tx, 0, h, &f));
    to_node(i, &f, 0u);
}

static void sync_node(int i, uint16_t k, uint32_t now)
{
    tbm_can_frame_t f;
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&sup_tx, k, k == 0u ? TBM_SYNC_FLAG_RESET : 0u, &f));
    to_node(i, &f, now);
}

/* The first `chunks` MEAS frames of sample k (-1: all). */
static void meas_node(int i, uint16_t k, int chunks, uint32_t now)
{
    tbm_can_frame_t f[TBM_PROTO_MAX_FRAMES];
    const int count = tbm_proto_pack_meas(&sup_tx, bus_settings.kind, k, &meas, N_MOT, f, TBM_PROTO_MAX_FRAMES);
    int c;
    TEST_ASSERT_TRUE(count > 0);
    for (c = 0; c < count && (chunks < 0 || c < chunks); ++c) {
        to_node(i, &f[c], now);
    }
}

static sent_t collect(int i)
{
    sent_t s;
    tbm_can_frame_t f;
    tbm_msg_t msg;
    memset(&s, 0, sizeof(s));
    while (tbm_bus_pop(&nodes[i], &f)) {
        if (tbm_canopen_classify(f.id, NULL) != TBM_CO_FRAME_NONE) {
            s.service++;   /* EMCY, heartbeat: CANopen's view, not the protocol's */
            continue;
        }
        s.frames++;
        TEST_ASSERT_EQUAL_INT(TBM_RX_OK, tbm_proto_decode(&obs_rx[i], &f, nodes[i].sample, &msg));
        if (msg.type == TBM_MSG_SETPOINT) {
            s.setpoints++;
        } else if (msg.type == TBM_MSG_SEQ) {
            s.seqs++;
            s.seq_iteration = msg.iteration;
            s.seq_flags = msg.flags;
        } else if (msg.type == TBM_MSG_FAULT && s.faults < 8) {
            s.fault_code[s.faults] = msg.code;
            s.fault_detail[s.faults] = msg.detail;
            s.faults++;
        }
    }
    return s;
}

/* Agent j's sequence of iteration `it` for sample k, every value v, packed with valid E2E. */
static int forge_seq(int j, uint16_t k, int it, double v, tbm_bus_kind_t kind, tbm_can_frame_t *f)
{
    tbm_agent_info_t info;
    tbm_real_t z[TBM_MAX_NZ];
    int r, count;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_info(&agents[j], &info));
    for (r = 0; r < info.n_z; ++r) {
        z[r] = (tbm_real_t)v;
    }
    count = tbm_proto_pack_seq(&forge_tx[j], kind, j, k, it, 0u, z, info.n_z, f, TBM_PROTO_MAX_FRAMES);
    TEST_ASSERT_TRUE(count > 0);
    return count;
}

/* Node i's copy of agent j's sequence is v everywhere (within the frame's quantisation). */
static int slice_is(int i, int j, double v)
{
    const int off = nodes[i].info.agent_offset[j];
    const int len = nodes[i].info.agent_offset[j + 1] - off;
    int r;
    for (r = 0; r < len; ++r) {
        if (fabs((double)nodes[i].U[off + r] - v) > 1e-4) {
            return 0;
        }
    }
    return 1;
}

/* ---- timeouts --------------------------------------------------------------------------------- */

/* Incomplete measurements end the sample exactly at the deadline tbm_bus_next_deadline announces. */
static void test_measurement_timeout_fires_at_its_deadline(void)
{
    const uint32_t t0 = 5000u;
    uint32_t d;
    sent_t s;
    make_nodes(2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    config_node(0, hash);
    sync_node(0, 0, t0);
    meas_node(0, 0, 1, t0);
    d = tbm_bus_next_deadline(&nodes[0], t0);
    TEST_ASSERT_EQUAL_UINT32(nodes[0].set.meas_timeout_us, d);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&nodes[0], t0 + d - 1u));
    TEST_ASSERT_EQUAL_INT(TBM_BUS_MEAS, nodes[0].state);
    TEST_ASSERT_EQUAL_INT(0, collect(0).frames);
    TEST_ASSERT_EQUAL_UINT32(1u, tbm_bus_next_deadline(&nodes[0], t0 + d - 1u));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&nodes[0], t0 + d));
    TEST_ASSERT_EQUAL_INT(TBM_BUS_IDLE, nodes[0].state);
    TEST_ASSERT_EQUAL_INT(1, tbm_bus_events(&nodes[0])->sample_dropped);
    s = collect(0);
    TEST_ASSERT_EQUAL_INT(1, s.faults);
    TEST_ASSERT_EQUAL_INT(TBM_FAULT_MEAS_TIMEOUT, s.fault_code[0]);
    TEST_ASSERT_EQUAL_INT(0, s.setpoints);
}

/* A sample dropped for missing measurements still moves the agent's model on by one sample, with
 * the torques the drives keep applying (tbm_agent_skip). */
static void test_dropped_sample_advances_the_model(void)
{
    tbm_agent_t ref;
    tbm_real_t x_node[TBM_MAX_NX], x_ref[TBM_MAX_NX], x_before[TBM_MAX_NX];
    sent_t s;
    int i, differs = 0;
    make_nodes(2, TBM_MODE_DECENTRALIZED, TBM_BUS_CLASSIC); /* a node finishes samples on its own */
    config_node(0, hash);
    sync_node(0, 0, 1000u);
    meas_node(0, 0, -1, 1000u);
    s = collect(0);
    TEST_ASSERT_EQUAL_INT(1, s.setpoints);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_IDLE, nodes[0].state);
    /* sample 1: only one MEAS chunk, then the deadline */
    ref = agents[0]; /* the agent as it is now (its cache is shared and read-only) */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_skip(&ref, nodes[0].applied_Nm));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_model_state(&agents[0], x_before));
    sync_node(0, 1, 2000u);
    meas_node(0, 1, 1, 2000u);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&nodes[0], 2000u + nodes[0].set.meas_timeout_us));
    TEST_ASSERT_EQUAL_INT(1, tbm_bus_events(&nodes[0])->sample_dropped);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_model_state(&agents[0], x_node));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_model_state(&ref, x_ref));
    for (i = 0; i < nodes[0].info.n_x; ++i) {
        TEST_ASSERT_TRUE(x_node[i] == x_ref[i]);
        differs |= x_node[i] != x_before[i];
    }
    TEST_ASSERT_TRUE(differs);
}

/* Agent 1 waits for agent 0's sequence: nothing happens before the step timeout; at it, the last
 * known sequence is substituted, the node reports it (FAULT UPSTREAM_TIMEOUT, detail agent 0) and
 * its own sequence says it was computed from a substitute. */
static void test_upstream_timeout_waits_then_substitutes_and_reports(void)
{
    const uint32_t t0 = 7000u;
    uint32_t d;
    sent_t s;
    make_nodes(2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    config_node(1, hash);
    sync_node(1, 0, t0);
    meas_node(1, 0, -1, t0);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_WAIT_UPSTREAM, nodes[1].state);
    TEST_ASSERT_EQUAL_INT(0, collect(1).frames);
    d = tbm_bus_next_deadline(&nodes[1], t0);
    TEST_ASSERT_EQUAL_UINT32(nodes[0].set.step_timeout_us, d);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&nodes[1], t0 + d - 1u));
    TEST_ASSERT_EQUAL_INT(TBM_BUS_WAIT_UPSTREAM, nodes[1].state);
    TEST_ASSERT_EQUAL_INT(0, collect(1).frames);
    TEST_ASSERT_EQUAL_UINT8(0u, nodes[1].status.substituted);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&nodes[1], t0 + d));
    s = collect(1);
    TEST_ASSERT_EQUAL_INT(1, s.faults);
    TEST_ASSERT_EQUAL_INT(TBM_FAULT_UPSTREAM_TIMEOUT, s.fault_code[0]);
    TEST_ASSERT_EQUAL_INT(0, s.fault_detail[0]);
    TEST_ASSERT_TRUE(s.seqs > 0);
    TEST_ASSERT_EQUAL_INT(1, s.seq_iteration);
    TEST_ASSERT_TRUE(((unsigned)s.seq_flags & TBM_SEQ_FLAG_SUBSTITUTED) != 0u);
    TEST_ASSERT_EQUAL_UINT8(1u, nodes[1].status.substituted);
    TEST_ASSERT_EQUAL_UINT8(1u, nodes[1].status.timeouts);
}

/* Agent 0 has sent its sequence and waits for agent 1's: at the step timeout the missing one is
 * substituted (FAULT, detail agent 1) and the next iteration starts. */
static void test_round_timeout_substitutes_the_missing_sequence(void)
{
    const uint32_t t0 = 9000u;
    sent_t s;
    make_nodes(2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    config_node(0, hash);
    sync_node(0, 0, t0);
    meas_node(0, 0, -1, t0);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_WAIT_ROUND, nodes[0].state);
    s = collect(0);
    TEST_ASSERT_EQUAL_INT(1, s.seq_iteration);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&nodes[0], t0 + nodes[0].set.step_timeout_us - 1u));
    TEST_ASSERT_EQUAL_INT(0, collect(0).frames);
    TEST_ASSERT_EQUAL_INT(1, nodes[0].p);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&nodes[0], t0 + nodes[0].set.step_timeout_us));
    s = collect(0);
    TEST_ASSERT_EQUAL_INT(1, s.faults);
    TEST_ASSERT_EQUAL_INT(TBM_FAULT_UPSTREAM_TIMEOUT, s.fault_code[0]);
    TEST_ASSERT_EQUAL_INT(1, s.fault_detail[0]);
    TEST_ASSERT_EQUAL_INT(2, nodes[0].p);
    TEST_ASSERT_EQUAL_INT(2, s.seq_iteration);
    TEST_ASSERT_TRUE(((unsigned)s.seq_flags & TBM_SEQ_FLAG_SUBSTITUTED) != 0u);
}

/* ---- stops in the middle of a sample ---------------------------------------------------------- */

/* Node 1 waits for agent 0's sequence; then a TRIP (or a CONFIG with another hash) arrives;
 * agent 0's sequence after it must not make the node solve or send a setpoint. */
static void stop_in_sample(int trip)
{
    tbm_can_frame_t f[TBM_PROTO_MAX_FRAMES];
    tbm_can_frame_t stop;
    int count, c;
    sent_t s;
    config_node(1, hash);
    sync_node(1, 0, 100u);
    meas_node(1, 0, -1, 100u);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_WAIT_UPSTREAM, nodes[1].state);
    /* packed now: the supervisor's alive counters run in the order it sends */
    if (trip) {
        TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_fault(&sup_tx, 0xFF, 0, 1, TBM_FAULT_SUPERVISOR, 0, &stop));
    } else {
        TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_config(&sup_tx, 0, hash ^ 0x100u, &stop));
    }
    to_node(1, &stop, 200u);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_IDLE, nodes[1].state);
    TEST_ASSERT_EQUAL_INT(1, tbm_bus_events(&nodes[1])->sample_dropped);
    (void)collect(1);
    count = forge_seq(0, 0, 1, 0.5, TBM_BUS_CLASSIC, f);
    for (c = 0; c < count; ++c) {
        to_node(1, &f[c], 300u);
    }
    s = collect(1);
    TEST_ASSERT_EQUAL_INT(0, s.seqs);
    TEST_ASSERT_EQUAL_INT(0, s.setpoints);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_IDLE, nodes[1].state);
}

static void test_trip_ends_the_sample(void)
{
    make_nodes(2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    stop_in_sample(1);
}

static void test_config_mismatch_ends_the_sample(void)
{
    make_nodes(2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    stop_in_sample(0);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_CONFIG_MISMATCH, tbm_bus_config_state(&nodes[1]));
}

/* ---- sequences a node must ignore ------------------------------------------------------------- */

/* Node 0 has solved iteration 1 and waits for agent 1; frames that must change nothing. */
static void expect_unchanged(const tbm_bus_node_t *before)
{
    TEST_ASSERT_EQUAL_INT(before->state, nodes[0].state);
    TEST_ASSERT_EQUAL_INT(before->p, nodes[0].p);
    TEST_ASSERT_EQUAL_MEMORY(before->seq_iter, nodes[0].seq_iter, sizeof(before->seq_iter));
    TEST_ASSERT_EQUAL_MEMORY(before->U, nodes[0].U, sizeof(before->U));
    TEST_ASSERT_EQUAL_INT(0, collect(0).frames);
}

static void start_node0_waiting_for_agent1(void)
{
    config_node(0, hash);
    sync_node(0, 0, 100u);
    meas_node(0, 0, -1, 100u);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_WAIT_ROUND, nodes[0].state);
    (void)collect(0);
}

static void test_own_identifier_and_other_sample_sequences_are_ignored(void)
{
    static tbm_bus_node_t before;
    tbm_can_frame_t f[TBM_PROTO_MAX_FRAMES];
    int count, c;
    make_nodes(2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    start_node0_waiting_for_agent1();
    before = nodes[0];
    /* a SEQ under node 0's own identifier (a second node configured as agent 0), iteration 2 */
    count = forge_seq(0, 0, 2, 0.9, TBM_BUS_CLASSIC, f);
    for (c = 0; c < count; ++c) {
        to_node(0, &f[c], 200u);
    }
    expect_unchanged(&before);
    /* agent 1's sequence, but of the next sample (passes the receiver: not in the past) */
    count = forge_seq(1, 1, 1, 0.9, TBM_BUS_CLASSIC, f);
    for (c = 0; c < count; ++c) {
        to_node(0, &f[c], 300u);
    }
    expect_unchanged(&before);
}

/* Once agent 1's iteration 1 is in, another iteration-1 sequence (late, or from a babbling node
 * with valid E2E) must not replace it. */
static void test_older_iteration_does_not_overwrite(void)
{
    tbm_can_frame_t f[TBM_PROTO_MAX_FRAMES];
    int count, c;
    make_nodes(2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    start_node0_waiting_for_agent1();
    count = forge_seq(1, 0, 1, 0.5, TBM_BUS_CLASSIC, f);
    for (c = 0; c < count; ++c) {
        to_node(0, &f[c], 200u);
    }
    TEST_ASSERT_EQUAL_INT(2, nodes[0].p); /* iteration 2 started (conv_tol 0: never converged) */
    TEST_ASSERT_TRUE(slice_is(0, 1, 0.5));
    (void)collect(0);
    count = forge_seq(1, 0, 1, 0.25, TBM_BUS_CLASSIC, f);
    for (c = 0; c < count; ++c) {
        to_node(0, &f[c], 300u);
    }
    TEST_ASSERT_TRUE(slice_is(0, 1, 0.5));
    TEST_ASSERT_EQUAL_INT(1, nodes[0].seq_iter[1]);
    TEST_ASSERT_EQUAL_INT(0, collect(0).frames);
}

/* Rewrite a frame's alive counter (low nibble of byte 1) and its CRC. */
static void renumber(tbm_can_frame_t *f, unsigned counter)
{
    f->data[1] = (uint8_t)((f->data[1] & 0xF0u) | (counter & 0x0Fu));
    f->data[0] = tbm_proto_crc8(f->id, f->data, f->len);
}

/* The first half of agent 1's iteration-1 chunks and the second half of its iteration-2 chunks
 * are not a sequence: iteration 2 starts the collection afresh. */
static void test_chunks_of_two_iterations_do_not_combine(void)
{
    static tbm_bus_node_t before;
    tbm_can_frame_t f1[TBM_PROTO_MAX_FRAMES], f2[TBM_PROTO_MAX_FRAMES];
    int count, c;
    unsigned counter = 0u;
    make_nodes(2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC);
    start_node0_waiting_for_agent1();
    before = nodes[0];
    count = forge_seq(1, 0, 1, 0.5, TBM_BUS_CLASSIC, f1);
    TEST_ASSERT_TRUE(count >= 4);
    (void)forge_seq(1, 0, 2, 0.25, TBM_BUS_CLASSIC, f2);
    for (c = 0; c < count; ++c) {
        tbm_can_frame_t *f = c < count / 2 ? &f1[c] : &f2[c];
        renumber(f, counter++); /* consecutive counters: every frame passes the receiver */
        to_node(0, f, 200u);
    }
    TEST_ASSERT_EQUAL_UINT32(0u, nodes[0].rx.rejects[TBM_RX_STALE_COUNTER] + nodes[0].rx.rejects[TBM_RX_BAD_CRC]);
    expect_unchanged(&before);
}

/* On FD a chunk has 30 slots; agent 0's 10 values leave 20 of padding, which must not land in the
 * next agents' slices. Node 3 still collects its measurements when agents 2 and 0 send (their
 * sequences are kept until its sample starts); agent 2's sequence must survive agent 0's frame.
 * The project's packer sends right-sized FD frames (no padding); agent 0's frame is sent here at
 * the DBC's full 64 bytes, zero slots after its values, as another packer may send it. */
static void test_chunk_padding_stays_in_the_senders_slice(void)
{
    tbm_can_frame_t f[TBM_PROTO_MAX_FRAMES];
    int count, c;
    make_nodes(4, TBM_MODE_SEQUENTIAL, TBM_BUS_FD);
    TEST_ASSERT_EQUAL_INT(10, nodes[3].info.agent_offset[1] - nodes[3].info.agent_offset[0]);
    config_node(3, hash);
    sync_node(3, 0, 100u);
    count = forge_seq(2, 0, 1, 0.75, TBM_BUS_FD, f);
    for (c = 0; c < count; ++c) {
        to_node(3, &f[c], 110u);
    }
    count = forge_seq(0, 0, 1, 0.5, TBM_BUS_FD, f);
    TEST_ASSERT_EQUAL_INT(1, count);
    TEST_ASSERT_TRUE(f[0].len < 64u);
    memset(&f[0].data[f[0].len], 0, 64u - (size_t)f[0].len);
    f[0].len = 64u;
    f[0].data[0] = tbm_proto_crc8(f[0].id, f[0].data, f[0].len);
    to_node(3, &f[0], 120u);
    meas_node(3, 0, -1, 130u);
    TEST_ASSERT_TRUE(slice_is(3, 0, 0.5));
    TEST_ASSERT_TRUE(slice_is(3, 2, 0.75));
}

/* ---- init ------------------------------------------------------------------------------------- */

static void test_init_refuses_more_iterations_than_a_frame_carries(void)
{
    tbm_agent_settings_t s;
    tbm_bus_settings_t bs;
    tbm_bus_settings_default(&bs);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, N_MOT, 2, TBM_MODE_SEQUENTIAL));
    s.max_iterations = TBM_PROTO_MAX_ITERATIONS + 1;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agents[0], &caches[0], 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_bus_init(&nodes[0], &agents[0], &bs));
    s.max_iterations = TBM_PROTO_MAX_ITERATIONS;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agents[0], &caches[0], 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&nodes[0], &agents[0], &bs));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_measurement_timeout_fires_at_its_deadline);
    RUN_TEST(test_dropped_sample_advances_the_model);
    RUN_TEST(test_upstream_timeout_waits_then_substitutes_and_reports);
    RUN_TEST(test_round_timeout_substitutes_the_missing_sequence);
    RUN_TEST(test_trip_ends_the_sample);
    RUN_TEST(test_config_mismatch_ends_the_sample);
    RUN_TEST(test_own_identifier_and_other_sample_sequences_are_ignored);
    RUN_TEST(test_older_iteration_does_not_overwrite);
    RUN_TEST(test_chunks_of_two_iterations_do_not_combine);
    RUN_TEST(test_chunk_padding_stays_in_the_senders_slice);
    RUN_TEST(test_init_refuses_more_iterations_than_a_frame_carries);
    return UNITY_END();
}
