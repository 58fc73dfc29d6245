/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Unit tests of tbm_node.h: the node loop that tbm-agent and the bare-metal image run, over a
 * fake port (this file implements tbm_port.h), no kernel.
 *
 * The fake port is an in-memory broadcast bus with the kernel's receive filters (a port receives
 * only the identifiers it opened with) and a simulated clock: every tbm_port_time_us() call
 * advances it by CLOCK_STEP_US, so the compute time a pass measures is deterministic, and a
 * receive that finds nothing advances it by the timeout. Failures (receive, send, a full transmit
 * queue, error frames) are injected per port. The supervisor (this test) puts SYNC and MEAS
 * straight into the nodes' receive queues, through the same filters.
 */
#include <string.h>

#include "unity.h"
#include "tbm/tbm.h"
#include "tbm/tbm_node.h"
/* White box, for one test: an agent's limits changed behind the node's back. */
#include "../../firmware/src/tbm_agent_impl.h"

#define N_MOT 4
#define N_NODES 2
#define QLEN 256
#define LOG_LEN 512
#define CLOCK_STEP_US 7u
#define MAX_WAIT_US 1000u
#define ERR_CLASS 0x00000004u /* CAN_ERR_CRTL of linux/can/error.h */

/* ---- fake port ------------------------------------------------------------------------------ */

typedef struct {
    int open;
    uint32_t ids[TBM_PORT_MAX_IDS];
    int n_ids;
    tbm_can_frame_t q[QLEN];
    int head, count;
    int fail_recv;            /* next receive fails */
    int fail_send;            /* next send fails */
    int tx_full_left;         /* sends that find the transmit queue full */
    int error_frames;         /* error frames to deliver before any data frame */
} fake_t;

static fake_t fake[N_NODES];
static int fakes_open;
static uint32_t clock_us;
static tbm_can_frame_t sent[LOG_LEN];   /* every frame sent by any node, in order */
static int n_sent;

static int accepts(const fake_t *p, uint32_t id)
{
    int i;
    for (i = 0; i < p->n_ids; ++i) {
        if (p->ids[i] == id) {
            return 1;
        }
    }
    return 0;
}

static void deliver(int to, const tbm_can_frame_t *f)
{
    fake_t *p = &fake[to];
    if (!p->open || !accepts(p, f->id)) {
        return; /* filtered out, as by the kernel */
    }
    TEST_ASSERT_TRUE_MESSAGE(p->count < QLEN, "fake receive queue overflow");
    p->q[(p->head + p->count) % QLEN] = *f;
    p->count++;
}

static tbm_port_status_t fail(tbm_port_t *port, tbm_port_op_t op)
{
    port->failed_op = op;
    port->os_error = 5;
    return TBM_PORT_FAILURE;
}

tbm_port_status_t tbm_port_open(tbm_port_t *port, const tbm_port_config_t *cfg)
{
    fake_t *p;
    int i;
    memset(port, 0, sizeof(*port));
    port->handle = -1;
    if (cfg == NULL || cfg->ifname == NULL || cfg->n_rx_ids < 0 || cfg->n_rx_ids > TBM_PORT_MAX_IDS ||
        fakes_open >= N_NODES) {
        return fail(port, TBM_PORT_OP_ARGS);
    }
    p = &fake[fakes_open];
    p->open = 1;
    p->n_ids = cfg->n_rx_ids;
    for (i = 0; i < cfg->n_rx_ids; ++i) {
        p->ids[i] = cfg->rx_ids[i];
    }
    port->handle = fakes_open++;
    port->flags = TBM_PORT_F_OPEN | (cfg->error_frames ? TBM_PORT_F_ERR_FRAMES : 0u) |
                  (cfg->kind == TBM_BUS_FD ? TBM_PORT_F_FD : 0u);
    strncpy(port->ifname, cfg->ifname, TBM_PORT_IFNAME_MAX - 1);
    return TBM_PORT_OK;
}

