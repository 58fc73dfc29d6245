/**
 * @file tbm_agent.h
 * @brief One MPC agent of the sequential-and-iterative distributed controller (Algorithm 1).
 *
 * Agent i owns the motors S_i and decides their torque sequence over the control horizon. Every
 * agent minimises the same global objective (design (30)/(38)) over its own variables, the
 * others' latest sequences U_j* entering as known inputs:
 *
 *   J = sum_{l=1..Hp} Qy (w_m(k+l|k) - w_ref)^2                       tracking, (rad/s)^2
 *     + sum_{b=0..N-1} sum_m R (u_m,b - u_m,b-1)^2                   input moves, u_m,-1 = u_m(k-1)
 *     + w_share sum_b sum_m (u_m,b - mean_j u_j,b)^2                  torque sharing (off: 0)
 *     + w_sync sum_l sum_m (w_p,m/i_m,m - mean_j w_p,j/i_m,j)^2       motor-speed sync (off: 0)
 *     + (x(k+Hp) - x_ss)' P (x(k+Hp) - x_ss)                          Riccati terminal cost (37), optional
 *
 * with torques scaled to u = T_e / T_max in [T_min/T_max, 1], input blocking (the torque is held
 * within each of N blocks, the last one to the end of the horizon), and the prediction (31):
 *
 *   y(k+l|k) = C x(k+l|k) + L_y (y_k - y_{k|k-1}),
 *
 * where x evolves with the model from the agent's own model state (an independent model, as in
 * DMC: it integrates the applied torques and the measured load), the measured load T_L is fed
 * forward as constant over the horizon and the output error is assumed to persist. L_y corrects
 * each pinion speed by its own error and the cutterhead speed by
 * (1 - a) e_m + a mean_i e_p,i / i_m,i, a = correction_motor_side: the motor-side estimate is free of
 * the gear-mesh ripple that no torque can suppress.
 *
 * Initialisation precomputes (in double, then rounded to tbm_real_t) the QP Hessian of the
 * agent's own variables and the linear maps from the parameters (x, u(k-1), T_L, output offsets)
 * and from the other agents' sequences to the QP gradient, so one iteration costs
 * O(n_z (n_u + n_p)) plus the fixed-iteration QP solve, whatever the horizon.
 *
 * Modes: SEQUENTIAL and PARALLEL use all motors in the prediction (the coordinator decides the
 * order); DECENTRALIZED predicts with the agent's own motors only (the others' inputs are
 * ignored, sharing is among the own motors); CENTRALIZED is one agent owning every motor.
 *
 * The agent never touches a clock, a socket or the heap: the caller owns every struct.
 */
#ifndef TBM_AGENT_H
#define TBM_AGENT_H

#include "tbm/tbm_model.h"
#include "tbm/tbm_qp.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Coordination mode of Algorithm 1 and its comparison variants. */
typedef enum {
    TBM_MODE_SEQUENTIAL = 0,   /**< agents solve in order 1..M, each with this iteration's upstream sequences */
    TBM_MODE_PARALLEL,         /**< Jacobi: every agent solves from the previous iteration's sequences */
    TBM_MODE_DECENTRALIZED,    /**< each agent's prediction ignores the other agents' inputs */
    TBM_MODE_CENTRALIZED,      /**< one agent owns every motor: the reference optimum */
    TBM_MODE_COUNT_            /**< number of modes (not a mode) */
} tbm_mode_t;

