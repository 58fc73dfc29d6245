/* SPDX-License-Identifier: Apache-2.0 */
/* CAN protocol: E2E protection, chunking, counters and measurement reassembly on top of the
 * codec generated from firmware/proto/tbm.dbc (tbm_codec.c). No clock, no I/O, no heap. */
#include <math.h>
#include <string.h>

#include "tbm/tbm_proto.h"
#include "tbm_codec.h"

#define SUPERVISOR_SOURCE TBM_PROTO_SUPERVISOR
#define SEQ_FLAGS (TBM_SEQ_FLAG_CONVERGED | TBM_SEQ_FLAG_SUBSTITUTED | TBM_SEQ_FLAG_FINAL)
#define NO_COUNTER 0xFFu
#define MAX_ALIVE_DELTA 3u

#if TBM_CODEC_SEQ_SLOTS != TBM_PROTO_VALUES_CLASSIC || TBM_CODEC_SEQ_FD_SLOTS != TBM_PROTO_VALUES_FD || \
    TBM_CODEC_SETPOINT_SLOTS != TBM_PROTO_VALUES_CLASSIC || TBM_CODEC_SETPOINT_FD_SLOTS != TBM_PROTO_VALUES_FD
#error "tbm_codec.h (the DBC) and tbm_proto.h disagree on the values per frame"
#endif
#if TBM_CODEC_FAULT_SOURCES != TBM_BUS_MAX_AGENTS || TBM_CODEC_SEQ_SOURCES != TBM_BUS_MAX_AGENTS || \
    TBM_CODEC_STATUS_SOURCES != TBM_BUS_MAX_AGENTS
#error "tbm_codec.h (the DBC) and tbm_proto.h disagree on the number of agents"
#endif
/* The classic and FD variants (and TRIP / FAULT) share their header signals: one index serves both. */
#if TBM_CODEC_SEQ_SIG_ITERATION != TBM_CODEC_SEQ_FD_SIG_ITERATION || TBM_CODEC_SEQ_SIG_CHUNK != TBM_CODEC_SEQ_FD_SIG_CHUNK || \
    TBM_CODEC_SEQ_SIG_CONVERGED != TBM_CODEC_SEQ_FD_SIG_CONVERGED || \
    TBM_CODEC_SEQ_SIG_SUBSTITUTED != TBM_CODEC_SEQ_FD_SIG_SUBSTITUTED || TBM_CODEC_SEQ_SIG_FINAL != TBM_CODEC_SEQ_FD_SIG_FINAL
#error "SEQ and SEQ_FD headers differ in the DBC"
#endif
#if TBM_CODEC_SETPOINT_SIG_CHUNK != TBM_CODEC_SETPOINT_FD_SIG_CHUNK
#error "SETPOINT and SETPOINT_FD headers differ in the DBC"
#endif
#if TBM_CODEC_FAULT_SIG_SEVERITY != TBM_CODEC_TRIP_SIG_SEVERITY || TBM_CODEC_FAULT_SIG_CODE != TBM_CODEC_TRIP_SIG_CODE || \
    TBM_CODEC_FAULT_SIG_DETAIL != TBM_CODEC_TRIP_SIG_DETAIL
#error "TRIP and FAULT layouts differ in the DBC"
#endif
#if TBM_CODEC_STATUS_MUX_VALUES != TBM_PROTO_STATUS_PAGES
#error "tbm_codec.h (the DBC) and tbm_proto.h disagree on the status pages"
#endif

/* The MEAS values in their order g: omega_m, reference, T_L (g = 0, 1, 2), then per motor i its
 * pinion speed (g = 3 + 2i) and its drive's measured torque (g = 4 + 2i). Interleaved, so that the
 * first 2n + 3 values of n motors sit where the DBC (of TBM_MAX_MOTORS motors) has them.
 * Classic: chunk 0 omega_m, reference; chunk 1 T_L; chunk 2 + i omega_p[i], torque[i]. FD: the
 * values in this order, 30 per chunk. */
#define MEAS_CLASSIC_HEAD_CHUNKS 2
#define MEAS_FD_HEAD_VALUES 3
#define MEAS_PER_MOTOR 2
#define MEAS_MAX_MOTORS (TBM_CODEC_MEAS_MUX_VALUES - MEAS_CLASSIC_HEAD_CHUNKS)

/* Value g of a chunk: FD c * 30 + j; classic 2c + j in the head chunks, then 3 + 2 (c - 2) + j. */
static int meas_index(int fd, int c, int j)
{
    if (fd) {
        return c * TBM_PROTO_VALUES_FD + j;
    }
    if (c < MEAS_CLASSIC_HEAD_CHUNKS) {
        return c * TBM_PROTO_VALUES_CLASSIC + j; /* 0, 1 | 2 */
    }
    return MEAS_FD_HEAD_VALUES + (c - MEAS_CLASSIC_HEAD_CHUNKS) * TBM_PROTO_VALUES_CLASSIC + j;
}

/* 1 if value g is a drive's measured torque. */
static int meas_is_torque(int g)
{
    return g >= MEAS_FD_HEAD_VALUES && (g - MEAS_FD_HEAD_VALUES) % MEAS_PER_MOTOR == 1;
}

static const tbm_codec_layout_t *layout(tbm_codec_layout_id_t id)
{
    return &tbm_codec_layouts[id];
}

static const tbm_codec_signal_t *sig(tbm_codec_layout_id_t id, int index)
{
    return &tbm_codec_layouts[id].signals[index];
}

static int kind_ok(tbm_bus_kind_t kind)
{
    return (int)kind == (int)TBM_BUS_CLASSIC || (int)kind == (int)TBM_BUS_FD;
}

static int ceil_div(int a, int b)
{
    return (a + b - 1) / b;
}

/* The CAN FD data lengths (ISO 11898-1 DLC 9..15 above 8 bytes). */
static const uint8_t fd_lengths[] = {8u, 12u, 16u, 20u, 24u, 32u, 48u, 64u};

/* Right-sized FD frames: the smallest FD length of at least `bytes` (the header and the values the
 * chunk carries), at most the DBC length. A 64-byte frame of 2 setpoints would spend 113 us of a
 * 1/5 Mbit/s bus on padding (docs/protocol.md, "Bus load"). */
static uint8_t fd_len_for(int bytes, uint8_t dbc_len)
{
    unsigned i;
    for (i = 0u; i < sizeof(fd_lengths); ++i) {
        if ((int)fd_lengths[i] >= bytes) {
            return fd_lengths[i] < dbc_len ? fd_lengths[i] : dbc_len;
        }
    }
    return dbc_len;
}

/* Whether len is a length the receiver accepts for a layout whose DBC length is dbc_len: that one,
 * or a valid FD length from 8 bytes up to it (a right-sized MEAS_FD, SEQ_FD or SETPOINT_FD chunk;
 * a classic layout has no FD length below its at most 8 bytes, so it keeps exactly its own). */
static int len_ok(uint8_t dbc_len, uint8_t len)
{
    unsigned i;
    if (len == dbc_len) {
        return 1;
    }
    if (len > dbc_len) {
        return 0; /* longer than the DBC's: not the frame it defines */
    }
    for (i = 0u; i < sizeof(fd_lengths); ++i) {
        if (fd_lengths[i] == len) {
            return 1;
        }
    }
    return 0;
}

/* Payload bytes up to the last of `count` 16-bit slots from slot `first` (a chunk's values). */
static int slots_end_byte(const tbm_codec_signal_t *s0, int count)
{
    return count > 0 ? ((int)s0[count - 1].start + (int)s0[count - 1].length + 7) / 8 : 4;
}

