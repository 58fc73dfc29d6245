/* SPDX-License-Identifier: Apache-2.0 */
/* In-process coordination: the agents' bus nodes on a loopback bus, with the supervisor's frames. */
#include <string.h>
#include "tbm/tbm_coord.h"

#define SUPERVISOR (-1)

static int put(tbm_coord_t *c, const tbm_can_frame_t *f, int sender)
{
    int slot;
    if (c->q_count >= TBM_COORD_QUEUE) {
        return 0;
    }
    slot = (c->q_head + c->q_count) % TBM_COORD_QUEUE;
    c->queue[slot] = *f;
    c->sender[slot] = sender;
    c->q_count++;
    return 1;
}

/* Everything node i queued goes on the bus. */
static int collect(tbm_coord_t *c, int i)
{
    tbm_can_frame_t f;
    while (tbm_bus_pop(&c->node[i], &f)) {
        if (!put(c, &f, i)) {
            return 0;
        }
    }
    return 1;
}

static int receives(const tbm_coord_t *c, int i, uint32_t id)
{
    int k;
    for (k = 0; k < c->n_rx_ids[i]; ++k) {
        if (c->rx_ids[i][k] == id) {
            return 1;
        }
    }
    return 0;
}

tbm_err_t tbm_coord_init(tbm_coord_t *c, tbm_agent_t *const *agents, int n_agents, tbm_bus_kind_t kind)
{
    tbm_agent_info_t info0;
    tbm_bus_settings_t bs;
    int i;
    tbm_err_t err;

    if (c == NULL || agents == NULL) {
        return TBM_ERR_NULL;
    }
    if (n_agents < 1 || n_agents > TBM_MAX_AGENTS || n_agents > TBM_BUS_MAX_AGENTS) {
        return TBM_ERR_SIZE;
    }
    if ((int)kind != (int)TBM_BUS_CLASSIC && (int)kind != (int)TBM_BUS_FD) {
        return TBM_ERR_SETTING;
    }
    for (i = 0; i < n_agents; ++i) {
        if (agents[i] == NULL) {
            return TBM_ERR_NULL;
        }
        if (tbm_agent_state(agents[i]) == TBM_AGENT_NONE) {
            return TBM_ERR_STATE;
        }
    }
    err = tbm_agent_info(agents[0], &info0);
    if (err != TBM_OK) {
        return err;
    }
    if (info0.n_agents != n_agents) {
        return TBM_ERR_PARTITION;
    }
    memset(c, 0, sizeof(*c));
    err = tbm_idplan_init(&c->plan, &agents[0]->settings, kind, n_agents);
    if (err != TBM_OK) {
        return err == TBM_ERR_SIZE ? TBM_ERR_SIZE : TBM_ERR_SETTING;
    }
    tbm_bus_settings_default(&bs);
    bs.kind = kind;
    for (i = 0; i < n_agents; ++i) {
        tbm_agent_info_t info;
        err = tbm_agent_info(agents[i], &info);
        if (err != TBM_OK) {
            return err;
        }
        if (info.id != i) {
            return TBM_ERR_PARTITION;
        }
        if (info.config_hash != info0.config_hash) {
            return TBM_ERR_CONFIG;
        }
        err = tbm_bus_init(&c->node[i], agents[i], &bs);
        if (err != TBM_OK) {
            return err;
        }
        c->n_rx_ids[i] = tbm_bus_rx_ids(&c->node[i], c->rx_ids[i], TBM_COORD_MAX_IDS);
        if (c->n_rx_ids[i] > TBM_COORD_MAX_IDS) {
            return TBM_ERR_SIZE;
        }
        memcpy(c->own_motor[i], info.own_motor, (size_t)info.n_own * sizeof(int));
        c->n_own[i] = info.n_own;
    }
    c->n_agents = n_agents;
    c->n_motors = info0.n_motors;
    c->kind = kind;
    c->config_hash = tbm_proto_config_hash(info0.config_hash);
    c->Ts_us = (uint32_t)(agents[0]->settings.Ts_s * 1e6 + 0.5);
    c->reset = 1;
    tbm_proto_tx_init(&c->tx);
    tbm_proto_rx_init(&c->rx);
    tbm_proto_tx_set_plan(&c->tx, &c->plan);
    tbm_proto_rx_set_plan(&c->rx, &c->plan);
    return TBM_OK;
}

tbm_err_t tbm_coord_reset(tbm_coord_t *c)
{
    if (c == NULL) {
        return TBM_ERR_NULL;
    }
    if (c->n_agents < 1) {
        return TBM_ERR_STATE;
    }
    c->reset = 1;
    return TBM_OK;
}

/* The supervisor's share of a frame: the setpoints, and the faults it counts. Returns 1 for a
 * FAULT CONFIG (a node that refuses the configuration). */
static int supervise(tbm_coord_t *c, const tbm_can_frame_t *f, tbm_coord_info_t *out)
{
    tbm_msg_t msg;
    int k;
    if (tbm_proto_decode(&c->rx, f, c->sample, &msg) != TBM_RX_OK) {
        return 0;
    }
    if (msg.type == TBM_MSG_FAULT || msg.type == TBM_MSG_TRIP) {
        out->faults++;
        return msg.code == (uint16_t)TBM_FAULT_CONFIG;
    }
    if (msg.type == TBM_MSG_SETPOINT && (int)msg.source < c->n_agents) {
        const int j = msg.source;
        const int per = msg.fd ? TBM_PROTO_VALUES_FD : TBM_PROTO_VALUES_CLASSIC;
        const int rest = c->n_own[j] - (int)msg.chunk * per;
        if ((int)msg.n_values < (rest < per ? rest : per)) {
            return 0; /* a chunk short of its setpoints: the motors keep the last ones */
        }
        for (k = 0; k < (int)msg.n_values; ++k) {
            const int idx = (int)msg.chunk * per + k;
            if (idx < c->n_own[j]) {
                const int mot = c->own_motor[j][idx];
                c->torque_Nm[mot] = msg.values[k];
                c->have[mot] = 1u;
            }
        }
    }
    return 0;
}

