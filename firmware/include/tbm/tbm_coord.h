/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file tbm_coord.h
 * @brief In-process coordination of M agents: M bus nodes (tbm_bus.h) on a loopback bus.
 *
 * Algorithm 1 and its variants exist once, in the agent node's state machine (tbm_bus.c). This
 * module runs M such nodes in one process and plays the supervisor, per sample:
 *
 *   1. CONFIG (at the first sample and every TBM_PROTO_CONFIG_PERIOD samples), SYNC(k) (with
 *      Reset after tbm_coord_reset) and MEAS(k), packed by the protocol's codec (tbm_proto.h);
 *   2. every frame a node queues goes to every other node that would receive it on a CAN bus (the
 *      node's tbm_bus_rx_ids, as a kernel filter would), in first-queued first-delivered order,
 *      until no frame is left: the nodes iterate exactly as they do over CAN;
 *   3. the setpoints are what the supervisor decodes from the nodes' SETPOINT frames, i.e. what
 *      the drives receive.
 *
 * So the in-process controller and the agents over CAN (`tbm-hil run`, one tbm-agent process per
 * agent) run the same code on the same frames: in lockstep they give identical setpoints. Time is
 * the sample clock (k Ts); no node timeout fires, because every frame arrives at once.
 */
#ifndef TBM_COORD_H
#define TBM_COORD_H

#include "tbm/tbm_bus.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Frames the loopback bus holds at once (every frame of a sample fits with room to spare). */
#define TBM_COORD_QUEUE 2048
/** Receive identifiers per node (tbm_bus_rx_ids: CONFIG, RESET, SYNC, MEAS, TRIP, 2 per other agent). */
#define TBM_COORD_MAX_IDS (5 + 2 * TBM_BUS_MAX_AGENTS)

/** Outcome of one coordinated sample. */
typedef struct {
    int iterations_used;            /**< coordination iterations run, 1..p_max */
    int converged;                  /**< 1 if stopped by the eps test */
    tbm_real_t conv_residual_Nm;    /**< max_i ||u_i^p - u_i^(p-1)||_inf at the last iteration, N m */
    tbm_real_t qp_residual;         /**< max QP residual of the last iteration */
    tbm_qp_status_t qp_status;      /**< worst QP status of the last iteration */
    int frames;                     /**< frames on the loopback bus in this sample */
    int faults;                     /**< FAULT frames the nodes sent in this sample */
    int meas_saturated;             /**< measurements sent clamped to their DBC range in this sample */
} tbm_coord_info_t;

/** Coordinator: the supervisor and M nodes; the agents are caller-owned and referenced. */
typedef struct {
    int n_agents;
    int n_motors;
    tbm_bus_kind_t kind;
    uint32_t config_hash;                         /**< tbm_proto_config_hash of the agents' configuration */
    uint32_t Ts_us;                               /**< sample time, us */
    uint16_t sample;                              /**< sample number of the next step */
    int reset;                                    /**< 1: the next SYNC carries Reset */
    tbm_bus_node_t node[TBM_BUS_MAX_AGENTS];
    uint32_t rx_ids[TBM_BUS_MAX_AGENTS][TBM_COORD_MAX_IDS];
    int n_rx_ids[TBM_BUS_MAX_AGENTS];
    int own_motor[TBM_BUS_MAX_AGENTS][TBM_MAX_MOTORS];  /**< each agent's motors, ascending */
    int n_own[TBM_BUS_MAX_AGENTS];
    tbm_idplan_t plan;                            /**< the identifier plan (the agents' settings) */
    tbm_proto_tx_t tx;                            /**< the supervisor's transmit state */
    tbm_proto_rx_t rx;                            /**< the supervisor's receive state */
    tbm_can_frame_t queue[TBM_COORD_QUEUE];       /**< frames on the bus, oldest first */
    int sender[TBM_COORD_QUEUE];                  /**< node that sent each (-1: the supervisor) */
    int q_head;
    int q_count;
    tbm_real_t torque_Nm[TBM_MAX_MOTORS];         /**< setpoints decoded in the last sample, N m */
    unsigned char have[TBM_MAX_MOTORS];           /**< 1: motor's setpoint arrived in this sample */
} tbm_coord_t;

/**
 * Attach n_agents initialised agents (agents[i] with id i, all built from the same configuration:
 * TBM_ERR_CONFIG otherwise) and create their nodes on a loopback bus of the given kind.
 */
tbm_err_t tbm_coord_init(tbm_coord_t *c, tbm_agent_t *const *agents, int n_agents, tbm_bus_kind_t kind);

/** Bumpless restart: the next step's SYNC carries Reset, so every agent restarts from its
 *  measurement (tbm_agent_reset). The first step after tbm_coord_init always does. */
tbm_err_t tbm_coord_reset(tbm_coord_t *c);

/**
 * One sample: torque_Nm receives the n setpoints (N m) as the drives receive them; info may be
 * NULL. TBM_ERR_NUMERIC for a non-finite measurement (nothing is sent); TBM_ERR_CONFIG if a node reports a configuration mismatch, TBM_ERR_STATE if a node did not
 * finish the sample, TBM_ERR_SIZE if the loopback bus overflowed; the node's own errors as they are.
 */
tbm_err_t tbm_coord_step(tbm_coord_t *c, const tbm_meas_t *m, tbm_real_t *torque_Nm, tbm_coord_info_t *info);

#ifdef __cplusplus
}
#endif

#endif /* TBM_COORD_H */
