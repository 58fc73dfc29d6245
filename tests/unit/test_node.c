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
#include "tbm_test_bus.h"
#include "tbm/tbm.h"
#include "tbm/tbm_node.h"
/* White box, for one test: an agent's limits changed behind the node's back. */
#include "../../firmware/src/tbm_agent_impl.h"

#define N_MOT 4
#define N_NODES 2
#define QLEN 256
#define LOG_LEN 4096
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
    uint32_t err_class;       /* their class (0: ERR_CLASS) and CAN_ERR_CRTL details (data[1]) */
    uint8_t err_crtl;
    int off;                  /* the port's controller is bus-off: it receives and sends nothing */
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
    if (!p->open || !accepts(p, f->id) || p->off) {
        return; /* filtered out, as by the kernel; or the controller is off the bus */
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
    TEST_ASSERT_FALSE_MESSAGE(p->off, "a frame sent while the port is bus-off");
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
        memset(f, 0, sizeof(*f));
        port->last_error_class = p->err_class != 0u ? p->err_class : ERR_CLASS;
        f->id = port->last_error_class;
        f->len = 8u;
        f->data[1] = p->err_crtl;
        /* the Linux port's rule (firmware/port/common/tbm_port.c) */
        port->bus_state = tbm_port_error_state(port->bus_state, port->last_error_class, f->data);
        p->off = port->bus_state == TBM_PORT_BUS_OFF;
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

tbm_port_bus_state_t tbm_port_bus_state(const tbm_port_t *port)
{
    return port->bus_state;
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
        td_nmt_start(&nodes[i]);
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
        /* the node's trip rule checks the drives' torques of MEAS (0 N m here), not these setpoints */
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

/* The bus state from SocketCAN error frames (CAN_ERR_* of linux/can/error.h). */
static void test_bus_state_from_error_frames(void)
{
    const uint8_t none[8] = {0};
    const uint8_t passive[8] = {0, 0x10u};  /* CAN_ERR_CRTL_RX_PASSIVE */
    const uint8_t tx_pass[8] = {0, 0x20u};  /* CAN_ERR_CRTL_TX_PASSIVE */
    const uint8_t warning[8] = {0, 0x08u};  /* CAN_ERR_CRTL_TX_WARNING: still error-active */
    const uint8_t active[8] = {0, 0x40u};   /* CAN_ERR_CRTL_ACTIVE */
    TEST_ASSERT_EQUAL_INT(TBM_PORT_BUS_PASSIVE, tbm_port_error_state(TBM_PORT_BUS_ACTIVE, 0x4u, passive));
    TEST_ASSERT_EQUAL_INT(TBM_PORT_BUS_PASSIVE, tbm_port_error_state(TBM_PORT_BUS_ACTIVE, 0x4u, tx_pass));
    TEST_ASSERT_EQUAL_INT(TBM_PORT_BUS_ACTIVE, tbm_port_error_state(TBM_PORT_BUS_ACTIVE, 0x4u, warning));
    TEST_ASSERT_EQUAL_INT(TBM_PORT_BUS_ACTIVE, tbm_port_error_state(TBM_PORT_BUS_PASSIVE, 0x4u, active));
    TEST_ASSERT_EQUAL_INT(TBM_PORT_BUS_ACTIVE, tbm_port_error_state(TBM_PORT_BUS_ACTIVE, 0x10u, passive)); /* not CRTL */
    TEST_ASSERT_EQUAL_INT(TBM_PORT_BUS_OFF, tbm_port_error_state(TBM_PORT_BUS_PASSIVE, 0x40u, none));
    TEST_ASSERT_EQUAL_INT(TBM_PORT_BUS_OFF, tbm_port_error_state(TBM_PORT_BUS_OFF, 0x4u, passive)); /* only a restart */
    TEST_ASSERT_EQUAL_INT(TBM_PORT_BUS_OFF, tbm_port_error_state(TBM_PORT_BUS_OFF, 0x2u, none));  /* a lost arbitration */
    TEST_ASSERT_EQUAL_INT(TBM_PORT_BUS_ACTIVE, tbm_port_error_state(TBM_PORT_BUS_OFF, 0x100u, none));
    TEST_ASSERT_EQUAL_INT(TBM_PORT_BUS_PASSIVE, tbm_port_error_state(TBM_PORT_BUS_PASSIVE, 0x4u, NULL));
    TEST_ASSERT_EQUAL_STRING("bus-off", tbm_port_bus_state_str(TBM_PORT_BUS_OFF));
    TEST_ASSERT_EQUAL_STRING("unknown bus state", tbm_port_bus_state_str(TBM_PORT_BUS_STATE_COUNT_));
}

/* Frames of node a's FAULT BUS_ERROR with detail `detail` among those sent. */
static int bus_error_faults(int a, uint16_t detail)
{
    tbm_proto_rx_t rx;
    tbm_msg_t msg;
    int i, found = 0;
    tbm_proto_rx_init(&rx);
    for (i = 0; i < n_sent; ++i) {
        if (tbm_proto_decode(&rx, &sent[i], 0, &msg) == TBM_RX_OK && msg.type == TBM_MSG_FAULT &&
            msg.source == (uint8_t)a && msg.code == (uint16_t)TBM_FAULT_BUS_ERROR && msg.detail == detail) {
            found++;
        }
    }
    return found;
}

/* Error-passive is reported and changes nothing else; bus-off stops node 0 at once (its setpoints'
 * safe stop; nothing sent while off: the fake asserts it), the controller's restart sends FAULT
 * BUS_ERROR (TBM_BUS_FAULT_BUS_OFF) and the next SYNC resumes it bumplessly (it holds the
 * setpoints where the stop ramp left them, then controls). */
static void test_bus_off_stops_the_node_and_the_restart_resumes_it(void)
{
    tbm_real_t held[TBM_MAX_MOTORS];
    int i, guard;
    uint16_t k = 0;
    start_sample(k, 0);
    TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, run_until(1));
    TEST_ASSERT_TRUE(nodes[0].last_setpoint_Nm[0] > (tbm_real_t)100.0);
    /* error-passive: said, nothing stops */
    fake[0].error_frames = 1;
    fake[0].err_class = 0x4u;
    fake[0].err_crtl = 0x20u;
    TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[0], &nodes[0], &stats[0], MAX_WAIT_US, &last[0]));
    TEST_ASSERT_EQUAL_INT(1, last[0].bus_state_changed);
    TEST_ASSERT_EQUAL_INT(TBM_PORT_BUS_PASSIVE, last[0].bus_state);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_NONE, tbm_bus_stop_state(&nodes[0]));
    TEST_ASSERT_EQUAL_UINT32(0u, stats[0].bus_offs);
    /* bus-off */
    fake[0].error_frames = 1;
    fake[0].err_class = 0x40u; /* CAN_ERR_BUSOFF */
    TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[0], &nodes[0], &stats[0], MAX_WAIT_US, &last[0]));
    TEST_ASSERT_EQUAL_INT(TBM_PORT_BUS_OFF, last[0].bus_state);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_BUS_OFF, last[0].stop_started);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_BUS_OFF, tbm_bus_stop_state(&nodes[0]));
    TEST_ASSERT_EQUAL_UINT32(1u, stats[0].bus_offs);
    TEST_ASSERT_TRUE(last[0].bus_off_discarded >= 1); /* the first stop setpoints (FAULT BUS_ERROR went out at the passive report) */
    /* off the bus for 1.5 s (the stop ramp takes 1 s): samples go on without node 0 */
    for (guard = 0; guard < 20000 && clock_us < 1600000u; ++guard) {
        if (guard % 50 == 0) {
            start_sample(++k, 0);
        }
        TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[0], &nodes[0], &stats[0], MAX_WAIT_US, &last[0]));
        TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[1], &nodes[1], &stats[1], MAX_WAIT_US, &last[1]));
    }
    TEST_ASSERT_TRUE(clock_us >= 1600000u);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_BUS_OFF, tbm_bus_stop_state(&nodes[0]));
    TEST_ASSERT_TRUE(stats[0].bus_off_discarded > 5u);  /* a stop setpoint every SYNC period */
    for (i = 0; i < nodes[0].info.n_own; ++i) {
        TEST_ASSERT_TRUE(nodes[0].last_setpoint_Nm[i] == (tbm_real_t)0); /* the ramp ended at 0 */
    }
    TEST_ASSERT_EQUAL_INT(0, bus_error_faults(0, (uint16_t)TBM_BUS_FAULT_BUS_OFF));
    /* the controller restarts (restart-ms): FAULT BUS_ERROR goes out, the stop holds until a SYNC */
    fake[0].error_frames = 1;
    fake[0].err_class = 0x100u; /* CAN_ERR_RESTARTED */
    TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[0], &nodes[0], &stats[0], MAX_WAIT_US, &last[0]));
    TEST_ASSERT_EQUAL_INT(TBM_PORT_BUS_ACTIVE, last[0].bus_state);
    TEST_ASSERT_EQUAL_INT(1, bus_error_faults(0, (uint16_t)TBM_BUS_FAULT_BUS_OFF));
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_BUS_OFF, tbm_bus_stop_state(&nodes[0]));
    memcpy(held, nodes[0].last_setpoint_Nm, sizeof(held));
    /* the next SYNC: node 0 joins (holds its drives' torques: 0 after the ramp), then controls */
    /* the SYNC numbering moved on by more than TBM_PROTO_SYNC_MAX_GAP while the node was off: the
     * jump is accepted at the TBM_PROTO_SYNC_CONFIRM-th consecutive SYNC (one more when the first
     * SYNC's alive counter looks stale after the gap: rule 6 of tbm_proto.h) */
    {
        int syncs = 0;
        while (tbm_bus_stop_state(&nodes[0]) != TBM_BUS_STOP_NONE && syncs < (int)TBM_PROTO_SYNC_CONFIRM + 2) {
            const unsigned long done = stats[1].samples_done;
            start_sample(++k, 0);
            syncs++;
            for (guard = 0; guard < 2000 && (stats[1].samples_done == done || fake[0].count > 0); ++guard) {
                TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[0], &nodes[0], &stats[0], MAX_WAIT_US, &last[0]));
                TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[1], &nodes[1], &stats[1], MAX_WAIT_US, &last[1]));
            }
        }
        TEST_ASSERT_TRUE(syncs >= (int)TBM_PROTO_SYNC_CONFIRM && syncs <= (int)TBM_PROTO_SYNC_CONFIRM + 1);
    }
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_NONE, tbm_bus_stop_state(&nodes[0]));
    for (i = 0; i < nodes[0].info.n_own; ++i) {
        TEST_ASSERT_TRUE(nodes[0].last_setpoint_Nm[i] == held[i]); /* no bump at the join */
    }
    {
        const unsigned long done = stats[0].samples_done;
        start_sample(++k, 0);
        for (guard = 0; guard < 2000 && stats[0].samples_done == done; ++guard) {
            TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[0], &nodes[0], &stats[0], MAX_WAIT_US, &last[0]));
            TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[1], &nodes[1], &stats[1], MAX_WAIT_US, &last[1]));
        }
        TEST_ASSERT_TRUE(stats[0].samples_done > done);
        TEST_ASSERT_TRUE(nodes[0].last_setpoint_Nm[0] > (tbm_real_t)0); /* controlling again */
    }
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

