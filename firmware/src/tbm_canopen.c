/* SPDX-License-Identifier: Apache-2.0 */
/* The CANopen (CiA 301) subset of an agent node: the identifier plan from the settings, the NMT
 * state machine and the boot-up, heartbeat, EMCY, SYNC and NMT frames (tbm_canopen.h). */
#include <string.h>

#include "tbm/tbm_canopen.h"
#include "tbm/tbm_cia402.h"

#define PDO_FC_FIRST 0x180u   /* TPDO1 */
#define PDO_FC_LAST 0x500u    /* RPDO4 */
#define FC_MASK 0x780u
#define NODE_MASK 0x7Fu
/* classes x (supervisor or agents) x variants: the identifiers a plan can have */
#define MAX_PLAN_IDS (2 * ((int)TBM_MSG_TYPE_COUNT_ * (TBM_BUS_MAX_AGENTS + 1)))

static int node_ok(int node_id)
{
    return node_id >= 1 && node_id <= TBM_CO_NODE_ID_MAX;
}

static int is_canopen(const tbm_idplan_t *p)
{
    return (int)p->profile != (int)TBM_CAN_PROFILE_LEGACY;
}

int tbm_canopen_node_id(const tbm_idplan_t *plan, int source)
{
    int node;
    if (plan == NULL || !is_canopen(plan)) {
        return 0;
    }
    if (source == (int)TBM_PROTO_SUPERVISOR) {
        node = (int)plan->supervisor_node_id;
    } else if (source >= 0 && source < (int)plan->n_agents) {
        node = (int)plan->node_id + source;
    } else {
        return 0;
    }
    return node_ok(node) ? node : 0;
}

/* Every identifier of the plan with its sender's node-ID (0 under LEGACY) into ids/nodes; the count. */
static int plan_ids(const tbm_idplan_t *p, uint32_t *ids, int *nodes, int *bad)
{
    int count = 0;
    int t, k, v;
    for (t = (int)TBM_MSG_TRIP; t < (int)TBM_MSG_TYPE_COUNT_; ++t) {
        const int agents = t == (int)TBM_MSG_FAULT || t == (int)TBM_MSG_SEQ || t == (int)TBM_MSG_SETPOINT ||
                           t == (int)TBM_MSG_STATUS;
        const int has_fd = t == (int)TBM_MSG_MEAS || t == (int)TBM_MSG_SEQ || t == (int)TBM_MSG_SETPOINT;
        const int senders = agents ? (int)p->n_agents : 1;
        int variants = 1;   /* LEGACY: the FD variant on its own identifier */
        if (has_fd && p->fd_offset != 0u) {
            variants = 2;
        }
        for (k = 0; k < senders; ++k) {
            const int src = agents ? k : (int)TBM_PROTO_SUPERVISOR;
            for (v = 0; v < variants; ++v) {
                const uint32_t id = tbm_proto_plan_id(p, (tbm_msg_type_t)t, v ? TBM_BUS_FD : TBM_BUS_CLASSIC, src);
                if (id == 0u) {
                    *bad = 1;   /* above 0x7FF, or a source without an offset */
                } else if (count < MAX_PLAN_IDS) {
                    ids[count] = id;
                    nodes[count] = tbm_canopen_node_id(p, src);
                    ++count;
                }
            }
        }
    }
    return count;
}

uint32_t tbm_idplan_drive_id(const tbm_idplan_t *plan, int motor, int tpdo)
{
    if (plan == NULL || motor < 0 || motor >= (int)plan->n_drives || plan->drive_node_id == 0u) {
        return 0u;
    }
    return tpdo ? tbm_cia402_tpdo_id((int)plan->drive_node_id + motor)
                : tbm_cia402_rpdo_id((int)plan->drive_node_id + motor);
}