tbm_port_status_t tbm_port_send(tbm_port_t *port, const tbm_can_frame_t *f)
{
    fake_t *p = &fake[port->handle];
    int i;
    if (p->fail_send) {
        p->fail_send = 0;
        return fail(port, TBM_PORT_OP_WRITE);
    }
    if (p->tx_full_left > 0) {
        p->tx_full_left--;
        port->tx_dropped++;
        return TBM_PORT_TX_FULL;
    }
    TEST_ASSERT_TRUE(n_sent < LOG_LEN);
    sent[n_sent++] = *f;
    for (i = 0; i < N_NODES; ++i) {
        if (i != port->handle) {
            deliver(i, f);
        }
    }
    port->tx_frames++;
    return TBM_PORT_OK;
}

tbm_port_status_t tbm_port_recv(tbm_port_t *port, tbm_can_frame_t *f, uint32_t timeout_us)
{
    fake_t *p = &fake[port->handle];
    if (p->fail_recv) {
        p->fail_recv = 0;
        return fail(port, TBM_PORT_OP_READ);
    }
    if (p->error_frames > 0) {
        p->error_frames--;
        port->last_error_class = ERR_CLASS;
        port->rx_error_frames++;
        return TBM_PORT_ERROR_FRAME;
    }
    if (p->count > 0) {
        *f = p->q[p->head];
        p->head = (p->head + 1) % QLEN;
        p->count--;
        port->rx_frames++;
        return TBM_PORT_FRAME;
    }
    clock_us += timeout_us;
    return TBM_PORT_TIMEOUT;
}

void tbm_port_close(tbm_port_t *port)
{
    if (port->handle >= 0) {
        fake[port->handle].open = 0;
    }
    port->handle = -1;
    port->flags = 0u;
}

uint32_t tbm_port_time_us(void)
{
    clock_us += CLOCK_STEP_US;
    return clock_us;
}

/* A simulated instruction counter: every reading is INSTR_STEP instructions after the last. */
#define INSTR_STEP 1000u
static uint32_t instr_count;
uint32_t tbm_port_instructions(void)
{
    instr_count += INSTR_STEP;
    return instr_count;
}

const char *tbm_port_op_str(tbm_port_op_t op)
{
    return op == TBM_PORT_OP_NONE ? "no failure" : "fake step";
}

const char *tbm_port_hint(const tbm_port_t *port)
{
    (void)port;
    return "";
}

void tbm_port_tick_us(uint32_t elapsed_us)
{
    clock_us += elapsed_us;
}

/* ---- nodes ---------------------------------------------------------------------------------- */

static tbm_params_t params;
static tbm_agent_build_t build;
static tbm_agent_t agents[N_NODES];
static tbm_agent_cache_mem_t caches[N_NODES];
static uint32_t config_hash; /* what the supervisor announces in CONFIG */
static tbm_bus_node_t nodes[N_NODES];
static tbm_port_t ports[N_NODES];
static tbm_node_stats_t stats[N_NODES];
static tbm_node_pass_t last[N_NODES];
static int solving_passes[N_NODES];   /* passes of run_until() in which a node call solved */
static tbm_proto_tx_t sup_tx;

/* CANopen: a node takes part once started (NMT start); its boot-up message is not the test's. */
static void nmt_start(tbm_bus_node_t *n)
{
    tbm_can_frame_t f;
    while (tbm_bus_pop(n, &f)) {
    }
    TEST_ASSERT_EQUAL_INT(1, tbm_canopen_pack_nmt(TBM_CO_NMT_START, 0, &f));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(n, &f, 0u));
    TEST_ASSERT_EQUAL_INT(TBM_NMT_OPERATIONAL, n->nmt.state);
}

