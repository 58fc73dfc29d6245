/* SPDX-License-Identifier: Apache-2.0 */
/* CiA 402 drives from the controller's side: power state machine and process data (tbm_cia402.h). */
#include <math.h>
#include <string.h>

#include "tbm/tbm_cia402.h"

/* The node does no double arithmetic (a single-precision MCU links no soft-float helpers): every
 * conversion here is in tbm_real_t, and the per mille stay within +-TBM_CIA402_PM_MAX. */
#define PM_MAX ((tbm_real_t)32767)

uint32_t tbm_cia402_rpdo_id(int node_id)
{
    return TBM_CIA402_RPDO1_BASE + ((uint32_t)node_id & 0x7Fu);
}

uint32_t tbm_cia402_tpdo_id(int node_id)
{
    return TBM_CIA402_TPDO1_BASE + ((uint32_t)node_id & 0x7Fu);
}

/* v (|v| <= PM_MAX) rounded to the nearest integer, half away from zero. */
static int32_t round_half_away(tbm_real_t v)
{
    return v >= (tbm_real_t)0 ? (int32_t)(v + (tbm_real_t)0.5) : -(int32_t)(-v + (tbm_real_t)0.5);
}

/* floor / ceil of v (|v| <= PM_MAX + 1). */
static int32_t floor_i32(tbm_real_t v)
{
    const int32_t t = (int32_t)v; /* toward zero */
    return (tbm_real_t)t > v ? t - 1 : t;
}

static int32_t ceil_i32(tbm_real_t v)
{
    const int32_t t = (int32_t)v;
    return (tbm_real_t)t < v ? t + 1 : t;
}

tbm_err_t tbm_cia402_drive_init(tbm_cia402_drive_t *d, int node_id, tbm_real_t rated_Nm, tbm_real_t T_min_Nm,
                                tbm_real_t T_max_Nm)
{
    tbm_real_t lo, hi, tol;
    int32_t ilo, ihi;
    if (d == NULL) {
        return TBM_ERR_NULL;
    }
    memset(d, 0, sizeof(*d));
    d->state = (uint8_t)TBM_CIA402_UNKNOWN;
    if (node_id < TBM_CIA402_NODE_ID_MIN || node_id > TBM_CIA402_NODE_ID_MAX) {
        return TBM_ERR_SETTING;
    }
    if (!isfinite(rated_Nm) || rated_Nm <= (tbm_real_t)0) {
        return TBM_ERR_PARAM;
    }
    if (!isfinite(T_min_Nm) || !isfinite(T_max_Nm) || T_min_Nm > T_max_Nm) {
        return TBM_ERR_LIMITS;
    }
    lo = T_min_Nm * (tbm_real_t)1000 / rated_Nm;
    hi = T_max_Nm * (tbm_real_t)1000 / rated_Nm;
    if (!(lo >= -PM_MAX && hi <= PM_MAX)) {
        return TBM_ERR_LIMITS;
    }
    /* inward: the drive never gets a torque outside [T_min, T_max]; the tolerance (1e-4 per
     * mille) forgives the rounding of limits that are whole per mille, e.g. 1500 of 1875 N m */
    tol = (tbm_real_t)1e-4;
    ilo = ceil_i32(lo - tol);
    ihi = floor_i32(hi + tol);
    if (ilo > ihi) {
        return TBM_ERR_LIMITS;
    }
    d->node_id = (uint8_t)node_id;
    d->rated_Nm = rated_Nm;
    d->lo_pm = (int16_t)ilo;
    d->hi_pm = (int16_t)ihi;
    d->resets_left = (uint8_t)TBM_CIA402_FAULT_RESETS_MAX;
    return TBM_OK;
}

tbm_cia402_state_t tbm_cia402_decode(uint16_t statusword)
{
    /* CiA 402 statusword: bit 0 ready to switch on, 1 switched on, 2 operation enabled, 3 fault,
     * 5 quick stop (0: active), 6 switch on disabled */
    const uint16_t s4f = (uint16_t)(statusword & 0x4Fu);
    const uint16_t s6f = (uint16_t)(statusword & 0x6Fu);
    if (s4f == 0x00u) {
        return TBM_CIA402_NOT_READY;
    }
    if (s4f == 0x40u) {
        return TBM_CIA402_SWITCH_ON_DISABLED;
    }
    if (s4f == 0x0Fu) {
        return TBM_CIA402_FAULT_REACTION;
    }
    if (s4f == 0x08u) {
        return TBM_CIA402_FAULT;
    }
    if (s6f == 0x21u) {
        return TBM_CIA402_READY;
    }
    if (s6f == 0x23u) {
        return TBM_CIA402_SWITCHED_ON;
    }
    if (s6f == 0x27u) {
        return TBM_CIA402_OPERATION_ENABLED;
    }
    if (s6f == 0x07u) {
        return TBM_CIA402_QUICK_STOP;
    }
    return TBM_CIA402_UNKNOWN;
}