/* The drives of a plan (n_drives > 0) against its node-IDs and its identifiers ids[0..count-1]. */
static tbm_err_t drives_check(const tbm_idplan_t *plan, const uint32_t *ids, int count)
{
    const int first = (int)plan->drive_node_id;
    const int last = first + (int)plan->n_drives - 1;
    int m, v, i;
    if ((int)plan->n_drives > TBM_MAX_MOTORS || !node_ok(first) || !node_ok(last)) {
        return TBM_ERR_SETTING;
    }
    if (is_canopen(plan)) {
        const int a0 = (int)plan->node_id;
        const int a1 = a0 + (int)plan->n_agents - 1;
        const int sup = (int)plan->supervisor_node_id;
        if ((sup >= first && sup <= last) || (a0 <= last && a1 >= first)) {
            return TBM_ERR_SETTING;   /* a drive on a node-ID of the supervisor or an agent */
        }
    }
    for (m = 0; m < (int)plan->n_drives; ++m) {
        for (v = 0; v < 2; ++v) {
            const uint32_t id = tbm_idplan_drive_id(plan, m, v);
            for (i = 0; i < count; ++i) {
                if (ids[i] == id) {
                    return TBM_ERR_SETTING;   /* a drive PDO on one of the plan's identifiers (LEGACY) */
                }
            }
        }
    }
    return TBM_OK;
}

tbm_err_t tbm_idplan_check(const tbm_idplan_t *plan)
{
    uint32_t ids[MAX_PLAN_IDS];
    int nodes[MAX_PLAN_IDS];
    int bad = 0;
    int count, i, j;
    if (plan == NULL) {
        return TBM_ERR_NULL;
    }
    memset(ids, 0, sizeof(ids));
    memset(nodes, 0, sizeof(nodes));
    if (plan->n_agents < 1u || plan->n_agents > (uint8_t)TBM_BUS_MAX_AGENTS) {
        return TBM_ERR_SIZE;
    }
    if (is_canopen(plan)) {
        const int last = (int)plan->node_id + (int)plan->n_agents - 1;
        if (!node_ok((int)plan->node_id) || !node_ok(last) || !node_ok((int)plan->supervisor_node_id) ||
            ((int)plan->supervisor_node_id >= (int)plan->node_id && (int)plan->supervisor_node_id <= last)) {
            return TBM_ERR_SETTING;
        }
    }
    count = plan_ids(plan, ids, nodes, &bad);
    if (bad) {
        return TBM_ERR_SETTING;
    }
    if (plan->n_drives > 0u && drives_check(plan, ids, count) != TBM_OK) {
        return TBM_ERR_SETTING;
    }
    for (i = 0; i < count; ++i) {
        if (is_canopen(plan)) {
            const uint32_t fc = ids[i] & FC_MASK;
            if (fc < PDO_FC_FIRST || fc > PDO_FC_LAST || (int)(ids[i] & NODE_MASK) != nodes[i]) {
                return TBM_ERR_SETTING;   /* outside its sender's own PDO range */
            }
        }
        for (j = i + 1; j < count; ++j) {
            if (ids[i] == ids[j]) {
                return TBM_ERR_SETTING;   /* two senders or classes on one identifier */
            }
        }
    }
    return TBM_OK;
}

tbm_err_t tbm_idplan_init(tbm_idplan_t *plan, const tbm_agent_settings_t *s, tbm_bus_kind_t kind, int n_agents)
{
    int base[TBM_MSG_TYPE_COUNT_];
    int t;
    if (plan == NULL || s == NULL) {
        return TBM_ERR_NULL;
    }
    if (n_agents < 1 || n_agents > TBM_BUS_MAX_AGENTS) {
        return TBM_ERR_SIZE;
    }
    if (s->can_profile < 0 || s->can_profile >= (int)TBM_CAN_PROFILE_COUNT_ || (unsigned)kind > (unsigned)TBM_BUS_FD ||
        !node_ok(s->can_node_id) || !node_ok(s->can_supervisor_node_id) || s->can_heartbeat_ms < 0 ||
        s->can_heartbeat_ms > 0xFFFF) {
        return TBM_ERR_SETTING;
    }
    base[TBM_MSG_NONE] = 0;
    base[TBM_MSG_TRIP] = s->can_base_trip;
    base[TBM_MSG_FAULT] = s->can_base_fault;
    base[TBM_MSG_SYNC] = s->can_base_sync;
    base[TBM_MSG_MEAS] = s->can_base_meas;
    base[TBM_MSG_SEQ] = s->can_base_seq;
    base[TBM_MSG_SETPOINT] = s->can_base_setpoint;
    base[TBM_MSG_STATUS] = s->can_base_status;
    base[TBM_MSG_CONFIG] = s->can_base_config;
    base[TBM_MSG_RESET] = s->can_base_reset;
    tbm_proto_plan_default(plan, (tbm_can_profile_t)s->can_profile, kind);
    for (t = (int)TBM_MSG_TRIP; t < (int)TBM_MSG_TYPE_COUNT_; ++t) {
        if (base[t] < 0 || base[t] > 0x7FF) {
            return TBM_ERR_SETTING;
        }
        if (base[t] != 0) {
            plan->base[t] = (uint16_t)base[t];
        }
    }
    plan->node_id = (uint8_t)s->can_node_id;
    plan->supervisor_node_id = (uint8_t)s->can_supervisor_node_id;
    plan->n_agents = (uint8_t)n_agents;
    plan->heartbeat_ms = is_canopen(plan) ? (uint16_t)s->can_heartbeat_ms : 0u;
    return tbm_idplan_check(plan);
}

