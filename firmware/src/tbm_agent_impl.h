/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Private to tbm_agent.c (and to generated agent caches): the contents of the agent's cache and
 * workspace, declared opaque in tbm/tbm_agent.h. Nothing else may include this header
 * (tools/check_encapsulation.py enforces it).
 */
#ifndef TBM_AGENT_IMPL_H
#define TBM_AGENT_IMPL_H

#include "tbm/tbm_agent.h"

/** Cache: everything tbm_agent_init() precomputes. A host generator may write it as const data for a
 *  target (tools/gen_cache.py); tbm_agent_attach() then checks `layout` against its own build. */
struct tbm_agent_cache {
    tbm_qp_cache_t qp;                        /**< own Hessian, box, step, momentum, bound */
    tbm_agent_settings_t settings;            /**< the settings it was built with */
    tbm_plaus_config_t plaus;                 /**< limits of the measurements' plausibility checks */
    double condition;                         /**< lambda_max / lambda_min of the own Hessian */
    /* Online data in tbm_real_t (no double arithmetic on a single-precision MCU): */
    tbm_real_t i_m[TBM_MAX_MOTORS];           /**< gear ratios pinion -> cutterhead */
    tbm_real_t ss_num[TBM_MAX_MOTORS];        /**< equilibrium: i_m q per motor, N m at the cutterhead per N m */
    tbm_real_t ss_den;                        /**< equilibrium: b_m + sum i_m^2 b_i, N m s/rad */
    tbm_real_t ss_twist_u[TBM_MAX_MOTORS];    /**< equilibrium twist per N m of torque: q / k_t */
    tbm_real_t ss_twist_w[TBM_MAX_MOTORS];    /**< equilibrium twist per rad/s of omega_m: b_i i_m / k_t */
    tbm_real_t conv_tol_Nm;                   /**< eps of Algorithm 1 (settings.conv_tol_Nm), N m */
    tbm_real_t w_share;                       /**< settings.w_share (the sharing without failed motors, online) */
    tbm_real_t A[TBM_MAX_NX * TBM_MAX_NX];    /**< discrete model in tbm_real_t */
    tbm_real_t B[TBM_MAX_NX * TBM_MAX_MOTORS];
    tbm_real_t E[TBM_MAX_NX];
    tbm_real_t gauge[TBM_MAX_NX];             /**< common rotation v (A v = v, C v = 0) */
    tbm_real_t Ly[TBM_MAX_NY * TBM_MAX_NY];   /**< output-error correction of (31) */
    tbm_real_t F[TBM_MAX_NZ * TBM_MAX_NP];    /**< gradient map from the parameters */
    tbm_real_t Hc[TBM_MAX_NZ * TBM_MAX_NU];   /**< gradient map from U (own columns zero) */
    tbm_real_t Hc_a[TBM_MAX_BLOCKS * TBM_MAX_BLOCKS]; /**< hc_kron: Hc row (b, k), column of block c = Hc_a[b N + c] */
    tbm_real_t T_max_Nm[TBM_MAX_MOTORS];      /**< scaling per motor */
    tbm_real_t q[TBM_MAX_MOTORS];             /**< reducer ratio of each motor (tbm_motor_params_t.q) */
    tbm_real_t T_min_Nm[TBM_MAX_MOTORS];
    uint32_t config_hash;                     /**< tbm_agent_config_hash of the build's inputs */
    uint32_t Ts_us;                           /**< Ts in us, rounded (the bus node's default SYNC period) */
    uint32_t layout;                          /**< tbm_agent_cache_layout() of the build that made it */
    int id;                                   /**< this agent, 0-based */
    int n_motors;                             /**< n */
    int n_agents;                             /**< M */
    int n_blocks;                             /**< N */
    int n_x;                                  /**< 2 (n + 1) */
    int n_own;                                /**< motors owned */
    int n_z;                                  /**< own decision variables = n_own * N */
    int n_u;                                  /**< all agents' variables = n * N */
    int n_p;                                  /**< parameters of the gradient map */
    int offset;                               /**< start of this agent's sequence in the global U */
    int qp_iterations;                        /**< iterations of a solve (settings.qp_iterations = 0: the most) */
    int hc_kron;                              /**< 1: Hc depends only on the blocks (Hc U = (Hc_a S) (x) 1, S the others' sums per block) */
    int own_motor[TBM_MAX_MOTORS];            /**< owned motor indices, ascending */
    int u_motor[TBM_MAX_NU];                  /**< motor of each global U entry */
    int u_block[TBM_MAX_NU];                  /**< block of each global U entry */
    int agent_offset[TBM_MAX_AGENTS + 1];     /**< start of each agent's sequence in U */
    int shift_src[TBM_MAX_BLOCKS];            /**< warm start: new block b takes old block shift_src[b] */
    unsigned char visible[TBM_MAX_MOTORS];    /**< 1: motor's input is in this agent's prediction */
};

/** Workspace of the online loop. */
struct tbm_agent_work {
    tbm_qp_work_t qp;
    tbm_qp_solution_t qp_sol;
    tbm_plaus_t plaus;               /**< plausibility checks of the measurements */
    tbm_real_t x_pred[TBM_MAX_NX];   /**< model state x(k|k-1) */
    tbm_real_t p[TBM_MAX_NP];        /**< parameters of this sample */
    tbm_real_t f0[TBM_MAX_NZ];       /**< F p */
    tbm_real_t f[TBM_MAX_NZ];        /**< f0 + Hc U */
    tbm_real_t u_prev_Nm[TBM_MAX_MOTORS];
    tbm_real_t load_Nm;              /**< T_L of this sample (for the model update) */
    tbm_real_t T_lim_Nm[TBM_MAX_MOTORS]; /**< run-time torque limit of every motor (tbm_agent_set_limits), N m */
    tbm_real_t lb[TBM_MAX_NZ];       /**< the QP box of the next solves: the cache's, narrowed by T_lim_Nm */
    tbm_real_t ub[TBM_MAX_NZ];
    /* Torque sharing without the failed motors (tbm_agent_set_limits): 2 w_share / n_vis and
     * 2 w_share / n_in (n_in: the visible motors still counted); share_in = 0: every visible motor
     * counts, no correction (the normal path). */
    tbm_real_t share_all;
    tbm_real_t share_in;
    unsigned char share_out[TBM_MAX_MOTORS]; /**< 1: a visible motor left out of the sharing mean */
    tbm_agent_state_t state;
};

#endif /* TBM_AGENT_IMPL_H */