/** Settings shared by all agents of one controller (and by the coordinator). */
typedef struct {
    tbm_mode_t mode;
    int n_agents;                          /**< M (1 for CENTRALIZED) */
    int agent_of_motor[TBM_MAX_MOTORS];    /**< owning agent (0-based) of each motor */
    double Ts_s;                           /**< sample time, s, 0.001..0.1 */
    int horizon;                           /**< Hp, samples */
    int n_blocks;                          /**< N, input blocks */
    int block_len[TBM_MAX_BLOCKS];         /**< samples per block; the last block extends to Hp */
    double q_track;                        /**< Qy, per (rad/s)^2 */
    double r_du;                           /**< R, per (scaled torque)^2 */
    double w_share;                        /**< torque-sharing weight, per (scaled torque)^2; 0 = design's objective */
    double w_sync;                         /**< motor-speed sync weight, per (rad/s)^2; 0 = off */
    int terminal_cost;                     /**< 1: add the Riccati terminal cost (37) */
    double correction_gain;                /**< scales L_y: 1 = the output error persists, 0 = none */
    double correction_motor_side;          /**< a in [0, 1], see the file comment */
    double qp_accuracy;                    /**< eps of the QP certificate (relative, see tbm_qp.h) */
    int qp_iterations;                     /**< fixed QP iterations; 0 = the a-priori bound for qp_accuracy */
    int qp_max_iterations;                 /**< cap applied when qp_iterations = 0 */
    int qp_online;                         /**< 1 (with qp_iterations = 0): each solve stops at the count its warm
                                                start certifies for qp_accuracy, at most the a-priori bound
                                                (tbm_qp_solve_certified); 0: always the a-priori bound */
    int max_iterations;                    /**< p_max of Algorithm 1 */
    double conv_tol_Nm;                    /**< eps of Algorithm 1: stop when every ||u_i^p - u_i^(p-1)||_inf <= eps, N m */
} tbm_agent_settings_t;

/** One sample's measurements and reference. */
typedef struct {
    tbm_real_t omega_p_rad_s[TBM_MAX_MOTORS];  /**< pinion speeds, rad/s */
    tbm_real_t omega_m_rad_s;                  /**< cutterhead speed, rad/s */
    tbm_real_t load_Nm;                        /**< measured load torque T_L, N m */
    tbm_real_t omega_ref_rad_s;                /**< reference from the optimisation layer, rad/s */
} tbm_meas_t;

/** Cache: everything tbm_agent_init() precomputes. */
typedef struct {
    int id;                                   /**< this agent, 0-based */
    int n_motors;                             /**< n */
    int n_x;                                  /**< 2 (n + 1) */
    int n_own;                                /**< motors owned */
    int n_z;                                  /**< own decision variables = n_own * N */
    int n_u;                                  /**< all agents' variables = n * N */
    int n_p;                                  /**< parameters of the gradient map */
    int offset;                               /**< start of this agent's sequence in the global U */
    int own_motor[TBM_MAX_MOTORS];            /**< owned motor indices, ascending */
    int u_motor[TBM_MAX_NU];                  /**< motor of each global U entry */
    int u_block[TBM_MAX_NU];                  /**< block of each global U entry */
    int agent_offset[TBM_MAX_AGENTS + 1];     /**< start of each agent's sequence in U */
    int shift_src[TBM_MAX_BLOCKS];            /**< warm start: new block b takes old block shift_src[b] */
    unsigned char visible[TBM_MAX_MOTORS];    /**< 1: motor's input is in this agent's prediction */
    tbm_real_t A[TBM_MAX_NX * TBM_MAX_NX];    /**< discrete model in tbm_real_t */
    tbm_real_t B[TBM_MAX_NX * TBM_MAX_MOTORS];
    tbm_real_t E[TBM_MAX_NX];
    tbm_real_t gauge[TBM_MAX_NX];             /**< common rotation v (A v = v, C v = 0) */
    tbm_real_t Ly[TBM_MAX_NY * TBM_MAX_NY];   /**< output-error correction of (31) */
    tbm_real_t F[TBM_MAX_NZ * TBM_MAX_NP];    /**< gradient map from the parameters */
    tbm_real_t Hc[TBM_MAX_NZ * TBM_MAX_NU];   /**< gradient map from U (own columns zero) */
    tbm_real_t T_max_Nm[TBM_MAX_MOTORS];      /**< scaling per motor */
    tbm_real_t T_min_Nm[TBM_MAX_MOTORS];
    double i_m[TBM_MAX_MOTORS];
    double ss_num[TBM_MAX_MOTORS];            /**< equilibrium: i_m q per motor, N m at the cutterhead per N m */
    double ss_den;                            /**< equilibrium: b_m + sum i_m^2 b_i, N m s/rad */
    double ss_twist_u[TBM_MAX_MOTORS];        /**< equilibrium twist per N m of torque: q / k_t */
    double ss_twist_w[TBM_MAX_MOTORS];        /**< equilibrium twist per rad/s of omega_m: b_i i_m / k_t */
    tbm_qp_cache_t qp;                        /**< own Hessian, box, step, momentum, bound */
    int qp_iterations;                        /**< iterations of a solve (settings.qp_iterations = 0: the most) */
} tbm_agent_cache_t;