void setUp(void)
{
    tbm_agent_settings_t s;
    tbm_bus_settings_t bs;
    int i;
    memset(fake, 0, sizeof(fake));
    fakes_open = 0;
    clock_us = 1000u;
    n_sent = 0;
    tbm_proto_tx_init(&sup_tx);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_params_default(&params, N_MOT));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, N_MOT, N_NODES, TBM_MODE_SEQUENTIAL));
    tbm_bus_settings_default(&bs);
    /* timeouts far beyond the fake clock's steps (a pass that finds nothing advances it by its
     * wait): the loop tests see no timeout unless they ask for one; the SYNC period they need */
    bs.meas_timeout_us = 20000u;
    bs.step_timeout_us = 20000u;
    bs.sync_period_us = 200000u;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_config_hash(&params, &s, &config_hash));
    config_hash = tbm_proto_config_hash(config_hash);
    for (i = 0; i < N_NODES; ++i) {
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agents[i], &caches[i], i, &params, &s, &build));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&nodes[i], &agents[i], &bs));
        nmt_start(&nodes[i]);
        TEST_ASSERT_EQUAL_INT(TBM_PORT_OK, tbm_node_open(&ports[i], &nodes[i], "vcan0", &stats[i]));
    }
}

void tearDown(void)
{
    int i;
    for (i = 0; i < N_NODES; ++i) {
        tbm_port_close(&ports[i]);
    }
}

/* The supervisor starts sample k: SYNC and (unless sync_only) the measurements at the equilibrium
 * speed 4 rad/s against 90 kN m with reference ref_rad_s, into every node's receive queue. */
static void start_sample_ref(uint16_t k, int sync_only, double ref_rad_s)
{
    tbm_can_frame_t frames[TBM_PROTO_MAX_FRAMES];
    tbm_meas_t m;
    int i, j, count;
    memset(&m, 0, sizeof(m));
    m.omega_m_rad_s = (tbm_real_t)4.0;
    m.omega_ref_rad_s = (tbm_real_t)ref_rad_s;
    m.load_Nm = (tbm_real_t)90e3;
    for (i = 0; i < N_MOT; ++i) {
        m.omega_p_rad_s[i] = (tbm_real_t)(4.0 * params.r_m / params.motor[i].r_i);
    }
    count = 0;
    if (k % TBM_PROTO_CONFIG_PERIOD == 0u) {
        TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_config(&sup_tx, k, config_hash, &frames[count++]));
    }
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&sup_tx, k, k == 0 ? TBM_SYNC_FLAG_RESET : 0u, &frames[count++]));
    if (!sync_only) {
        const int n = tbm_proto_pack_meas(&sup_tx, TBM_BUS_CLASSIC, k, &m, N_MOT, &frames[count],
                                          TBM_PROTO_MAX_FRAMES - count);
        TEST_ASSERT_TRUE(n > 0);
        count += n;
    }
    for (j = 0; j < count; ++j) {
        for (i = 0; i < N_NODES; ++i) {
            deliver(i, &frames[j]);
        }
    }
}

static void start_sample(uint16_t k, int sync_only)
{
    start_sample_ref(k, sync_only, 4.2);
}

/* Passes on every node in turn until each has ended (or dropped) `samples` samples; returns the
 * first result that is not TBM_NODE_OK (or TBM_NODE_OK). */
static tbm_node_result_t run_until(unsigned long samples)
{
    int guard, i;
    for (guard = 0; guard < 2000; ++guard) {
        int done = 1;
        for (i = 0; i < N_NODES; ++i) {
            const tbm_node_result_t r = tbm_node_pass(&ports[i], &nodes[i], &stats[i], MAX_WAIT_US, &last[i]);
            if (r != TBM_NODE_OK) {
                return r;
            }
            solving_passes[i] += last[i].solves > 0;
            if (stats[i].samples_done + stats[i].samples_dropped < samples) {
                done = 0;
            }
        }
        if (done) {
            return TBM_NODE_OK;
        }
    }
    TEST_FAIL_MESSAGE("the nodes did not finish the sample");
    return TBM_NODE_RESULT_COUNT_;
}

