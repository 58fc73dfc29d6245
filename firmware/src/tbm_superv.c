/* SPDX-License-Identifier: Apache-2.0 */
/* The supervisor's trip rule and output limit (tbm_superv.h). */
#include <math.h>
#include <string.h>

#include "tbm/tbm_superv.h"

/* Remark 1 of the design: the output limit 0..7 rad/s (overload: TBM_SUPERV_OVERLOAD_TIME_US). */
#define OMEGA_MAX_RAD_S 7.0
#define OVERSPEED_MARGIN_RAD_S 1.0

tbm_err_t tbm_superv_config_init(tbm_superv_config_t *cfg, int n_motors, const tbm_real_t *T_max_Nm)
{
    int i;
    if (cfg == NULL || T_max_Nm == NULL) {
        return TBM_ERR_NULL;
    }
    if (n_motors < 1 || n_motors > TBM_MAX_MOTORS) {
        return TBM_ERR_SIZE;
    }
    for (i = 0; i < n_motors; ++i) {
        if (!(T_max_Nm[i] > (tbm_real_t)0) || !isfinite(T_max_Nm[i])) {
            return TBM_ERR_LIMITS;
        }
    }
    memset(cfg, 0, sizeof(*cfg));
    cfg->n_motors = n_motors;
    for (i = 0; i < n_motors; ++i) {
        cfg->T_max_Nm[i] = T_max_Nm[i];
        (void)tbm_superv_set_rated(cfg, i, (tbm_real_t)TBM_SUPERV_T_N_DEFAULT_NM);
    }
    cfg->overload_time_us = TBM_SUPERV_OVERLOAD_TIME_US;
    cfg->omega_min_rad_s = (tbm_real_t)0;
    cfg->omega_max_rad_s = (tbm_real_t)OMEGA_MAX_RAD_S;
    cfg->overspeed_margin_rad_s = (tbm_real_t)OVERSPEED_MARGIN_RAD_S;
    return TBM_OK;
}

tbm_err_t tbm_superv_config_default(tbm_superv_config_t *cfg, const tbm_params_t *p)
{
    tbm_real_t tmax[TBM_MAX_MOTORS];
    tbm_err_t err;
    int i;
    if (cfg == NULL || p == NULL) {
        return TBM_ERR_NULL;
    }
    err = tbm_params_check(p);
    if (err != TBM_OK) {
        return err;
    }
    for (i = 0; i < p->n_motors; ++i) {
        tmax[i] = (tbm_real_t)p->motor[i].T_max_Nm;
    }
    return tbm_superv_config_init(cfg, p->n_motors, tmax);
}

tbm_err_t tbm_superv_set_rated(tbm_superv_config_t *cfg, int motor, tbm_real_t T_N_Nm)
{
    if (cfg == NULL) {
        return TBM_ERR_NULL;
    }
    if (motor < 0 || motor >= cfg->n_motors) {
        return TBM_ERR_SIZE;
    }
    if (!(T_N_Nm > (tbm_real_t)0) || !isfinite(T_N_Nm)) {
        return TBM_ERR_PARAM;
    }
    cfg->T_N_Nm[motor] = T_N_Nm;
    /* 0.8 T_N as 4 T_N / 5: the product by 4 is exact, so the result is 0.8 T_N correctly rounded
     * in tbm_real_t (0.8 * 1875 = 1500 N m exactly, the design's T_max), without a double */
    cfg->overload_Nm[motor] = T_N_Nm * (tbm_real_t)4 / (tbm_real_t)5;
    return TBM_OK;
}

void tbm_superv_init(tbm_superv_t *st)
{
    if (st != NULL) {
        memset(st, 0, sizeof(*st));
    }
}

static int superv_config_ok(const tbm_superv_config_t *cfg)
{
    return cfg->n_motors >= 1 && cfg->n_motors <= TBM_MAX_MOTORS;
}

/* Latch motor i's trip (once). */
static int trip(tbm_superv_t *st, int i, tbm_trip_cause_t cause, uint32_t t_us)
{
    if (st->cause[i] != TBM_TRIP_NONE) {
        return 0;
    }
    st->cause[i] = cause;
    st->at_us[i] = t_us;
    st->tripped++;
    st->trips++;
    return 1;
}