/* drives = cia402: the port's filters let the own drives' TPDO1 in (tbm_bus_rx_ids) and no other
 * drive's; a drive fault shows in the pass (drive_fault) and goes out as FAULT DRIVE. */
static void test_cia402_drive_fault_passes_the_port_filter_and_is_reported(void)
{
    tbm_agent_settings_t s;
    tbm_bus_settings_t bs;
    tbm_can_frame_t f;
    tbm_node_pass_t pass;
    int i, faults = 0;
    tbm_port_close(&ports[0]);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, N_MOT, N_NODES, TBM_MODE_SEQUENTIAL));
    s.drives = (int)TBM_DRIVES_CIA402;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agents[0], &caches[0], 0, &params, &s, &build));
    tbm_bus_settings_default(&bs);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&nodes[0], &agents[0], &bs));
    td_nmt_start(&nodes[0]);
    fakes_open = 0; /* node 0's fake port again, with the new filters */
    TEST_ASSERT_EQUAL_INT(TBM_PORT_OK, tbm_node_open(&ports[0], &nodes[0], "vcan0", &stats[0]));
    TEST_ASSERT_EQUAL_INT(0, ports[0].handle);
    memset(&f, 0, sizeof(f));
    f.id = tbm_cia402_tpdo_id(s.drive_node_id_base + N_MOT / N_NODES); /* the next agent's first drive */
    f.len = 8u;
    f.data[0] = 0x08u; /* statusword: Fault */
    deliver(0, &f);
    TEST_ASSERT_EQUAL_INT(0, fake[0].count); /* filtered out */
    f.id = tbm_cia402_tpdo_id(s.drive_node_id_base + 1); /* agent 1 owns motors 1 and 2 */
    deliver(0, &f);
    TEST_ASSERT_EQUAL_INT(1, fake[0].count);
    n_sent = 0;
    TEST_ASSERT_EQUAL_INT(TBM_NODE_OK, tbm_node_pass(&ports[0], &nodes[0], &stats[0], MAX_WAIT_US, &pass));
    TEST_ASSERT_EQUAL_INT(TBM_PORT_FRAME, pass.rx);
    TEST_ASSERT_EQUAL_INT(2, pass.drive_fault);
    for (i = 0; i < n_sent; ++i) {
        faults += sent[i].id == tbm_proto_id(&nodes[0].tx, TBM_MSG_FAULT, TBM_BUS_CLASSIC, 0) ? 1 : 0;
    }
    TEST_ASSERT_EQUAL_INT(1, faults);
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
    RUN_TEST(test_cia402_drive_fault_passes_the_port_filter_and_is_reported);
    RUN_TEST(test_bad_arguments);
    RUN_TEST(test_bus_state_from_error_frames);
    RUN_TEST(test_bus_off_stops_the_node_and_the_restart_resumes_it);
    return UNITY_END();
}