static int count_sent(uint32_t id)
{
    int i, c = 0;
    for (i = 0; i < n_sent; ++i) {
        c += sent[i].id == id;
    }
    return c;
}

/* ---- tests ---------------------------------------------------------------------------------- */

static void test_a_sample_over_the_loop(void)
{
    tbm_proto_rx_t rx;
    tbm_msg_t msg;
    int i, a, setpoints = 0;
    start_sample(0, 0);
    solving_passes[0] = solving_passes[1] = 0;
    TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, run_until(1));
    tbm_proto_rx_init(&rx);
    for (a = 0; a < N_NODES; ++a) {
        TEST_ASSERT_EQUAL_UINT32(1u, stats[a].samples_done);
        TEST_ASSERT_EQUAL_UINT32(0u, stats[a].samples_dropped);
        TEST_ASSERT_EQUAL_UINT32(0u, stats[a].outbox_dropped);
        TEST_ASSERT_EQUAL_UINT32(0u, stats[a].saturated);
        /* the compute time of the solving calls, as the simulated clock saw it (one step between
         * the two readings around each call; no timeouts here, so only the frame calls solve and
         * a pass makes at most one of them), went to the node */
        TEST_ASSERT_TRUE(solving_passes[a] >= 1);
        TEST_ASSERT_EQUAL_UINT32(CLOCK_STEP_US * (uint32_t)solving_passes[a], stats[a].last_compute_us);
        TEST_ASSERT_EQUAL_UINT32(stats[a].last_compute_us, nodes[a].compute_us);
        TEST_ASSERT_EQUAL_UINT32(0u, stats[a].compute_us);
        /* and the instruction count likewise (one step between its two readings) */
        TEST_ASSERT_EQUAL_UINT32(INSTR_STEP * (uint32_t)solving_passes[a], stats[a].last_compute_count);
        TEST_ASSERT_EQUAL_UINT32(stats[a].last_compute_count, nodes[a].compute_count);
        TEST_ASSERT_TRUE(count_sent(tbm_proto_id(&nodes[0].tx, TBM_MSG_SEQ, TBM_BUS_CLASSIC, a)) > 0);
        TEST_ASSERT_EQUAL_INT(1, count_sent(tbm_proto_id(&nodes[0].tx, TBM_MSG_SETPOINT, TBM_BUS_CLASSIC, a)));
        /* the filters let through no frame a node does not need (its own or the setpoints) */
        TEST_ASSERT_EQUAL_UINT32(0u, nodes[a].rx.rejects[TBM_RX_UNKNOWN_ID]);
        TEST_ASSERT_EQUAL_INT(0, fake[a].count);
    }
    /* what went out on the bus is what each node applied */
    for (i = 0; i < n_sent; ++i) {
        if (tbm_proto_decode(&rx, &sent[i], 0, &msg) == TBM_RX_OK && msg.type == TBM_MSG_SETPOINT) {
            TEST_ASSERT_DOUBLE_WITHIN(0.025, nodes[msg.source].last_setpoint_Nm[0], msg.values[0]);
            TEST_ASSERT_DOUBLE_WITHIN(0.025, nodes[msg.source].last_setpoint_Nm[1], msg.values[1]);
            TEST_ASSERT_TRUE(msg.values[0] > 0.0 && msg.values[0] <= 1500.0);
            setpoints++;
        }
    }
    TEST_ASSERT_EQUAL_INT(N_NODES, setpoints);
    /* the next sample runs the same way */
    start_sample(1, 0);
    TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, run_until(2));
    TEST_ASSERT_EQUAL_UINT32(2u, stats[0].samples_done);
    TEST_ASSERT_EQUAL_UINT32(2u, stats[1].samples_done);
}