/* ---- CRC and frame envelope -------------------------------------------------------------------- */

uint8_t tbm_proto_crc8(uint32_t id, const uint8_t *data, uint8_t len)
{
    /* table-driven (tbm_codec_crc8_table, generated with the polynomial): one lookup per byte */
    unsigned crc = 0xFFu;
    unsigned i;
    crc = tbm_codec_crc8_table[(crc ^ (id & 0xFFu)) & 0xFFu];
    crc = tbm_codec_crc8_table[(crc ^ ((id >> 8) & 0xFFu)) & 0xFFu];
    if (data != NULL) {
        for (i = 1u; i < (unsigned)len; ++i) {
            crc = tbm_codec_crc8_table[(crc ^ data[i]) & 0xFFu];
        }
    }
    return (uint8_t)(crc ^ 0xFFu);
}

/* Empty frame of a layout with the next alive counter of its identifier and the sample. */
static void frame_begin(tbm_proto_tx_t *tx, tbm_codec_layout_id_t lid, uint32_t id, uint16_t sample,
                        tbm_can_frame_t *f)
{
    const tbm_codec_layout_t *l = layout(lid);
    const uint32_t idx = id & 0x7FFu;
    memset(f, 0, sizeof(*f));
    f->id = id;
    f->len = l->length;
    f->fd = l->fd;
    tbm_codec_put_raw(f->data, &l->signals[l->alive], (uint32_t)(tx->counter[idx] & 0x0Fu));
    tx->counter[idx] = (uint8_t)((tx->counter[idx] + 1u) & 0x0Fu);
    tbm_codec_put_raw(f->data, &l->signals[l->sample], (uint32_t)sample);
}

static void frame_end(tbm_can_frame_t *f)
{
    f->data[0] = tbm_proto_crc8(f->id, f->data, f->len);
}

/* ---- state, identifiers, sizes ----------------------------------------------------------------- */

/* Profile defaults of the bases (docs/protocol.md, section 1). CANOPEN: CiA 301 PDO function codes,
 * added to the sender's node-ID, in the priority order of the legacy plan (TRIP/FAULT, CONFIG,
 * SYNC before SETPOINT, MEAS before SEQ, STATUS last): an agent's FAULT on its TPDO1, SETPOINT
 * TPDO2, SEQ TPDO3, STATUS TPDO4; the supervisor (five classes) on TPDO1 TRIP, TPDO2 SYNC, TPDO3
 * RESET and the RPDO1/RPDO2 COB-IDs of its own node-ID for CONFIG and MEAS (nobody else may send
 * there: they are node S's). CONFIG below SYNC below MEAS matters: a node takes the first sample
 * only after the CONFIG, and MEAS only after the SYNC. LEGACY: the plan of protocol version 2.
 * Index: tbm_msg_type_t. */
static const uint16_t canopen_base[TBM_MSG_TYPE_COUNT_] = {
    0u, TBM_CANOPEN_BASE_TRIP, TBM_CANOPEN_BASE_FAULT, TBM_CANOPEN_BASE_SYNC, TBM_CANOPEN_BASE_MEAS,
    TBM_CANOPEN_BASE_SEQ, TBM_CANOPEN_BASE_SETPOINT, TBM_CANOPEN_BASE_STATUS, TBM_CANOPEN_BASE_CONFIG,
    TBM_CANOPEN_BASE_RESET,
};
/* the DBC's identifiers (the schema's [[proto.message]]) */
static const uint16_t legacy_base[TBM_MSG_TYPE_COUNT_] = {
    0u, TBM_CODEC_TRIP_ID, TBM_CODEC_FAULT_ID_BASE, TBM_CODEC_SYNC_ID, TBM_CODEC_MEAS_ID, TBM_CODEC_SEQ_ID_BASE,
    TBM_CODEC_SETPOINT_ID_BASE, TBM_CODEC_STATUS_ID_BASE, TBM_CODEC_CONFIG_ID, TBM_CODEC_RESET_ID,
};
/* The tables follow tbm_msg_type_t (a compile-time check: the array size turns negative). */
typedef char tbm_proto_base_order_check[(TBM_MSG_NONE == 0 && TBM_MSG_TRIP == 1 && TBM_MSG_FAULT == 2 &&
                                          TBM_MSG_SYNC == 3 && TBM_MSG_MEAS == 4 && TBM_MSG_SEQ == 5 &&
                                          TBM_MSG_SETPOINT == 6 && TBM_MSG_STATUS == 7 && TBM_MSG_CONFIG == 8 &&
                                          TBM_MSG_RESET == 9 && TBM_MSG_TYPE_COUNT_ == 10) ? 1 : -1];
/* the legacy FD variants: one offset for MEAS, SEQ and SETPOINT */
#if TBM_CODEC_SEQ_FD_ID_BASE - TBM_CODEC_SEQ_ID_BASE != TBM_CODEC_SETPOINT_FD_ID_BASE - TBM_CODEC_SETPOINT_ID_BASE || \
    TBM_CODEC_MEAS_FD_ID - TBM_CODEC_MEAS_ID != TBM_CODEC_SEQ_FD_ID_BASE - TBM_CODEC_SEQ_ID_BASE
#error "the DBC's FD identifiers are not one offset from the classic ones"
#endif
#define LEGACY_FD_OFFSET (TBM_CODEC_SEQ_FD_ID_BASE - TBM_CODEC_SEQ_ID_BASE)

void tbm_proto_plan_default(tbm_idplan_t *plan, tbm_can_profile_t profile, tbm_bus_kind_t kind)
{
    const int legacy = (int)profile == (int)TBM_CAN_PROFILE_LEGACY;
    int t;
    if (plan == NULL) {
        return;
    }
    memset(plan, 0, sizeof(*plan));
    for (t = 0; t < (int)TBM_MSG_TYPE_COUNT_; ++t) {
        plan->base[t] = legacy ? legacy_base[t] : canopen_base[t];
    }
    plan->profile = (uint8_t)(legacy ? TBM_CAN_PROFILE_LEGACY : TBM_CAN_PROFILE_CANOPEN);
    plan->kind = (uint8_t)(kind_ok(kind) ? kind : TBM_BUS_CLASSIC);
    plan->fd_offset = legacy ? (uint16_t)LEGACY_FD_OFFSET : 0u;
    plan->node_id = (uint8_t)TBM_CANOPEN_NODE_DEFAULT;
    plan->supervisor_node_id = (uint8_t)TBM_CANOPEN_SUPERVISOR_NODE_DEFAULT;
    plan->n_agents = (uint8_t)TBM_BUS_MAX_AGENTS;
    plan->heartbeat_ms = legacy ? 0u : (uint16_t)TBM_CANOPEN_HEARTBEAT_DEFAULT_MS;
}

static const tbm_idplan_t *plan_or_default(const tbm_idplan_t *plan, tbm_idplan_t *scratch)
{
    if (plan != NULL) {
        return plan;
    }
    tbm_proto_plan_default(scratch, TBM_CAN_PROFILE_CANOPEN, TBM_BUS_CLASSIC);
    return scratch;
}

void tbm_proto_tx_init(tbm_proto_tx_t *tx)
{
    if (tx != NULL) {
        memset(tx, 0, sizeof(*tx));
        tbm_proto_plan_default(&tx->plan, TBM_CAN_PROFILE_CANOPEN, TBM_BUS_CLASSIC);
    }
}

