/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Fuzz harness of an agent node's receive path: tbm_bus_on_frame and tbm_bus_poll.
 *
 * The input drives M agent nodes (tbm_bus.h) of one of a few controller configurations (first
 * byte) through a small language of operations (fuzz_bus.h): raw frames of any identifier, length
 * and FD flag, clock advances, and frames the harness builds itself with a valid E2E protection
 * (CONFIG, SYNC, MEAS, SEQ of a babbling node, TRIP), plus the nodes' own traffic, delivered, lost,
 * corrupted, reordered or replayed as the input says. Raw bytes alone almost never pass the CRC,
 * the alive counter and the configuration hash, so a fuzzer fed only raw frames would never see a
 * node solve; the built frames let it reach every state of Algorithm 1 and perturb it there.
 *
 * After every call into a node the harness checks (and aborts, which the fuzzer reports):
 * - the call returned TBM_OK;
 * - no frame was dropped from the outbox (the harness drains it after every call, so a drop is an
 *   overflow within one call) and no SEQ / SETPOINT value had to be clamped or was NaN;
 * - every frame the node queued passes the E2E checks of a receiver that sees all its frames,
 *   and is a type a node may send (a TRIP only DRIVE_TORQUE, from its own trip rule on a
 *   measured drive torque);
 * - every SETPOINT value is finite and within the motor's [T_min, T_max] (quantised like the
 *   frame quantises them), and so are the node's own setpoints and applied torques before the
 *   codec sees them;
 * - the agent's sequence is finite and within its QP box, its model state and the node's copy of
 *   every agent's sequence are finite, and the node's state and iteration are in range;
 * - after a poll no timeout is still due, and when the clock runs past every timeout without a
 *   new SYNC, every node ends its sample (liveness).
 *
 * The agents are built once (tbm_agent_init is the slow part) and restored from that snapshot for
 * every input, so that an input's outcome depends on nothing but the input.
 */
/* clock_gettime for the frames-per-second report (harness only; the library never reads a clock) */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fuzz_bus.h"
#include "tbm/tbm.h"

#define MAX_NODES 4
#define BUS_Q 256       /* frames in flight on the bus */
#define HIST 32         /* delivered frames kept for replay and mutation */
#define SETTLE_GUARD 64 /* clock advances within one sample before the harness gives up waiting */

#if TBM_USE_DOUBLE
#define PRECISION "double"
#else
#define PRECISION "float"
#endif

typedef struct {
    const char *name;
    int n_motors;
    int n_agents;
    tbm_mode_t mode;
    tbm_bus_kind_t kind;
    double t_min_1; /* motor 1's T_min (0: default) */
    double t_max_2; /* motor 2's T_max (0: default) */
    int p_max;      /* 0: default */
} cfg_def_t;

/* Every mode the bus runs, both bus kinds, M = 2 and 4, and limits other than [0, 1500] so that
 * a check against the wrong motor's limits cannot pass by accident. */
static const cfg_def_t CFG_DEFS[] = {
    {"n=4 M=2 sequential classic", 4, 2, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC, 0.0, 0.0, 0},
    {"n=4 M=2 sequential FD", 4, 2, TBM_MODE_SEQUENTIAL, TBM_BUS_FD, 0.0, 0.0, 0},
    {"n=4 M=4 sequential classic", 4, 4, TBM_MODE_SEQUENTIAL, TBM_BUS_CLASSIC, 0.0, 0.0, 0},
    {"n=4 M=2 parallel FD", 4, 2, TBM_MODE_PARALLEL, TBM_BUS_FD, 0.0, 0.0, 0},
    {"n=4 M=2 decentralized classic", 4, 2, TBM_MODE_DECENTRALIZED, TBM_BUS_CLASSIC, 0.0, 0.0, 0},
    {"n=4 M=2 sequential FD, T_min,1 200, T_max,2 1200, p_max 6", 4, 2, TBM_MODE_SEQUENTIAL, TBM_BUS_FD, 200.0,
     1200.0, 6},
    {"n=8 M=4 sequential FD", 8, 4, TBM_MODE_SEQUENTIAL, TBM_BUS_FD, 0.0, 0.0, 0},
};
#define N_CFG ((int)(sizeof(CFG_DEFS) / sizeof(CFG_DEFS[0])))

typedef struct {
    tbm_params_t params;
    tbm_agent_settings_t settings;
    tbm_bus_settings_t bs;
    int M;
    uint32_t hash;                       /* CONFIG hash of this configuration */
    tbm_agent_t snapshot[MAX_NODES];     /* the agents right after tbm_agent_init */
    tbm_agent_cache_mem_t cache[MAX_NODES];
    tbm_agent_info_t info[MAX_NODES];
    tbm_real_t lb[MAX_NODES][TBM_MAX_NZ]; /* each agent's QP box (scaled torques) */
    tbm_real_t ub[MAX_NODES][TBM_MAX_NZ];
    tbm_real_t sp_lo[TBM_MAX_MOTORS];     /* T_min, T_max as a SETPOINT frame carries them */
    tbm_real_t sp_hi[TBM_MAX_MOTORS];
    double omega_p_per_m[TBM_MAX_MOTORS]; /* pinion speed per cutterhead speed (gear ratio) */
} cfg_t;

static cfg_t cfgs[N_CFG];
static tbm_agent_build_t build_scratch;
static tbm_model_t model_scratch;
static tbm_model_work_t model_work;