static void test_error_frame_is_counted_as_a_bus_error(void)
{
    fake[0].error_frames = 1;
    TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[0], &nodes[0], &stats[0], MAX_WAIT_US, &last[0]));
    TEST_ASSERT_EQUAL_INT(TBM_PORT_ERROR_FRAME, last[0].rx);
    TEST_ASSERT_EQUAL_UINT32(ERR_CLASS, last[0].error_class);
    TEST_ASSERT_EQUAL_UINT8(1, nodes[0].status.bus_errors);
    TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[0], &nodes[0], &stats[0], MAX_WAIT_US, &last[0]));
    TEST_ASSERT_EQUAL_INT(TBM_PORT_TIMEOUT, last[0].rx);
}

static void test_full_transmit_queue_drops_and_the_loop_goes_on(void)
{
    /* agent 1's first SEQ frame is lost: agent 2 times out, substitutes and both still end the sample */
    int dropped = 0, i;
    uint32_t dropped_id = 0u;
    fake[0].tx_full_left = 1;
    start_sample(0, 0);
    for (i = 0; i < 2000 && (stats[0].samples_done < 1u || stats[1].samples_done < 1u); ++i) {
        TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[0], &nodes[0], &stats[0], MAX_WAIT_US, &last[0]));
        TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[1], &nodes[1], &stats[1], MAX_WAIT_US, &last[1]));
        if (last[0].tx_full > 0) {
            dropped += last[0].tx_full;
            dropped_id = last[0].tx_full_id;
        }
    }
    TEST_ASSERT_EQUAL_INT(1, dropped);
    TEST_ASSERT_EQUAL_HEX32(tbm_proto_id(&nodes[0].tx, TBM_MSG_SEQ, TBM_BUS_CLASSIC, 0), dropped_id);
    TEST_ASSERT_EQUAL_UINT32(1u, ports[0].tx_dropped);
    TEST_ASSERT_EQUAL_UINT32(1u, stats[0].samples_done);
    TEST_ASSERT_EQUAL_UINT32(1u, stats[1].samples_done);
    TEST_ASSERT_TRUE(nodes[1].status.substituted >= 1u);
}

static void test_measurement_timeout_drops_the_sample(void)
{
    start_sample(0, 1); /* SYNC, no measurements */
    TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, run_until(1));
    TEST_ASSERT_EQUAL_UINT32(0u, stats[0].samples_done);
    TEST_ASSERT_EQUAL_UINT32(1u, stats[0].samples_dropped);
    TEST_ASSERT_EQUAL_UINT32(1u, stats[1].samples_dropped);
    TEST_ASSERT_EQUAL_INT(1, count_sent(tbm_proto_id(&nodes[0].tx, TBM_MSG_FAULT, TBM_BUS_CLASSIC, 0)));
    TEST_ASSERT_EQUAL_INT(0, count_sent(tbm_proto_id(&nodes[0].tx, TBM_MSG_SETPOINT, TBM_BUS_CLASSIC, 0)));
}

static void test_port_failures_end_the_pass(void)
{
    fake[0].fail_recv = 1;
    TEST_ASSERT_EQUAL_INT(TBM_NODE_PORT_RECV, tbm_node_pass(&ports[0], &nodes[0], &stats[0], MAX_WAIT_US, &last[0]));
    TEST_ASSERT_EQUAL_INT(TBM_PORT_OP_READ, ports[0].failed_op);
    start_sample(0, 0);
    fake[0].fail_send = 1;
    TEST_ASSERT_EQUAL_INT(TBM_NODE_PORT_SEND, run_until(1));
    TEST_ASSERT_EQUAL_INT(TBM_PORT_OP_WRITE, ports[0].failed_op);
}