void tbm_proto_rx_init(tbm_proto_rx_t *rx)
{
    if (rx != NULL) {
        tbm_proto_plan_default(&rx->plan, TBM_CAN_PROFILE_CANOPEN, TBM_BUS_CLASSIC);
        memset(rx->last_counter, NO_COUNTER, sizeof(rx->last_counter));
        memset(rx->rejects, 0, sizeof(rx->rejects));
        rx->sync_any = 0u;
        rx->sync_confirm = 0u;
        rx->sync_candidate = 0u;
    }
}

void tbm_proto_tx_set_plan(tbm_proto_tx_t *tx, const tbm_idplan_t *plan)
{
    if (tx != NULL && plan != NULL) {
        tx->plan = *plan;
    }
}

void tbm_proto_rx_set_plan(tbm_proto_rx_t *rx, const tbm_idplan_t *plan)
{
    if (rx != NULL && plan != NULL) {
        rx->plan = *plan;
    }
}

static int agent_ok(int agent)
{
    return agent >= 0 && agent < TBM_BUS_MAX_AGENTS;
}

static int has_fd_variant(int type)
{
    return type == (int)TBM_MSG_MEAS || type == (int)TBM_MSG_SEQ || type == (int)TBM_MSG_SETPOINT;
}

static int per_agent(int type)
{
    return type == (int)TBM_MSG_FAULT || type == (int)TBM_MSG_SEQ || type == (int)TBM_MSG_SETPOINT ||
           type == (int)TBM_MSG_STATUS;
}

/* Offset of a source under the plan; -1 for none. */
static int source_offset(const tbm_idplan_t *p, int source)
{
    const int co = (int)p->profile != (int)TBM_CAN_PROFILE_LEGACY;
    if (source == (int)SUPERVISOR_SOURCE) {
        return co ? (int)p->supervisor_node_id : 0;
    }
    if (!agent_ok(source) || source >= (int)p->n_agents) {
        return -1;
    }
    return co ? (int)p->node_id + source : source;
}

/* The identifier of (type, variant fd, source); 0 for none. */
static uint32_t plan_id(const tbm_idplan_t *p, int type, int fd, int source)
{
    int off;
    uint32_t id;
    if (type <= (int)TBM_MSG_NONE || type >= (int)TBM_MSG_TYPE_COUNT_ || (fd && !has_fd_variant(type))) {
        return 0u;
    }
    if (type == (int)TBM_MSG_TRIP || type == (int)TBM_MSG_FAULT) {
        type = source == (int)SUPERVISOR_SOURCE ? (int)TBM_MSG_TRIP : (int)TBM_MSG_FAULT;
    } else if (!per_agent(type)) {
        source = (int)SUPERVISOR_SOURCE;
    } else if (source == (int)SUPERVISOR_SOURCE) {
        return 0u;
    }
    off = source_offset(p, source);
    if (off < 0) {
        return 0u;
    }
    id = (uint32_t)p->base[type] + (uint32_t)off + (fd ? (uint32_t)p->fd_offset : 0u);
    return id <= 0x7FFu ? id : 0u;
}

uint32_t tbm_proto_plan_id(const tbm_idplan_t *plan, tbm_msg_type_t type, tbm_bus_kind_t kind, int source)
{
    tbm_idplan_t scratch;
    if (!kind_ok(kind)) {
        return 0u;
    }
    return plan_id(plan_or_default(plan, &scratch), (int)type,
                   (int)kind == (int)TBM_BUS_FD && has_fd_variant((int)type), source);
}

tbm_msg_type_t tbm_proto_plan_find(const tbm_idplan_t *plan, uint32_t id, int prefer_fd, int *source, int *fd)
{
    tbm_idplan_t scratch;
    const tbm_idplan_t *p = plan_or_default(plan, &scratch);
    int t, v;
    if (id > 0x7FFu || id == 0u) {
        return TBM_MSG_NONE;
    }
    for (t = (int)TBM_MSG_TRIP; t < (int)TBM_MSG_TYPE_COUNT_; ++t) {
        for (v = 0; v < 2; ++v) {
            /* the preferred variant first: where both share the identifier it wins */
            const int vfd = prefer_fd ? 1 - v : v;
            int src = (int)SUPERVISOR_SOURCE;
            if (vfd && !has_fd_variant(t)) {
                continue;
            }
            if (per_agent(t)) {
                const int off0 = source_offset(p, 0);
                const int d = (int)id - (int)p->base[t] - (vfd ? (int)p->fd_offset : 0) - off0;
                if (d < 0 || d >= (int)p->n_agents) {
                    continue;
                }
                src = d;
            }
            if (plan_id(p, t, vfd, src) == id) {
                if (source != NULL) {
                    *source = src;
                }
                if (fd != NULL) {
                    *fd = vfd;
                }
                return (tbm_msg_type_t)t;
            }
        }
    }
    return TBM_MSG_NONE;
}

uint32_t tbm_proto_id(const tbm_proto_tx_t *tx, tbm_msg_type_t type, tbm_bus_kind_t kind, int source)
{
    return tbm_proto_plan_id(tx != NULL ? &tx->plan : NULL, type, kind, source);
}

static int meas_frames(tbm_bus_kind_t kind, int n_motors)
{
    if (n_motors < 1 || n_motors > TBM_MAX_MOTORS || n_motors > MEAS_MAX_MOTORS) {
        return -1;
    }
    if ((int)kind == (int)TBM_BUS_FD) {
        return ceil_div(MEAS_PER_MOTOR * n_motors + MEAS_FD_HEAD_VALUES, TBM_PROTO_VALUES_FD);
    }
    return MEAS_CLASSIC_HEAD_CHUNKS + ceil_div(MEAS_PER_MOTOR * n_motors, TBM_PROTO_VALUES_CLASSIC);
}

static int slots_of(tbm_bus_kind_t kind)
{
    return (int)kind == (int)TBM_BUS_FD ? TBM_PROTO_VALUES_FD : TBM_PROTO_VALUES_CLASSIC;
}

void tbm_proto_setpoint_range(tbm_real_t *min_Nm, tbm_real_t *max_Nm)
{
    const tbm_codec_signal_t *s = sig(TBM_CODEC_LAYOUT_SETPOINT, TBM_CODEC_SETPOINT_SLOT0);
    if (min_Nm != NULL) {
        *min_Nm = s->minimum;
    }
    if (max_Nm != NULL) {
        *max_Nm = s->maximum;
    }
}

void tbm_proto_drive_torque_range(tbm_real_t *min_Nm, tbm_real_t *max_Nm)
{
    const tbm_codec_signal_t *s = sig(TBM_CODEC_LAYOUT_MEAS, TBM_CODEC_MEAS_SIG_DRIVE_TORQUE0);
    if (min_Nm != NULL) {
        *min_Nm = (tbm_real_t)(s->raw_min + 1) * s->factor; /* the lowest raw value: not measured */
    }
    if (max_Nm != NULL) {
        *max_Nm = s->maximum;
    }
}

int tbm_proto_frames_needed(tbm_bus_kind_t kind, tbm_msg_type_t type, int values)
{
    int frames;
    if (!kind_ok(kind)) {
        return -1;
    }
    switch ((int)type) {
    case TBM_MSG_TRIP:
    case TBM_MSG_FAULT:
    case TBM_MSG_SYNC:
    case TBM_MSG_CONFIG:
    case TBM_MSG_RESET:
        return 1;
    case TBM_MSG_STATUS:
        return TBM_PROTO_STATUS_PAGES;
    case TBM_MSG_MEAS:
        return meas_frames(kind, values);
    case TBM_MSG_SEQ:
        if (values < 1) {
            return -1;
        }
        frames = ceil_div(values, slots_of(kind));
        return frames <= TBM_PROTO_SEQ_MAX_CHUNKS ? frames : -1;
    case TBM_MSG_SETPOINT:
        if (values < 1 || values > TBM_MAX_MOTORS) {
            return -1;
        }
        return ceil_div(values, slots_of(kind));
    default:
        return -1;
    }
}