int tbm_superv_step(tbm_superv_t *st, const tbm_superv_config_t *cfg, uint32_t t_us, uint32_t dt_us,
                    const tbm_real_t *torque_meas_Nm, tbm_real_t omega_m_rad_s)
{
    int i, count = 0;
    if (st == NULL || cfg == NULL || torque_meas_Nm == NULL || !superv_config_ok(cfg)) {
        return -1;
    }
    for (i = 0; i < cfg->n_motors; ++i) {
        const tbm_real_t T = torque_meas_Nm[i];
        /* negated comparisons: a NaN torque trips (PEAK) instead of passing */
        if (!(T <= cfg->T_N_Nm[i])) {
            count += trip(st, i, TBM_TRIP_PEAK, t_us);
        }
        if (T > cfg->overload_Nm[i]) {
            /* saturating: a sum that wrapped would restart the count below the limit */
            st->over_us[i] = dt_us > UINT32_MAX - st->over_us[i] ? UINT32_MAX : st->over_us[i] + dt_us;
            if (st->over_us[i] > cfg->overload_time_us) {
                count += trip(st, i, TBM_TRIP_OVERLOAD, t_us);
            }
        } else {
            st->over_us[i] = 0u;
        }
    }
    if (!(omega_m_rad_s <= cfg->omega_max_rad_s + cfg->overspeed_margin_rad_s)) {
        for (i = 0; i < cfg->n_motors; ++i) {
            count += trip(st, i, TBM_TRIP_OVERSPEED, t_us);
        }
    }
    return count;
}

int tbm_superv_drive_fault(tbm_superv_t *st, const tbm_superv_config_t *cfg, int motor, uint32_t t_us)
{
    if (st == NULL || cfg == NULL || !superv_config_ok(cfg) || motor < 0 || motor >= cfg->n_motors) {
        return -1;
    }
    return trip(st, motor, TBM_TRIP_DRIVE_FAULT, t_us);
}

tbm_real_t tbm_superv_ref(tbm_superv_t *st, const tbm_superv_config_t *cfg, tbm_real_t ref_rad_s)
{
    tbm_real_t lo, hi, r;
    if (st == NULL || cfg == NULL) {
        return (tbm_real_t)0; /* misuse: standstill, the safe reference */
    }
    lo = cfg->omega_min_rad_s;
    hi = cfg->omega_max_rad_s;
    /* NaN-safe: a NaN fails the first comparison and becomes lo */
    r = ref_rad_s >= lo ? (ref_rad_s <= hi ? ref_rad_s : hi) : lo;
    if (!(r == ref_rad_s)) {
        st->ref_clamped++;
    }
    return r;
}

int tbm_superv_check_setpoints(tbm_superv_t *st, const tbm_superv_config_t *cfg, const tbm_real_t *setpoint_Nm)
{
    int i, count = 0;
    if (st == NULL || cfg == NULL || setpoint_Nm == NULL || !superv_config_ok(cfg)) {
        return -1;
    }
    for (i = 0; i < cfg->n_motors; ++i) {
        if (!(setpoint_Nm[i] >= (tbm_real_t)0 && setpoint_Nm[i] <= cfg->T_max_Nm[i])) {
            ++count;
        }
    }
    st->violations += (uint32_t)count;
    return count;
}

tbm_err_t tbm_superv_reset_trip(tbm_superv_t *st, const tbm_superv_config_t *cfg, int motor)
{
    if (st == NULL || cfg == NULL) {
        return TBM_ERR_NULL;
    }
    if (motor < 0 || motor >= cfg->n_motors || !superv_config_ok(cfg)) {
        return TBM_ERR_SIZE;
    }
    if (st->cause[motor] != TBM_TRIP_NONE) {
        st->cause[motor] = TBM_TRIP_NONE;
        st->tripped--;
    }
    st->over_us[motor] = 0u;
    return TBM_OK;
}