static void test_clamped_values_are_counted_and_reported(void)
{
    /* Agent 1's limits raised behind the node's back (tbm_bus_init refuses them): a large reference
     * step drives its torques beyond the SETPOINT range, and every clamped value is counted in the
     * pass, the totals, the node's events and STATUS page 4. */
    tbm_proto_rx_t rx;
    tbm_msg_t msg;
    int i, k, pass_total = 0, page4 = 0;
    tbm_agent_cache_t *c = (tbm_agent_cache_t *)(void *)caches[0].bytes;
    for (i = 0; i < c->n_own; ++i) {
        c->T_max_Nm[c->own_motor[i]] = (tbm_real_t)5000.0;
    }
    /* the run-time limits start at the T_max of the build: raise them to the poked ones */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_set_limits(&agents[0], c->T_max_Nm));
    for (k = 0; k < TBM_PROTO_STATUS_ROTATION; ++k) {
        int guard;
        start_sample_ref((uint16_t)k, 0, 7.0);
        for (guard = 0; guard < 2000 && (stats[0].samples_done < (unsigned long)k + 1u ||
                                         stats[1].samples_done < (unsigned long)k + 1u); ++guard) {
            TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[0], &nodes[0], &stats[0], MAX_WAIT_US, &last[0]));
            TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[1], &nodes[1], &stats[1], MAX_WAIT_US, &last[1]));
            pass_total += last[0].saturated;
            TEST_ASSERT_EQUAL_INT(0, last[1].saturated);
        }
    }
    TEST_ASSERT_TRUE(nodes[0].tx.saturated >= 1u);   /* at least the first setpoint, at the limit */
    TEST_ASSERT_EQUAL_UINT32(nodes[0].tx.saturated, stats[0].saturated);
    TEST_ASSERT_EQUAL_INT((int)nodes[0].tx.saturated, pass_total);
    TEST_ASSERT_EQUAL_UINT32(0u, stats[1].saturated);
    /* STATUS page 4 went out in the fifth sample, after that sample's setpoints */
    tbm_proto_rx_init(&rx);
    for (i = 0; i < n_sent; ++i) {
        if (tbm_proto_decode(&rx, &sent[i], 0, &msg) == TBM_RX_OK && msg.type == TBM_MSG_STATUS &&
            msg.source == 0u && msg.chunk == 4u) {
            TEST_ASSERT_EQUAL_UINT8(nodes[0].tx.saturated > 255u ? 255u : nodes[0].tx.saturated, msg.status.saturated);
            page4++;
        }
    }
    TEST_ASSERT_EQUAL_INT(1, page4);
}

static void test_library_error_ends_the_pass(void)
{
    /* an agent that lost its initialisation cannot begin the sample the measurements complete */
    int i;
    tbm_node_result_t r = TBM_NODE_OK;
    memset(&agents[0].work, 0, sizeof(agents[0].work)); /* TBM_AGENT_NONE */
    start_sample(0, 0);
    for (i = 0; i < 100 && r == TBM_NODE_OK; ++i) {
        r = tbm_node_pass(&ports[0], &nodes[0], &stats[0], MAX_WAIT_US, &last[0]);
    }
    TEST_ASSERT_EQUAL_INT(TBM_NODE_LIBRARY, r);
    TEST_ASSERT_EQUAL_STRING("tbm_bus_on_frame", last[0].failed_call);
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, last[0].err);
}

/* Before the daemon exits on an error it tells the bus: FAULT NODE_ERROR with the error code. */
static void test_node_fail_sends_a_fault_before_it_stops(void)
{
    tbm_proto_rx_t rx;
    tbm_msg_t msg;
    int i, found = 0;
    TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_fail(&ports[0], &nodes[0], (uint16_t)TBM_ERR_STATE));
    tbm_proto_rx_init(&rx);
    for (i = 0; i < n_sent; ++i) {
        if (tbm_proto_decode(&rx, &sent[i], 0, &msg) == TBM_RX_OK && msg.type == TBM_MSG_FAULT && msg.source == 0u) {
            TEST_ASSERT_EQUAL_INT(TBM_FAULT_NODE_ERROR, msg.code);
            TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, msg.detail);
            found++;
        }
    }
    TEST_ASSERT_EQUAL_INT(1, found);
    /* the other node counts it and the loop hands it to the daemon (which logs it) */
    TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[1], &nodes[1], &stats[1], MAX_WAIT_US, &last[1]));
    TEST_ASSERT_EQUAL_INT(1, last[1].faults_received);
    TEST_ASSERT_EQUAL_INT(0, last[1].fault_source);
    TEST_ASSERT_EQUAL_INT(TBM_FAULT_NODE_ERROR, last[1].fault_code);
    TEST_ASSERT_EQUAL_INT(TBM_ERR_STATE, last[1].fault_detail);
    TEST_ASSERT_EQUAL_UINT32(1u, stats[1].faults_received);
    /* a port that cannot send any more says so */
    fake[0].fail_send = 1;
    TEST_ASSERT_EQUAL_INT(TBM_NODE_PORT_SEND, tbm_node_fail(&ports[0], &nodes[0], 1u));
    TEST_ASSERT_EQUAL_INT(TBM_NODE_LIBRARY, tbm_node_fail(NULL, &nodes[0], 1u));
}

