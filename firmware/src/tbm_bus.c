/* SPDX-License-Identifier: Apache-2.0 */
/* Algorithm 1 over CAN: the sequencing state machine of one agent node. */
#include <math.h>
#include <string.h>
#include "tbm/tbm_bus.h"

static uint8_t sat8(uint32_t v)
{
    return v > 255u ? (uint8_t)255u : (uint8_t)v;
}

static void inc8(uint8_t *c)
{
    if (*c < 255u) {
        ++*c;
    }
}

static uint32_t elapsed(uint32_t now_us, uint32_t since_us)
{
    return (uint32_t)(now_us - since_us); /* wraps correctly */
}

static int n_agents(const tbm_bus_node_t *n)
{
    return n->info.n_agents;
}

static int own_id(const tbm_bus_node_t *n)
{
    return n->info.id;
}

static int exchanges(const tbm_bus_node_t *n)
{
    return n->agent->settings.mode != TBM_MODE_DECENTRALIZED && n_agents(n) > 1;
}

static int slice_len(const tbm_bus_node_t *n, int j)
{
    return n->info.agent_offset[j + 1] - n->info.agent_offset[j];
}

/* The STATUS period, samples (at least 1: the settings check keeps it in 1..100). */
static uint32_t status_period(const tbm_bus_node_t *n)
{
    const int p = n->agent->settings.status_period;
    return p > 1 ? (uint32_t)p : 1u;
}

/* seq_aggregate: the sequences travel as first block + block means (tbm_proto_seq_aggregate). */
static int aggregated(const tbm_bus_node_t *n)
{
    return n->agent->settings.seq_aggregate != 0;
}

/* Values of agent j's sequence on the bus. */
static int wire_len(const tbm_bus_node_t *n, int j)
{
    const int len = slice_len(n, j);
    return aggregated(n) ? tbm_proto_seq_values(len / n->info.n_blocks, n->info.n_blocks, 1) : len;
}

/* Agent j's received sequence (rxbuf, as sent) into U. */
static void take_seq(tbm_bus_node_t *n, int j)
{
    const int off = n->info.agent_offset[j];
    if (aggregated(n)) {
        (void)tbm_proto_seq_expand(n->rxbuf + off, slice_len(n, j) / n->info.n_blocks, n->info.n_blocks, n->U + off);
    } else {
        memcpy(n->U + off, n->rxbuf + off, (size_t)slice_len(n, j) * sizeof(tbm_real_t));
    }
}

/* The own sequence z of iteration p as SEQ frames; returns the frames or -1. */
static int pack_own_seq(tbm_bus_node_t *n, int p, uint8_t flags, const tbm_real_t *z, tbm_can_frame_t *frames)
{
    tbm_real_t v[TBM_MAX_NZ];
    const tbm_real_t *src = z;
    int count = n->info.n_z;
    if (aggregated(n)) {
        count = tbm_proto_seq_aggregate(z, n->info.n_own, n->info.n_blocks, v);
        src = v;
    }
    return tbm_proto_pack_seq(&n->tx, n->set.kind, own_id(n), n->sample, p, flags, src, count, frames,
                              TBM_PROTO_MAX_FRAMES);
}

static void put_out(tbm_bus_node_t *n, const tbm_can_frame_t *frames, int count)
{
    int i;
    for (i = 0; i < count; ++i) {
        if (n->out_count >= TBM_BUS_OUTBOX) {
            n->dropped_tx++;
            n->ev.tx_dropped++;
            continue;
        }
        n->outbox[(n->out_head + n->out_count) % TBM_BUS_OUTBOX] = frames[i];
        n->out_count++;
    }
}

static int operational(const tbm_bus_node_t *n)
{
    return n->nmt.state == (uint8_t)TBM_NMT_OPERATIONAL;
}

/* The protocol's frames are PDOs: sent only while operational (CiA 301), else not at all (they
 * are not counted as dropped: nothing was meant to go out). */
static void queue(tbm_bus_node_t *n, const tbm_can_frame_t *frames, int count)
{
    if (operational(n)) {
        put_out(n, frames, count);
    }
}

/* EMCY of a fault or trip (CANopen, pre-operational and operational). */
static void send_emcy(tbm_bus_node_t *n, tbm_fault_t code, int trip, uint16_t detail)
{
    tbm_can_frame_t f;
    if (n->canopen && (n->nmt.state == (uint8_t)TBM_NMT_OPERATIONAL || n->nmt.state == (uint8_t)TBM_NMT_PRE_OPERATIONAL) &&
        tbm_canopen_pack_emcy((int)n->nmt.node_id, code, trip, detail, &f) == 1) {
        put_out(n, &f, 1);
    }
}

static void send_fault(tbm_bus_node_t *n, tbm_fault_t code, uint16_t detail)
{
    tbm_can_frame_t f;
    if (tbm_proto_pack_fault(&n->tx, own_id(n), n->sample, 0, code, detail, &f) == 1) {
        queue(n, &f, 1);
        inc8(&n->status.faults);
    }
    send_emcy(n, code, 0, detail);
}

/* Boot-up (CANopen): initialising -> pre-operational, the boot-up message queued. LEGACY: always
 * operational. */
static void boot(tbm_bus_node_t *n)
{
    tbm_can_frame_t f;
    if (!n->canopen) {
        n->nmt.state = (uint8_t)TBM_NMT_OPERATIONAL;
        return;
    }
    tbm_nmt_init(&n->nmt, tbm_canopen_node_id(&n->tx.plan, own_id(n)));
    if (tbm_canopen_pack_bootup((int)n->nmt.node_id, &f) == 1) {
        put_out(n, &f, 1);
    }
    tbm_nmt_booted(&n->nmt);
}

/* A fault episode of own drive i that began: FAULT DRIVE (detail: motor << 8 | reason), once. */
static void drive_faults(tbm_bus_node_t *n, int i)
{
    tbm_cia402_fault_t why;
    if (tbm_cia402_take_fault(&n->drive[i], &why)) {
        const int m = n->info.own_motor[i];
        send_fault(n, TBM_FAULT_DRIVE, (uint16_t)(((uint32_t)m << 8) | (uint32_t)why));
        n->ev.drive_fault = m + 1;
    }
}

/* The own setpoints (N m, own-motor order) to the drives: one SETPOINT group (native), or one
 * RPDO1 per own drive (cia402; a sample passes for the drive's TPDO timeout). Counts the values
 * clamped. Returns the frames queued, -1 if the group does not fit in TBM_PROTO_MAX_FRAMES. */
static int send_setpoints(tbm_bus_node_t *n, const tbm_real_t *own)
{
    tbm_can_frame_t frames[TBM_PROTO_MAX_FRAMES];
    int i, count;
    if (n->cia402) {
        for (i = 0; i < n->info.n_own; ++i) {
            tbm_cia402_drive_t *d = &n->drive[i];
            const uint32_t sat0 = d->saturated;
            tbm_cia402_tick(d);
            drive_faults(n, i);
            if (tbm_cia402_pack_rpdo(d, own[i], 1, &frames[0]) == 1) {
                queue(n, frames, 1);
            }
            n->ev.saturated += (int)(d->saturated - sat0);
        }
        return n->info.n_own;
    }
    {
        const uint32_t sat0 = n->tx.saturated;
        count = tbm_proto_pack_setpoint(&n->tx, n->set.kind, own_id(n), n->sample, own, n->info.n_own, frames,
                                        TBM_PROTO_MAX_FRAMES);
        if (count > 0) {
            queue(n, frames, count);
        }
        n->ev.saturated += (int)(n->tx.saturated - sat0);
    }
    return count;
}

/* The own motors' CiA 402 drives (setting drives = cia402): node-ID base + motor index, rated
 * torque from the setting (mN m), the motor's limits with 0 in them (a stop ramps to 0 even
 * below T_min). */