tbm_err_t tbm_idplan_set_drives(tbm_idplan_t *plan, const tbm_agent_settings_t *s, int n_motors)
{
    tbm_err_t err;
    if (plan == NULL || s == NULL) {
        return TBM_ERR_NULL;
    }
    plan->drive_node_id = 0u;
    plan->n_drives = 0u;
    if (n_motors < 1 || n_motors > TBM_MAX_MOTORS) {
        return TBM_ERR_SIZE;
    }
    if (s->drives == (int)TBM_DRIVES_NATIVE) {
        return tbm_idplan_check(plan);
    }
    if (s->drives != (int)TBM_DRIVES_CIA402 || !node_ok(s->drive_node_id_base) ||
        !node_ok(s->drive_node_id_base + n_motors - 1)) {
        return TBM_ERR_SETTING;
    }
    plan->drive_node_id = (uint8_t)s->drive_node_id_base;
    plan->n_drives = (uint8_t)n_motors;
    err = tbm_idplan_check(plan);
    if (err != TBM_OK) {
        plan->drive_node_id = 0u;
        plan->n_drives = 0u;
    }
    return err;
}

/* ---- NMT ---------------------------------------------------------------------------------------- */

void tbm_nmt_init(tbm_nmt_t *nmt, int node_id)
{
    if (nmt != NULL) {
        nmt->state = (uint8_t)TBM_NMT_INITIALISING;
        nmt->node_id = (uint8_t)(node_ok(node_id) ? node_id : 0);
    }
}

void tbm_nmt_booted(tbm_nmt_t *nmt)
{
    if (nmt != NULL && nmt->state == (uint8_t)TBM_NMT_INITIALISING) {
        nmt->state = (uint8_t)TBM_NMT_PRE_OPERATIONAL;
    }
}

int tbm_nmt_on_frame(tbm_nmt_t *nmt, const tbm_can_frame_t *f)
{
    uint8_t cs;
    if (nmt == NULL || f == NULL || f->id != TBM_CO_NMT_ID || f->fd != 0u || f->len != 2u ||
        (f->data[1] != 0u && f->data[1] != nmt->node_id) || nmt->state == (uint8_t)TBM_NMT_INITIALISING) {
        return 0;
    }
    cs = f->data[0];
    switch (cs) {
    case TBM_CO_NMT_START:
        nmt->state = (uint8_t)TBM_NMT_OPERATIONAL;
        break;
    case TBM_CO_NMT_STOP:
        nmt->state = (uint8_t)TBM_NMT_STOPPED;
        break;
    case TBM_CO_NMT_PRE_OPERATIONAL:
        nmt->state = (uint8_t)TBM_NMT_PRE_OPERATIONAL;
        break;
    case TBM_CO_NMT_RESET_NODE:
    case TBM_CO_NMT_RESET_COMM:
        nmt->state = (uint8_t)TBM_NMT_INITIALISING;
        break;
    default:
        return 0;
    }
    return (int)cs;
}

uint8_t tbm_canopen_nmt_code(tbm_nmt_state_t state)
{
    switch ((int)state) {
    case TBM_NMT_INITIALISING:
        return 0x00u;
    case TBM_NMT_STOPPED:
        return 0x04u;
    case TBM_NMT_OPERATIONAL:
        return 0x05u;
    case TBM_NMT_PRE_OPERATIONAL:
        return 0x7Fu;
    default:
        return 0xFFu;
    }
}

/* ---- frames ------------------------------------------------------------------------------------- */