/* A trip raised on one node reaches the other through the loop: it latches and reports it. */
static void test_trip_reaches_the_other_node_through_the_loop(void)
{
    start_sample(0, 0);
    TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, run_until(1));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_trip(&nodes[0], TBM_FAULT_BUS_ERROR, 0, tbm_port_time_us()));
    TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[0], &nodes[0], &stats[0], MAX_WAIT_US, &last[0]));
    TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[1], &nodes[1], &stats[1], MAX_WAIT_US, &last[1]));
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_TRIP, tbm_bus_stop_state(&nodes[1]));
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_TRIP, last[1].stop_started);
    TEST_ASSERT_EQUAL_INT(1, last[1].fault_trip);
    TEST_ASSERT_TRUE(stats[1].faults_received >= 1u);
}

static void test_bad_arguments(void)
{
    tbm_port_t p;
    TEST_ASSERT_EQUAL_INT(TBM_PORT_FAILURE, tbm_node_open(&p, NULL, "vcan0", &stats[0]));
    TEST_ASSERT_EQUAL_INT(TBM_PORT_OP_ARGS, p.failed_op);
    TEST_ASSERT_EQUAL_INT(-1, p.handle);
    TEST_ASSERT_EQUAL_INT(TBM_PORT_FAILURE, tbm_node_open(&p, &nodes[0], "vcan0", NULL));
    TEST_ASSERT_EQUAL_INT(TBM_NODE_LIBRARY, tbm_node_pass(NULL, &nodes[0], &stats[0], MAX_WAIT_US, &last[0]));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, last[0].err);
    TEST_ASSERT_EQUAL_STRING("tbm_node_pass", last[0].failed_call);
    TEST_ASSERT_EQUAL_INT(TBM_NODE_LIBRARY, tbm_node_pass(&ports[0], &nodes[0], &stats[0], MAX_WAIT_US, NULL));
    TEST_ASSERT_EQUAL_STRING("CAN receive failed", tbm_node_result_str(TBM_NODE_PORT_RECV));
    TEST_ASSERT_EQUAL_STRING("unknown result", tbm_node_result_str(TBM_NODE_RESULT_COUNT_));
    TEST_ASSERT_EQUAL_STRING("timeout", tbm_port_status_str(TBM_PORT_TIMEOUT));
    TEST_ASSERT_EQUAL_STRING("unknown result", tbm_port_status_str(TBM_PORT_STATUS_COUNT_));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_a_sample_over_the_loop);
    RUN_TEST(test_error_frame_is_counted_as_a_bus_error);
    RUN_TEST(test_full_transmit_queue_drops_and_the_loop_goes_on);
    RUN_TEST(test_measurement_timeout_drops_the_sample);
    RUN_TEST(test_port_failures_end_the_pass);
    RUN_TEST(test_clamped_values_are_counted_and_reported);
    RUN_TEST(test_library_error_ends_the_pass);
    RUN_TEST(test_node_fail_sends_a_fault_before_it_stops);
    RUN_TEST(test_trip_reaches_the_other_node_through_the_loop);
    RUN_TEST(test_bad_arguments);
    return UNITY_END();
}