static tbm_err_t init_drives(tbm_bus_node_t *n)
{
    const tbm_agent_settings_t *st = &n->agent->settings;
    /* the plan's drives: tbm_idplan_set_drives checked their node-IDs against the nodes' and the PDOs */
    const int base = (int)n->tx.plan.drive_node_id;
    const int mnm = st->drive_rated_torque_mNm > 0 ? st->drive_rated_torque_mNm : TBM_CIA402_RATED_DEFAULT_MNM;
    const tbm_real_t rated = (tbm_real_t)mnm / (tbm_real_t)1000;
    int i;
    if (n->tx.plan.n_drives == 0u) {
        return TBM_OK; /* native drives */
    }
    n->cia402 = 1u;
    for (i = 0; i < n->info.n_own; ++i) {
        const int m = n->info.own_motor[i];
        const tbm_real_t lo = n->info.T_min_Nm[m] < (tbm_real_t)0 ? n->info.T_min_Nm[m] : (tbm_real_t)0;
        const tbm_err_t err = tbm_cia402_drive_init(&n->drive[i], base + m, rated, lo, n->info.T_max_Nm[m]);
        if (err != TBM_OK) {
            return err;
        }
    }
    return TBM_OK;
}

/* The trip rule on the own motors: the design's T_N for each, their setpoint limits. */
static tbm_err_t init_rule(tbm_bus_node_t *n)
{
    tbm_real_t tmax[TBM_MAX_MOTORS];
    int i;
    for (i = 0; i < n->info.n_own; ++i) {
        tmax[i] = n->info.T_max_Nm[n->info.own_motor[i]];
        n->meas_torque_Nm[i] = (tbm_real_t)NAN; /* no MEAS yet: nothing measured */
    }
    tbm_superv_init(&n->rule);
    return tbm_superv_config_init(&n->rule_cfg, n->info.n_own, tmax);
}

void tbm_bus_settings_default(tbm_bus_settings_t *s)
{
    if (s == NULL) {
        return;
    }
    s->kind = TBM_BUS_CLASSIC;
    s->meas_timeout_us = 0u;
    s->step_timeout_us = 0u;
    s->sync_period_us = 0u;
    s->sync_watchdog = TBM_BUS_SYNC_WATCHDOG_DEFAULT;
    s->stop_time_us = TBM_BUS_STOP_TIME_DEFAULT_US;
}

/* The settings with every 0 resolved (tbm_bus.h, "Timing"); TBM_ERR_SETTING for a value out of
 * range, TBM_ERR_TIMING for timeouts that cannot end a sample before the next SYNC. Integer us:
 * the node does no double arithmetic (Ts comes in us from tbm_agent_info). */
static tbm_err_t resolve_timing(const tbm_agent_t *agent, const tbm_agent_info_t *info, const tbm_bus_settings_t *s,
                                tbm_bus_settings_t *out)
{
    const uint32_t p_max = (uint32_t)agent->settings.max_iterations;
    const uint32_t m = (uint32_t)info->n_agents;
    const int exch = agent->settings.mode != TBM_MODE_DECENTRALIZED && info->n_agents > 1;
    uint32_t period = s->sync_period_us;
    uint64_t need;
    *out = *s;
    if (period == 0u) {
        period = info->Ts_us; /* rounded by tbm_agent_init: no double arithmetic on the MCU */
    }
    if (period < TBM_BUS_TIMEOUT_MIN_US || period > TBM_BUS_TIMEOUT_MAX_US ||
        s->meas_timeout_us > TBM_BUS_TIMEOUT_MAX_US || s->step_timeout_us > TBM_BUS_TIMEOUT_MAX_US ||
        s->sync_watchdog < 1u || s->sync_watchdog > TBM_BUS_SYNC_WATCHDOG_MAX ||
        s->stop_time_us < TBM_BUS_TIMEOUT_MIN_US || s->stop_time_us > TBM_BUS_TIMEOUT_MAX_US ||
        (uint64_t)s->sync_watchdog * period > 0x7FFFFFFFu) {
        return TBM_ERR_SETTING;
    }
    out->sync_period_us = period;
    if (out->meas_timeout_us == 0u) {
        out->meas_timeout_us = period / 4u > 0u ? period / 4u : 1u;
    }
    if (out->step_timeout_us == 0u) {
        const uint32_t st = period / (2u * p_max * m);
        out->step_timeout_us = st > 0u ? st : 1u;
    }
    need = (uint64_t)out->meas_timeout_us + (exch ? 2u * (uint64_t)p_max * out->step_timeout_us : 0u);
    if (need > (uint64_t)period) {
        return TBM_ERR_TIMING;
    }
    return TBM_OK;
}

tbm_err_t tbm_bus_init(tbm_bus_node_t *node, tbm_agent_t *agent, const tbm_bus_settings_t *s)
{
    tbm_agent_info_t info;
    tbm_bus_settings_t set;
    tbm_idplan_t plan;
    tbm_err_t err;
    if (node == NULL || agent == NULL || s == NULL) {
        return TBM_ERR_NULL;
    }
    err = tbm_agent_info(agent, &info);
    if (err != TBM_OK) {
        return err;
    }
    if (info.n_agents > TBM_BUS_MAX_AGENTS) {
        return TBM_ERR_SIZE;
    }
    /* p_max: the SEQ frame carries the iteration in 4 bits (the setting's bus_max in the schema;
     * an integer test here, so that the node does no double arithmetic on a single-precision MCU) */
    if (agent->settings.max_iterations > TBM_PROTO_MAX_ITERATIONS) {
        return TBM_ERR_SETTING;
    }
    if ((unsigned)s->kind > (unsigned)TBM_BUS_FD) {
        return TBM_ERR_SETTING;
    }
    err = resolve_timing(agent, &info, s, &set);
    if (err != TBM_OK) {
        return err;
    }
    err = tbm_idplan_init(&plan, &agent->settings, s->kind, info.n_agents);
    if (err == TBM_OK) {
        err = tbm_idplan_set_drives(&plan, &agent->settings, info.n_motors); /* the drives' node-IDs and PDOs */
    }
    if (err != TBM_OK) {
        return err == TBM_ERR_SIZE ? TBM_ERR_SIZE : TBM_ERR_SETTING;
    }
    {
        /* every agent's sequence must fit the SEQ chunks of this bus kind */
        int j;
        const int agg = agent->settings.seq_aggregate != 0;
        if (agg && agent->settings.mode != TBM_MODE_DECENTRALIZED && info.n_agents > 1 &&
            !tbm_agent_coupling_by_blocks(agent)) {
            return TBM_ERR_SETTING; /* the means would not carry what this agent's prediction uses */
        }
        for (j = 0; j < info.n_agents; ++j) {
            const int slice = info.agent_offset[j + 1] - info.agent_offset[j];
            const int len = agg ? tbm_proto_seq_values(slice / info.n_blocks, info.n_blocks, 1) : slice;
            const int frames = tbm_proto_frames_needed(s->kind, TBM_MSG_SEQ, len);
            if (frames < 1 || frames > TBM_PROTO_SEQ_MAX_CHUNKS || frames > TBM_PROTO_MAX_FRAMES) {
                return TBM_ERR_SIZE;
            }
        }
    }
    {
        /* a setpoint the frame cannot carry would reach the drives clamped */
        tbm_real_t lo, hi;
        int i;
        tbm_proto_setpoint_range(&lo, &hi);
        for (i = 0; i < info.n_motors; ++i) {
            if (info.T_min_Nm[i] < lo || info.T_max_Nm[i] > hi) {
                return TBM_ERR_LIMITS;
            }
        }
    }
    memset(node, 0, sizeof(*node));
    node->agent = agent;
    node->info = info;
    node->config_hash = tbm_proto_config_hash(info.config_hash);
    node->config = TBM_BUS_CONFIG_UNKNOWN;
    node->set = set;
    node->watchdog_us = set.sync_watchdog * set.sync_period_us;
    tbm_proto_tx_init(&node->tx);
    tbm_proto_rx_init(&node->rx);
    tbm_proto_tx_set_plan(&node->tx, &plan);
    tbm_proto_rx_set_plan(&node->rx, &plan);
    node->canopen = (uint8_t)(plan.profile == (uint8_t)TBM_CAN_PROFILE_CANOPEN);
    node->state = TBM_BUS_IDLE;
    node->status.mode = (uint8_t)agent->settings.mode;
    err = init_rule(node);
    if (err != TBM_OK) {
        return err;
    }
    err = init_drives(node);
    if (err != TBM_OK) {
        return err;
    }
    boot(node);
    return TBM_OK;
}

static void drop_sample(tbm_bus_node_t *n);

/* Leaving operational: no sample in progress, no numbering (the next SYNC joins bumplessly). */
static void leave_operational(tbm_bus_node_t *n)
{
    if (n->state != TBM_BUS_IDLE) {
        drop_sample(n);
    }
    n->have_sync = 0;
    n->listen = 0u;
}

