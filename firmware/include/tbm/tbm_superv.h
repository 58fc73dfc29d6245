/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file tbm_superv.h
 * @brief The supervisor's trip rule (Remark 1 of the design) and its output limit, as a pure module.
 *
 * Per motor i, from the drive's measured torque T_i (N m) and the rated torque T_N,i:
 *
 *   PEAK       T_i > T_N,i at any sample (or T_i not finite);
 *   OVERLOAD   T_i > overload_fraction T_N,i (0.8) for longer than overload_time_s (5 s): the time
 *              above accumulates over consecutive samples, each counting dt_s, and restarts at 0
 *              at the first sample at or below;
 *   OVERSPEED  omega_m > omega_max + overspeed_margin: trips every motor.
 *
 * A trip is latched (tbm_superv_t.cause, at_s) until tbm_superv_reset_trip; what the node does
 * on a trip (TRIP frame, safe stop) is the node's. The design's output limit
 * omega_min <= omega_m <= omega_max (0..7 rad/s): tbm_superv_ref clamps a reference into it and
 * counts every one it had to clamp (a NaN becomes omega_min). tbm_superv_check_setpoints counts
 * the setpoints outside [0, T_max,i] or not finite: the violations, which must stay 0.
 *
 * Pure: no clock (the caller passes the time), no heap, fixed sizes; the state is caller-owned.
 */
#ifndef TBM_SUPERV_H
#define TBM_SUPERV_H

#include <stdint.h>

#include "tbm/tbm_model.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Rated motor torque T_N of the design, N m (Remark 1; T_max = 0.8 T_N = 1500 N m). */
#define TBM_SUPERV_T_N_DEFAULT_NM 1875.0

/** What the rule is checked against. */
typedef struct {
    int n_motors;                           /**< n */
    tbm_real_t T_N_Nm[TBM_MAX_MOTORS];      /**< rated torque of each motor, N m */
    tbm_real_t T_max_Nm[TBM_MAX_MOTORS];    /**< setpoint limit of each motor (the violations), N m */
    tbm_real_t overload_Nm[TBM_MAX_MOTORS]; /**< overload_fraction T_N, N m (tbm_superv_config_default) */
    tbm_real_t overload_time_s;             /**< longest time above the overload torque, s */
    tbm_real_t omega_min_rad_s;             /**< output limit: lowest reference, rad/s */
    tbm_real_t omega_max_rad_s;             /**< output limit: highest reference, rad/s */
    tbm_real_t overspeed_margin_rad_s;      /**< omega_m above omega_max by more than this trips, rad/s */
} tbm_superv_config_t;

/** Supervisor state (caller-owned). */
typedef struct {
    tbm_trip_cause_t cause[TBM_MAX_MOTORS]; /**< latched trip cause of each motor (TBM_TRIP_NONE: running) */
    double at_s[TBM_MAX_MOTORS];            /**< time of each latched trip, s */
    double over_s[TBM_MAX_MOTORS];          /**< time above the overload torque so far, s */
    int tripped;                            /**< motors with a latched trip */
    uint32_t trips;                         /**< trips since init (a reset trip counts again) */
    uint32_t ref_clamped;                   /**< references tbm_superv_ref clamped */
    uint32_t violations;                    /**< setpoints outside [0, T_max] or not finite */
} tbm_superv_t;

/**
 * The design's rule for the parameters p: T_N = TBM_SUPERV_T_N_DEFAULT_NM and T_max from p for
 * every motor, overload at 0.8 T_N for 5 s, output limit 0..7 rad/s, overspeed margin 1 rad/s.
 * TBM_ERR_NULL or TBM_ERR_PARAM (tbm_params_check).
 */
tbm_err_t tbm_superv_config_default(tbm_superv_config_t *cfg, const tbm_params_t *p);

/** Set motor i's rated torque (N m, > 0, finite) and its overload torque 0.8 T_N with it. */
tbm_err_t tbm_superv_set_rated(tbm_superv_config_t *cfg, int motor, double T_N_Nm);

/** Clear the state: nothing tripped, no counts. */
void tbm_superv_init(tbm_superv_t *st);

/**
 * One sample at time t_s lasting dt_s (s, >= 0): the rule on the measured torques (n values, N m)
 * and omega_m (rad/s). Returns the number of motors that tripped in this sample (0 if none; a
 * latched motor does not trip again), or -1 for misuse (NULL, a bad dt_s or configuration).
 */
int tbm_superv_step(tbm_superv_t *st, const tbm_superv_config_t *cfg, double t_s, double dt_s,
                    const tbm_real_t *torque_meas_Nm, tbm_real_t omega_m_rad_s);

/** The reference within the output limit [omega_min, omega_max] (a NaN: omega_min); counts a clamp.
 *  NULL st or cfg: 0 rad/s. */
tbm_real_t tbm_superv_ref(tbm_superv_t *st, const tbm_superv_config_t *cfg, tbm_real_t ref_rad_s);

/** Count the setpoints (n values, N m) outside [0, T_max,i] or not finite; returns this call's count. */
int tbm_superv_check_setpoints(tbm_superv_t *st, const tbm_superv_config_t *cfg, const tbm_real_t *setpoint_Nm);

/**
 * Motor i's drive reports a fault at time t_s (s): the CiA 402 statusword's fault bit, seen by the
 * supervisor in the drive's TPDO (tbm_cia402_on_tpdo, tbm_cia402_take_fault). Latches
 * TBM_TRIP_DRIVE_FAULT like a trip of the rule; returns 1 if the motor tripped now, 0 if it was
 * latched already, -1 for misuse (NULL, a motor out of range).
 */
int tbm_superv_drive_fault(tbm_superv_t *st, const tbm_superv_config_t *cfg, int motor, double t_s);

/** Clear motor i's latched trip (the explicit reset); TBM_ERR_SIZE for a motor out of range. */
tbm_err_t tbm_superv_reset_trip(tbm_superv_t *st, const tbm_superv_config_t *cfg, int motor);

#ifdef __cplusplus
}
#endif

#endif /* TBM_SUPERV_H */
