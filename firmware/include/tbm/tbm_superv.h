/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file tbm_superv.h
 * @brief The supervisor's trip rule (Remark 1 of the design) and its output limit, as a pure module.
 *
 * Per motor i, from the drive's measured torque T_i (N m) and the rated torque T_N,i:
 *
 *   PEAK       T_i > T_N,i at any sample (or T_i not finite);
 *   OVERLOAD   T_i > overload_fraction T_N,i (0.8) for longer than overload_time_us (5 s): the time
 *              above accumulates over consecutive samples, each counting dt_us, and restarts at 0
 *              at the first sample at or below;
 *   OVERSPEED  omega_m > omega_max + overspeed_margin: trips every motor.
 *
 * Time is integer us (uint32_t): the caller's clock (t_us: any epoch, wrapping, as a bus node's
 * now_us) and the sample's length dt_us. An integer sum is exact: 500 samples of 10 000 us are
 * exactly 5 s, so "more than 5 s" trips at the 501st sample above, on every build; a float sum of
 * 0.01 s would land on either side of 5 s by rounding, and a double one is soft-float on a
 * single-precision FPU (Cortex-M4F), where every bus node runs this rule for its own motors. The
 * time above saturates at UINT32_MAX (71 min), far above any overload time.
 *
 * A trip is latched (tbm_superv_t.cause, at_us) until tbm_superv_reset_trip; what the node does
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
    uint32_t overload_time_us;              /**< longest time above the overload torque, us */
    tbm_real_t omega_min_rad_s;             /**< output limit: lowest reference, rad/s */
    tbm_real_t omega_max_rad_s;             /**< output limit: highest reference, rad/s */
    tbm_real_t overspeed_margin_rad_s;      /**< omega_m above omega_max by more than this trips, rad/s */
} tbm_superv_config_t;

/** Supervisor state (caller-owned). */
typedef struct {
    tbm_trip_cause_t cause[TBM_MAX_MOTORS]; /**< latched trip cause of each motor (TBM_TRIP_NONE: running) */
    uint32_t at_us[TBM_MAX_MOTORS];         /**< caller's time (t_us) of each latched trip, us */
    uint32_t over_us[TBM_MAX_MOTORS];       /**< time above the overload torque so far, us (saturates) */
    int tripped;                            /**< motors with a latched trip */
    uint32_t trips;                         /**< trips since init (a reset trip counts again) */
    uint32_t ref_clamped;                   /**< references tbm_superv_ref clamped */
    uint32_t violations;                    /**< setpoints outside [0, T_max] or not finite */
} tbm_superv_t;

/** Longest time above 0.8 T_N of the design (Remark 1), us. */
#define TBM_SUPERV_OVERLOAD_TIME_US 5000000u

/**
 * The design's rule for the parameters p: T_N = TBM_SUPERV_T_N_DEFAULT_NM and T_max from p for
 * every motor, overload at 0.8 T_N for 5 s, output limit 0..7 rad/s, overspeed margin 1 rad/s.
 * TBM_ERR_NULL or TBM_ERR_PARAM (tbm_params_check).
 */
tbm_err_t tbm_superv_config_default(tbm_superv_config_t *cfg, const tbm_params_t *p);

/**
 * The same rule for n motors with the setpoint limits T_max_Nm (n values, N m), without the
 * double-precision parameters (a bus node: its own motors). TBM_ERR_NULL, TBM_ERR_SIZE for n out
 * of 1..TBM_MAX_MOTORS, TBM_ERR_LIMITS for a limit not finite or <= 0.
 */
tbm_err_t tbm_superv_config_init(tbm_superv_config_t *cfg, int n_motors, const tbm_real_t *T_max_Nm);

/** Set motor i's rated torque (N m, > 0, finite) and its overload torque 0.8 T_N with it. */
tbm_err_t tbm_superv_set_rated(tbm_superv_config_t *cfg, int motor, tbm_real_t T_N_Nm);

/** Clear the state: nothing tripped, no counts. */
void tbm_superv_init(tbm_superv_t *st);

/**
 * One sample at time t_us lasting dt_us (us): the rule on the measured torques (n values, N m)
 * and omega_m (rad/s). Returns the number of motors that tripped in this sample (0 if none; a
 * latched motor does not trip again), or -1 for misuse (NULL, a bad configuration).
 */
int tbm_superv_step(tbm_superv_t *st, const tbm_superv_config_t *cfg, uint32_t t_us, uint32_t dt_us,
                    const tbm_real_t *torque_meas_Nm, tbm_real_t omega_m_rad_s);

/** The reference within the output limit [omega_min, omega_max] (a NaN: omega_min); counts a clamp.
 *  NULL st or cfg: 0 rad/s. */
tbm_real_t tbm_superv_ref(tbm_superv_t *st, const tbm_superv_config_t *cfg, tbm_real_t ref_rad_s);

/** Count the setpoints (n values, N m) outside [0, T_max,i] or not finite; returns this call's count. */
int tbm_superv_check_setpoints(tbm_superv_t *st, const tbm_superv_config_t *cfg, const tbm_real_t *setpoint_Nm);

/**
 * Motor i's drive reports a fault at time t_us (us): the CiA 402 statusword's fault bit, seen by the
 * supervisor in the drive's TPDO (tbm_cia402_on_tpdo, tbm_cia402_take_fault). Latches
 * TBM_TRIP_DRIVE_FAULT like a trip of the rule; returns 1 if the motor tripped now, 0 if it was
 * latched already, -1 for misuse (NULL, a motor out of range).
 */
int tbm_superv_drive_fault(tbm_superv_t *st, const tbm_superv_config_t *cfg, int motor, uint32_t t_us);

/** Clear motor i's latched trip (the explicit reset); TBM_ERR_SIZE for a motor out of range. */
tbm_err_t tbm_superv_reset_trip(tbm_superv_t *st, const tbm_superv_config_t *cfg, int motor);

#ifdef __cplusplus
}
#endif

#endif /* TBM_SUPERV_H */