/* An NMT command for this node (CANopen). */
static void on_nmt(tbm_bus_node_t *n, const tbm_can_frame_t *f)
{
    const int was_op = operational(n);
    const int cs = tbm_nmt_on_frame(&n->nmt, f);
    if (cs == (int)TBM_CO_NMT_RESET_NODE) {
        /* the node as tbm_bus_init left it; the agent object keeps its state and the node joins */
        tbm_agent_t *agent = n->agent;
        tbm_agent_info_t info;
        tbm_bus_settings_t set;
        tbm_idplan_t plan;
        const uint32_t hash = n->config_hash;
        /* a latched trip survives the reset: only a RESET frame with a reason ends it (docs/safety.md);
         * so do the trip rule's rated torques and latched causes */
        tbm_superv_config_t rule_cfg;
        tbm_superv_t rule;
        const uint8_t stop = n->stop;
        const uint16_t trip_code = n->trip_code;
        const uint32_t stop_start_us = n->stop_start_us;
        const uint32_t stop_sent_us = n->stop_sent_us;
        tbm_real_t stop_from_Nm[TBM_MAX_MOTORS];
        memcpy(stop_from_Nm, n->stop_from_Nm, sizeof(stop_from_Nm));
        rule_cfg = n->rule_cfg;
        rule = n->rule;
        info = n->info;
        set = n->set;
        plan = n->tx.plan;
        memset(n, 0, sizeof(*n));
        n->agent = agent;
        n->info = info;
        n->set = set;
        n->config_hash = hash;
        n->config = TBM_BUS_CONFIG_UNKNOWN;
        n->watchdog_us = set.sync_watchdog * set.sync_period_us;
        tbm_proto_tx_init(&n->tx);
        tbm_proto_rx_init(&n->rx);
        tbm_proto_tx_set_plan(&n->tx, &plan);
        tbm_proto_rx_set_plan(&n->rx, &plan);
        n->canopen = 1u;
        n->state = TBM_BUS_IDLE;
        n->status.mode = (uint8_t)agent->settings.mode;
        (void)init_drives(n); /* it succeeded in tbm_bus_init with the same plan */
        n->rule_cfg = rule_cfg;
        n->rule = rule;
        if (stop == (uint8_t)TBM_BUS_STOP_TRIP) {
            n->stop = stop;
            n->trip_code = trip_code;
            n->stop_start_us = stop_start_us;
            n->stop_sent_us = stop_sent_us;
            memcpy(n->stop_from_Nm, stop_from_Nm, sizeof(stop_from_Nm));
        }
        boot(n);
    } else if (cs == (int)TBM_CO_NMT_RESET_COMM) {
        tbm_idplan_t plan;
        plan = n->tx.plan;
        leave_operational(n);
        tbm_proto_tx_init(&n->tx);
        tbm_proto_rx_init(&n->rx);
        tbm_proto_tx_set_plan(&n->tx, &plan);
        tbm_proto_rx_set_plan(&n->rx, &plan);
        n->config = TBM_BUS_CONFIG_UNKNOWN;
        boot(n);
    } else if (was_op && !operational(n)) {
        leave_operational(n);
    } else {
        /* entered operational, or no change */
    }
}

/* The heartbeat (CANopen): every heartbeat_ms from the first call with a time on. */
static void heartbeat(tbm_bus_node_t *n, uint32_t now_us)
{
    const uint32_t period_us = (uint32_t)n->tx.plan.heartbeat_ms * 1000u;
    tbm_can_frame_t f;
    if (!n->canopen || period_us == 0u) {
        return;
    }
    if (!n->hb_armed) {
        n->hb_armed = 1u;
        n->hb_last_us = now_us;
        return;
    }
    if (elapsed(now_us, n->hb_last_us) >= period_us &&
        tbm_canopen_pack_heartbeat((int)n->nmt.node_id, (tbm_nmt_state_t)n->nmt.state, &f) == 1) {
        put_out(n, &f, 1);
        n->hb_last_us = now_us;
    }
}

/* Sequences the agent needs before solving iteration p. */
static int ready_to_solve(const tbm_bus_node_t *n)
{
    const int me = own_id(n);
    int j;
    if (!exchanges(n)) {
        return 1;
    }
    for (j = 0; j < n_agents(n); ++j) {
        int need;
        if (j == me || n->absent[j]) {
            continue; /* a silent agent is not waited for */
        }
        if (n->agent->settings.mode == TBM_MODE_SEQUENTIAL && j < me) {
            need = n->p;         /* upstream: this iteration */
        } else {
            need = n->p - 1;     /* downstream (sequential) or everyone (parallel): the previous one */
        }
        if ((int)n->seq_iter[j] < need) {
            return 0;
        }
    }
    return 1;
}

static int round_complete(const tbm_bus_node_t *n)
{
    int j;
    if (!exchanges(n)) {
        return 1;
    }
    for (j = 0; j < n_agents(n); ++j) {
        if ((int)n->seq_iter[j] < n->p && !n->absent[j]) {
            return 0;
        }
    }
    return 1;
}

static int all_converged(const tbm_bus_node_t *n)
{
    int j;
    if (!exchanges(n)) {
        return n->own_conv;
    }
    for (j = 0; j < n_agents(n); ++j) {
        if (!n->seq_conv[j] && !n->absent[j]) {
            return 0;
        }
    }
    return 1;
}

static tbm_err_t solve_and_send(tbm_bus_node_t *n, uint32_t now_us)
{
    tbm_agent_t *a = n->agent;
    const int me = own_id(n);
    tbm_can_frame_t frames[TBM_PROTO_MAX_FRAMES];
    tbm_err_t err;

    err = tbm_agent_iterate(a, n->U, n->U + n->info.offset);
    if (err != TBM_OK) {
        return err;
    }
    n->ev.solved++;
    n->own_conv = (uint8_t)(a->sol.delta_Nm <= n->info.conv_tol_Nm);
    if (a->sol.qp_status == TBM_QP_NONFINITE) {
        send_fault(n, TBM_FAULT_QP_NONFINITE, (uint16_t)n->p);
    }
    n->seq_iter[me] = (uint8_t)n->p;
    n->seq_conv[me] = n->own_conv;
    if (exchanges(n)) {
        uint8_t flags = 0u;
        int count;
        if (n->own_conv) {
            flags |= TBM_SEQ_FLAG_CONVERGED;
        }
        if (n->substituted) {
            flags |= TBM_SEQ_FLAG_SUBSTITUTED;
        }
        if (n->p >= a->settings.max_iterations) {
            flags |= TBM_SEQ_FLAG_FINAL;
        }
        const uint32_t sat0 = n->tx.saturated;
        count = pack_own_seq(n, n->p, flags, a->sol.z, frames);
        if (count < 0) {
            return TBM_ERR_SIZE;
        }
        n->ev.saturated += (int)(n->tx.saturated - sat0);
        queue(n, frames, count);
    }
    n->substituted = 0;
    n->state = TBM_BUS_WAIT_ROUND;
    n->wait_start_us = now_us;
    return TBM_OK;
}

/* Setpoints of a stop: the own setpoints when it began, ramped linearly to 0 within stop_time_us,
 * then 0; one SETPOINT group, sent now. */
static void send_stop_setpoints(tbm_bus_node_t *n, uint32_t now_us)
{
    const uint32_t t = elapsed(now_us, n->stop_start_us);
    const tbm_real_t left = t >= n->set.stop_time_us
                                ? (tbm_real_t)0
                                : (tbm_real_t)1 - (tbm_real_t)t / (tbm_real_t)n->set.stop_time_us;
    int i;
    for (i = 0; i < n->info.n_own; ++i) {
        const tbm_real_t v = n->stop_from_Nm[i] * left;
        n->last_setpoint_Nm[i] = v > (tbm_real_t)0 ? v : (tbm_real_t)0;
    }
    (void)send_setpoints(n, n->last_setpoint_Nm);
    n->stop_sent_us = now_us;
    n->ev.stop_setpoints = 1;
}


/* Begin a stop (or turn a safe stop into a latched trip, which keeps the ramp going). */
static void enter_stop(tbm_bus_node_t *n, tbm_bus_stop_t why, uint32_t now_us)
{
    int i;
    if (n->stop != (uint8_t)TBM_BUS_STOP_NONE) {
        if (why == TBM_BUS_STOP_TRIP) {
            n->stop = (uint8_t)TBM_BUS_STOP_TRIP;
        }
        return;
    }
    if (n->state != TBM_BUS_IDLE) {
        drop_sample(n);
    }
    n->stop = (uint8_t)why;
    n->ev.stop_started = (int)why;
    for (i = 0; i < n->info.n_own; ++i) {
        n->stop_from_Nm[i] = n->last_setpoint_Nm[i];
    }
    n->stop_start_us = now_us;
    send_stop_setpoints(n, now_us);
}