/* ---- transmit ---------------------------------------------------------------------------------- */

int tbm_proto_pack_sync(tbm_proto_tx_t *tx, uint16_t sample, uint8_t flags, tbm_can_frame_t *out)
{
    if (tx == NULL || out == NULL || (flags & ~TBM_SYNC_FLAG_RESET) != 0u) {
        return -1;
    }
    frame_begin(tx, TBM_CODEC_LAYOUT_SYNC, tbm_proto_id(tx, TBM_MSG_SYNC, TBM_BUS_CLASSIC, 0), sample, out);
    tbm_codec_put_raw(out->data, sig(TBM_CODEC_LAYOUT_SYNC, TBM_CODEC_SYNC_SIG_RESET),
                      (flags & TBM_SYNC_FLAG_RESET) != 0u ? 1u : 0u);
    frame_end(out);
    return 1;
}

uint32_t tbm_proto_config_hash(uint32_t agent_config_hash)
{
    /* FNV-1a continued over the version, little endian */
    uint32_t h = agent_config_hash;
    const uint32_t v = (uint32_t)TBM_PROTO_VERSION;
    int k;
    for (k = 0; k < 4; ++k) {
        h ^= (v >> (8 * k)) & 0xFFu;
        h *= 16777619u;
    }
    return h;
}

int tbm_proto_pack_config(tbm_proto_tx_t *tx, uint16_t sample, uint32_t hash, tbm_can_frame_t *out)
{
    if (tx == NULL || out == NULL) {
        return -1;
    }
    frame_begin(tx, TBM_CODEC_LAYOUT_CONFIG, tbm_proto_id(tx, TBM_MSG_CONFIG, TBM_BUS_CLASSIC, 0), sample, out);
    tbm_codec_put_raw(out->data, sig(TBM_CODEC_LAYOUT_CONFIG, TBM_CODEC_CONFIG_SIG_VERSION),
                      (uint32_t)TBM_PROTO_VERSION);
    tbm_codec_put_raw(out->data, sig(TBM_CODEC_LAYOUT_CONFIG, TBM_CODEC_CONFIG_SIG_HASH), hash);
    frame_end(out);
    return 1;
}

int tbm_proto_pack_reset(tbm_proto_tx_t *tx, uint16_t sample, tbm_reset_reason_t reason, uint16_t detail,
                         tbm_can_frame_t *out)
{
    /* a reset without a reason is not a reset: the receivers ignore it, so it is not sent */
    if (tx == NULL || out == NULL || (unsigned)reason == (unsigned)TBM_RESET_NONE ||
        (unsigned)reason >= (unsigned)TBM_RESET_REASON_COUNT_) {
        return -1;
    }
    frame_begin(tx, TBM_CODEC_LAYOUT_RESET, tbm_proto_id(tx, TBM_MSG_RESET, TBM_BUS_CLASSIC, 0), sample, out);
    tbm_codec_put_raw(out->data, sig(TBM_CODEC_LAYOUT_RESET, TBM_CODEC_RESET_SIG_REASON), (uint32_t)reason);
    tbm_codec_put_raw(out->data, sig(TBM_CODEC_LAYOUT_RESET, TBM_CODEC_RESET_SIG_DETAIL), (uint32_t)detail);
    frame_end(out);
    return 1;
}

/* Value g of the measurement (the order of meas_index). */
static tbm_real_t meas_value(const tbm_meas_t *m, int g)
{
    const int i = (g - MEAS_FD_HEAD_VALUES) / MEAS_PER_MOTOR;
    if (g == 0) {
        return m->omega_m_rad_s;
    }
    if (g == 1) {
        return m->omega_ref_rad_s;
    }
    if (g == 2) {
        return m->load_Nm;
    }
    return meas_is_torque(g) ? m->drive_torque_Nm[i] : m->omega_p_rad_s[i];
}

/* A drive's measured torque: NaN (not measured) as the signal's lowest raw value, which no finite
 * torque takes (they clamp to the next one, counted); returns 1 if the value was clamped. */
static int put_drive_torque(uint8_t *data, const tbm_codec_signal_t *s, tbm_real_t v)
{
    const tbm_real_t lowest = (tbm_real_t)(s->raw_min + 1) * s->factor;
    if (v != v) {
        tbm_codec_put_raw(data, s, (uint32_t)s->raw_min);
        return 0;
    }
    if (v < lowest) {
        const int clamped = tbm_codec_put(data, s, lowest);
        return (clamped != 0 || v < lowest - (tbm_real_t)0.5 * s->factor) ? 1 : 0;
    }
    return tbm_codec_put(data, s, v);
}

int tbm_proto_pack_meas(tbm_proto_tx_t *tx, tbm_bus_kind_t kind, uint16_t sample, const tbm_meas_t *m, int n_motors,
                        tbm_can_frame_t *out, int max)
{
    const int fd = (int)kind == (int)TBM_BUS_FD;
    const tbm_codec_layout_id_t lid = fd ? TBM_CODEC_LAYOUT_MEAS_FD : TBM_CODEC_LAYOUT_MEAS;
    const uint32_t id = tbm_proto_id(tx, TBM_MSG_MEAS, kind, 0);
    const int frames = kind_ok(kind) ? meas_frames(kind, n_motors) : -1;
    const int n_values = MEAS_PER_MOTOR * n_motors + MEAS_FD_HEAD_VALUES;
    int c, j;
    if (tx == NULL || m == NULL || out == NULL || frames < 0 || max < frames || id == 0u) {
        return -1;
    }
    for (c = 0; c < frames; ++c) {
        tbm_can_frame_t *f = &out[c];
        int count = 0;
        const tbm_codec_signal_t *s = tbm_codec_mux_signals(layout(lid), (uint32_t)c, &count);
        if (s == NULL) {
            return -1;   /* cannot happen: meas_frames() bounds c by the DBC's chunks */
        }
        frame_begin(tx, lid, id, sample, f);
        tbm_codec_put_raw(f->data, &layout(lid)->signals[layout(lid)->mux_signal], (uint32_t)c);
        if (fd) {
            /* the last chunk carries the rest of the values only */
            const int used = n_values - c * TBM_PROTO_VALUES_FD < count ? n_values - c * TBM_PROTO_VALUES_FD : count;
            f->len = fd_len_for(slots_end_byte(s, used), layout(lid)->length);
        }
        for (j = 0; j < count; ++j) {
            const int g = meas_index(fd, c, j);
            if (g < n_values) {
                tx->saturated += (uint32_t)(meas_is_torque(g) ? put_drive_torque(f->data, &s[j], meas_value(m, g))
                                                              : tbm_codec_put(f->data, &s[j], meas_value(m, g)));
            }
        }
        frame_end(f);
    }
    return frames;
}

/* Chunked values into the generic slots of a SEQ or SETPOINT layout. */
static void put_slots(tbm_proto_tx_t *tx, tbm_can_frame_t *f, tbm_codec_layout_id_t lid, int slot0, int slots,
                      const tbm_real_t *v, int first, int count)
{
    int j;
    for (j = 0; j < slots && first + j < count; ++j) {
        tx->saturated += (uint32_t)tbm_codec_put(f->data, sig(lid, slot0 + j), v[first + j]);
    }
}