/* State of one input */
static const cfg_t *cfg;
static int cfg_index;
static int M;
static tbm_agent_t agents[MAX_NODES];
static tbm_bus_node_t nodes[MAX_NODES];
static tbm_proto_rx_t obs_rx[MAX_NODES]; /* a receiver that sees every frame node i sends */
static tbm_proto_tx_t sup_tx;            /* the supervisor */
static uint16_t sup_sample;              /* sample of the supervisor's last SYNC */
static int sup_synced;
static uint32_t now_us;
static struct {
    tbm_can_frame_t f;
    int from;
} busq[BUS_Q];
static int busq_head, busq_count;
static tbm_can_frame_t hist[HIST];
static int hist_count, hist_next;

static fz_stats_t stats;
static struct timespec t_start, cpu_start;
static int initialised;

static uint8_t *rec_buf;
static size_t rec_cap, rec_len;

/* ---- input reader: past the end every read is 0, so any byte string is a valid input ---------- */

typedef struct {
    const uint8_t *p;
    size_t n, i;
} rd_t;

static int rd_more(const rd_t *r)
{
    return r->i < r->n;
}

static uint8_t rd_u8(rd_t *r)
{
    return r->i < r->n ? r->p[r->i++] : 0u;
}

static uint16_t rd_u16(rd_t *r)
{
    const uint16_t lo = rd_u8(r);
    return (uint16_t)(lo | (uint16_t)(rd_u8(r) << 8));
}

static uint32_t rd_u32(rd_t *r)
{
    const uint32_t lo = rd_u16(r);
    return lo | ((uint32_t)rd_u16(r) << 16);
}

/* ---- checks -------------------------------------------------------------------------------------- */

static void fail(int node, const char *what)
{
    fprintf(stderr, "fuzz_bus (%s): CHECK FAILED: node %d of configuration %d (%s): %s\n", PRECISION, node,
            cfg_index, cfg != NULL ? CFG_DEFS[cfg_index].name : "?", what);
    abort();
}

static int finite(tbm_real_t v)
{
    return isfinite((double)v) != 0;
}

static void check_setpoints(int i, const tbm_msg_t *msg)
{
    const tbm_agent_info_t *info = &cfg->info[i];
    /* a stop ramps to 0 and a joining node holds where its drives are (0 when fresh): below T_min */
    const tbm_bus_events_t *ev = tbm_bus_events(&nodes[i]);
    const int to_zero = ev->stop_setpoints != 0 || ev->joined != 0;
    const int per = msg->fd ? TBM_PROTO_VALUES_FD : TBM_PROTO_VALUES_CLASSIC;
    int k;
    if (msg->source != (uint8_t)i) {
        fail(i, "SETPOINT with another agent's identifier");
    }
    if ((msg->fd != 0u) != (cfg->bs.kind == TBM_BUS_FD)) {
        fail(i, "SETPOINT of the wrong bus kind");
    }
    for (k = 0; k < per; ++k) {
        const int idx = (int)msg->chunk * per + k;
        const tbm_real_t v = msg->values[k];
        int mot;
        if (idx >= info->n_own) {
            break;
        }
        mot = info->own_motor[idx];
        if (!finite(v)) {
            fail(i, "non-finite SETPOINT value");
        }
        if (v < (to_zero ? (tbm_real_t)0 : cfg->sp_lo[mot]) || v > cfg->sp_hi[mot]) {
            fprintf(stderr, "fuzz_bus: motor %d setpoint %.9g outside [%.9g, %.9g]\n", mot, (double)v,
                    (double)cfg->sp_lo[mot], (double)cfg->sp_hi[mot]);
            fail(i, "SETPOINT value outside the motor's torque limits");
        }
        stats.setpoints++;
    }
}

/* Every frame a node queues, as its receivers will see it. */
static void check_output(int i, const tbm_can_frame_t *f)
{
    tbm_msg_t msg;
    tbm_rx_class_t v;
    int k, co_node = 0;
    const tbm_co_frame_t co = tbm_canopen_classify(f->id, &co_node);
    if (co == TBM_CO_FRAME_HEARTBEAT || co == TBM_CO_FRAME_EMCY) {
        /* the node's own CANopen services (tbm_canopen.h): its own node-ID, a 1-byte state or an
         * 8-byte EMCY, classic; the canopen master sees the rest (tests/test_canopen.py) */
        if (co_node != (int)nodes[i].nmt.node_id || f->fd != 0u ||
            f->len != (co == TBM_CO_FRAME_HEARTBEAT ? 1u : 8u)) {
            fprintf(stderr, "fuzz_bus: CANopen frame 0x%03x len %u fd %u of node %d\n", (unsigned)f->id,
                    (unsigned)f->len, (unsigned)f->fd, (int)nodes[i].nmt.node_id);
            fail(i, "the node sent a CANopen service frame outside its own node-ID or of a wrong length");
        }
        return;
    }
    v = tbm_proto_decode(&obs_rx[i], f, nodes[i].sample, &msg);
    if (v != TBM_RX_OK) {
        fprintf(stderr, "fuzz_bus: frame 0x%03x len %u fd %u: %s\n", (unsigned)f->id, (unsigned)f->len,
                (unsigned)f->fd, tbm_rx_class_str(v));
        fail(i, "the node sent a frame that its receivers reject");
    }
    switch (msg.type) {
    case TBM_MSG_SETPOINT:
        check_setpoints(i, &msg);
        break;
    case TBM_MSG_SEQ:
        if (msg.source != (uint8_t)i || msg.iteration < 1u ||
            (int)msg.iteration > agents[i].settings.max_iterations) {
            fail(i, "SEQ with a wrong source or iteration");
        }
        for (k = 0; k < (int)msg.n_values; ++k) {
            if (!finite(msg.values[k])) {
                fail(i, "non-finite SEQ value");
            }
        }
        break;
    case TBM_MSG_FAULT:
        stats.faults++;
        if (msg.source != (uint8_t)i || msg.code >= (uint16_t)TBM_FAULT_CODE_COUNT_) {
            fail(i, "FAULT with a wrong source or code");
        }
        break;
    case TBM_MSG_STATUS:
        if (msg.source != (uint8_t)i) {
            fail(i, "STATUS with another agent's identifier");
        }
        break;
    case TBM_MSG_TRIP:
        /* the node's own trip rule of Remark 1 (tbm_bus.h): a measured drive torque of the fuzzed
         * MEAS (or TPDO) above T_N trips its motor, on the node's own FAULT identifier */
        stats.faults++;
        if (msg.source != (uint8_t)i || msg.code != (uint16_t)TBM_FAULT_DRIVE_TORQUE ||
            (int)(msg.detail >> 8) >= cfg->params.n_motors || (msg.detail & 0xFFu) == (uint16_t)TBM_TRIP_NONE) {
            fail(i, "TRIP with a wrong source, code or detail");
        }
        break;
    case TBM_MSG_NONE:
    case TBM_MSG_SYNC:
    case TBM_MSG_MEAS:
    case TBM_MSG_CONFIG:
    case TBM_MSG_TYPE_COUNT_:
    default:
        fail(i, "the node sent a frame type only the supervisor sends");
        break;
    }
}

