/* SPDX-License-Identifier: Apache-2.0 */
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

#include <stddef.h>
#include <stdint.h>

#include "tbm/tbm_model.h"
#include "tbm/tbm_plaus.h"
#include "tbm/tbm_qp.h"

#ifdef __cplusplus
extern "C" {
#endif

/* tbm_mode_t (the coordination mode), tbm_agent_state_t and tbm_mode_str(): tbm/tbm_schema.h. */

/** Settings shared by all agents of one controller (and by the coordinator). Every field but the
 *  structure (mode, n_agents, agent_of_motor) is a setting of the settings table, settable by name
 *  (tbm_settings.h), with its range, default and unit in firmware/schema/tbm.toml. */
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
    int seq_aggregate;                     /**< 1: SEQ carries the first block per motor and the later blocks'
                                                means over the agent's motors (docs/protocol.md; a bus node
                                                refuses it unless tbm_agent_coupling_by_blocks) */
    int status_period;                     /**< samples between two STATUS pages of a bus node (agent a: the
                                                samples k with (k + a) mod status_period = 0) */
    int plaus_samples;                     /**< k: implausible samples in a row that raise the fault (tbm_plaus.h) */
    double plaus_omega_m_max_rad_s;        /**< range of omega_m, rad/s (omega_p,i: i_m,i times it) */
    double plaus_load_max_Nm;              /**< range of the load, N m; 0: twice what the drives hold at T_max */
    double plaus_rate_factor;              /**< margin on the speeds' rigid-body rate bound */
    double plaus_load_rise_s;              /**< fastest sweep of the load's whole range, s */
    double plaus_cross_tol_rad_s;          /**< |omega_m - mean omega_p,i / i_m,i| allowed, rad/s */
    int drives;                            /**< tbm_drives_t: the nodes' drive protocol (tbm_cia402.h) */
    int drive_node_id_base;                /**< CANopen node-ID of motor 1's CiA 402 drive (motor i: base + i) */
    int drive_rated_torque_mNm;            /**< T_N of every motor (0x6076), mN m; 0: TBM_CIA402_RATED_DEFAULT_MNM */
    /* The bus's identifier plan and CANopen node (tbm_canopen.h, tbm_idplan_init): not used by the
     * agent itself, but part of its configuration (hash) so that all nodes agree on the plan. */
    int can_profile;                       /**< tbm_can_profile_t */
    int can_node_id;                       /**< CANopen node-ID of agent 0 (agent a: + a) */
    int can_supervisor_node_id;            /**< node-ID of the supervisor's PDOs */
    int can_heartbeat_ms;                  /**< heartbeat producer time, ms; 0: none (not hashed) */
    int can_base_trip;                     /**< identifier bases per message class; 0: the profile's */
    int can_base_sync;
    int can_base_meas;
    int can_base_config;
    int can_base_reset;
    int can_base_seq;
    int can_base_setpoint;
    int can_base_status;
    int can_base_fault;
} tbm_agent_settings_t;

/** One sample's measurements and reference. */
typedef struct {
    tbm_real_t omega_p_rad_s[TBM_MAX_MOTORS];  /**< pinion speeds, rad/s */
    tbm_real_t omega_m_rad_s;                  /**< cutterhead speed, rad/s */
    tbm_real_t load_Nm;                        /**< measured load torque T_L, N m */
    tbm_real_t omega_ref_rad_s;                /**< reference from the optimisation layer, rad/s */
    /** The drives' measured (actual) torques, N m; NaN: that drive's torque is not measured. Not
     *  used by the agent: MEAS carries them to the bus nodes' trip rule (tbm_bus.h). */
    tbm_real_t drive_torque_Nm[TBM_MAX_MOTORS];
} tbm_meas_t;

/** The agent's current decision and the outcome of its last solve. */
typedef struct {
    tbm_real_t z[TBM_MAX_NZ];            /**< own sequence, scaled (T_e / T_max), block-major */
    tbm_real_t delta_Nm;                 /**< ||z - z_previous_iterate||_inf in N m (last iterate) */
    tbm_real_t qp_residual;              /**< residual of the last solve */
    tbm_qp_status_t qp_status;           /**< status of the last solve */
    int qp_iterations;                   /**< iterations the last solve ran */
    tbm_real_t y_err[TBM_MAX_NY];        /**< y_k - y_{k|k-1}, rad/s */
} tbm_agent_solution_t;