/** Workspace of the online loop. */
typedef struct {
    tbm_real_t x_pred[TBM_MAX_NX];   /**< model state x(k|k-1) */
    tbm_real_t p[TBM_MAX_NP];        /**< parameters of this sample */
    tbm_real_t f0[TBM_MAX_NZ];       /**< F p */
    tbm_real_t f[TBM_MAX_NZ];        /**< f0 + Hc U */
    tbm_real_t u_prev_Nm[TBM_MAX_MOTORS];
    tbm_real_t load_Nm;              /**< T_L of this sample (for the model update) */
    tbm_qp_work_t qp;
    tbm_qp_solution_t qp_sol;
} tbm_agent_work_t;

/** The agent's current decision and the outcome of its last solve. */
typedef struct {
    tbm_real_t z[TBM_MAX_NZ];            /**< own sequence, scaled, block-major */
    tbm_real_t delta_Nm;                 /**< ||z - z_previous_iterate||_inf in N m (last iterate) */
    tbm_real_t qp_residual;              /**< residual of the last solve */
    tbm_qp_status_t qp_status;           /**< status of the last solve */
    tbm_real_t y_err[TBM_MAX_NY];        /**< y_k - y_{k|k-1}, rad/s */
} tbm_agent_solution_t;

/** One agent: settings, cache, workspace and solution, all caller-owned. */
typedef struct {
    tbm_agent_settings_t settings;
    tbm_agent_cache_t cache;
    tbm_agent_work_t work;
    tbm_agent_solution_t sol;
    int phase;   /**< 0 not initialised, 1 initialised, 2 ready, 3 inside a sample */
} tbm_agent_t;

/** Scratch of tbm_agent_init() (double precision); not needed afterwards. */
typedef struct {
    tbm_model_t model;
    tbm_model_work_t model_work;
    tbm_qp_setup_work_t qp_work;
    double Z[TBM_MAX_NX * (TBM_MAX_NX + TBM_MAX_NU + 1)];  /**< state responses to each column */
    double rows[TBM_MAX_NZ * (TBM_MAX_NU + TBM_MAX_NP)];   /**< own rows of [H | F], double */
    double v[TBM_MAX_NU + TBM_MAX_NP];                     /**< one cost row */
    double P[TBM_MAX_NX * TBM_MAX_NX];                     /**< terminal weight */
    double R1[TBM_MAX_NX * TBM_MAX_NX];                    /**< Riccati scratch (twist coordinates) */
    double R2[TBM_MAX_NX * TBM_MAX_NX];
    double R3[TBM_MAX_NX * TBM_MAX_NX];
    double R4[TBM_MAX_NX * TBM_MAX_NX];
    double R5[TBM_MAX_NX * TBM_MAX_NX];
    double RB[2][TBM_MAX_NX * TBM_MAX_MOTORS];
    double RK[TBM_MAX_MOTORS * TBM_MAX_NX];
    double RG[TBM_MAX_MOTORS * TBM_MAX_MOTORS];
    double T[TBM_MAX_NX * (TBM_MAX_NU + TBM_MAX_NP)];      /**< terminal rows */
    double lb[TBM_MAX_NZ];
    double ub[TBM_MAX_NZ];
} tbm_agent_build_t;