static void check_node(int i)
{
    const tbm_bus_node_t *n = &nodes[i];
    const tbm_agent_t *a = &agents[i];
    const tbm_agent_info_t *info = &cfg->info[i];
    const tbm_agent_state_t st = tbm_agent_state(a);
    tbm_real_t x[TBM_MAX_NX];
    int k;

    if ((unsigned)n->state >= (unsigned)TBM_BUS_STATE_COUNT_) {
        fail(i, "node state out of range");
    }
    if ((n->state == TBM_BUS_WAIT_UPSTREAM || n->state == TBM_BUS_WAIT_ROUND) &&
        (n->p < 1 || n->p > a->settings.max_iterations)) {
        fail(i, "iteration out of [1, p_max]");
    }
    if (n->out_count < 0 || n->out_count > TBM_BUS_OUTBOX) {
        fail(i, "outbox count out of range");
    }
    if (st == TBM_AGENT_NONE) {
        fail(i, "the agent lost its build");
    }
    for (k = 0; k < info->n_u; ++k) {
        if (!finite(n->U[k])) {
            fail(i, "non-finite value in the node's copy of the sequences");
        }
    }
    for (k = 0; k < info->n_own; ++k) {
        const int mot = info->own_motor[k];
        const tbm_real_t v = n->last_setpoint_Nm[k];
        /* a joining node holds where its drives are (tbm_bus.h): 0 for a fresh one */
        if (!finite(v) || (n->ev.sample_done && !n->ev.joined && (v < (tbm_real_t)info->T_min_Nm[mot] ||
                                                 v > (tbm_real_t)info->T_max_Nm[mot]))) {
            fail(i, "own setpoint non-finite or outside the limits before quantisation");
        }
    }
    if (st != TBM_AGENT_BUILT) {
        for (k = 0; k < info->n_motors; ++k) {
            const tbm_real_t v = n->applied_Nm[k];
            /* [0, T_max]: drives that a stop ramped down, or a joining node's (0 when fresh), are
             * below T_min, and the node commits what they apply (tbm_bus.h) */
            if (!finite(v) || v < (tbm_real_t)0 || v > (tbm_real_t)info->T_max_Nm[k]) {
                fail(i, "applied torque non-finite or outside the limits");
            }
        }
        for (k = 0; k < info->n_z; ++k) {
            const tbm_real_t z = a->sol.z[k];
            if (!finite(z) || z < cfg->lb[i][k] || z > cfg->ub[i][k]) {
                fprintf(stderr, "fuzz_bus: z[%d] = %.9g, box [%.9g, %.9g]\n", k, (double)z, (double)cfg->lb[i][k],
                        (double)cfg->ub[i][k]);
                fail(i, "the agent's sequence is non-finite or outside its QP box");
            }
        }
        if (tbm_agent_model_state(a, x) != TBM_OK) {
            fail(i, "model state not readable");
        }
        for (k = 0; k < info->n_x; ++k) {
            if (!finite(x[k])) {
                fail(i, "non-finite model state");
            }
        }
    }
}

static void bus_push(const tbm_can_frame_t *f, int from)
{
    if (busq_count == BUS_Q) {
        /* the bus is full: the oldest frame is lost (the nodes must cope with that too) */
        busq_head = (busq_head + 1) % BUS_Q;
        busq_count--;
    }
    busq[(busq_head + busq_count) % BUS_Q].f = *f;
    busq[(busq_head + busq_count) % BUS_Q].from = from;
    busq_count++;
}

static void after_call(int i, tbm_err_t err)
{
    tbm_bus_node_t *n = &nodes[i];
    const tbm_bus_events_t *ev = tbm_bus_events(n);
    tbm_can_frame_t f;
    if (err != TBM_OK) {
        fprintf(stderr, "fuzz_bus: %s\n", tbm_err_str(err));
        fail(i, "tbm_bus_on_frame / tbm_bus_poll returned an error");
    }
    if (ev->tx_dropped != 0 || n->dropped_tx != 0u) {
        fail(i, "the outbox overflowed");
    }
    if (ev->saturated != 0) {
        fail(i, "a SEQ or SETPOINT value left its frame's range (or was NaN)");
    }
    stats.solves += (unsigned long long)ev->solved;
    stats.samples_done += (unsigned long long)(ev->sample_done != 0);
    stats.samples_dropped += (unsigned long long)(ev->sample_dropped != 0);
    stats.config_faults += (unsigned long long)(ev->config_fault != 0);
    check_node(i);
    while (tbm_bus_pop(n, &f)) {
        check_output(i, &f);
        bus_push(&f, i);
    }
}