static tbm_err_t finish_sample(tbm_bus_node_t *n)
{
    tbm_agent_t *a = n->agent;
    tbm_real_t own[TBM_MAX_MOTORS];
    tbm_real_t applied[TBM_MAX_MOTORS];
    tbm_can_frame_t frames[TBM_PROTO_MAX_FRAMES];
    int i;
    uint32_t sat;
    tbm_err_t err;

    err = tbm_agent_first_torques(a, own);
    if (err != TBM_OK) {
        return err;
    }
    if (send_setpoints(n, own) < 0) {
        return TBM_ERR_SIZE;
    }
    /* Applied torques of every motor: own exact, the others' from the first block of their
     * last sequence (what their drives receive, up to the setpoint quantisation). */
    err = tbm_agent_applied_torques(a, n->U, applied);
    if (err != TBM_OK) {
        return err;
    }
    for (i = 0; i < n->info.n_own; ++i) {
        n->last_setpoint_Nm[i] = own[i];
    }
    for (i = 0; i < (int)n->cia402 * n->info.n_own; ++i) {
        /* a CiA 402 drive that refused the target torque (not in Operation enabled: the walk there,
         * a fault) applies none: the model commits 0 for it, not the torque it was offered */
        if (n->drive[i].target_pm_sent == 0u) {
            applied[n->info.own_motor[i]] = (tbm_real_t)0;
        }
    }
    memcpy(n->applied_Nm, applied, (size_t)n->info.n_motors * sizeof(tbm_real_t));
    err = tbm_agent_commit(a, applied);
    if (err != TBM_OK) {
        return err;
    }
    n->status.iterations_used = (uint8_t)n->p;
    n->status.converged = (uint8_t)all_converged(n);
    n->status.conv_residual_Nm = a->sol.delta_Nm;
    n->status.qp_residual = a->sol.qp_residual;
    n->status.compute_us = n->compute_us;
    n->status.compute_count = n->compute_count;
    for (i = 1; i < (int)TBM_RX_CLASS_COUNT_; ++i) {
        n->status.rejects[i] = sat8(n->rx.rejects[i]);
    }
    sat = n->tx.saturated;
    for (i = 0; i < (int)n->cia402 * n->info.n_own; ++i) {
        sat += n->drive[i].saturated; /* the RPDOs' clamped target torques */
    }
    n->status.saturated = sat8(sat);
    {
        /* never silent about rejected frames: one FAULT per sample that had any */
        uint32_t total = 0u;
        for (i = 1; i < (int)TBM_RX_CLASS_COUNT_; ++i) {
            total += n->rx.rejects[i];
        }
        if (total != n->rejects_reported) {
            const uint32_t d = total - n->rejects_reported;
            send_fault(n, TBM_FAULT_REJECTS, d > 0xFFFFu ? (uint16_t)0xFFFFu : (uint16_t)d);
            n->rejects_reported = total;
        }
    }
    /* One status page per status_period samples (staggered by the agent: the agents' pages spread
     * over the samples) keeps the bus load of the status at M / status_period frames a sample. */
    if (((uint32_t)n->sample + (uint32_t)own_id(n)) % status_period(n) == 0u) {
        if (tbm_proto_pack_status_page(&n->tx, own_id(n), n->sample, (int)n->status_page, &n->status, frames) == 1) {
            queue(n, frames, 1);
        }
        n->status_page = (uint8_t)((n->status_page + 1u) % (unsigned)TBM_PROTO_STATUS_ROTATION);
    }
    /* The compute count every sample (not one page in five), so that a processor-in-the-loop run
     * sees every sample's count; only from a port that counts, so a bus without one carries the
     * same frames as before. */
    if (n->compute_count != 0u &&
        tbm_proto_pack_status_page(&n->tx, own_id(n), n->sample, TBM_PROTO_STATUS_ROTATION, &n->status, frames) == 1) {
        queue(n, frames, 1);
    }
    n->ev.sample_done = 1;
    n->state = TBM_BUS_IDLE;
    return TBM_OK;
}

/* Make all the progress the frames received so far allow. */
static tbm_err_t advance(tbm_bus_node_t *n, uint32_t now_us)
{
    tbm_err_t err = TBM_OK;
    for (;;) {
        if (n->state == TBM_BUS_WAIT_UPSTREAM && ready_to_solve(n)) {
            err = solve_and_send(n, now_us);
            if (err != TBM_OK) {
                return err;
            }
        } else if (n->state == TBM_BUS_WAIT_ROUND && round_complete(n)) {
            if (all_converged(n) || n->p >= n->agent->settings.max_iterations) {
                return finish_sample(n);
            }
            n->p++;
            n->state = TBM_BUS_WAIT_UPSTREAM;
            n->wait_start_us = now_us;
        } else {
            return TBM_OK;
        }
    }
}

/* The others' sequences shifted by one sample, as each agent shifts its own warm start. */
static tbm_err_t shift_others(tbm_bus_node_t *n)
{
    int j;
    for (j = 0; j < n_agents(n); ++j) {
        if (j != own_id(n)) {
            const tbm_err_t err = tbm_agent_shift(n->agent, n->U + n->info.agent_offset[j],
                                                  slice_len(n, j) / n->info.n_blocks);
            if (err != TBM_OK) {
                return err;
            }
        }
    }
    return TBM_OK;
}

/* Joining a running controller (a fresh node at a SYNC without Reset, or the end of a stop): the
 * drives hold the node's last setpoints (0 for a fresh node: a drive drops a stale setpoint), so
 * the agent restarts from the measurements with those torques as u(k-1) and only holds them for
 * one sample (tbm_agent_skip); it controls from the next SYNC on, from where its drives are:
 * no torque bump. */
static tbm_err_t join_sample(tbm_bus_node_t *n)
{
    tbm_agent_t *a = n->agent;
    tbm_can_frame_t frames[TBM_PROTO_MAX_FRAMES];
    int i, count;
    tbm_err_t err = tbm_agent_reset(a, &n->m);
    if (err == TBM_OK) {
        err = tbm_agent_rest_sequences(a, n->U);
    }
    if (err == TBM_OK) {
        err = tbm_agent_last_torques(a, n->applied_Nm);
    }
    if (err != TBM_OK) {
        return err;
    }
    for (i = 0; i < n->info.n_own; ++i) {
        n->applied_Nm[n->info.own_motor[i]] = n->last_setpoint_Nm[i];
    }
    err = tbm_agent_skip(a, n->applied_Nm);
    if (err != TBM_OK) {
        return err;
    }
    (void)send_setpoints(n, n->last_setpoint_Nm);
    if (exchanges(n)) {
        /* Say so: the held torques over the horizon as this sample's final sequence, so that the
         * others wait for this agent from the next SYNC on and start from where its drives are;
         * and listen to theirs for the rest of the sample (staged ones already arrived). */
        tbm_real_t z[TBM_MAX_NZ];
        const int nb = n->info.n_blocks;
        int b, j;
        memset(z, 0, sizeof(z));
        for (b = 0; b < nb; ++b) {
            for (i = 0; i < n->info.n_own; ++i) {
                const tbm_real_t tmax = n->info.T_max_Nm[n->info.own_motor[i]];
                z[b * n->info.n_own + i] = tmax > (tbm_real_t)0 ? n->last_setpoint_Nm[i] / tmax : (tbm_real_t)0;
            }
        }
        memcpy(n->U + n->info.offset, z, (size_t)n->info.n_z * sizeof(tbm_real_t));
        count = pack_own_seq(n, 1, (uint8_t)TBM_SEQ_FLAG_FINAL, z, frames);
        if (count > 0) {
            queue(n, frames, count);
        }
        for (j = 0; j < n_agents(n); ++j) {
            if (n->staged[j]) {
                take_seq(n, j);
                n->staged[j] = 0u;
            }
        }
        n->listen = 1u;
    }
    n->join = 0u;
    n->need_reset = 0u;
    n->ev.joined = 1;
    n->ev.sample_done = 1;
    n->state = TBM_BUS_IDLE;
    return TBM_OK;
}