/** Information about an initialised agent. */
typedef struct {
    int n_z;
    double L;                   /**< QP step bound */
    double mu;                  /**< QP strong-convexity bound */
    double condition;           /**< lambda_max / lambda_min of the own Hessian */
    long bound_iterations;      /**< a-priori iterations for qp_accuracy */
    int qp_iterations;          /**< iterations per solve: the fixed count, or the most a certified solve runs */
    int certified;              /**< 1 if qp_iterations >= bound_iterations */
} tbm_agent_info_t;

/**
 * Defaults: the given mode; n_agents agents owning contiguous, nearly equal groups of motors
 * (CENTRALIZED: one agent); Ts 10 ms; Hp 300 (3 s); N 10 blocks of 1, 2, 4, 8, 16, 32, 48, 64,
 * 64, 61 samples; Qy 1; R 10; w_share 1; w_sync 0; no terminal cost; L_y gain 1 with
 * correction_motor_side 1; qp_accuracy 1e-4 with the iteration count from the bound (qp_online 0) capped at
 * 1000; p_max 3; eps 0.1 N m.
 */
tbm_err_t tbm_agent_settings_default(tbm_agent_settings_t *s, int n_motors, int n_agents, tbm_mode_t mode);

/** Validate settings against n motors; TBM_OK or the first problem found. */
tbm_err_t tbm_agent_settings_check(const tbm_agent_settings_t *s, int n_motors);

/** Build agent `id` for parameters p and settings s; scratch is only used during the call. */
tbm_err_t tbm_agent_init(tbm_agent_t *a, int id, const tbm_params_t *p, const tbm_agent_settings_t *s,
                         tbm_agent_build_t *scratch);

/**
 * Bumpless start: put the model at the equilibrium with equal torques (clamped to the limits)
 * that holds the measured cutterhead speed against the measured load, and the warm start and
 * u(k-1) at that torque.
 */
tbm_err_t tbm_agent_reset(tbm_agent_t *a, const tbm_meas_t *m);

/**
 * Start a sample: output-error correction (31), gradient parameters, f0 = F p, and the warm start
 * (the previous solution shifted by one sample). Call once per sample before iterating.
 */
tbm_err_t tbm_agent_begin(tbm_agent_t *a, const tbm_meas_t *m);

/**
 * One coordination iteration: solve the own QP with the other agents' sequences taken from
 * U (global layout, cache.agent_offset), warm-started from the own current sequence, and write
 * the new own sequence to U_out (n_z values; may be U + offset). DECENTRALIZED ignores U.
 */
tbm_err_t tbm_agent_iterate(tbm_agent_t *a, const tbm_real_t *U, tbm_real_t *U_out);

/**
 * End a sample: torques_Nm holds the torque applied to every motor (n values, N m). Advances the
 * model state with them and with this sample's load, and keeps them as u(k-1).
 */
tbm_err_t tbm_agent_commit(tbm_agent_t *a, const tbm_real_t *torques_Nm);

/**
 * A sample without a solve (measurements missing, or the sample abandoned): advance the model by
 * one sample with the torques the drives kept applying (n values, N m) and the last load. Valid
 * after tbm_agent_reset or tbm_agent_begin; ends the sample like tbm_agent_commit.
 */
tbm_err_t tbm_agent_skip(tbm_agent_t *a, const tbm_real_t *torques_Nm);

/** The first torque of each own motor, N m (n_own values, in own_motor order), within its limits. */
tbm_err_t tbm_agent_first_torques(const tbm_agent_t *a, tbm_real_t *torques_Nm);

/** Solver facts of an initialised agent. */
tbm_err_t tbm_agent_info(const tbm_agent_t *a, tbm_agent_info_t *info);

/** Message for a mode; never NULL. */
const char *tbm_mode_str(tbm_mode_t mode);

#ifdef __cplusplus
}
#endif

#endif /* TBM_AGENT_H */