/* ---- delivery ------------------------------------------------------------------------------------ */

static void rec_byte(uint8_t b)
{
    if (rec_buf != NULL && rec_len < rec_cap) {
        rec_buf[rec_len++] = b;
    }
}

static void remember(const tbm_can_frame_t *f)
{
    hist[hist_next] = *f;
    hist_next = (hist_next + 1) % HIST;
    if (hist_count < HIST) {
        hist_count++;
    }
}

static void feed(int i, const tbm_can_frame_t *f)
{
    stats.frames++;
    after_call(i, tbm_bus_on_frame(&nodes[i], f, now_us));
}

/* f to every node in mask except `from` (-1: the supervisor or the input sent it). */
static void deliver(const tbm_can_frame_t *f, int from, unsigned mask)
{
    int i, k;
    if (rec_buf != NULL && mask == (1u << M) - 1u) {
        rec_byte((uint8_t)(FZ_OP_RAW | (f->fd ? 0x40u : 0u)));
        rec_byte((uint8_t)(f->id & 0xFFu));
        rec_byte((uint8_t)(f->id >> 8));
        rec_byte(f->len);
        for (k = 0; k < (int)f->len && k < TBM_CAN_MAX_LEN; ++k) {
            rec_byte(f->data[k]);
        }
        rec_byte((uint8_t)M); /* target: all */
    }
    remember(f);
    for (i = 0; i < M; ++i) {
        if (i != from && (mask & (1u << i)) != 0u) {
            feed(i, f);
        }
    }
}

static void deliver_all(const tbm_can_frame_t *f)
{
    deliver(f, -1, (1u << M) - 1u);
}

/* target byte: 0..M-1 one node, anything else all of them */
static unsigned target_mask(uint8_t b)
{
    const int t = (int)(b % (unsigned)(M + 1));
    return t < M ? 1u << t : (1u << M) - 1u;
}

/* A poll handles every timeout that is due: afterwards the node is idle or has time left (else a
 * port that sleeps until tbm_bus_next_deadline would spin). */
static void poll_node(int i)
{
    stats.polls++;
    after_call(i, tbm_bus_poll(&nodes[i], now_us));
    if (tbm_bus_next_deadline(&nodes[i], now_us) == 0u) {
        fail(i, "a timeout is still due right after tbm_bus_poll");
    }
}

static void poll_all(void)
{
    int i;
    for (i = 0; i < M; ++i) {
        poll_node(i);
    }
}

static void advance_clock(uint32_t dt_us)
{
    now_us += dt_us;
    if (rec_buf != NULL) {
        /* FZ_OP_TIME in ms (modifier 0x10); dt is a whole number of ms here */
        const uint32_t ms = dt_us / 1000u;
        rec_byte((uint8_t)(FZ_OP_TIME | 0x10u));
        rec_byte((uint8_t)(ms & 0xFFu));
        rec_byte((uint8_t)((ms >> 8) & 0xFFu));
    }
}

/* Deliver the nodes' frames until the bus is quiet (frames from node j lost where drop_mask has bit
 * j); returns frames moved. */
static int pump(unsigned drop_mask, int limit)
{
    int moved = 0;
    while (busq_count > 0 && moved < limit) {
        const tbm_can_frame_t f = busq[busq_head].f;
        const int from = busq[busq_head].from;
        busq_head = (busq_head + 1) % BUS_Q;
        busq_count--;
        moved++;
        if (from >= 0 && (drop_mask & (1u << from)) != 0u) {
            continue;
        }
        deliver(&f, from, (1u << M) - 1u);
    }
    return moved;
}

static int all_idle(void)
{
    int i;
    for (i = 0; i < M; ++i) {
        if (nodes[i].state != TBM_BUS_IDLE) {
            return 0;
        }
    }
    return 1;
}

/* Run the bus until every node is idle again, letting the clock run past the timeouts whenever
 * everybody waits (as the real nodes' deadlines would). */
static void settle(unsigned drop_mask)
{
    int guard;
    for (guard = 0; guard < SETTLE_GUARD; ++guard) {
        (void)pump(drop_mask, 4 * BUS_Q);
        if (all_idle() || guard == SETTLE_GUARD - 1) {
            break;
        }
        /* the resolved timeouts (the settings' 0 means derived from Ts) */
        advance_clock(nodes[0].set.step_timeout_us > nodes[0].set.meas_timeout_us ? nodes[0].set.step_timeout_us + 1000u
                                                                                   : nodes[0].set.meas_timeout_us + 1000u);
        poll_all();
    }
    /* Liveness: with no new SYNC, every wait ends by a timeout, so after 2 p_max + 1 of them (far
     * fewer than the guard) every node must be idle again. */
    if (!all_idle()) {
        fail(-1, "a node still waits although the clock ran past all its timeouts");
    }
}

/* ---- frames the harness builds ------------------------------------------------------------------- */

static void fix_crc(tbm_can_frame_t *f)
{
    if (f->len >= 1u && f->len <= TBM_CAN_MAX_LEN) {
        f->data[0] = tbm_proto_crc8(f->id, f->data, f->len);
    }
}

static void send_config(uint32_t hash)
{
    tbm_can_frame_t f;
    if (tbm_proto_pack_config(&sup_tx, sup_sample, hash, &f) == 1) {
        deliver_all(&f);
    }
}

static void send_sync(uint16_t sample, uint8_t flags, unsigned mask)
{
    tbm_can_frame_t f;
    if (tbm_proto_pack_sync(&sup_tx, sample, flags, &f) == 1) {
        sup_sample = sample;
        sup_synced = 1;
        deliver(&f, -1, mask);
    }
}

/* A measurement value: mostly near the plausible one v0, sometimes an extreme (the frame
 * saturates it, NaN is sent as 0). */