static tbm_err_t begin_sample(tbm_bus_node_t *n, uint32_t now_us)
{
    tbm_agent_t *a = n->agent;
    int j;
    tbm_err_t err;

    n->m = n->meas.meas;
    if (n->cia402) {
        /* CiA 402 drives: an own motor's pinion speed is its drive's velocity actual value 0x606C
         * (motor shaft, rad/s) over the reducer ratio, once a TPDO is current (tbm_cia402.h);
         * before that, and for a silent drive, MEAS's. */
        for (j = 0; j < n->info.n_own; ++j) {
            const tbm_cia402_drive_t *d = &n->drive[j];
            if (isfinite(tbm_cia402_torque_Nm(d))) {
                const int m = n->info.own_motor[j];
                n->m.omega_p_rad_s[m] = tbm_cia402_velocity_rad_s(d) / n->info.q[m];
            }
        }
    }
    if (n->join) {
        return join_sample(n);
    }
    if (tbm_agent_state(a) == TBM_AGENT_BUILT || n->need_reset) {
        err = tbm_agent_reset(a, &n->m);
        if (err == TBM_OK) {
            /* Until the others speak, assume they start where this agent's reset put every motor. */
            err = tbm_agent_rest_sequences(a, n->U);
        }
        if (err == TBM_OK) {
            err = tbm_agent_last_torques(a, n->applied_Nm);
        }
        n->need_reset = 0u;
    } else {
        err = shift_others(n);
    }
    if (err != TBM_OK) {
        return err;
    }
    for (j = 0; j < n_agents(n); ++j) {
        if (n->absent[j]) {
            /* a silent agent's drives drop their stale setpoint: its motors give no torque */
            memset(n->U + n->info.agent_offset[j], 0, (size_t)slice_len(n, j) * sizeof(tbm_real_t));
        }
    }
    err = tbm_agent_begin(a, &n->m);
    if (err != TBM_OK) {
        return err;
    }
    n->ran = 1u;
    {
        /* A signal held k samples in a row by the agent's plausibility checks: one FAULT per
         * raise, the detail names the signal (tbm_plaus.h order). */
        uint32_t events;
        int signal;
        if (tbm_agent_plaus_fault(a, &events, &signal) == TBM_OK && events != n->plaus_faults) {
            n->plaus_faults = events;
            send_fault(n, TBM_FAULT_PLAUSIBILITY, (uint16_t)signal);
        }
    }
    memcpy(n->U + n->info.offset, a->sol.z, (size_t)n->info.n_z * sizeof(tbm_real_t));
    /* Sequences of this sample that arrived while this node still collected its measurements
     * (another node may hold them first) replace the shifted ones now. */
    for (j = 0; j < n_agents(n); ++j) {
        if (n->staged[j]) {
            take_seq(n, j);
            n->staged[j] = 0u;
        }
    }
    n->p = 1;
    n->own_conv = 0u;
    n->substituted = 0u;
    n->state = TBM_BUS_WAIT_UPSTREAM;
    n->wait_start_us = now_us;
    return advance(n, now_us);
}

/* A sample without setpoints: the drives keep their last ones, and the model moves on with them. */
static void drop_sample(tbm_bus_node_t *n)
{
    const tbm_agent_state_t st = tbm_agent_state(n->agent);
    n->ev.sample_dropped = 1;
    if (st == TBM_AGENT_READY || st == TBM_AGENT_IN_SAMPLE) {
        (void)tbm_agent_skip(n->agent, n->applied_Nm);
    }
    n->state = TBM_BUS_IDLE;
}

/* A SYNC came while the node still iterated: end the sample with what it has. The late agents'
 * sequences are the last known ones (shifted); if this iteration was not solved yet, solve it
 * once with them, so that the setpoints are this sample's and not the warm start. They go out
 * stamped with the new sample: the drives hold them during it, and a receiver would reject the
 * old sample number as past. */
static tbm_err_t finish_late(tbm_bus_node_t *n, uint16_t sample)
{
    const int me = own_id(n);
    int j;
    for (j = 0; j < n_agents(n); ++j) {
        if (j != me && !n->absent[j] && (int)n->seq_iter[j] < n->p) {
            n->seq_iter[j] = (uint8_t)n->p;
            n->seq_conv[j] = 0u;
            inc8(&n->status.substituted);
        }
    }
    if ((int)n->seq_iter[me] < n->p) {
        const tbm_err_t err = tbm_agent_iterate(n->agent, n->U, n->U + n->info.offset);
        if (err != TBM_OK) {
            return err;
        }
        n->ev.solved++;
        n->seq_iter[me] = (uint8_t)n->p;
    }
    n->ev.sample_finished_late = 1;
    n->sample = sample;
    return finish_sample(n);
}

/* The motors of the agents declared silent leave the agent's torque-sharing mean (run-time limit 0,
 * tbm_agent_set_limits, TBM_AGENT_SHARE_MIN_FRACTION): the live agents take the load over within
 * their limits instead of holding their share of a mean that counts the silent drives' 0 N m; a
 * member again gets the limits back that its motors had (a failed drive's 0 stays). */
static void absent_limits(tbm_bus_node_t *n)
{
    tbm_real_t lim[TBM_MAX_MOTORS];
    int i;
    if (tbm_agent_limits(n->agent, lim) != TBM_OK) {
        return;
    }
    for (i = 0; i < n->info.n_motors; ++i) {
        const int j = n->agent->settings.agent_of_motor[i];
        if (j == own_id(n) || j < 0 || j >= TBM_BUS_MAX_AGENTS) {
            continue;
        }
        if (n->absent[j] && !n->absent_held[i]) {
            n->absent_saved_Nm[i] = lim[i];
            n->absent_held[i] = 1u;
            lim[i] = (tbm_real_t)0;
        } else if (!n->absent[j] && n->absent_held[i]) {
            lim[i] = n->absent_saved_Nm[i];
            n->absent_held[i] = 0u;
        } else {
            /* unchanged */
        }
    }
    (void)tbm_agent_set_limits(n->agent, lim); /* within [0, T_max]: cannot fail */
}

/* Who spoke in the sample that ends: an agent without a sequence in TBM_BUS_SILENT_SAMPLES
 * samples in a row is declared silent (once); one that speaks again is a member again. */
static void count_silence(tbm_bus_node_t *n)
{
    int j;
    int changed = 0;
    if (!exchanges(n)) {
        return;
    }
    for (j = 0; j < n_agents(n); ++j) {
        if (j == own_id(n)) {
            continue;
        }
        if (n->heard[j]) {
            n->silent[j] = 0u;
            changed |= n->absent[j] != 0u;
            n->absent[j] = 0u; /* rejoins at this SYNC */
        } else if (n->ran) {
            inc8(&n->silent[j]);
            if ((int)n->silent[j] >= TBM_BUS_SILENT_SAMPLES && !n->absent[j]) {
                n->absent[j] = 1u;
                changed = 1;
                n->ev.agent_silent = j + 1;
                send_fault(n, TBM_FAULT_AGENT_SILENT, (uint16_t)j);
            }
        }
        n->heard[j] = 0u;
    }
    if (changed) {
        absent_limits(n);
    }
}

/* The trip rule of Remark 1 on the own motors, at a SYNC the node runs (tbm_bus.h). Time: integer
 * us, the SYNC numbers' gap times Ts (exact, no FPU needed: 500 samples of 10 ms are 5 s on every
 * build; lockstep HIL paces SYNC by the agents, so the wall clock between SYNCs is not the
 * machine's time); a gap beyond TBM_PROTO_SYNC_MAX_GAP is a renumbering and counts one sample. */
