/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file tbm_plaus.h
 * @brief Plausibility of the measurements: range, rate and cross checks, hold-last-good, fault after k.
 *
 * Signals, in this order: omega_p,1..n (rad/s), omega_m (rad/s), T_L (N m) (the fields of a
 * tbm_meas_t; the reference is no measurement and is not checked). Per sample and signal x:
 *
 *   range   |x| <= x_max (omega_m_max; omega_p,i: i_m,i omega_m_max; load_max); a NaN fails it;
 *   rate    |x - x_last_good| <= step (h + 1), h the samples held since x_last_good: the most the
 *           signal can move in that time, step = rate bound * Ts (+ the ripple allowance for omega_m);
 *   cross   omega_m only: |omega_m - mean_i omega_p,i / i_m,i| <= cross_tol, with the pinion
 *           speeds of this sample as checked (the motor-side estimate is n sensors against one).
 *
 * A sample of a signal that fails is never passed on: the output holds the last good value, the
 * failure is counted, and the signal's run h grows. A run of k (plaus_samples) failures in a row
 * raises the fault (tbm_plaus_t.fault, and fault_events counts each raise). A value that fails only
 * the rate check but is confirmed by the next sample (within step of it) is a real step, not a
 * glitch: that next sample is accepted, so a load step is delayed by one sample and never faults.
 * A run ends at the first good sample, which clears the fault of that signal.
 *
 * Defaults (tbm_plaus_config_from, from the settings plaus_* of tbm_agent_settings_t):
 *   load_max   = plaus_load_max_Nm, or 0: 2 sum_i i_m,i q_i T_max,i, twice the load all drives hold
 *                at T_max (the equilibrium of the model at omega = 0);
 *   a_m        = (sum_i i_m,i q_i T_max,i + load_max) / (J_m + sum_i i_m,i^2 (J_d,i q_i^2 + J_c,i)):
 *                the cutterhead's acceleration at full torque against the largest load on the
 *                rigid machine, rad/s^2; the pinions' i_m,i a_m;
 *   steps      = plaus_rate_factor a Ts for the speeds, plus plaus_cross_tol_rad_s for omega_m (its
 *                gear-mesh ripple, which no rigid bound covers: up to 0.57 rad/s in set3); for the
 *                load load_max Ts / plaus_load_rise_s.
 *
 * The state is caller-owned and fixed in size; no heap, no clock (Ts is in the configuration).
 */
#ifndef TBM_PLAUS_H
#define TBM_PLAUS_H

#include <stdint.h>

#include "tbm/tbm_model.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Signals checked: n pinion speeds, omega_m and the load. */
#define TBM_PLAUS_MAX_SIGNALS (TBM_MAX_MOTORS + 2)

/** Index of omega_m among the signals of n motors (the pinion speeds are 0..n-1). */
#define TBM_PLAUS_OMEGA_M(n) (n)
/** Index of the load among the signals of n motors. */
#define TBM_PLAUS_LOAD(n) ((n) + 1)

/** Why a sample of a signal failed (tbm_plaus_t.last_cause), bit flags. */
#define TBM_PLAUS_RANGE 0x1u
#define TBM_PLAUS_RATE 0x2u
#define TBM_PLAUS_CROSS 0x4u

/** The checks' limits (what tbm_plaus_config_from derives; any may be set directly). */
typedef struct {
    int n_motors;                                /**< n */
    int k_fault;                                 /**< failures in a row that raise the fault, >= 1 */
    tbm_real_t max[TBM_PLAUS_MAX_SIGNALS];       /**< range: |x| <= max, rad/s or N m */
    tbm_real_t step[TBM_PLAUS_MAX_SIGNALS];      /**< rate: most change per sample, rad/s or N m */
    tbm_real_t inv_i_m[TBM_MAX_MOTORS];          /**< 1 / i_m,i: pinion to cutterhead speed */
    tbm_real_t cross_tol_rad_s;                  /**< cross check of omega_m, rad/s */
} tbm_plaus_config_t;

/** State of the checks (caller-owned). */
typedef struct {
    tbm_real_t last[TBM_PLAUS_MAX_SIGNALS];      /**< last good value (what a failing sample is replaced by) */
    tbm_real_t cand[TBM_PLAUS_MAX_SIGNALS];      /**< the last rate-only failure (a step to confirm) */
    int held[TBM_PLAUS_MAX_SIGNALS];             /**< failures in a row */
    unsigned char cand_ok[TBM_PLAUS_MAX_SIGNALS];/**< 1: cand holds a rate-only failure of the previous sample */
    unsigned char last_cause[TBM_PLAUS_MAX_SIGNALS]; /**< TBM_PLAUS_* of the signal's last failure */
    uint32_t rejected[TBM_PLAUS_MAX_SIGNALS];    /**< failed samples of each signal, in total */
    uint32_t rejected_total;                     /**< failed samples of all signals, in total */
    uint32_t fault_events;                       /**< times a signal reached k failures in a row */
    int fault;                                   /**< 1 while some signal has k or more failures in a row */
    int fault_signal;                            /**< the first such signal (-1: none) */
    int started;                                 /**< 0 until the first sample (tbm_plaus_start) */
} tbm_plaus_t;

/** The plaus_* settings of tbm_agent_settings_t (firmware/schema/tbm.toml: ranges, defaults). */
typedef struct {
    double Ts_s;                  /**< sample time, s */
    int samples;                  /**< plaus_samples: k */
    double omega_m_max_rad_s;     /**< plaus_omega_m_max_rad_s */
    double load_max_Nm;           /**< plaus_load_max_Nm (0: derived) */
    double rate_factor;           /**< plaus_rate_factor */
    double load_rise_s;           /**< plaus_load_rise_s */
    double cross_tol_rad_s;       /**< plaus_cross_tol_rad_s */
} tbm_plaus_settings_t;

/**
 * The limits for parameters p (n motors) and settings s, as the file comment derives them.
 * TBM_ERR_NULL, TBM_ERR_PARAM (tbm_params_check) or TBM_ERR_SETTING (a setting out of its range).
 */
tbm_err_t tbm_plaus_config_from(tbm_plaus_config_t *cfg, const tbm_params_t *p, const tbm_plaus_settings_t *s);

/** Clear the state (counters too): the next sample starts the checks afresh. */
void tbm_plaus_init(tbm_plaus_t *st);

/**
 * (Re)start from the signals x (n + 2 values): each signal's last good value becomes x's, clamped
 * into its range (a NaN: 0); the runs and the fault are cleared, the counters kept.
 */
tbm_err_t tbm_plaus_start(tbm_plaus_t *st, const tbm_plaus_config_t *cfg, const tbm_real_t *x);

/**
 * Check one sample of the signals x (n + 2 values): y receives x with every failing signal
 * replaced by its last good value (y may be x). A state never started starts from x first
 * (tbm_plaus_start). Returns TBM_OK whatever the verdict (TBM_ERR_NULL, TBM_ERR_SIZE for misuse);
 * the verdict is in st (held, fault, counters).
 */
tbm_err_t tbm_plaus_filter(tbm_plaus_t *st, const tbm_plaus_config_t *cfg, const tbm_real_t *x, tbm_real_t *y);

#ifdef __cplusplus
}
#endif

#endif /* TBM_PLAUS_H */