/*
 * The precomputed data (cache) and the online workspace are private to tbm_agent.c: their types are
 * declared here and defined in firmware/src/tbm_agent_impl.h, so no other module can read them.
 * Their storage is still caller-owned and sized at compile time: TBM_AGENT_CACHE_BYTES and
 * TBM_AGENT_WORK_BYTES are upper bounds of their sizes for this build's TBM_MAX_* (tbm_agent.c
 * checks at compile time that the definitions fit, with less than 64 bytes to spare).
 */
typedef struct tbm_agent_cache tbm_agent_cache_t;
typedef struct tbm_agent_work tbm_agent_work_t;

/** Bytes of an agent's cache: the model, the gradient maps and the QP (tbm_qp_cache_t); a multiple of
 *  8, so that the storage (a union with a double) has no padding after its bytes. */
#define TBM_AGENT_CACHE_BYTES (((TBM_AGENT_CACHE_BYTES_ + 7u) / 8u) * 8u)
#define TBM_AGENT_CACHE_BYTES_                                                                            \
    (sizeof(tbm_qp_cache_t) + sizeof(tbm_agent_settings_t) + sizeof(tbm_plaus_config_t) +                 \
     sizeof(double) +                                                                                     \
     sizeof(tbm_real_t) * (size_t)(TBM_MAX_NX * TBM_MAX_NX + TBM_MAX_NX * TBM_MAX_MOTORS + 2 * TBM_MAX_NX + \
                                   TBM_MAX_NY * TBM_MAX_NY + TBM_MAX_NZ * TBM_MAX_NP +                     \
                                   TBM_MAX_NZ * TBM_MAX_NU + TBM_MAX_BLOCKS * TBM_MAX_BLOCKS +            \
                                   7 * TBM_MAX_MOTORS + 3) +                                              \
     sizeof(int) * (size_t)(14 + TBM_MAX_MOTORS + 2 * TBM_MAX_NU + TBM_MAX_AGENTS + 1 + TBM_MAX_BLOCKS) +  \
     (size_t)TBM_MAX_MOTORS + 16u)

/** Bytes of an agent's workspace: the model state, the gradient and the QP workspace. */
#define TBM_AGENT_WORK_BYTES                                                                      \
    (sizeof(tbm_qp_work_t) + sizeof(tbm_qp_solution_t) + sizeof(tbm_plaus_t) +                    \
     sizeof(tbm_real_t) * (size_t)(TBM_MAX_NX + TBM_MAX_NP + 4 * TBM_MAX_NZ + 2 * TBM_MAX_MOTORS + 3) + \
     (size_t)TBM_MAX_MOTORS + sizeof(int) * 2u + 16u)

/** Storage of one agent's cache (caller-owned; contents private). */
typedef union {
    double align_d;
    void *align_p;
    unsigned char bytes[TBM_AGENT_CACHE_BYTES];
} tbm_agent_cache_mem_t;

/** One agent: caller-owned. settings and sol are public (read them, never write them); the
 *  workspace and the cache it points to are private. */