static void trip_rule(tbm_bus_node_t *n, uint32_t now_us)
{
    tbm_trip_cause_t before[TBM_MAX_MOTORS];
    uint32_t gap = 1u;
    int i, tripped;
    if (n->rule_armed) {
        gap = (uint32_t)(uint16_t)(n->sample - n->rule_sample);
        if (gap < 1u || gap > TBM_PROTO_SYNC_MAX_GAP) {
            gap = 1u;
        }
    }
    n->rule_armed = 1u;
    n->rule_sample = n->sample;
    for (i = 0; i < n->info.n_own; ++i) {
        before[i] = n->rule.cause[i];
        if (n->cia402) {
            const tbm_real_t t = tbm_cia402_torque_Nm(&n->drive[i]);
            if (isfinite(t)) {
                n->rule_torque_Nm[i] = t; /* unknown (no or a stale TPDO): the last known torque */
            }
        } else if (isfinite(n->meas_torque_Nm[i])) {
            /* native drives: the measured torque of the last complete MEAS (an incomplete one
             * keeps the one before: the last known torque, as a stale TPDO above) */
            n->rule_torque_Nm[i] = n->meas_torque_Nm[i];
        } else {
            n->rule_torque_Nm[i] = n->last_setpoint_Nm[i]; /* not measured (yet): what the drive was told */
        }
    }
    /* omega_m 0: OVERSPEED is the machine supervisor's (tbm_bus.h) */
    tripped = tbm_superv_step(&n->rule, &n->rule_cfg, now_us, gap * n->info.Ts_us, n->rule_torque_Nm,
                              (tbm_real_t)0);
    if (tripped <= 0) {
        return;
    }
    for (i = 0; i < n->info.n_own; ++i) {
        if (n->rule.cause[i] != before[i]) {
            const int m = n->info.own_motor[i];
            tbm_can_frame_t f;
            if (tbm_proto_pack_fault(&n->tx, own_id(n), n->sample, 1, TBM_FAULT_DRIVE_TORQUE,
                                     (uint16_t)(((uint32_t)m << 8) | (uint32_t)n->rule.cause[i]), &f) == 1) {
                queue(n, &f, 1);
                inc8(&n->status.faults);
            }
            n->ev.drive_trip = m + 1;
        }
    }
    n->trip_code = (uint16_t)TBM_FAULT_DRIVE_TORQUE;
    enter_stop(n, TBM_BUS_STOP_TRIP, now_us);
}

static tbm_err_t start_sample(tbm_bus_node_t *n, uint16_t sample, uint8_t flags, uint32_t now_us)
{
    if (n->state == TBM_BUS_WAIT_UPSTREAM || n->state == TBM_BUS_WAIT_ROUND) {
        const tbm_err_t err = finish_late(n, sample);
        if (err != TBM_OK) {
            return err;
        }
    } else if (n->state != TBM_BUS_IDLE) {
        drop_sample(n); /* the measurements never completed */
    }
    count_silence(n);
    n->ran = 0u;
    n->listen = 0u;
    n->bus_error_reported = 0u;
    if (!n->have_sync && (flags & TBM_SYNC_FLAG_RESET) == 0u) {
        n->join = 1u; /* a running controller: join it from where the drives are */
    }
    n->sample = sample;
    n->have_sync = 1;
    if (flags & TBM_SYNC_FLAG_RESET) {
        n->need_reset = 1u; /* bumpless restart from this sample's measurements */
        n->join = 0u;
    }
    tbm_proto_meas_begin(&n->meas, (uint8_t)(sample & 0xFFu), n->info.n_motors);
    memset(n->seq_iter, 0, sizeof(n->seq_iter));
    memset(n->seq_conv, 0, sizeof(n->seq_conv));
    memset(n->chunk_have, 0, sizeof(n->chunk_have));
    memset(n->rx_iter, 0, sizeof(n->rx_iter));
    memset(n->staged, 0, sizeof(n->staged));
    n->state = TBM_BUS_MEAS;
    n->wait_start_us = now_us;
    return TBM_OK;
}

static void seq_chunk(tbm_bus_node_t *n, const tbm_msg_t *msg)
{
    const int j = msg->source;
    const int off = n->info.agent_offset[j];
    const int len = wire_len(n, j);
    const int per = msg->fd ? TBM_PROTO_VALUES_FD : TBM_PROTO_VALUES_CLASSIC;
    const int chunks = (len + per - 1) / per;
    const int start = (int)msg->chunk * per;
    int i;

    if (msg->iteration < 1u || (int)msg->iteration <= (int)n->seq_iter[j] || start >= len || chunks > 32 ||
        (int)msg->n_values < (len - start < per ? len - start : per)) {
        return; /* an old iteration, a chunk outside the sequence, or one short of its values */
    }
    if (n->rx_iter[j] != msg->iteration) {
        n->rx_iter[j] = msg->iteration;
        n->chunk_have[j] = 0u;
    }
    for (i = 0; i < (int)msg->n_values && start + i < len; ++i) {
        n->rxbuf[off + start + i] = msg->values[i];
    }
    n->chunk_have[j] |= 1u << msg->chunk;
    n->chunk_need[j] = chunks >= 32 ? 0xFFFFFFFFu : ((1u << chunks) - 1u);
    if ((n->chunk_have[j] & n->chunk_need[j]) == n->chunk_need[j]) {
        if (n->state == TBM_BUS_MEAS) {
            n->staged[j] = 1u; /* U still holds last sample's sequences, shifted at the start */
        } else {
            take_seq(n, j);
        }
        n->seq_iter[j] = msg->iteration;
        n->seq_conv[j] = (uint8_t)((msg->flags & TBM_SEQ_FLAG_CONVERGED) != 0u);
        n->chunk_have[j] = 0u;
    }
}

/* A FAULT or TRIP of another node: counted and handed to the port (tbm_bus_events). */
static void on_fault_frame(tbm_bus_node_t *n, const tbm_msg_t *msg)
{
    if (n->faults_rx < 0xFFFFFFFFu) {
        n->faults_rx++;
    }
    n->ev.fault_rx = 1;
    n->ev.fault_source = (int)msg->source;
    n->ev.fault_trip = msg->type == TBM_MSG_TRIP;
    n->ev.fault_code = (int)msg->code;
    n->ev.fault_detail = (int)msg->detail;
}

/* The supervisor's CONFIG decides whether this node may run: only with the same configuration
 * hash (which covers the protocol version). A mismatch is reported every time it is seen. */
static void on_config(tbm_bus_node_t *n, const tbm_msg_t *msg)
{
    if (msg->version == (uint8_t)TBM_PROTO_VERSION && msg->hash == n->config_hash) {
        n->config = TBM_BUS_CONFIG_OK;
        return;
    }
    n->config = TBM_BUS_CONFIG_MISMATCH;
    n->ev.config_fault = 1;
    if (n->state != TBM_BUS_IDLE) {
        drop_sample(n);
    }
    send_fault(n, TBM_FAULT_CONFIG, (uint16_t)(n->config_hash & 0xFFFFu));
}