int tbm_proto_pack_seq(tbm_proto_tx_t *tx, tbm_bus_kind_t kind, int agent, uint16_t sample, int iteration,
                       uint8_t flags, const tbm_real_t *z, int n_z, tbm_can_frame_t *out, int max)
{
    const int fd = (int)kind == (int)TBM_BUS_FD;
    const tbm_codec_layout_id_t lid = fd ? TBM_CODEC_LAYOUT_SEQ_FD : TBM_CODEC_LAYOUT_SEQ;
    const int frames = tbm_proto_frames_needed(kind, TBM_MSG_SEQ, n_z);
    const int slot0 = fd ? TBM_CODEC_SEQ_FD_SLOT0 : TBM_CODEC_SEQ_SLOT0;
    const int slots = slots_of(kind);
    uint32_t id;
    int c;
    if (tx == NULL || z == NULL || out == NULL || !agent_ok(agent) || iteration < 1 || iteration > 15 ||
        (flags & ~SEQ_FLAGS) != 0u || frames < 0 || max < frames) {
        return -1;
    }
    id = tbm_proto_id(tx, TBM_MSG_SEQ, kind, agent);
    if (id == 0u) {
        return -1;
    }
    for (c = 0; c < frames; ++c) {
        tbm_can_frame_t *f = &out[c];
        frame_begin(tx, lid, id, sample, f);
        tbm_codec_put_raw(f->data, sig(lid, TBM_CODEC_SEQ_SIG_ITERATION), (uint32_t)iteration);
        tbm_codec_put_raw(f->data, sig(lid, TBM_CODEC_SEQ_SIG_CHUNK), (uint32_t)c);
        tbm_codec_put_raw(f->data, sig(lid, TBM_CODEC_SEQ_SIG_CONVERGED), (flags & TBM_SEQ_FLAG_CONVERGED) != 0u);
        tbm_codec_put_raw(f->data, sig(lid, TBM_CODEC_SEQ_SIG_SUBSTITUTED), (flags & TBM_SEQ_FLAG_SUBSTITUTED) != 0u);
        tbm_codec_put_raw(f->data, sig(lid, TBM_CODEC_SEQ_SIG_FINAL), (flags & TBM_SEQ_FLAG_FINAL) != 0u);
        put_slots(tx, f, lid, slot0, slots, z, c * slots, n_z);
        if (fd) {
            f->len = fd_len_for(slots_end_byte(sig(lid, slot0), n_z - c * slots < slots ? n_z - c * slots : slots),
                                layout(lid)->length);
        }
        frame_end(f);
    }
    return frames;
}

int tbm_proto_seq_values(int n_own, int n_blocks, int aggregate)
{
    if (n_own < 1 || n_own > TBM_MAX_MOTORS || n_blocks < 1 || n_blocks > TBM_MAX_BLOCKS) {
        return -1;
    }
    return aggregate != 0 ? n_own + n_blocks - 1 : n_own * n_blocks;
}

int tbm_proto_seq_aggregate(const tbm_real_t *z, int n_own, int n_blocks, tbm_real_t *out)
{
    const int count = tbm_proto_seq_values(n_own, n_blocks, 1);
    int b, k;
    if (z == NULL || out == NULL || count < 0) {
        return -1;
    }
    for (k = 0; k < n_own; ++k) {
        out[k] = z[k];
    }
    for (b = 1; b < n_blocks; ++b) {
        tbm_real_t sum = (tbm_real_t)0;
        for (k = 0; k < n_own; ++k) {
            sum += z[b * n_own + k];
        }
        out[n_own + b - 1] = sum / (tbm_real_t)n_own;
    }
    return count;
}

int tbm_proto_seq_expand(const tbm_real_t *v, int n_own, int n_blocks, tbm_real_t *z)
{
    int b, k;
    if (v == NULL || z == NULL || tbm_proto_seq_values(n_own, n_blocks, 1) < 0) {
        return -1;
    }
    /* v and z must not overlap (v is shorter: n_own + n_blocks - 1 <= n_own n_blocks) */
    for (b = n_blocks - 1; b >= 1; --b) {
        for (k = 0; k < n_own; ++k) {
            z[b * n_own + k] = v[n_own + b - 1];
        }
    }
    for (k = 0; k < n_own; ++k) {
        z[k] = v[k];
    }
    return n_own * n_blocks;
}

int tbm_proto_pack_setpoint(tbm_proto_tx_t *tx, tbm_bus_kind_t kind, int agent, uint16_t sample,
                            const tbm_real_t *torque_Nm, int count, tbm_can_frame_t *out, int max)
{
    const int fd = (int)kind == (int)TBM_BUS_FD;
    const tbm_codec_layout_id_t lid = fd ? TBM_CODEC_LAYOUT_SETPOINT_FD : TBM_CODEC_LAYOUT_SETPOINT;
    const int frames = tbm_proto_frames_needed(kind, TBM_MSG_SETPOINT, count);
    const int slot0 = fd ? TBM_CODEC_SETPOINT_FD_SLOT0 : TBM_CODEC_SETPOINT_SLOT0;
    const int slots = slots_of(kind);
    uint32_t id;
    int c;
    if (tx == NULL || torque_Nm == NULL || out == NULL || !agent_ok(agent) || frames < 0 || max < frames) {
        return -1;
    }
    id = tbm_proto_id(tx, TBM_MSG_SETPOINT, kind, agent);
    if (id == 0u) {
        return -1;
    }
    for (c = 0; c < frames; ++c) {
        tbm_can_frame_t *f = &out[c];
        frame_begin(tx, lid, id, sample, f);
        tbm_codec_put_raw(f->data, sig(lid, TBM_CODEC_SETPOINT_SIG_CHUNK), (uint32_t)c);
        put_slots(tx, f, lid, slot0, slots, torque_Nm, c * slots, count);
        if (fd) {
            f->len = fd_len_for(slots_end_byte(sig(lid, slot0), count - c * slots < slots ? count - c * slots : slots),
                                layout(lid)->length);
        }
        frame_end(f);
    }
    return frames;
}

#define STATUS_SIG(name) sig(TBM_CODEC_LAYOUT_STATUS, TBM_CODEC_STATUS_SIG_##name)

