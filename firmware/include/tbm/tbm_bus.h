/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file tbm_bus.h
 * @brief Algorithm 1 over CAN: the sequencing state machine of one agent node.
 *
 * One node wraps one agent (tbm_agent.h) and speaks the protocol of tbm_proto.h. Per sample:
 *
 *  1. SYNC(k) arrives: the node starts collecting MEAS(k); when complete it begins the sample
 *     (output-error correction, warm start; the other agents' sequences are shifted as the agents
 *     shift their own).
 *  2. Iteration p = 1, 2, ...:
 *     - SEQUENTIAL: agent i solves once it holds the SEQ of iteration p of every agent j < i (and,
 *       for p > 1, of iteration p-1 of every j > i); it then sends its SEQ(p) with its
 *       convergence flag (||u_i^p - u_i^(p-1)||_inf <= eps).
 *     - PARALLEL: every agent solves once it holds iteration p-1 of all others.
 *     - DECENTRALIZED: no sequences are exchanged; each agent iterates alone.
 *     Iteration p ends when the node holds SEQ(p) of every agent: if every flag says converged,
 *     or p = p_max, the sample ends, else iteration p+1 starts. Every node takes this decision
 *     from the same frames, so all agree.
 *  3. End of sample: the node sends SETPOINT (first block of its sequence, to its drives) and a
 *     STATUS page, and commits the applied torques of all motors (own: exact; others: the first
 *     block of their last sequence) to its model.
 *
 * Timeouts (per step, from the moment the node started waiting): a missing upstream SEQ is
 * replaced by the last known sequence of that agent (shifted at the sample start), the node
 * flags TBM_SEQ_FLAG_SUBSTITUTED, counts a timeout and sends a FAULT (UPSTREAM_TIMEOUT, detail
 * = agent id); incomplete measurements drop the sample with a FAULT (MEAS_TIMEOUT) and the
 * drives keep their last setpoint.
 *
 * Configuration: the node stays off (ignores SYNC, sends nothing but FAULT) until a CONFIG frame
 * carries its own configuration hash, tbm_proto_config_hash() of the agent's tbm_agent_config_hash
 * (drive parameters, settings) and the protocol version. A CONFIG with another hash sends FAULT
 * CONFIG (detail: the low 16 bits of the node's own hash), drops the sample in progress and keeps
 * the node off until a CONFIG with its hash arrives.
 *
 * The node never reads a clock: every entry point takes the time (us, any epoch, wrapping) as an
 * argument, and frames to send are queued for the caller (the port) to transmit.
 */
#ifndef TBM_BUS_H
#define TBM_BUS_H

#include "tbm/tbm_proto.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Frames one node may queue within one sample. */
#define TBM_BUS_OUTBOX 96

/** Timing and bus settings of a node. */
typedef struct {
    tbm_bus_kind_t kind;           /**< classic or FD frames */
    uint32_t meas_timeout_us;      /**< SYNC -> complete measurements */
    uint32_t step_timeout_us;      /**< wait for one upstream sequence (or the end of an iteration) */
} tbm_bus_settings_t;

/* tbm_bus_state_t (where a node is within the sample) and tbm_bus_config_t (its view of the bus
 * configuration): tbm/tbm_schema.h. */

/** What a node did in the last call (for the port's bookkeeping). */
typedef struct {
    int solved;                 /**< QP solves run in this call */
    int sample_done;            /**< 1 if a sample ended (setpoints queued) */
    int sample_dropped;         /**< 1 if a sample was dropped (measurement timeout) */
    int tx_dropped;             /**< frames that did not fit in the outbox (the port should report them) */
    int saturated;              /**< values of the SEQ / SETPOINT frames queued in this call that were
                                     clamped to their DBC range (the port should report them) */
    int config_fault;           /**< 1 if a CONFIG with another configuration hash arrived */
    int sync_ignored;           /**< 1 if a SYNC was ignored because the configuration is not confirmed */
} tbm_bus_events_t;

/** One agent node. Caller-owned; the agent must outlive the node. */
typedef struct {
    tbm_agent_t *agent;
    tbm_agent_info_t info;                   /**< the agent's facts (tbm_agent_info at init) */
    uint32_t config_hash;                    /**< tbm_proto_config_hash of the agent's configuration */
    uint8_t config;                          /**< tbm_bus_config_t */
    tbm_bus_settings_t set;
    tbm_proto_tx_t tx;
    tbm_proto_rx_t rx;
    tbm_bus_state_t state;
    uint16_t sample;                         /**< current sample number (from SYNC) */
    int have_sync;                           /**< 1 once a SYNC was seen */
    uint8_t need_reset;                      /**< SYNC asked for a reset: done at the sample start */
    uint32_t plaus_faults;                   /**< the agent's plausibility fault raises already reported */
    int p;                                   /**< current iteration (1-based) */
    tbm_meas_asm_t meas;
    tbm_meas_t m;                            /**< measurements of the current sample */
    tbm_real_t U[TBM_MAX_NU];                /**< latest known sequences of every agent (scaled) */
    tbm_real_t rxbuf[TBM_MAX_NU];            /**< sequences being received (chunks) */
    uint32_t chunk_have[TBM_MAX_AGENTS];     /**< chunks of the sequence being received, per agent */
    uint32_t chunk_need[TBM_MAX_AGENTS];
    uint8_t rx_iter[TBM_MAX_AGENTS];         /**< iteration of the sequence being received */
    uint8_t seq_iter[TBM_MAX_AGENTS];        /**< iteration of the latest complete sequence this sample */
    uint8_t seq_conv[TBM_MAX_AGENTS];        /**< its convergence flag */
    uint8_t staged[TBM_MAX_AGENTS];          /**< complete before this node's measurements: applied at the sample start */
    uint8_t own_conv;                        /**< own flag of the current iteration */
    uint8_t substituted;                     /**< 1 if this iteration used a substituted sequence */
    uint32_t wait_start_us;                  /**< start of the current wait */
    tbm_can_frame_t outbox[TBM_BUS_OUTBOX];
    int out_head;
    int out_count;
    uint32_t dropped_tx;                     /**< frames that did not fit in the outbox */
    tbm_status_t status;
    uint8_t status_page;                     /**< next STATUS page to send */
    uint32_t compute_us;                     /**< reported by the port (tbm_bus_report_compute) */
    uint32_t compute_count;                  /**< reported by the port (tbm_bus_report_count); 0: none */
    tbm_real_t last_setpoint_Nm[TBM_MAX_MOTORS];  /**< own setpoints of the last finished sample */
    tbm_real_t applied_Nm[TBM_MAX_MOTORS];        /**< every motor's applied torque of the last sample */
    tbm_bus_events_t ev;
} tbm_bus_node_t;

/** Defaults: classic CAN, 20 ms measurement timeout, 20 ms step timeout. */
void tbm_bus_settings_default(tbm_bus_settings_t *s);

/** Attach an initialised agent (tbm_agent_init) with the bus settings; TBM_ERR_SETTING if its p_max
 *  exceeds TBM_PROTO_MAX_ITERATIONS or a timeout is 0, TBM_ERR_SIZE if an agent's
 *  sequence needs more SEQ chunks than the protocol has on this bus kind, TBM_ERR_LIMITS if a
 *  motor's torque limits leave the range a SETPOINT frame carries (tbm_proto_setpoint_range()). */
tbm_err_t tbm_bus_init(tbm_bus_node_t *node, tbm_agent_t *agent, const tbm_bus_settings_t *s);

/** Feed one received frame at time now_us. Frames not for this node are ignored. */
tbm_err_t tbm_bus_on_frame(tbm_bus_node_t *node, const tbm_can_frame_t *f, uint32_t now_us);

/** Handle timeouts at time now_us (call at least when tbm_bus_next_deadline says). */
tbm_err_t tbm_bus_poll(tbm_bus_node_t *node, uint32_t now_us);

/** Microseconds from now_us until the node needs tbm_bus_poll; UINT32_MAX when it waits for SYNC only. */
uint32_t tbm_bus_next_deadline(const tbm_bus_node_t *node, uint32_t now_us);

/** Take the next queued frame to send; returns 0 when the queue is empty. */
int tbm_bus_pop(tbm_bus_node_t *node, tbm_can_frame_t *out);

/** The port reports the compute time of the last sample (sent in the next STATUS), us. */
void tbm_bus_report_compute(tbm_bus_node_t *node, uint32_t compute_us);

/** The port reports the instructions (or core cycles) of the last sample's compute: sent in STATUS
 *  page 5 of the next sample and of every sample after it (0: the port does not count; page 5 is
 *  then not sent). */
void tbm_bus_report_count(tbm_bus_node_t *node, uint32_t count);

/** The port counts a CAN error frame / controller error. */
void tbm_bus_count_bus_error(tbm_bus_node_t *node);

/** Whether the node runs: its view of the supervisor's CONFIG. */
tbm_bus_config_t tbm_bus_config_state(const tbm_bus_node_t *node);

/** What the last call did; cleared at the start of every tbm_bus_on_frame / tbm_bus_poll. */
const tbm_bus_events_t *tbm_bus_events(const tbm_bus_node_t *node);

/** Identifiers this node needs to receive (for kernel filters): writes at most max and returns how
 *  many there are (more than max means the list was too short). */
int tbm_bus_rx_ids(const tbm_bus_node_t *node, uint32_t *ids, int max);

#ifdef __cplusplus
}
#endif

#endif /* TBM_BUS_H */