tbm_err_t tbm_coord_step(tbm_coord_t *c, const tbm_meas_t *m, tbm_real_t *torque_Nm, tbm_coord_info_t *info)
{
    uint32_t sat0;
    tbm_can_frame_t frames[TBM_PROTO_MAX_FRAMES];
    tbm_coord_info_t out;
    int done[TBM_BUS_MAX_AGENTS];
    int i, count, config_fault = 0;
    uint32_t now_us;
    tbm_err_t err = TBM_OK;

    if (c == NULL || m == NULL || torque_Nm == NULL) {
        return TBM_ERR_NULL;
    }
    if (c->n_agents < 1) {
        return TBM_ERR_STATE;
    }
    /* the codec would send a non-finite value as 0 (and count it): a controller refuses it */
    err = tbm_meas_check(m, c->n_motors);
    if (err != TBM_OK) {
        return err;
    }
    memset(&out, 0, sizeof(out));
    memset(done, 0, sizeof(done));
    memset(c->have, 0, sizeof(c->have));
    c->q_head = 0;
    c->q_count = 0;
    now_us = (uint32_t)c->sample * c->Ts_us;

    if (c->reset || c->sample % TBM_PROTO_CONFIG_PERIOD == 0u) {
        /* CANopen: the nodes take part once started (a restarted node with the next CONFIG) */
        if (c->plan.profile == (uint8_t)TBM_CAN_PROFILE_CANOPEN &&
            tbm_canopen_pack_nmt(TBM_CO_NMT_START, 0, &frames[0]) == 1) {
            (void)put(c, &frames[0], SUPERVISOR);
        }
        if (tbm_proto_pack_config(&c->tx, c->sample, c->config_hash, &frames[0]) == 1) {
            (void)put(c, &frames[0], SUPERVISOR);
        }
    }
    if (c->plan.profile == (uint8_t)TBM_CAN_PROFILE_CANOPEN &&
        tbm_canopen_pack_sync(tbm_canopen_sync_counter(c->sample), &frames[0]) == 1) {
        (void)put(c, &frames[0], SUPERVISOR); /* the CiA 301 SYNC, for CANopen devices */
    }
    if (tbm_proto_pack_sync(&c->tx, c->sample, c->reset ? (uint8_t)TBM_SYNC_FLAG_RESET : 0u, &frames[0]) == 1) {
        (void)put(c, &frames[0], SUPERVISOR);
    }
    sat0 = c->tx.saturated;
    count = tbm_proto_pack_meas(&c->tx, c->kind, c->sample, m, c->n_motors, frames, TBM_PROTO_MAX_FRAMES);
    if (count < 0) {
        return TBM_ERR_SIZE;
    }
    out.meas_saturated = (int)(c->tx.saturated - sat0);
    for (i = 0; i < count; ++i) {
        (void)put(c, &frames[i], SUPERVISOR);
    }
    c->reset = 0;

    while (c->q_count > 0 && err == TBM_OK) {
        const tbm_can_frame_t f = c->queue[c->q_head];
        const int from = c->sender[c->q_head];
        c->q_head = (c->q_head + 1) % TBM_COORD_QUEUE;
        c->q_count--;
        out.frames++;
        for (i = 0; i < c->n_agents && err == TBM_OK; ++i) {
            const tbm_bus_events_t *ev;
            if (i == from || !receives(c, i, f.id)) {
                continue; /* a CAN controller does not receive its own frames; filters drop the rest */
            }
            err = tbm_bus_on_frame(&c->node[i], &f, now_us);
            ev = tbm_bus_events(&c->node[i]);
            done[i] |= ev->sample_done;
            config_fault |= ev->config_fault;
            if (err == TBM_OK && !collect(c, i)) {
                err = TBM_ERR_SIZE;
            }
        }
        /* the supervisor listens to the setpoints and the faults only */
        if (from != SUPERVISOR && (f.id == tbm_proto_id(&c->tx, TBM_MSG_SETPOINT, c->kind, from) ||
                                   f.id == tbm_proto_id(&c->tx, TBM_MSG_FAULT, c->kind, from))) {
            config_fault |= supervise(c, &f, &out);
        }
    }
    c->sample++;
    if (err != TBM_OK) {
        return err;
    }
    if (config_fault) {
        return TBM_ERR_CONFIG;
    }
    for (i = 0; i < c->n_agents; ++i) {
        const tbm_agent_t *a = c->node[i].agent;
        if (!done[i]) {
            return TBM_ERR_STATE;
        }
        if (a->sol.delta_Nm > out.conv_residual_Nm) {
            out.conv_residual_Nm = a->sol.delta_Nm;
        }
        if (a->sol.qp_residual > out.qp_residual) {
            out.qp_residual = a->sol.qp_residual;
        }
        if ((int)a->sol.qp_status > (int)out.qp_status) {
            out.qp_status = a->sol.qp_status;
        }
    }
    for (i = 0; i < c->n_motors; ++i) {
        if (!c->have[i]) {
            return TBM_ERR_STATE;
        }
    }
    out.iterations_used = c->node[0].status.iterations_used;
    out.converged = c->node[0].status.converged;
    memcpy(torque_Nm, c->torque_Nm, (size_t)c->n_motors * sizeof(tbm_real_t));
    if (info != NULL) {
        *info = out;
    }
    return TBM_OK;
}