int tbm_proto_pack_status_page(tbm_proto_tx_t *tx, int agent, uint16_t sample, int page, const tbm_status_t *st,
                               tbm_can_frame_t *out)
{
    uint8_t *d;
    if (tx == NULL || st == NULL || out == NULL || !agent_ok(agent) || page < 0 || page >= TBM_PROTO_STATUS_PAGES ||
        tbm_proto_id(tx, TBM_MSG_STATUS, TBM_BUS_CLASSIC, agent) == 0u) {
        return -1;
    }
    frame_begin(tx, TBM_CODEC_LAYOUT_STATUS, tbm_proto_id(tx, TBM_MSG_STATUS, TBM_BUS_CLASSIC, agent), sample, out);
    d = out->data;
    tbm_codec_put_raw(d, STATUS_SIG(PAGE), (uint32_t)page);
    switch (page) {
    case 0:
        (void)tbm_codec_put_count(d, STATUS_SIG(MODE), st->mode);
        (void)tbm_codec_put_count(d, STATUS_SIG(CONVERGED), st->converged != 0u);
        (void)tbm_codec_put_count(d, STATUS_SIG(ITERATIONS), st->iterations_used);
        (void)tbm_codec_put(d, STATUS_SIG(CONV_RESIDUAL), st->conv_residual_Nm);
        break;
    case 1:
        (void)tbm_codec_put(d, STATUS_SIG(QP_RESIDUAL), st->qp_residual);
        (void)tbm_codec_put_count(d, STATUS_SIG(COMPUTE_TIME), st->compute_us);
        break;
    case 2:
        (void)tbm_codec_put_count(d, STATUS_SIG(REJ_CRC), st->rejects[TBM_RX_BAD_CRC]);
        (void)tbm_codec_put_count(d, STATUS_SIG(REJ_REPEATED), st->rejects[TBM_RX_BAD_COUNTER]);
        (void)tbm_codec_put_count(d, STATUS_SIG(REJ_STALE), st->rejects[TBM_RX_STALE_COUNTER]);
        (void)tbm_codec_put_count(d, STATUS_SIG(REJ_UNKNOWN_ID), st->rejects[TBM_RX_UNKNOWN_ID]);
        break;
    case 3:
        (void)tbm_codec_put_count(d, STATUS_SIG(REJ_LENGTH), st->rejects[TBM_RX_BAD_LENGTH]);
        (void)tbm_codec_put_count(d, STATUS_SIG(REJ_FD), st->rejects[TBM_RX_BAD_FD]);
        (void)tbm_codec_put_count(d, STATUS_SIG(REJ_PAST_SAMPLE), st->rejects[TBM_RX_PAST_SAMPLE]);
        (void)tbm_codec_put_count(d, STATUS_SIG(FAULTS), st->faults);
        break;
    case 5:
        (void)tbm_codec_put_count(d, STATUS_SIG(COMPUTE_COUNT), st->compute_count);
        break;
    default:
        (void)tbm_codec_put_count(d, STATUS_SIG(TIMEOUTS), st->timeouts);
        (void)tbm_codec_put_count(d, STATUS_SIG(SUBSTITUTED), st->substituted);
        (void)tbm_codec_put_count(d, STATUS_SIG(BUS_ERRORS), st->bus_errors);
        (void)tbm_codec_put_count(d, STATUS_SIG(SATURATED), st->saturated);
        break;
    }
    frame_end(out);
    return 1;
}

int tbm_proto_pack_status(tbm_proto_tx_t *tx, int agent, uint16_t sample, const tbm_status_t *st,
                          tbm_can_frame_t *out, int max)
{
    int page;
    if (tx == NULL || st == NULL || out == NULL || !agent_ok(agent) || max < TBM_PROTO_STATUS_PAGES) {
        return -1;
    }
    for (page = 0; page < TBM_PROTO_STATUS_PAGES; ++page) {
        (void)tbm_proto_pack_status_page(tx, agent, sample, page, st, &out[page]);
    }
    return TBM_PROTO_STATUS_PAGES;
}

int tbm_proto_pack_fault(tbm_proto_tx_t *tx, int source, uint16_t sample, int trip, tbm_fault_t code,
                         uint16_t detail, tbm_can_frame_t *out)
{
    const int supervisor = source == (int)SUPERVISOR_SOURCE;
    const tbm_codec_layout_id_t lid = supervisor ? TBM_CODEC_LAYOUT_TRIP : TBM_CODEC_LAYOUT_FAULT;
    uint32_t id;
    if (tx == NULL || out == NULL || (!supervisor && !agent_ok(source)) || (unsigned)code >= (unsigned)TBM_FAULT_CODE_COUNT_) {
        return -1;
    }
    id = tbm_proto_id(tx, TBM_MSG_FAULT, TBM_BUS_CLASSIC, source);
    if (id == 0u) {
        return -1;
    }
    frame_begin(tx, lid, id, sample, out);
    tbm_codec_put_raw(out->data, sig(lid, TBM_CODEC_FAULT_SIG_SEVERITY), trip != 0 ? 1u : 0u);
    tbm_codec_put_raw(out->data, sig(lid, TBM_CODEC_FAULT_SIG_CODE), (uint32_t)code);
    tbm_codec_put_raw(out->data, sig(lid, TBM_CODEC_FAULT_SIG_DETAIL), (uint32_t)detail);
    frame_end(out);
    return 1;
}

/* ---- receive ----------------------------------------------------------------------------------- */

static tbm_rx_class_t verdict(tbm_proto_rx_t *rx, tbm_rx_class_t c)
{
    if (rx->rejects[c] < 0xFFFFFFFFu) {
        rx->rejects[c] += 1u;
    }
    return c;
}

/* Alive counter check and update (rule 6 of tbm_proto.h). */
static tbm_rx_class_t check_alive(tbm_proto_rx_t *rx, uint32_t id, uint8_t counter)
{
    const uint8_t last = rx->last_counter[id];
    unsigned delta;
    if (last == NO_COUNTER) {
        rx->last_counter[id] = counter;
        return TBM_RX_OK;
    }
    delta = ((unsigned)counter - (unsigned)last) & 0x0Fu;
    if (delta == 0u) {
        return TBM_RX_BAD_COUNTER;
    }
    rx->last_counter[id] = counter;
    return delta <= MAX_ALIVE_DELTA ? TBM_RX_OK : TBM_RX_STALE_COUNTER;
}

static void decode_status(const uint8_t *d, int page, tbm_status_t *st)
{
    switch (page) {
    case 0:
        st->mode = (uint8_t)tbm_codec_get_raw(d, STATUS_SIG(MODE));
        st->converged = (uint8_t)tbm_codec_get_raw(d, STATUS_SIG(CONVERGED));
        st->iterations_used = (uint8_t)tbm_codec_get_raw(d, STATUS_SIG(ITERATIONS));
        st->conv_residual_Nm = tbm_codec_get(d, STATUS_SIG(CONV_RESIDUAL));
        break;
    case 1:
        st->qp_residual = tbm_codec_get(d, STATUS_SIG(QP_RESIDUAL));
        st->compute_us = tbm_codec_get_raw(d, STATUS_SIG(COMPUTE_TIME));
        break;
    case 2:
        st->rejects[TBM_RX_BAD_CRC] = (uint8_t)tbm_codec_get_raw(d, STATUS_SIG(REJ_CRC));
        st->rejects[TBM_RX_BAD_COUNTER] = (uint8_t)tbm_codec_get_raw(d, STATUS_SIG(REJ_REPEATED));
        st->rejects[TBM_RX_STALE_COUNTER] = (uint8_t)tbm_codec_get_raw(d, STATUS_SIG(REJ_STALE));
        st->rejects[TBM_RX_UNKNOWN_ID] = (uint8_t)tbm_codec_get_raw(d, STATUS_SIG(REJ_UNKNOWN_ID));
        break;
    case 3:
        st->rejects[TBM_RX_BAD_LENGTH] = (uint8_t)tbm_codec_get_raw(d, STATUS_SIG(REJ_LENGTH));
        st->rejects[TBM_RX_BAD_FD] = (uint8_t)tbm_codec_get_raw(d, STATUS_SIG(REJ_FD));
        st->rejects[TBM_RX_PAST_SAMPLE] = (uint8_t)tbm_codec_get_raw(d, STATUS_SIG(REJ_PAST_SAMPLE));
        st->faults = (uint8_t)tbm_codec_get_raw(d, STATUS_SIG(FAULTS));
        break;
    case 5:
        st->compute_count = tbm_codec_get_raw(d, STATUS_SIG(COMPUTE_COUNT));
        break;
    default:
        st->timeouts = (uint8_t)tbm_codec_get_raw(d, STATUS_SIG(TIMEOUTS));
        st->substituted = (uint8_t)tbm_codec_get_raw(d, STATUS_SIG(SUBSTITUTED));
        st->bus_errors = (uint8_t)tbm_codec_get_raw(d, STATUS_SIG(BUS_ERRORS));
        st->saturated = (uint8_t)tbm_codec_get_raw(d, STATUS_SIG(SATURATED));
        break;
    }
}