int16_t tbm_cia402_torque_to_pm(tbm_real_t torque_Nm, tbm_real_t rated_Nm, int16_t lo_pm, int16_t hi_pm,
                                int *clamped)
{
    tbm_real_t pm;
    int c = 0;
    int16_t out;
    if (!isfinite(torque_Nm) || !isfinite(rated_Nm) || rated_Nm <= (tbm_real_t)0) {
        if (clamped != NULL) {
            *clamped = 1;
        }
        return 0;
    }
    pm = torque_Nm * (tbm_real_t)1000 / rated_Nm;
    /* saturate before rounding: pm may be far outside int16 (or inf) */
    if (!(pm >= (tbm_real_t)lo_pm)) {
        out = lo_pm;
        if (pm < (tbm_real_t)lo_pm - (tbm_real_t)0.5) {
            c = 1; /* more than rounding moved it */
        }
    } else if (!(pm <= (tbm_real_t)hi_pm)) {
        out = hi_pm;
        if (pm > (tbm_real_t)hi_pm + (tbm_real_t)0.5) {
            c = 1;
        }
    } else {
        out = (int16_t)round_half_away(pm);
    }
    if (clamped != NULL) {
        *clamped = c;
    }
    return out;
}

tbm_real_t tbm_cia402_pm_to_Nm(int16_t pm, tbm_real_t rated_Nm)
{
    return (tbm_real_t)pm * rated_Nm / (tbm_real_t)1000;
}

uint16_t tbm_cia402_next_controlword(tbm_cia402_drive_t *d, int enable)
{
    if (d == NULL) {
        return TBM_CIA402_CW_DISABLE_VOLTAGE;
    }
    switch ((tbm_cia402_state_t)d->state) {
    case TBM_CIA402_SWITCH_ON_DISABLED:
        return TBM_CIA402_CW_SHUTDOWN;
    case TBM_CIA402_READY:
        return enable ? TBM_CIA402_CW_SWITCH_ON : TBM_CIA402_CW_SHUTDOWN;
    case TBM_CIA402_SWITCHED_ON:
    case TBM_CIA402_OPERATION_ENABLED:
        return enable ? TBM_CIA402_CW_ENABLE_OPERATION : TBM_CIA402_CW_SHUTDOWN;
    case TBM_CIA402_QUICK_STOP:
        return TBM_CIA402_CW_DISABLE_VOLTAGE;
    case TBM_CIA402_FAULT:
        /* a fault reset is the rising edge of bit 7: one controlword without it in between */
        if ((d->controlword & TBM_CIA402_CW_FAULT_RESET) == 0u && d->resets_left > 0u) {
            return TBM_CIA402_CW_FAULT_RESET;
        }
        return TBM_CIA402_CW_DISABLE_VOLTAGE;
    case TBM_CIA402_FAULT_REACTION:
    case TBM_CIA402_NOT_READY:
    case TBM_CIA402_UNKNOWN:
    case TBM_CIA402_STATE_COUNT_:
    default:
        return TBM_CIA402_CW_DISABLE_VOLTAGE;
    }
}

static void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}

int tbm_cia402_pack_rpdo(tbm_cia402_drive_t *d, tbm_real_t torque_Nm, int enable, tbm_can_frame_t *out)
{
    uint16_t cw;
    int16_t pm = 0;
    if (d == NULL || out == NULL) {
        return 0;
    }
    cw = tbm_cia402_next_controlword(d, enable);
    if ((cw & TBM_CIA402_CW_FAULT_RESET) != 0u) {
        d->resets_left--;
        d->resets++;
    }
    d->target_pm_sent = 0u;
    if (!isfinite(torque_Nm)) {
        d->nonfinite++;
    } else if (!enable || d->state != (uint8_t)TBM_CIA402_OPERATION_ENABLED) {
        d->refused++;
    } else {
        int clamped = 0;
        d->target_pm_sent = 1u;
        pm = tbm_cia402_torque_to_pm(torque_Nm, d->rated_Nm, d->lo_pm, d->hi_pm, &clamped);
        if (clamped) {
            d->saturated++;
        }
    }
    d->controlword = cw;
    memset(out, 0, sizeof(*out));
    out->id = tbm_cia402_rpdo_id((int)d->node_id);
    out->len = (uint8_t)TBM_CIA402_RPDO_LEN;
    out->fd = 0u;
    put_u16(&out->data[TBM_CIA402_RPDO_CONTROLWORD_BYTE], cw);
    put_u16(&out->data[TBM_CIA402_RPDO_TARGET_TORQUE_BYTE], (uint16_t)pm);
    out->data[TBM_CIA402_RPDO_MODE_BYTE] = (uint8_t)TBM_CIA402_MODE_CST;
    return 1;
}