static void frame(tbm_can_frame_t *out, uint32_t id, uint8_t len)
{
    memset(out, 0, sizeof(*out));
    out->id = id;
    out->len = len;
}

int tbm_canopen_pack_bootup(int node_id, tbm_can_frame_t *out)
{
    return tbm_canopen_pack_heartbeat(node_id, TBM_NMT_INITIALISING, out);
}

int tbm_canopen_pack_heartbeat(int node_id, tbm_nmt_state_t state, tbm_can_frame_t *out)
{
    const uint8_t code = tbm_canopen_nmt_code(state);
    if (out == NULL || !node_ok(node_id) || code == 0xFFu) {
        return -1;
    }
    frame(out, TBM_CO_HEARTBEAT_BASE + (uint32_t)node_id, 1u);
    out->data[0] = code;
    return 1;
}

int tbm_canopen_pack_emcy(int node_id, tbm_fault_t code, int trip, uint16_t detail, tbm_can_frame_t *out)
{
    uint8_t reg = 0u;
    uint16_t ec;
    if (out == NULL || !node_ok(node_id) || (unsigned)code >= (unsigned)TBM_FAULT_CODE_COUNT_) {
        return -1;
    }
    ec = tbm_fault_emcy(code, &reg);
    frame(out, TBM_CO_EMCY_BASE + (uint32_t)node_id, (uint8_t)TBM_CO_EMCY_LEN);
    out->data[0] = (uint8_t)(ec & 0xFFu);
    out->data[1] = (uint8_t)(ec >> 8);
    out->data[2] = reg;
    out->data[3] = (uint8_t)code;          /* manufacturer-specific: the project's fault code, */
    out->data[4] = trip != 0 ? 1u : 0u;    /* its severity */
    out->data[5] = (uint8_t)(detail & 0xFFu);
    out->data[6] = (uint8_t)(detail >> 8); /* and its detail */
    return 1;
}

int tbm_canopen_pack_sync(uint8_t counter, tbm_can_frame_t *out)
{
    if (out == NULL || counter > TBM_CO_SYNC_OVERFLOW) {
        return -1;
    }
    frame(out, TBM_CO_SYNC_ID, counter != 0u ? 1u : 0u);
    out->data[0] = counter;
    return 1;
}

int tbm_canopen_pack_nmt(uint8_t command, int node_id, tbm_can_frame_t *out)
{
    if (out == NULL || (node_id != 0 && !node_ok(node_id)) ||
        (command != TBM_CO_NMT_START && command != TBM_CO_NMT_STOP && command != TBM_CO_NMT_PRE_OPERATIONAL &&
         command != TBM_CO_NMT_RESET_NODE && command != TBM_CO_NMT_RESET_COMM)) {
        return -1;
    }
    frame(out, TBM_CO_NMT_ID, 2u);
    out->data[0] = command;
    out->data[1] = (uint8_t)node_id;
    return 1;
}

uint8_t tbm_canopen_sync_counter(uint16_t sample)
{
    return (uint8_t)((unsigned)sample % TBM_CO_SYNC_OVERFLOW + 1u);
}

tbm_co_frame_t tbm_canopen_classify(uint32_t id, int *node_id)
{
    const int node = (int)(id & NODE_MASK);
    tbm_co_frame_t kind = TBM_CO_FRAME_NONE;
    if (id > 0x7FFu) {
        kind = TBM_CO_FRAME_NONE;   /* an extended identifier */
    } else if (id == TBM_CO_NMT_ID) {
        kind = TBM_CO_FRAME_NMT;
    } else if (id == TBM_CO_SYNC_ID) {
        kind = TBM_CO_FRAME_SYNC;
    } else if ((id & FC_MASK) == TBM_CO_EMCY_BASE && node_ok(node)) {
        kind = TBM_CO_FRAME_EMCY;
    } else if ((id & FC_MASK) == TBM_CO_HEARTBEAT_BASE && node_ok(node)) {
        kind = TBM_CO_FRAME_HEARTBEAT;
    } else {
        kind = TBM_CO_FRAME_NONE;
    }
    if (node_id != NULL) {
        *node_id = kind == TBM_CO_FRAME_EMCY || kind == TBM_CO_FRAME_HEARTBEAT ? node : 0;
    }
    return kind;
}