static tbm_real_t meas_value(uint8_t sel, double v0, double step)
{
    static const double special[] = {0.0, -0.0, 1e30, -1e30, 1e-30, 32.767, -32.768, 16383500.0, -16384000.0};
    if (sel < 0xE0u) {
        return (tbm_real_t)(v0 + ((double)sel - 112.0) * step);
    }
    sel = (uint8_t)(sel - 0xE0u);
    if (sel == 0u) {
        return (tbm_real_t)NAN;
    }
    if (sel == 1u) {
        return (tbm_real_t)INFINITY;
    }
    if (sel == 2u) {
        return (tbm_real_t)-INFINITY;
    }
    return (tbm_real_t)special[(sel - 3u) % (unsigned)(sizeof(special) / sizeof(special[0]))];
}

/* Measurements near the steady state of 4 rad/s against 90 kN m (per 4 motors): exact, or each
 * value chosen by one input byte (meas_value). */
static void make_meas(rd_t *r, int perturb, tbm_meas_t *m)
{
    const double w0 = 4.0;
    const double load = 90e3 * (double)cfg->params.n_motors / 4.0;
    int i;
    memset(m, 0, sizeof(*m));
    m->omega_m_rad_s = perturb ? meas_value(rd_u8(r), w0, 0.01) : (tbm_real_t)w0;
    m->omega_ref_rad_s = perturb ? meas_value(rd_u8(r), w0, 0.01) : (tbm_real_t)w0;
    m->load_Nm = perturb ? meas_value(rd_u8(r), load, 2000.0) : (tbm_real_t)load;
    for (i = 0; i < cfg->params.n_motors; ++i) {
        const double wp = w0 * cfg->omega_p_per_m[i];
        m->omega_p_rad_s[i] = perturb ? meas_value(rd_u8(r), wp, 0.02) : (tbm_real_t)wp;
    }
}

static int pack_meas(tbm_bus_kind_t kind, const tbm_meas_t *m, tbm_can_frame_t *frames)
{
    return tbm_proto_pack_meas(&sup_tx, kind, sup_sample, m, cfg->params.n_motors, frames, TBM_PROTO_MAX_FRAMES);
}

static tbm_bus_kind_t other_kind(tbm_bus_kind_t k)
{
    return k == TBM_BUS_FD ? TBM_BUS_CLASSIC : TBM_BUS_FD;
}

/* One sample as the supervisor runs it: CONFIG when due, SYNC, all MEAS frames, then the bus
 * until every node is done. The modifier bits lose a node's frames or restart the agents. */
static void op_sample(rd_t *r, uint8_t op)
{
    tbm_can_frame_t frames[TBM_PROTO_MAX_FRAMES];
    tbm_meas_t m;
    const uint8_t pb = rd_u8(r);
    const uint16_t k = sup_synced ? (uint16_t)(sup_sample + 1u) : 0u;
    int count, c;
    unsigned drop = 0u;
    if (!sup_synced || k % TBM_PROTO_CONFIG_PERIOD == 0u) {
        send_config(cfg->hash);
    }
    send_sync(k, (!sup_synced || (op & 0x10u) != 0u) ? TBM_SYNC_FLAG_RESET : 0u, (1u << M) - 1u);
    /* small drifts of the measurement so that the agents keep working */
    make_meas(r, 0, &m);
    m.omega_m_rad_s += (tbm_real_t)(((double)(pb & 0x0Fu) - 7.5) * 0.002);
    m.load_Nm += (tbm_real_t)(((double)(pb >> 4) - 7.5) * 5000.0);
    count = pack_meas(cfg->bs.kind, &m, frames);
    for (c = 0; c < count; ++c) {
        deliver_all(&frames[c]);
    }
    if ((op & 0x20u) != 0u) {
        drop = 1u << (pb % (unsigned)M); /* this node's frames are lost in this sample */
    }
    settle(drop);
}

static void op_raw(rd_t *r, uint8_t op)
{
    tbm_can_frame_t f;
    int k;
    const uint16_t id = rd_u16(r);
    uint8_t len = rd_u8(r);
    memset(&f, 0, sizeof(f));
    f.id = (op & 0x10u) != 0u ? (uint32_t)id : (uint32_t)(id & 0x7FFu);
    if ((op & 0x20u) == 0u) {
        len = (uint8_t)(len % (TBM_CAN_MAX_LEN + 1)); /* a length the frame can hold */
    }
    f.len = len;
    f.fd = (uint8_t)((op >> 6) & 1u);
    for (k = 0; k < (int)len && k < TBM_CAN_MAX_LEN; ++k) {
        f.data[k] = rd_u8(r);
    }
    {
        const unsigned mask = target_mask(rd_u8(r));
        if ((op & 0x80u) != 0u && f.id <= 0x7FFu && len >= 2u && len <= TBM_CAN_MAX_LEN) {
            /* the next alive counter the (first) target expects, and a valid CRC */
            int t = 0;
            while (((mask >> t) & 1u) == 0u) {
                ++t;
            }
            f.data[1] = (uint8_t)((f.data[1] & 0xF0u) | ((nodes[t].rx.last_counter[f.id] + 1u) & 0x0Fu));
            fix_crc(&f);
        }
        deliver(&f, -1, mask);
    }
}

static void op_time(rd_t *r, uint8_t op)
{
    uint32_t dt;
    if ((op & 0x20u) != 0u) {
        dt = rd_u32(r); /* any jump, wrapping the clock */
    } else {
        dt = (uint32_t)rd_u16(r) * ((op & 0x10u) != 0u ? 1000u : 16u);
    }
    now_us += dt;
    if ((op & 0x40u) != 0u) {
        poll_node((int)(rd_u8(r) % (unsigned)M));
    } else {
        poll_all();
    }
}