/* The values of the slots that lie within the frame's len bytes (a right-sized FD frame carries
 * only its chunk's values; n_values says how many). */
static void get_values(const uint8_t *d, uint8_t len, const tbm_codec_signal_t *s, int count, tbm_msg_t *msg)
{
    int j;
    for (j = 0; j < count && j < TBM_PROTO_VALUES_FD && (int)s[j].start + (int)s[j].length <= 8 * (int)len; ++j) {
        msg->values[j] = tbm_codec_get(d, &s[j]);
    }
    msg->n_values = (uint8_t)j;
}

static void decode_into(const tbm_can_frame_t *f, tbm_codec_layout_id_t lid, int source, uint32_t mux, tbm_msg_t *msg)
{
    const tbm_codec_layout_t *l = layout(lid);
    const uint8_t *d = f->data;
    int count = 0;
    const tbm_codec_signal_t *s;
    memset(msg, 0, sizeof(*msg));
    msg->source = (uint8_t)source;
    msg->fd = l->fd;
    msg->sample = (uint16_t)tbm_codec_get_raw(d, &l->signals[l->sample]);
    switch (lid) {
    case TBM_CODEC_LAYOUT_TRIP:
    case TBM_CODEC_LAYOUT_FAULT:
        msg->flags = tbm_codec_get_raw(d, sig(lid, TBM_CODEC_FAULT_SIG_SEVERITY)) != 0u ? 1u : 0u;
        msg->type = msg->flags != 0u ? TBM_MSG_TRIP : TBM_MSG_FAULT;
        msg->code = (uint16_t)tbm_codec_get_raw(d, sig(lid, TBM_CODEC_FAULT_SIG_CODE));
        msg->detail = (uint16_t)tbm_codec_get_raw(d, sig(lid, TBM_CODEC_FAULT_SIG_DETAIL));
        break;
    case TBM_CODEC_LAYOUT_SYNC:
        msg->type = TBM_MSG_SYNC;
        msg->flags = tbm_codec_get_raw(d, sig(lid, TBM_CODEC_SYNC_SIG_RESET)) != 0u ? TBM_SYNC_FLAG_RESET : 0u;
        break;
    case TBM_CODEC_LAYOUT_RESET:
        msg->type = TBM_MSG_RESET;
        msg->code = (uint16_t)tbm_codec_get_raw(d, sig(lid, TBM_CODEC_RESET_SIG_REASON));
        msg->detail = (uint16_t)tbm_codec_get_raw(d, sig(lid, TBM_CODEC_RESET_SIG_DETAIL));
        break;
    case TBM_CODEC_LAYOUT_CONFIG:
        msg->type = TBM_MSG_CONFIG;
        msg->version = (uint8_t)tbm_codec_get_raw(d, sig(lid, TBM_CODEC_CONFIG_SIG_VERSION));
        msg->hash = tbm_codec_get_raw(d, sig(lid, TBM_CODEC_CONFIG_SIG_HASH));
        break;
    case TBM_CODEC_LAYOUT_MEAS:
    case TBM_CODEC_LAYOUT_MEAS_FD:
        msg->type = TBM_MSG_MEAS;
        msg->chunk = (uint8_t)mux;
        s = tbm_codec_mux_signals(l, mux, &count);
        if (s != NULL) {
            int j;
            get_values(d, f->len, s, count, msg);
            for (j = 0; j < (int)msg->n_values; ++j) {
                /* the lowest raw value of a drive torque: not measured (put_drive_torque) */
                if (meas_is_torque(meas_index(l->fd != 0u, (int)mux, j)) && tbm_codec_get_int(d, &s[j]) == s[j].raw_min) {
                    msg->values[j] = (tbm_real_t)NAN;
                }
            }
        }
        break;
    case TBM_CODEC_LAYOUT_SEQ:
    case TBM_CODEC_LAYOUT_SEQ_FD:
        msg->type = TBM_MSG_SEQ;
        msg->iteration = (uint8_t)tbm_codec_get_raw(d, sig(lid, TBM_CODEC_SEQ_SIG_ITERATION));
        msg->chunk = (uint8_t)tbm_codec_get_raw(d, sig(lid, TBM_CODEC_SEQ_SIG_CHUNK));
        msg->flags = (uint8_t)((tbm_codec_get_raw(d, sig(lid, TBM_CODEC_SEQ_SIG_CONVERGED)) != 0u ?
                                TBM_SEQ_FLAG_CONVERGED : 0u) |
                               (tbm_codec_get_raw(d, sig(lid, TBM_CODEC_SEQ_SIG_SUBSTITUTED)) != 0u ?
                                TBM_SEQ_FLAG_SUBSTITUTED : 0u) |
                               (tbm_codec_get_raw(d, sig(lid, TBM_CODEC_SEQ_SIG_FINAL)) != 0u ?
                                TBM_SEQ_FLAG_FINAL : 0u));
        if (lid == TBM_CODEC_LAYOUT_SEQ_FD) {
            get_values(d, f->len, sig(lid, TBM_CODEC_SEQ_FD_SLOT0), TBM_CODEC_SEQ_FD_SLOTS, msg);
        } else {
            get_values(d, f->len, sig(lid, TBM_CODEC_SEQ_SLOT0), TBM_CODEC_SEQ_SLOTS, msg);
        }
        break;
    case TBM_CODEC_LAYOUT_SETPOINT:
    case TBM_CODEC_LAYOUT_SETPOINT_FD:
        msg->type = TBM_MSG_SETPOINT;
        msg->chunk = (uint8_t)tbm_codec_get_raw(d, sig(lid, TBM_CODEC_SETPOINT_SIG_CHUNK));
        if (lid == TBM_CODEC_LAYOUT_SETPOINT_FD) {
            get_values(d, f->len, sig(lid, TBM_CODEC_SETPOINT_FD_SLOT0), TBM_CODEC_SETPOINT_FD_SLOTS, msg);
        } else {
            get_values(d, f->len, sig(lid, TBM_CODEC_SETPOINT_SLOT0), TBM_CODEC_SETPOINT_SLOTS, msg);
        }
        break;
    case TBM_CODEC_LAYOUT_STATUS:
        msg->type = TBM_MSG_STATUS;
        msg->chunk = (uint8_t)mux;
        decode_status(d, (int)mux, &msg->status);
        break;
    default:
        msg->type = TBM_MSG_NONE;
        break;
    }
}

/* The codec layout of a message type and variant; TBM_CODEC_LAYOUT_COUNT_ for none. */
static tbm_codec_layout_id_t layout_of(tbm_msg_type_t type, int fd)
{
    switch ((int)type) {
    case TBM_MSG_TRIP:
        return TBM_CODEC_LAYOUT_TRIP;
    case TBM_MSG_FAULT:
        return TBM_CODEC_LAYOUT_FAULT;
    case TBM_MSG_SYNC:
        return TBM_CODEC_LAYOUT_SYNC;
    case TBM_MSG_CONFIG:
        return TBM_CODEC_LAYOUT_CONFIG;
    case TBM_MSG_RESET:
        return TBM_CODEC_LAYOUT_RESET;
    case TBM_MSG_MEAS:
        return fd ? TBM_CODEC_LAYOUT_MEAS_FD : TBM_CODEC_LAYOUT_MEAS;
    case TBM_MSG_SEQ:
        return fd ? TBM_CODEC_LAYOUT_SEQ_FD : TBM_CODEC_LAYOUT_SEQ;
    case TBM_MSG_SETPOINT:
        return fd ? TBM_CODEC_LAYOUT_SETPOINT_FD : TBM_CODEC_LAYOUT_SETPOINT;
    case TBM_MSG_STATUS:
        return TBM_CODEC_LAYOUT_STATUS;
    default:
        return TBM_CODEC_LAYOUT_COUNT_;
    }
}