typedef struct {
    tbm_agent_settings_t settings;      /**< the settings the agent was built with */
    tbm_agent_solution_t sol;           /**< the current decision */
    const tbm_agent_cache_t *cache;     /**< private: the cache (in a tbm_agent_cache_mem_t) */
    union {
        double align_d;
        void *align_p;
        unsigned char bytes[TBM_AGENT_WORK_BYTES];
    } work;                             /**< private: tbm_agent_work_t */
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

/** What an initialised agent is: its place in the global sequence and its solver facts. */
typedef struct {
    int id;                                 /**< this agent, 0-based */
    int n_motors;                           /**< n */
    int n_agents;                           /**< M */
    int n_blocks;                           /**< N */
    int n_own;                              /**< motors owned */
    int n_z;                                /**< own decision variables = n_own N */
    int n_u;                                /**< all agents' variables = n N (the global sequence U) */
    int offset;                             /**< start of this agent's sequence in U */
    int n_x;                                /**< model states = 2 (n + 1) */
    int n_p;                                /**< parameters of the gradient map (tbm_agent_gradient_maps) */
    int own_motor[TBM_MAX_MOTORS];          /**< owned motor indices, ascending */
    int agent_offset[TBM_MAX_AGENTS + 1];   /**< start of each agent's sequence in U (block-major,
                                                 own motors ascending within a block) */
    tbm_real_t T_min_Nm[TBM_MAX_MOTORS];    /**< torque limits of every motor, N m */
    tbm_real_t T_max_Nm[TBM_MAX_MOTORS];
    tbm_real_t q[TBM_MAX_MOTORS];           /**< reducer ratio of every motor: motor-shaft speed = q omega_p, - */
    tbm_real_t conv_tol_Nm;                 /**< eps of Algorithm 1, N m */
    uint32_t config_hash;                   /**< tbm_agent_config_hash() of the parameters and settings */
    uint32_t Ts_us;                         /**< the sample time Ts, us (rounded; integer for the bus node) */
    double L;                               /**< QP step bound */
    double mu;                              /**< QP strong-convexity bound */
    double condition;                       /**< lambda_max / lambda_min of the own Hessian */
    long bound_iterations;                  /**< a-priori iterations for qp_accuracy */
    int qp_iterations;                      /**< iterations per solve: the fixed count, or the most a certified solve runs */
    int certified;                          /**< 1 if qp_iterations >= bound_iterations */
} tbm_agent_info_t;

/**
 * Defaults: the given mode; n_agents agents owning contiguous, nearly equal groups of motors
 * (CENTRALIZED: one agent); every other field the default of the settings table
 * (tbm_settings_reset; firmware/schema/tbm.toml: Ts 10 ms, Hp 300, 10 blocks, ..., p_max 3).
 */
tbm_err_t tbm_agent_settings_default(tbm_agent_settings_t *s, int n_motors, int n_agents, tbm_mode_t mode);

/** A measurement set of n motors usable by the agents: TBM_OK, or TBM_ERR_NUMERIC for a
 *  non-finite value (TBM_ERR_NULL, TBM_ERR_SIZE for bad arguments). */
tbm_err_t tbm_meas_check(const tbm_meas_t *m, int n_motors);

/** Validate settings against n motors: the structure (mode, partition), every setting's range
 *  (tbm_settings_check) and the rules between them (the blocks within the horizon, at most
 *  TBM_MAX_NZ variables per agent, qp_max_iterations >= 1 when qp_iterations is 0); TBM_OK or the
 *  first problem found. */
tbm_err_t tbm_agent_settings_check(const tbm_agent_settings_t *s, int n_motors);

/**
 * Hash of everything that must agree between the agents of one controller: the drive parameters
 * (n motors) and the settings (mode, partition, horizon, blocks, weights, solver and coordination
 * settings). 32-bit FNV-1a over a canonical little-endian encoding (doubles by their IEEE-754 bits),
 * so the same configuration gives the same hash on every platform and in float and double builds.
 */
tbm_err_t tbm_agent_config_hash(const tbm_params_t *p, const tbm_agent_settings_t *s, uint32_t *hash);

/**
 * Build agent `id` for parameters p and settings s into the caller's cache storage and attach it
 * (a keeps a pointer to cache); scratch is only used during the call.
 */
tbm_err_t tbm_agent_init(tbm_agent_t *a, tbm_agent_cache_mem_t *cache, int id, const tbm_params_t *p,
                         const tbm_agent_settings_t *s, tbm_agent_build_t *scratch);

/**
 * Attach an agent to a cache made elsewhere, e.g. const data that a host generator wrote for this
 * target (tools/gen_cache.py): no model build, no eigenvalues, no double precision at run time. The
 * agent's settings are the cache's. TBM_ERR_CONFIG if the cache was made by a build of another
 * layout (other TBM_MAX_*, precision or ABI: tbm_agent_cache_layout() differs) or is not a cache.
 */
tbm_err_t tbm_agent_attach(tbm_agent_t *a, const tbm_agent_cache_t *cache);

/** tbm_agent_attach() to a cache in its storage type (what tools/gen_cache.py writes). */
tbm_err_t tbm_agent_attach_mem(tbm_agent_t *a, const tbm_agent_cache_mem_t *cache);

/** Fingerprint of this build's cache layout (sizes and offsets of its fields, tbm_real_t, TBM_MAX_*). */
uint32_t tbm_agent_cache_layout(void);

/** Where the agent is in its life cycle (TBM_AGENT_NONE for NULL). */
tbm_agent_state_t tbm_agent_state(const tbm_agent_t *a);

/**
 * Bumpless start: put the model at the equilibrium with equal torques (clamped to the limits)
 * that holds the measured cutterhead speed against the measured load, and the warm start and
 * u(k-1) at that torque.
 */
tbm_err_t tbm_agent_reset(tbm_agent_t *a, const tbm_meas_t *m);

/**
 * Start a sample: the plausibility checks of the measurements (tbm_plaus.h, limits from the
 * parameters and the plaus_* settings: a signal that fails is replaced by its last good value, so
 * no implausible sample reaches the prediction; tbm_agent_plaus tells the verdict), output-error
 * correction (31), gradient parameters, f0 = F p, and the warm start (the previous solution
 * shifted by one sample, tbm_agent_shift). Call once per sample before iterating. A non-finite
 * measurement is refused (TBM_ERR_NUMERIC), not held: the caller skips the sample.
 */
tbm_err_t tbm_agent_begin(tbm_agent_t *a, const tbm_meas_t *m);

/**
 * One coordination iteration: solve the own QP with the other agents' sequences taken from
 * U (global layout, tbm_agent_info_t.agent_offset), warm-started from the own current sequence,
 * and write the new own sequence to U_out (n_z values; may be U + offset). DECENTRALIZED ignores U.
 */
tbm_err_t tbm_agent_iterate(tbm_agent_t *a, const tbm_real_t *U, tbm_real_t *U_out);

/**
 * End a sample: torques_Nm holds the torque applied to every motor (n values, N m). Advances the
 * model state with them and with this sample's load, and keeps them as u(k-1). A torque outside
 * motor m's limits [min(T_min, T_now), T_max] (T_now: tbm_agent_set_limits) is rejected with
 * TBM_ERR_LIMITS, a non-finite one with TBM_ERR_NUMERIC: the torques come from the agents
 * (tbm_agent_applied_torques, always within), so one outside is a caller's error, and a model fed
 * with it would predict a machine that cannot exist. On an error nothing changes and the sample
 * stays open (commit valid torques, or tbm_agent_skip).
 */
tbm_err_t tbm_agent_commit(tbm_agent_t *a, const tbm_real_t *torques_Nm);

/**
 * A sample without a solve (measurements missing, or the sample abandoned): advance the model by
 * one sample with the torques the drives kept applying (n values, N m) and the last load. Valid
 * after tbm_agent_reset or tbm_agent_begin; ends the sample like tbm_agent_commit. Unlike commit it
 * clamps a torque outside the limits into them (a sample without a solve must always end); a
 * non-finite torque is still TBM_ERR_NUMERIC.
 */
tbm_err_t tbm_agent_skip(tbm_agent_t *a, const tbm_real_t *torques_Nm);

/** The first torque of each own motor, N m (n_own values, in own_motor order), within its limits
 *  (the run-time ones of tbm_agent_set_limits; a NaN maps to the lower limit). */
tbm_err_t tbm_agent_first_torques(const tbm_agent_t *a, tbm_real_t *torques_Nm);

/**
 * The torque every motor receives in this sample when U holds every agent's sequence (n values,
 * N m): the own motors' tbm_agent_first_torques, the others' first block of U times T_max, each
 * within its limits. This is what the agent commits when it only knows the others' sequences.
 */
tbm_err_t tbm_agent_applied_torques(const tbm_agent_t *a, const tbm_real_t *U, tbm_real_t *torques_Nm);

/**
 * Run-time torque limits: T_max_now_Nm[m] (n values, N m, within [0, T_max_m] of the parameters;
 * 0 for a failed drive) bounds motor m's torque from the next tbm_agent_iterate on: the QP box of
 * each own variable becomes [min(T_min, T_now), T_now] / T_max, and every torque the agent hands
 * out (first, applied, reset) is clamped to it, the others' motors too, so the coordination sees
 * the new torques and the remaining motors take over within their limits. The QP's certificate
 * stays valid (a box no wider than the cache's, tbm_qp_solve_box). TBM_ERR_LIMITS for a limit out
 * of [0, T_max], TBM_ERR_NUMERIC for a non-finite one; on an error nothing changes. Callable in any
 * state after init; tbm_agent_init and tbm_agent_attach start with T_now = T_max.
 */
tbm_err_t tbm_agent_set_limits(tbm_agent_t *a, const tbm_real_t *T_max_now_Nm);

/**
 * A motor whose run-time limit is at most its T_min, or below this share of its T_max (5 %: 75 N m
 * of the default 1500 N m), is left out of the torque-sharing mean (w_share) from the next
 * tbm_agent_iterate on: the motors left share equally among themselves instead of being pulled
 * toward a failed drive's 0 N m (without this, 3 of 4 motors run ~3 % slow at the step scenario's
 * load, docs/safety.md). The cache's Hessian still counts it; the difference goes into the linear
 * term (tbm_agent.c, share_correct), so the QP's certificate holds.
 */
#define TBM_AGENT_SHARE_MIN_FRACTION 0.05

/** The run-time torque limits in force (n values, N m; tbm_agent_set_limits). */
tbm_err_t tbm_agent_limits(const tbm_agent_t *a, tbm_real_t *T_max_now_Nm);

/** The state of the agent's plausibility checks (counters, runs, fault; tbm_plaus.h), copied to st.
 *  tbm_agent_reset restarts the checks from its measurement (counters kept). */
tbm_err_t tbm_agent_plaus(const tbm_agent_t *a, tbm_plaus_t *st);

/** The plausibility fault in brief (for a node, without the whole state): events = fault raises so
 *  far (tbm_plaus_t.fault_events), signal = the signal in fault now (-1: none). */
tbm_err_t tbm_agent_plaus_fault(const tbm_agent_t *a, uint32_t *events, int *signal);

/** u(k-1): the torques committed last (or set by the reset), every motor, N m (n values). */
tbm_err_t tbm_agent_last_torques(const tbm_agent_t *a, tbm_real_t *torques_Nm);

/**
 * Shift the sequence z of an agent owning n_own motors (block-major, n_own N values) by one sample
 * in place, as tbm_agent_begin shifts the own warm start: every agent of the controller shifts the
 * same way, so an agent can shift the others' last sequences itself.
 */
tbm_err_t tbm_agent_shift(const tbm_agent_t *a, tbm_real_t *z, int n_own);

/** 1 if the agent's coupling to the others depends only on the blocks (equal motors in the model:
 *  Hc U = (Hc_a S) (x) 1, S the others' inputs summed per block, docs/controller.md "The Hessian's
 *  structure"), so that the others' later blocks may arrive as means (seq_aggregate); 0 if not, or
 *  if the agent is not built. */
int tbm_agent_coupling_by_blocks(const tbm_agent_t *a);

/** Fill the global sequence U (n_u values) with u(k-1) of every motor, scaled: the guess of the
 *  other agents' sequences until they speak (after a reset every agent rests at the same torque). */
tbm_err_t tbm_agent_rest_sequences(const tbm_agent_t *a, tbm_real_t *U);

/** For analysis tools: the QP of the last tbm_agent_iterate as the solver saw it: H (n_z x n_z,
 *  row-major), f (n_z), lb, ub (n_z, scaled torques: the box of the run-time limits); any pointer
 *  may be NULL. */
tbm_err_t tbm_agent_last_qp(const tbm_agent_t *a, tbm_real_t *H, tbm_real_t *f, tbm_real_t *lb, tbm_real_t *ub);

/** For analysis tools: the gradient maps f = F p + Hc U + H z of (38): Hc (n_z x n_u), F (n_z x n_p) with
 *  p = [x, u(k-1) (N m), T_L (N m), L_y e - r], and L_y of (31) (n + 1 squared), row-major; any
 *  pointer may be NULL. */
tbm_err_t tbm_agent_gradient_maps(const tbm_agent_t *a, tbm_real_t *Hc, tbm_real_t *F, tbm_real_t *Ly);

/** The model state x(k|k-1) of the agent's independent model (n_x values, rad and rad/s). */
tbm_err_t tbm_agent_model_state(const tbm_agent_t *a, tbm_real_t *x);

/** Facts of an initialised agent: its place in U, its limits and its solver. */
tbm_err_t tbm_agent_info(const tbm_agent_t *a, tbm_agent_info_t *info);

#ifdef __cplusplus
}
#endif

#endif /* TBM_AGENT_H */