static void op_meas(rd_t *r, uint8_t op)
{
    tbm_can_frame_t frames[TBM_PROTO_MAX_FRAMES];
    tbm_meas_t m;
    const tbm_bus_kind_t kind = (op & 0x10u) != 0u ? other_kind(cfg->bs.kind) : cfg->bs.kind;
    int count, c, skip = -1;
    make_meas(r, 1, &m);
    count = pack_meas(kind, &m, frames);
    if ((op & 0x20u) != 0u && count > 0) {
        skip = (int)(rd_u8(r) % (unsigned)count);
    }
    for (c = 0; c < count; ++c) {
        const int idx = (op & 0x40u) != 0u ? count - 1 - c : c; /* reversed order */
        if (idx != skip) {
            deliver_all(&frames[idx]);
        }
    }
}

static void op_measraw(rd_t *r, uint8_t op)
{
    tbm_can_frame_t frames[TBM_PROTO_MAX_FRAMES];
    tbm_meas_t m;
    const tbm_bus_kind_t kind = (op & 0x10u) != 0u ? other_kind(cfg->bs.kind) : cfg->bs.kind;
    int count, c, k;
    make_meas(r, 0, &m);
    count = pack_meas(kind, &m, frames);
    for (c = 0; c < count; ++c) {
        /* the value bytes (4..) from the input: every raw value the signals can hold */
        for (k = 4; k < (int)frames[c].len; ++k) {
            frames[c].data[k] = rd_u8(r);
        }
        fix_crc(&frames[c]);
        deliver_all(&frames[c]);
    }
}

static void op_config(rd_t *r, uint8_t op)
{
    tbm_can_frame_t f;
    uint32_t hash = cfg->hash;
    if ((op & 0x10u) != 0u) {
        hash ^= rd_u32(r);
    }
    if (tbm_proto_pack_config(&sup_tx, sup_sample, hash, &f) != 1) {
        return;
    }
    if ((op & 0x20u) != 0u) {
        f.data[3] = rd_u8(r); /* the Version signal */
        fix_crc(&f);
    }
    deliver(&f, -1, (op & 0x40u) != 0u ? target_mask(rd_u8(r)) : (1u << M) - 1u);
}

static void op_pump(rd_t *r, uint8_t op)
{
    unsigned drop = 0u;
    if ((op & 0x10u) != 0u) {
        drop = rd_u8(r);
    }
    if ((op & 0x20u) != 0u && busq_count > 0) {
        /* corrupt one bit of the next frame in flight */
        tbm_can_frame_t *f = &busq[busq_head].f;
        const uint8_t pos = rd_u8(r);
        if (f->len > 0u) {
            f->data[(pos >> 3) % f->len] ^= (uint8_t)(1u << (pos & 7u));
        }
    }
    (void)pump(drop, (op & 0x40u) != 0u ? 1 + (int)rd_u8(r) : 4 * BUS_Q);
}

static void op_pump1(rd_t *r)
{
    const uint8_t maskb = rd_u8(r);
    if (busq_count > 0) {
        const tbm_can_frame_t f = busq[busq_head].f;
        const int from = busq[busq_head].from;
        busq_head = (busq_head + 1) % BUS_Q;
        busq_count--;
        deliver(&f, from, (unsigned)maskb & ((1u << M) - 1u));
    }
}

/* Node j babbles: a SEQ of any iteration, flags, sample and values, with a valid E2E protection
 * from j's own transmit state (so its counters stay consistent). */
static void op_forge(rd_t *r, uint8_t op)
{
    tbm_can_frame_t frames[TBM_PROTO_MAX_FRAMES];
    tbm_real_t z[TBM_MAX_NZ];
    const int j = (int)(rd_u8(r) % (unsigned)M);
    const int iteration = 1 + (int)(rd_u8(r) % 15u);
    const uint8_t flags = (uint8_t)(rd_u8(r) & 0xE0u);
    const uint16_t sample = (op & 0x10u) != 0u ? (uint16_t)rd_u8(r) : sup_sample;
    const tbm_bus_kind_t kind = (op & 0x40u) != 0u ? other_kind(cfg->bs.kind) : cfg->bs.kind;
    const int n_z = cfg->info[j].n_z;
    int k, count;
    for (k = 0; k < n_z; ++k) {
        if ((op & 0x20u) != 0u) {
            static const double special[] = {0.0, 1.0, 2.0, -1.0, 1e30, 0.5};
            const uint8_t s = rd_u8(r);
            z[k] = s == 0xFFu ? (tbm_real_t)NAN : (tbm_real_t)special[s % 6u];
        } else {
            z[k] = (tbm_real_t)((double)rd_u16(r) / 65535.0);
        }
    }
    count = tbm_proto_pack_seq(&nodes[j].tx, kind, j, sample, iteration, flags, z, n_z, frames, TBM_PROTO_MAX_FRAMES);
    for (k = 0; k < count; ++k) {
        (void)tbm_proto_decode(&obs_rx[j], &frames[k], nodes[j].sample, NULL); /* j's observer saw it */
        deliver(&frames[k], (op & 0x80u) != 0u ? -1 : j, (1u << M) - 1u);
    }
}