/* The SYNC window and the confirmation of a jump (rule 7 of tbm_proto.h). */
static tbm_rx_class_t check_sync(tbm_proto_rx_t *rx, const tbm_can_frame_t *f, uint16_t current_sample)
{
    const tbm_codec_layout_t *l = layout(TBM_CODEC_LAYOUT_SYNC);
    const uint32_t s = tbm_codec_get_raw(f->data, &l->signals[l->sample]);
    const uint32_t d = (s - (uint32_t)current_sample) & 0xFFFFu;
    const int reset = tbm_codec_get_raw(f->data, sig(TBM_CODEC_LAYOUT_SYNC, TBM_CODEC_SYNC_SIG_RESET)) != 0u;
    if (reset || rx->sync_any != 0u || (d >= 1u && d <= TBM_PROTO_SYNC_MAX_GAP)) {
        rx->sync_any = 0u;
        rx->sync_confirm = 0u;
        return TBM_RX_OK;
    }
    if (d == 0u) {
        return TBM_RX_PAST_SAMPLE; /* the current sample again */
    }
    /* Out of the window: one more SYNC of a new numbering if it follows the last rejected one. */
    {
        const uint32_t dc = (s - (uint32_t)rx->sync_candidate) & 0xFFFFu;
        if (rx->sync_confirm > 0u && dc >= 1u && dc <= TBM_PROTO_SYNC_MAX_GAP) {
            rx->sync_confirm++;
        } else {
            rx->sync_confirm = 1u;
        }
    }
    rx->sync_candidate = (uint16_t)s;
    if (rx->sync_confirm >= TBM_PROTO_SYNC_CONFIRM) {
        rx->sync_confirm = 0u;
        return TBM_RX_OK;
    }
    return TBM_RX_PAST_SAMPLE; /* outside the window: counted with the past samples */
}

tbm_rx_class_t tbm_proto_decode(tbm_proto_rx_t *rx, const tbm_can_frame_t *f, uint16_t current_sample,
                                tbm_msg_t *msg)
{
    const tbm_codec_layout_t *l;
    tbm_codec_layout_id_t lid;
    uint32_t mux = 0u;
    tbm_rx_class_t c;
    tbm_msg_type_t type;
    int source = 0;
    int fd = 0;
    if (rx == NULL || f == NULL) {
        return TBM_RX_UNKNOWN_ID;
    }
    type = tbm_proto_plan_find(&rx->plan, f->id, f->fd != 0u, &source, &fd);
    lid = layout_of(type, fd);
    if (lid == TBM_CODEC_LAYOUT_COUNT_) {
        return verdict(rx, TBM_RX_UNKNOWN_ID);
    }
    l = layout(lid);
    if ((f->fd != 0u) != (l->fd != 0u)) {
        return verdict(rx, TBM_RX_BAD_FD);
    }
    if (!len_ok(l->length, f->len)) {
        return verdict(rx, TBM_RX_BAD_LENGTH);
    }
    if (f->data[0] != tbm_proto_crc8(f->id, f->data, f->len)) {
        return verdict(rx, TBM_RX_BAD_CRC);
    }
    if (l->mux_signal != 0xFFu) {
        mux = tbm_codec_get_raw(f->data, &l->signals[l->mux_signal]);
        if (tbm_codec_mux_signals(l, mux, NULL) == NULL) {
            return verdict(rx, TBM_RX_UNKNOWN_ID);
        }
    }
    c = check_alive(rx, f->id, (uint8_t)tbm_codec_get_raw(f->data, &l->signals[l->alive]));
    if (c != TBM_RX_OK) {
        return verdict(rx, c);
    }
    if (lid == TBM_CODEC_LAYOUT_SYNC) {
        c = check_sync(rx, f, current_sample);
        if (c != TBM_RX_OK) {
            return verdict(rx, c);
        }
    } else if (lid != TBM_CODEC_LAYOUT_TRIP && lid != TBM_CODEC_LAYOUT_FAULT && lid != TBM_CODEC_LAYOUT_CONFIG &&
               lid != TBM_CODEC_LAYOUT_RESET) {
        const uint32_t s = tbm_codec_get_raw(f->data, &l->signals[l->sample]);
        const uint32_t d = (s - (uint32_t)current_sample) & 0xFFu;
        if (d >= 0x80u) {
            return verdict(rx, TBM_RX_PAST_SAMPLE);
        }
    }
    if (msg != NULL) {
        decode_into(f, lid, source, mux, msg);
    }
    return verdict(rx, TBM_RX_OK);
}

/* ---- measurement reassembly -------------------------------------------------------------------- */

void tbm_proto_meas_begin(tbm_meas_asm_t *a, uint8_t sample_lo, int n_motors)
{
    if (a == NULL) {
        return;
    }
    memset(a, 0, sizeof(*a));
    a->sample_lo = sample_lo;
    a->fd = 0xFFu;
    a->n_motors = meas_frames(TBM_BUS_CLASSIC, n_motors) > 0 ? n_motors : 0;
}

int tbm_proto_meas_add(tbm_meas_asm_t *a, const tbm_msg_t *msg)
{
    const tbm_bus_kind_t kind = msg != NULL && msg->fd != 0u ? TBM_BUS_FD : TBM_BUS_CLASSIC;
    int frames, j, was_complete;
    uint64_t bit;
    if (a == NULL || msg == NULL || msg->type != TBM_MSG_MEAS || a->n_motors < 1 ||
        (uint8_t)(msg->sample & 0xFFu) != a->sample_lo) {
        return 0;
    }
    frames = meas_frames(kind, a->n_motors);
    if (a->fd != msg->fd) {   /* first chunk, or the bus kind changed: (re)start */
        a->fd = msg->fd;
        a->have = 0u;
        a->need = ((uint64_t)1u << frames) - 1u; /* frames <= 2 + TBM_MAX_MOTORS = 34 */
    }
    if ((int)msg->chunk >= frames) {
        return 0;
    }
    if (msg->fd != 0u) {
        /* a right-sized chunk must still carry every value of the set it covers */
        const int rest = MEAS_PER_MOTOR * a->n_motors + MEAS_FD_HEAD_VALUES - (int)msg->chunk * TBM_PROTO_VALUES_FD;
        if ((int)msg->n_values < (rest < TBM_PROTO_VALUES_FD ? rest : TBM_PROTO_VALUES_FD)) {
            return 0;
        }
    }
    was_complete = a->have == a->need;
    bit = (uint64_t)1u << msg->chunk;
    for (j = 0; j < (int)msg->n_values; ++j) {
        const int g = meas_index(msg->fd != 0u, (int)msg->chunk, j);
        const int i = (g - MEAS_FD_HEAD_VALUES) / MEAS_PER_MOTOR;
        if (g == 0) {
            a->meas.omega_m_rad_s = msg->values[j];
        } else if (g == 1) {
            a->meas.omega_ref_rad_s = msg->values[j];
        } else if (g == 2) {
            a->meas.load_Nm = msg->values[j];
        } else if (i < a->n_motors) {
            if (meas_is_torque(g)) {
                a->meas.drive_torque_Nm[i] = msg->values[j];
            } else {
                a->meas.omega_p_rad_s[i] = msg->values[j];
            }
        }
    }
    a->have |= bit;
    return !was_complete && a->have == a->need;
}