static uint16_t get_u16(const uint8_t *p)
{
    return (uint16_t)((uint16_t)p[0] | (uint16_t)((uint16_t)p[1] << 8));
}

/* Two's complement little endian without implementation-defined conversions. */
static int16_t get_i16(const uint8_t *p)
{
    const int32_t u = (int32_t)p[0] | ((int32_t)p[1] << 8);
    return (int16_t)(u >= 0x8000 ? u - 0x10000 : u);
}

static int32_t get_i32(const uint8_t *p)
{
    const int64_t u = (int64_t)p[0] | ((int64_t)p[1] << 8) | ((int64_t)p[2] << 16) | ((int64_t)p[3] << 24);
    return (int32_t)(u >= 0x80000000LL ? u - 0x100000000LL : u);
}

static void begin_fault(tbm_cia402_drive_t *d, tbm_cia402_fault_t why)
{
    if (d->fault_active) {
        return;
    }
    d->fault_active = 1u;
    d->fault_new = 1u;
    d->fault_reason = (uint8_t)why;
    d->faults++;
}

int tbm_cia402_on_tpdo(tbm_cia402_drive_t *d, const tbm_can_frame_t *f)
{
    tbm_cia402_state_t st;
    uint8_t was;
    if (d == NULL || f == NULL || f->id != tbm_cia402_tpdo_id((int)d->node_id)) {
        return 0;
    }
    if (f->len != (uint8_t)TBM_CIA402_TPDO_LEN) {
        return -1;
    }
    was = d->state;
    d->statusword = get_u16(&f->data[TBM_CIA402_TPDO_STATUSWORD_BYTE]);
    d->torque_pm = get_i16(&f->data[TBM_CIA402_TPDO_TORQUE_BYTE]);
    d->velocity = get_i32(&f->data[TBM_CIA402_TPDO_VELOCITY_BYTE]);
    d->have_tpdo = 1u;
    d->age = 0u;
    st = tbm_cia402_decode(d->statusword);
    d->state = (uint8_t)st;
    if ((d->statusword & TBM_CIA402_SW_FAULT) != 0u) {
        begin_fault(d, TBM_CIA402_FAULT_STATUSWORD);
    } else if (st == TBM_CIA402_OPERATION_ENABLED) {
        /* the episode ends where the drive runs again: the next fault gets its resets */
        d->fault_active = 0u;
        d->resets_left = (uint8_t)TBM_CIA402_FAULT_RESETS_MAX;
    } else if (was == (uint8_t)TBM_CIA402_OPERATION_ENABLED &&
               d->controlword == TBM_CIA402_CW_ENABLE_OPERATION) {
        begin_fault(d, TBM_CIA402_FAULT_DROPPED);
    } else {
        /* on the way up (or down on command): nothing to report */
    }
    return 1;
}

void tbm_cia402_tick(tbm_cia402_drive_t *d)
{
    if (d == NULL) {
        return;
    }
    if (d->age < 255u) {
        d->age++;
    }
    /* age counts this sample too: the TPDO of the sample it arrived in makes age 1 here */
    if (d->have_tpdo && d->age > (uint8_t)TBM_CIA402_TPDO_TIMEOUT_SAMPLES) {
        d->have_tpdo = 0u;
        d->state = (uint8_t)TBM_CIA402_UNKNOWN;
        begin_fault(d, TBM_CIA402_FAULT_SILENT);
    }
}

int tbm_cia402_take_fault(tbm_cia402_drive_t *d, tbm_cia402_fault_t *reason)
{
    int r;
    if (d == NULL) {
        return 0;
    }
    r = d->fault_new ? 1 : 0;
    d->fault_new = 0u;
    if (reason != NULL) {
        *reason = (tbm_cia402_fault_t)d->fault_reason;
    }
    return r;
}

void tbm_cia402_clear_faults(tbm_cia402_drive_t *d)
{
    if (d == NULL) {
        return;
    }
    d->resets_left = (uint8_t)TBM_CIA402_FAULT_RESETS_MAX;
    d->fault_active = 0u;
}

tbm_real_t tbm_cia402_torque_Nm(const tbm_cia402_drive_t *d)
{
    if (d == NULL || !d->have_tpdo) {
        return (tbm_real_t)NAN;
    }
    return tbm_cia402_pm_to_Nm(d->torque_pm, d->rated_Nm);
}

tbm_real_t tbm_cia402_velocity_rad_s(const tbm_cia402_drive_t *d)
{
    if (d == NULL || !d->have_tpdo) {
        return (tbm_real_t)NAN;
    }
    return (tbm_real_t)d->velocity * (tbm_real_t)TBM_CIA402_VELOCITY_UNIT_RAD_S;
}