static void op_trip(rd_t *r, uint8_t op)
{
    tbm_can_frame_t f;
    const uint8_t code = rd_u8(r);
    const uint16_t detail = rd_u16(r);
    const int trip = (op & 0x20u) != 0u;
    if ((op & 0x10u) != 0u) {
        const int j = (int)(rd_u8(r) % (unsigned)M);
        if (tbm_proto_pack_fault(&nodes[j].tx, j, sup_sample, trip, (tbm_fault_t)(code % TBM_FAULT_CODE_COUNT_), detail,
                                 &f) == 1) {
            (void)tbm_proto_decode(&obs_rx[j], &f, nodes[j].sample, NULL);
            deliver(&f, j, (1u << M) - 1u);
        }
    } else if (tbm_proto_pack_fault(&sup_tx, 0xFF, sup_sample, 1, (tbm_fault_t)(code % TBM_FAULT_CODE_COUNT_), detail,
                                    &f) == 1) {
        deliver_all(&f);
    }
}

static void op_history(rd_t *r, uint8_t op, int mutate)
{
    tbm_can_frame_t f;
    int k, flips;
    const uint8_t which = rd_u8(r);
    if (hist_count == 0) {
        return;
    }
    f = hist[(hist_next + HIST - 1 - (int)(which % (unsigned)hist_count)) % HIST];
    if (mutate) {
        flips = 1 + (int)((op >> 4) & 3u);
        for (k = 0; k < flips; ++k) {
            const uint8_t pos = rd_u8(r);
            if (f.len > 0u && f.len <= TBM_CAN_MAX_LEN) {
                f.data[(pos >> 3) % f.len] ^= (uint8_t)(1u << (pos & 7u));
            }
        }
        if ((op & 0x40u) != 0u) {
            fix_crc(&f);
        }
    }
    deliver(&f, -1, target_mask(rd_u8(r)));
}

/* ---- set-up ---------------------------------------------------------------------------------------- */

static void die(const char *what, int c, tbm_err_t err)
{
    fprintf(stderr, "fuzz_bus: set-up of configuration %d failed: %s: %s\n", c, what, tbm_err_str(err));
    abort();
}

static void setup_cfg(int c)
{
    const cfg_def_t *d = &CFG_DEFS[c];
    cfg_t *g = &cfgs[c];
    tbm_proto_tx_t tx;
    tbm_proto_rx_t rx;
    tbm_can_frame_t frames[TBM_PROTO_MAX_FRAMES];
    tbm_real_t v[TBM_MAX_MOTORS];
    tbm_msg_t msg;
    tbm_err_t err;
    int i, k, count;

    err = tbm_params_default(&g->params, d->n_motors);
    if (err != TBM_OK) {
        die("tbm_params_default", c, err);
    }
    if (d->t_min_1 > 0.0) {
        g->params.motor[1].T_min_Nm = d->t_min_1;
    }
    if (d->t_max_2 > 0.0) {
        g->params.motor[2].T_max_Nm = d->t_max_2;
    }
    err = tbm_agent_settings_default(&g->settings, d->n_motors, d->n_agents, d->mode);
    if (err != TBM_OK) {
        die("tbm_agent_settings_default", c, err);
    }
    if (d->p_max > 0) {
        g->settings.max_iterations = d->p_max;
    }
    g->M = g->settings.n_agents;
    if (g->M > MAX_NODES) {
        die("too many agents for the harness", c, TBM_ERR_SIZE);
    }
    tbm_bus_settings_default(&g->bs);
    g->bs.kind = d->kind;
    for (i = 0; i < g->M; ++i) {
        err = tbm_agent_init(&g->snapshot[i], &g->cache[i], i, &g->params, &g->settings, &build_scratch);
        if (err != TBM_OK) {
            die("tbm_agent_init", c, err);
        }
        err = tbm_agent_info(&g->snapshot[i], &g->info[i]);
        if (err != TBM_OK) {
            die("tbm_agent_info", c, err);
        }
        err = tbm_agent_last_qp(&g->snapshot[i], NULL, NULL, g->lb[i], g->ub[i]);
        if (err != TBM_OK) {
            die("tbm_agent_last_qp", c, err);
        }
    }
    err = tbm_agent_config_hash(&g->params, &g->settings, &g->hash);
    if (err != TBM_OK) {
        die("tbm_agent_config_hash", c, err);
    }
    g->hash = tbm_proto_config_hash(g->hash);
    err = tbm_model_build(&model_scratch, &g->params, g->settings.Ts_s, &model_work);
    if (err != TBM_OK) {
        die("tbm_model_build", c, err);
    }
    for (i = 0; i < d->n_motors; ++i) {
        g->omega_p_per_m[i] = model_scratch.i_m[i];
    }
    /* The limits as a SETPOINT frame carries them: the quantisation is monotonic, so any torque in
     * [T_min, T_max] arrives within [q(T_min), q(T_max)]. */
    for (k = 0; k < 2; ++k) {
        for (i = 0; i < d->n_motors; ++i) {
            v[i] = (tbm_real_t)(k == 0 ? g->params.motor[i].T_min_Nm : g->params.motor[i].T_max_Nm);
        }
        tbm_proto_tx_init(&tx);
        tbm_proto_rx_init(&rx);
        count = tbm_proto_pack_setpoint(&tx, TBM_BUS_FD, 0, 0, v, d->n_motors, frames, TBM_PROTO_MAX_FRAMES);
        if (count != 1 || tbm_proto_decode(&rx, &frames[0], 0, &msg) != TBM_RX_OK) {
            die("quantising the limits", c, TBM_ERR_SIZE);
        }
        for (i = 0; i < d->n_motors; ++i) {
            if (k == 0) {
                g->sp_lo[i] = msg.values[i];
            } else {
                g->sp_hi[i] = msg.values[i];
            }
        }
    }
}

static void print_stats_at_exit(void)
{
    fz_print_stats();
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    int c;
    (void)argc;
    (void)argv;
    if (initialised) {
        return 0;
    }
    for (c = 0; c < N_CFG; ++c) {
        setup_cfg(c);
    }
    initialised = 1;
    (void)clock_gettime(CLOCK_MONOTONIC, &t_start);
    (void)clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &cpu_start);
    (void)atexit(print_stats_at_exit);
    return 0;
}