tbm_err_t tbm_bus_on_frame(tbm_bus_node_t *node, const tbm_can_frame_t *f, uint32_t now_us)
{
    tbm_msg_t msg;
    tbm_rx_class_t verdict;
    uint16_t current;

    if (node == NULL || f == NULL) {
        return TBM_ERR_NULL;
    }
    memset(&node->ev, 0, sizeof(node->ev));
    if (node->canopen) {
        const tbm_co_frame_t svc = tbm_canopen_classify(f->id, NULL);
        heartbeat(node, now_us);
        if (svc == TBM_CO_FRAME_NMT) {
            on_nmt(node, f);
            return TBM_OK;
        }
        if (svc != TBM_CO_FRAME_NONE || !operational(node)) {
            return TBM_OK; /* SYNC, EMCY, heartbeats: not the node's business; no PDO unless operational */
        }
    }
    /* Before the first SYNC every sample number is new. */
    current = node->have_sync ? node->sample : (uint16_t)0xFFFFu;
    if (!node->have_sync) {
        node->rx.sync_any = 1u;
    }
    if (node->cia402) {
        /* the own drives' TPDO1: not the protocol's (no E2E header) */
        int i;
        for (i = 0; i < node->info.n_own; ++i) {
            const int r = tbm_cia402_on_tpdo(&node->drive[i], f);
            if (r != 0) {
                if (r > 0) {
                    node->ev.drive_tpdo = 1;
                    drive_faults(node, i);
                }
                return TBM_OK;
            }
        }
    }
    verdict = tbm_proto_decode(&node->rx, f, current, &msg);
    if (verdict != TBM_RX_OK) {
        return TBM_OK; /* counted in rx.rejects, reported in STATUS */
    }
    switch (msg.type) {
    case TBM_MSG_CONFIG:
        on_config(node, &msg);
        return TBM_OK;
    case TBM_MSG_SYNC:
        if (node->config != TBM_BUS_CONFIG_OK) {
            node->ev.sync_ignored = 1; /* off the bus until the configuration is confirmed */
            return TBM_OK;
        }
        node->last_sync_us = now_us;
        if (node->stop == (uint8_t)TBM_BUS_STOP_TRIP || node->bus_off != 0u) {
            /* latched (or still bus-off): the SYNC only keeps the numbering and paces the stop setpoints */
            node->sample = msg.sample;
            node->have_sync = 1;
            send_stop_setpoints(node, now_us);
            return TBM_OK;
        }
        if (node->stop == (uint8_t)TBM_BUS_STOP_SYNC_LOSS || node->stop == (uint8_t)TBM_BUS_STOP_BUS_OFF) {
            node->stop = (uint8_t)TBM_BUS_STOP_NONE; /* a valid SYNC again: bumpless restart */
            node->join = 1u;
        }
        {
            const tbm_err_t err = start_sample(node, msg.sample, msg.flags, now_us);
            if (err == TBM_OK) {
                trip_rule(node, now_us);
            }
            return err;
        }
    case TBM_MSG_MEAS:
        if (node->state == TBM_BUS_MEAS && tbm_proto_meas_add(&node->meas, &msg)) {
            int i;
            for (i = 0; i < node->info.n_own; ++i) {
                /* the own drives' measured torques, for the trip rule at the next SYNC (NaN: not measured) */
                node->meas_torque_Nm[i] = node->meas.meas.drive_torque_Nm[node->info.own_motor[i]];
            }
            return begin_sample(node, now_us);
        }
        return TBM_OK;
    case TBM_MSG_SEQ:
        if ((int)msg.source < n_agents(node) && (uint8_t)msg.sample == (uint8_t)(node->sample & 0xFFu)) {
            node->heard[msg.source] = 1u; /* it speaks, whether this node still listens or not */
        }
        if ((node->state == TBM_BUS_MEAS || node->state == TBM_BUS_WAIT_UPSTREAM ||
             node->state == TBM_BUS_WAIT_ROUND || (node->state == TBM_BUS_IDLE && node->listen)) &&
            (int)msg.source < n_agents(node) && (int)msg.source != own_id(node) &&
            (uint8_t)msg.sample == (uint8_t)(node->sample & 0xFFu)) {
            seq_chunk(node, &msg);
            return advance(node, now_us);
        }
        return TBM_OK;
    case TBM_MSG_TRIP:
        on_fault_frame(node, &msg);
        if (node->stop != (uint8_t)TBM_BUS_STOP_TRIP) {
            const int sup = msg.source == (uint8_t)TBM_PROTO_SUPERVISOR;
            node->trip_code = msg.code;
            enter_stop(node, TBM_BUS_STOP_TRIP, now_us);
            send_fault(node, sup ? TBM_FAULT_SUPERVISOR : TBM_FAULT_TRIP_LATCHED,
                       sup ? msg.code : (uint16_t)(((unsigned)msg.source << 8) | (msg.code & 0xFFu)));
        }
        return TBM_OK;
    case TBM_MSG_FAULT:
        on_fault_frame(node, &msg);
        return TBM_OK;
    case TBM_MSG_RESET:
        if (node->stop == (uint8_t)TBM_BUS_STOP_TRIP && msg.code != (uint16_t)TBM_RESET_NONE &&
            msg.code < (uint16_t)TBM_RESET_REASON_COUNT_) {
            node->stop = (uint8_t)TBM_BUS_STOP_NONE;
            node->join = 1u; /* the model stood still: restart from the next measurements */
            node->ev.trip_reset = 1;
            node->ev.reset_reason = (int)msg.code;
            {
                int i; /* the rule's latches and time above 0.8 T_N restart with the node */
                for (i = 0; i < node->info.n_own; ++i) {
                    (void)tbm_superv_reset_trip(&node->rule, &node->rule_cfg, i);
                }
            }
        }
        if (msg.code != (uint16_t)TBM_RESET_NONE && msg.code < (uint16_t)TBM_RESET_REASON_COUNT_) {
            /* the operator's reset also gives the own drives their fault resets again */
            int i;
            for (i = 0; i < (int)node->cia402 * node->info.n_own; ++i) {
                tbm_cia402_clear_faults(&node->drive[i]);
            }
        }
        return TBM_OK;
    case TBM_MSG_NONE:
    case TBM_MSG_SETPOINT:
    case TBM_MSG_STATUS:
    case TBM_MSG_TYPE_COUNT_:
    default:
        return TBM_OK;
    }
}

tbm_err_t tbm_bus_poll(tbm_bus_node_t *node, uint32_t now_us)
{
    int j;
    if (node == NULL) {
        return TBM_ERR_NULL;
    }
    memset(&node->ev, 0, sizeof(node->ev));
    heartbeat(node, now_us);
    if (!operational(node)) {
        return TBM_OK; /* no PDO, no sample: nothing to time */
    }
    if (node->stop != (uint8_t)TBM_BUS_STOP_NONE) {
        /* stopping: a stop setpoint every SYNC period, whether SYNCs come or not */
        if (elapsed(now_us, node->stop_sent_us) >= node->set.sync_period_us) {
            send_stop_setpoints(node, now_us);
        }
        return TBM_OK;
    }
    if (node->have_sync && node->config == TBM_BUS_CONFIG_OK &&
        elapsed(now_us, node->last_sync_us) >= node->watchdog_us) {
        /* the SYNC watchdog: the supervisor (or the bus) is gone */
        send_fault(node, TBM_FAULT_SYNC_TIMEOUT, (uint16_t)node->set.sync_watchdog);
        enter_stop(node, TBM_BUS_STOP_SYNC_LOSS, now_us);
        return TBM_OK;
    }
    switch (node->state) {
    case TBM_BUS_MEAS:
        if (elapsed(now_us, node->wait_start_us) >= node->set.meas_timeout_us) {
            inc8(&node->status.timeouts);
            send_fault(node, TBM_FAULT_MEAS_TIMEOUT, (uint16_t)node->meas.have);
            drop_sample(node);
        }
        return TBM_OK;
    case TBM_BUS_WAIT_UPSTREAM:
        if (!ready_to_solve(node) && elapsed(now_us, node->wait_start_us) >= node->set.step_timeout_us) {
            /* Go on with the last known sequences of the late agents (already shifted). */
            const int me = own_id(node);
            for (j = 0; j < n_agents(node); ++j) {
                const int need = (node->agent->settings.mode == TBM_MODE_SEQUENTIAL && j < me) ? node->p
                                                                                               : node->p - 1;
                if (j != me && !node->absent[j] && (int)node->seq_iter[j] < need) {
                    node->seq_iter[j] = (uint8_t)need;
                    node->seq_conv[j] = 0u;
                    inc8(&node->status.timeouts);
                    inc8(&node->status.substituted);
                    send_fault(node, TBM_FAULT_UPSTREAM_TIMEOUT, (uint16_t)j);
                }
            }
            node->substituted = 1u;
        }
        return advance(node, now_us);
    case TBM_BUS_WAIT_ROUND:
        if (!round_complete(node) && elapsed(now_us, node->wait_start_us) >= node->set.step_timeout_us) {
            for (j = 0; j < n_agents(node); ++j) {
                if ((int)node->seq_iter[j] < node->p && !node->absent[j]) {
                    /* the next iteration (if any) goes on with its last known sequence */
                    node->seq_iter[j] = (uint8_t)node->p;
                    node->seq_conv[j] = 0u;
                    node->substituted = 1u;
                    inc8(&node->status.timeouts);
                    inc8(&node->status.substituted);
                    send_fault(node, TBM_FAULT_UPSTREAM_TIMEOUT, (uint16_t)j);
                }
            }
        }
        return advance(node, now_us);
    case TBM_BUS_IDLE:
    case TBM_BUS_STATE_COUNT_:
    default:
        return TBM_OK;
    }
}

static uint32_t left_of(uint32_t now_us, uint32_t since_us, uint32_t limit_us)
{
    const uint32_t used = elapsed(now_us, since_us);
    return used >= limit_us ? 0u : limit_us - used;
}