static void reset_input(int c)
{
    int i;
    cfg_index = c;
    cfg = &cfgs[c];
    M = cfg->M;
    for (i = 0; i < M; ++i) {
        /* the agent as built: its cache is read-only after tbm_agent_init, the snapshot holds the rest */
        agents[i] = cfg->snapshot[i];
        if (tbm_bus_init(&nodes[i], &agents[i], &cfg->bs) != TBM_OK) {
            die("tbm_bus_init", c, TBM_ERR_STATE);
        }
        tbm_proto_rx_init(&obs_rx[i]);
    }
    tbm_proto_tx_init(&sup_tx);
    sup_sample = 0u;
    sup_synced = 0;
    now_us = 1000u;
    busq_head = 0;
    busq_count = 0;
    hist_count = 0;
    hist_next = 0;
    {
        /* the supervisor's NMT start (CANopen profile): a pre-operational node takes no PDO, so
         * without it no input would reach a sample; an input may still stop or reset the nodes */
        tbm_can_frame_t start;
        if (tbm_canopen_pack_nmt((uint8_t)TBM_CO_NMT_START, 0, &start) != 1) {
            die("tbm_canopen_pack_nmt", c, TBM_ERR_STATE);
        }
        for (i = 0; i < M; ++i) {
            after_call(i, tbm_bus_on_frame(&nodes[i], &start, now_us));
        }
        busq_head = 0;
        busq_count = 0;
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    rd_t r;
    if (!initialised) {
        (void)LLVMFuzzerInitialize(NULL, NULL);
    }
    r.p = data;
    r.n = size;
    r.i = 0u;
    stats.inputs++;
    reset_input((int)(rd_u8(&r) % (unsigned)N_CFG));
    rec_byte((uint8_t)cfg_index);
    while (rd_more(&r)) {
        const uint8_t op = rd_u8(&r);
        switch (op & 0x0Fu) {
        case FZ_OP_RAW:
            op_raw(&r, op);
            break;
        case FZ_OP_TIME:
            op_time(&r, op);
            break;
        case FZ_OP_SYNC: {
            const uint16_t k = (op & 0x10u) != 0u ? rd_u16(&r) : (uint16_t)(sup_sample + (sup_synced ? 1u : 0u));
            const unsigned mask = (op & 0x40u) != 0u ? target_mask(rd_u8(&r)) : (1u << M) - 1u;
            send_sync(k, (op & 0x20u) != 0u ? TBM_SYNC_FLAG_RESET : 0u, mask);
            break;
        }
        case FZ_OP_MEAS:
            op_meas(&r, op);
            break;
        case FZ_OP_CONFIG:
            op_config(&r, op);
            break;
        case FZ_OP_PUMP:
            op_pump(&r, op);
            break;
        case FZ_OP_PUMP1:
            op_pump1(&r);
            break;
        case FZ_OP_FORGE:
            op_forge(&r, op);
            break;
        case FZ_OP_MEASRAW:
            op_measraw(&r, op);
            break;
        case FZ_OP_TRIP:
            op_trip(&r, op);
            break;
        case FZ_OP_MUTATE:
            op_history(&r, op, 1);
            break;
        case FZ_OP_REPLAY:
            op_history(&r, op, 0);
            break;
        default:
            op_sample(&r, op);
            break;
        }
    }
    return 0;
}

/* ---- reporting ----------------------------------------------------------------------------------- */

int fz_config_count(void)
{
    return N_CFG;
}

const char *fz_config_name(int c)
{
    return c >= 0 && c < N_CFG ? CFG_DEFS[c].name : "?";
}

void fz_config_sizes(int c, int *n_motors, int *n_z0)
{
    const int ok = c >= 0 && c < N_CFG;
    *n_motors = ok ? cfgs[c].params.n_motors : 0;
    *n_z0 = ok ? cfgs[c].info[0].n_z : 0;
}

const fz_stats_t *fz_stats(void)
{
    return &stats;
}

static double since(clockid_t clk, const struct timespec *t0)
{
    struct timespec t;
    (void)clock_gettime(clk, &t);
    return (double)(t.tv_sec - t0->tv_sec) + 1e-9 * (double)(t.tv_nsec - t0->tv_nsec);
}

void fz_print_stats(void)
{
    /* The rate per CPU second is what the harness and the node cost; the wall-clock rate also
     * depends on what else the machine runs. */
    const double wall = since(CLOCK_MONOTONIC, &t_start);
    const double cpu = since(CLOCK_PROCESS_CPUTIME_ID, &cpu_start);
    fprintf(stderr,
            "fuzz_bus (%s): %llu inputs, %llu frames into tbm_bus_on_frame: %.0f frames per CPU second (%.1f s CPU, "
            "%.1f s wall, %.0f frames/s wall); %llu polls, %llu QP solves, %llu samples with setpoints, %llu dropped, "
            "%llu setpoint values checked, %llu FAULT frames, %llu CONFIG mismatches; every check held\n",
            PRECISION, stats.inputs, stats.frames, cpu > 0.0 ? (double)stats.frames / cpu : 0.0, cpu, wall,
            wall > 0.0 ? (double)stats.frames / wall : 0.0, stats.polls, stats.solves, stats.samples_done,
            stats.samples_dropped, stats.setpoints, stats.faults, stats.config_faults);
}

void fz_record_start(uint8_t *buf, size_t cap)
{
    rec_buf = buf;
    rec_cap = cap;
    rec_len = 0u;
}

size_t fz_record_stop(void)
{
    const size_t n = rec_len;
    rec_buf = NULL;
    rec_cap = 0u;
    rec_len = 0u;
    return n;
}