uint32_t tbm_bus_next_deadline(const tbm_bus_node_t *node, uint32_t now_us)
{
    uint32_t next = 0xFFFFFFFFu;
    if (node == NULL) {
        return next;
    }
    if (node->canopen && node->tx.plan.heartbeat_ms != 0u) {
        /* unarmed: the first poll arms it */
        next = node->hb_armed ? left_of(now_us, node->hb_last_us, (uint32_t)node->tx.plan.heartbeat_ms * 1000u) : 0u;
    }
    if (!operational(node)) {
        return next;
    }
    if (node->stop != (uint8_t)TBM_BUS_STOP_NONE) {
        const uint32_t left = left_of(now_us, node->stop_sent_us, node->set.sync_period_us);
        return left < next ? left : next;
    }
    if (node->have_sync && node->config == TBM_BUS_CONFIG_OK) {
        const uint32_t left = left_of(now_us, node->last_sync_us, node->watchdog_us);
        if (left < next) {
            next = left;
        }
    }
    if (node->state != TBM_BUS_IDLE) {
        const uint32_t limit = node->state == TBM_BUS_MEAS ? node->set.meas_timeout_us : node->set.step_timeout_us;
        const uint32_t left = left_of(now_us, node->wait_start_us, limit);
        if (left < next) {
            next = left;
        }
    }
    return next;
}

int tbm_bus_pop(tbm_bus_node_t *node, tbm_can_frame_t *out)
{
    if (node == NULL || out == NULL || node->out_count == 0) {
        return 0;
    }
    *out = node->outbox[node->out_head];
    node->out_head = (node->out_head + 1) % TBM_BUS_OUTBOX;
    node->out_count--;
    return 1;
}

void tbm_bus_report_compute(tbm_bus_node_t *node, uint32_t compute_us)
{
    if (node != NULL) {
        node->compute_us = compute_us;
    }
}

void tbm_bus_report_count(tbm_bus_node_t *node, uint32_t count)
{
    if (node != NULL) {
        node->compute_count = count;
    }
}

void tbm_bus_count_bus_error(tbm_bus_node_t *node)
{
    if (node != NULL) {
        inc8(&node->status.bus_errors);
        if (!node->bus_error_reported) {
            /* once per sample: a bus that keeps failing must not be flooded by the node itself */
            node->bus_error_reported = 1u;
            send_fault(node, TBM_FAULT_BUS_ERROR, (uint16_t)node->status.bus_errors);
        }
    }
}

tbm_err_t tbm_bus_trip(tbm_bus_node_t *node, tbm_fault_t code, uint16_t detail, uint32_t now_us)
{
    tbm_can_frame_t f;
    if (node == NULL) {
        return TBM_ERR_NULL;
    }
    if ((unsigned)code >= (unsigned)TBM_FAULT_CODE_COUNT_) {
        return TBM_ERR_SETTING;
    }
    memset(&node->ev, 0, sizeof(node->ev));
    if (tbm_proto_pack_fault(&node->tx, own_id(node), node->sample, 1, code, detail, &f) == 1) {
        queue(node, &f, 1);
        inc8(&node->status.faults);
    }
    send_emcy(node, code, 1, detail);
    node->trip_code = (uint16_t)code;
    enter_stop(node, TBM_BUS_STOP_TRIP, now_us);
    return TBM_OK;
}

void tbm_bus_bus_off(tbm_bus_node_t *node, int off, uint32_t now_us)
{
    if (node == NULL || (off != 0 && node->bus_off != 0u) || (off == 0 && node->bus_off == 0u)) {
        return; /* no change */
    }
    memset(&node->ev, 0, sizeof(node->ev));
    node->bus_off = (uint8_t)(off != 0 ? 1u : 0u);
    if (off == 0) {
        send_fault(node, TBM_FAULT_BUS_ERROR, (uint16_t)TBM_BUS_FAULT_BUS_OFF); /* heard again */
    } else if (node->config == TBM_BUS_CONFIG_OK) {
        if (node->stop == (uint8_t)TBM_BUS_STOP_SYNC_LOSS) {
            node->stop = (uint8_t)TBM_BUS_STOP_BUS_OFF; /* the ramp goes on; ends after the restart */
        }
        enter_stop(node, TBM_BUS_STOP_BUS_OFF, now_us);
    } else {
        /* off the bus anyway (no CONFIG with this node's hash): nothing to stop */
    }
}

tbm_err_t tbm_bus_set_rated(tbm_bus_node_t *node, int motor, tbm_real_t T_N_Nm)
{
    int i;
    if (node == NULL) {
        return TBM_ERR_NULL;
    }
    for (i = 0; i < node->info.n_own; ++i) {
        if (node->info.own_motor[i] == motor) {
            if (!(T_N_Nm > (tbm_real_t)0) || !isfinite(T_N_Nm)) {
                return TBM_ERR_PARAM;
            }
            tbm_real_t wire_max;
            tbm_proto_drive_torque_range(NULL, &wire_max);
            if (T_N_Nm < node->info.T_max_Nm[motor]) {
                return TBM_ERR_LIMITS;
            }
            if (!node->cia402 && !(T_N_Nm < wire_max)) {
                return TBM_ERR_LIMITS; /* a measured torque above T_N would arrive clamped below it */
            }
            return tbm_superv_set_rated(&node->rule_cfg, i, T_N_Nm);
        }
    }
    return TBM_ERR_SIZE;
}

void tbm_bus_fail(tbm_bus_node_t *node, uint16_t detail)
{
    if (node != NULL) {
        send_fault(node, TBM_FAULT_NODE_ERROR, detail);
    }
}

tbm_bus_stop_t tbm_bus_stop_state(const tbm_bus_node_t *node)
{
    return node == NULL ? TBM_BUS_STOP_NONE : (tbm_bus_stop_t)node->stop;
}

int tbm_bus_agent_absent(const tbm_bus_node_t *node, int j)
{
    if (node == NULL || j < 0 || j >= node->info.n_agents || j >= TBM_BUS_MAX_AGENTS) {
        return 0;
    }
    return node->absent[j] != 0u;
}

tbm_nmt_state_t tbm_bus_nmt_state(const tbm_bus_node_t *node)
{
    return node == NULL ? TBM_NMT_INITIALISING : (tbm_nmt_state_t)node->nmt.state;
}

tbm_bus_config_t tbm_bus_config_state(const tbm_bus_node_t *node)
{
    return node == NULL ? TBM_BUS_CONFIG_UNKNOWN : (tbm_bus_config_t)node->config;
}

const tbm_bus_events_t *tbm_bus_events(const tbm_bus_node_t *node)
{
    return node == NULL ? NULL : &node->ev;
}

int tbm_bus_rx_ids(const tbm_bus_node_t *node, uint32_t *ids, int max)
{
    int count = 0;
    int j;
    if (node == NULL || ids == NULL) {
        return 0;
    }
#define ADD_ID(v)              \
    do {                       \
        if (count < max) {     \
            ids[count] = (v);  \
        }                      \
        ++count;               \
    } while (0)
    if (node->canopen) {
        ADD_ID(TBM_CO_NMT_ID);
    }
    ADD_ID(tbm_proto_id(&node->tx, TBM_MSG_CONFIG, node->set.kind, 0));
    ADD_ID(tbm_proto_id(&node->tx, TBM_MSG_RESET, node->set.kind, 0));
    ADD_ID(tbm_proto_id(&node->tx, TBM_MSG_SYNC, node->set.kind, 0));
    ADD_ID(tbm_proto_id(&node->tx, TBM_MSG_MEAS, node->set.kind, 0));
    ADD_ID(tbm_proto_id(&node->tx, TBM_MSG_TRIP, node->set.kind, 0xFF));
    for (j = 0; j < n_agents(node); ++j) {
        if (j == own_id(node)) {
            continue;
        }
        ADD_ID(tbm_proto_id(&node->tx, TBM_MSG_TRIP, node->set.kind, j));
        if (exchanges(node)) {
            ADD_ID(tbm_proto_id(&node->tx, TBM_MSG_SEQ, node->set.kind, j));
        }
    }
    if (node->cia402) {
        for (j = 0; j < node->info.n_own; ++j) {
            ADD_ID(tbm_idplan_drive_id(&node->tx.plan, node->info.own_motor[j], 1));
        }
    }
#undef ADD_ID
    return count; /* may exceed max: the caller's list was too short */
}

const tbm_cia402_drive_t *tbm_bus_drive(const tbm_bus_node_t *node, int i)
{
    if (node == NULL || !node->cia402 || i < 0 || i >= node->info.n_own) {
        return NULL;
    }
    return &node->drive[i];
}

tbm_real_t tbm_bus_drive_torque_Nm(const tbm_bus_node_t *node, int i)
{
    const tbm_cia402_drive_t *d = tbm_bus_drive(node, i);
    return d != NULL ? tbm_cia402_torque_Nm(d) : (tbm_real_t)NAN;
}
