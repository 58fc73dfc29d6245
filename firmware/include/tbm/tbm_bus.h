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
 * drives keep their last setpoint. A SYNC that arrives while the node is still iterating ends
 * that sample with what it has (the late sequences substituted, one solve if it had none) and
 * sends its setpoints before it starts the new one: a late agent never costs a setpoint.
 *
 * Timing (docs/safety.md). P is the SYNC period (sync_period_us; 0 = the agent's Ts), M the
 * agents, p_max the iterations. Timeouts 0 are derived:
 *     meas_timeout = P / 4,    step_timeout = P / (2 p_max M)   (integer us, at least 1)
 * and tbm_bus_init refuses (TBM_ERR_TIMING) timeouts that cannot end a sample before the next
 * SYNC: meas_timeout + 2 p_max step_timeout > P when the agents exchange sequences (an iteration
 * waits at most one step for upstream and one for the round), meas_timeout > P otherwise.
 *
 * Degraded operation: an agent from which no sequence arrived in TBM_BUS_SILENT_SAMPLES samples
 * in a row is declared silent (FAULT AGENT_SILENT, detail = its id, once): the node no longer
 * waits for it and takes its motors' torques as 0 (its drives drop a stale setpoint) in the
 * prediction and the commit, and sets their run-time limits to 0 (tbm_agent_set_limits), so that
 * the torque sharing leaves them out and the live motors take the load over within their limits.
 * Its first sequence again makes it a member at the next SYNC (the limits it had back).
 * Joining: a node whose first SYNC has no Reset (a restarted agent), or that ends a stop, restarts
 * its agent from the measurements with its drives' torques (its last setpoints; 0 for a fresh node,
 * whose drives dropped the stale setpoint) as u(k-1), holds them for that sample (SETPOINT, and a
 * SEQ of them over the horizon with TBM_SEQ_FLAG_FINAL, so that the others count it as a member
 * again from the next SYNC; no solve), takes the others' sequences of that sample, and controls
 * from the next SYNC on: no torque bump.
 *
 * Stops: the node ramps its setpoints linearly from the last ones to 0 within stop_time_us and
 * then keeps sending 0, one SETPOINT per SYNC period (from tbm_bus_poll, or at each SYNC):
 *  - SYNC watchdog: no valid SYNC for sync_watchdog periods P (armed by the first SYNC) sends
 *    FAULT SYNC_TIMEOUT and stops (TBM_BUS_STOP_SYNC_LOSS); the next valid SYNC resumes with a
 *    bumpless restart from its measurements.
 *  - Bus-off (the port reports it, tbm_bus_bus_off; tbm_node_pass does): TBM_BUS_STOP_BUS_OFF at
 *    once; when the CAN controller is back on the bus, FAULT BUS_ERROR (detail
 *    TBM_BUS_FAULT_BUS_OFF) and the first valid SYNC resumes with a bumpless restart.
 *  - TRIP (from the supervisor, another agent or tbm_bus_trip) latches (TBM_BUS_STOP_TRIP): FAULT
 *    SUPERVISOR (a supervisor's trip) or TRIP_LATCHED (detail: agent << 8 | code) once, the stop
 *    ramp, SYNCs only keep the numbering; a RESET frame with a reason (not TBM_RESET_NONE) clears
 *    it and the node restarts bumplessly at the next SYNC.
 *
 * The trip rule of Remark 1 on the own motors (tbm_superv.h, docs/safety.md): at every SYNC the
 * node accepts while running, each own motor's drive torque is checked against its rated torque
 * T_N (default TBM_SUPERV_T_N_DEFAULT_NM, per motor by tbm_bus_set_rated): above T_N trips PEAK,
 * above 0.8 T_N for more than 5 s (the samples' time in integer us: the SYNC numbers' gap times
 * the agent's Ts) trips OVERLOAD. The torque is the drive's measured torque: with drives = cia402
 * its TPDO (0x6077; while unknown, the last known one: a silent drive is FAULT DRIVE's); with
 * native drives the supervisor's MEAS (the drive torques it measures, per motor; tbm_proto.h),
 * that of the last complete MEAS (an incomplete one keeps the last known). Only where no
 * measurement exists (before the first complete MEAS, or a MEAS that says "not measured" for
 * the motor: NaN) the node checks the torque it commands (its last setpoint). OVERSPEED stays
 * the machine supervisor's: the node's omega_m is the raw MEAS value, and a one-sample glitch of it
 * must not stop the machine. A trip sends one TRIP (DRIVE_TORQUE, detail: motor << 8 |
 * tbm_trip_cause_t) per own motor that tripped and latches like tbm_bus_trip (TBM_BUS_STOP_TRIP:
 * the stop ramp, RESET with a reason clears it and the rule's state).
 *
 * Never silent: FAULT REJECTS (detail: frames rejected since the last report) at the end of a
 * sample in which the E2E checks rejected frames; FAULT BUS_ERROR at the first CAN error of a
 * sample (tbm_bus_count_bus_error); FAULT NODE_ERROR from tbm_bus_fail before the port stops;
 * FAULT and TRIP frames of the other nodes are counted (faults_rx) and reported in the events.
 *
 * Configuration: the node stays off (ignores SYNC, sends nothing but FAULT) until a CONFIG frame
 * carries its own configuration hash, tbm_proto_config_hash() of the agent's tbm_agent_config_hash
 * (drive parameters, settings) and the protocol version. A CONFIG with another hash sends FAULT
 * CONFIG (detail: the low 16 bits of the node's own hash), drops the sample in progress and keeps
 * the node off until a CONFIG with its hash arrives.
 *
 * Drives (setting drives, tbm_cia402.h): native sends the SETPOINT group; cia402 sends instead,
 * wherever a SETPOINT group would go (end of sample, join, stop ramp), one RPDO1 per own motor to
 * its drive (node-ID drive_node_id_base + motor index, in the identifier plan: tbm_idplan_set_drives
 * refuses a drive on the supervisor's or an agent's node-ID), with the controlword of the drive's power
 * state machine and the target torque only in Operation enabled, and reads the drives' TPDO1
 * (statusword, actual torque and speed: tbm_bus_drive). A drive fault (statusword fault bit, a
 * silent TPDO, leaving Operation enabled) sends FAULT DRIVE (detail: motor << 8 | reason) once per
 * episode; the node sends at most TBM_CIA402_FAULT_RESETS_MAX fault resets per episode, and a RESET
 * frame with a reason (the operator's) allows them again (tbm_cia402_clear_faults).
 * CANopen (the can_profile setting TBM_CAN_PROFILE_CANOPEN, tbm_canopen.h): the node is the
 * CANopen node tbm_canopen_node_id(plan, agent). tbm_bus_init queues its boot-up message and leaves
 * it pre-operational: it takes part (takes and sends the frames of tbm_proto.h, its PDOs) only
 * while operational, after an NMT start (the supervisor sends one before every CONFIG). Leaving
 * operational (NMT stop or enter pre-operational) drops the sample in progress and forgets the
 * sample numbering (the next SYNC joins bumplessly; the SYNC watchdog waits for it). NMT reset
 * node restarts the node as tbm_bus_init left it (the agent keeps its state and joins), reset
 * communication the protocol state (counters, plan, numbering); both send the boot-up again.
 * It sends its heartbeat every can_heartbeat_ms (from tbm_bus_poll; tbm_bus_next_deadline counts
 * it) and an EMCY with every FAULT or TRIP it sends (not while stopped). LEGACY: none of this; the
 * node is always operational.
 *
 * The node never reads a clock: every entry point takes the time (us, any epoch, wrapping) as an
 * argument, and frames to send are queued for the caller (the port) to transmit.
 */
#ifndef TBM_BUS_H
#define TBM_BUS_H

#include "tbm/tbm_cia402.h"
#include "tbm/tbm_canopen.h"
#include "tbm/tbm_proto.h"
#include "tbm/tbm_superv.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Detail of the FAULT BUS_ERROR that follows a bus-off (tbm_bus_bus_off); the other BUS_ERRORs
 *  carry the error count, at most 255. */
#define TBM_BUS_FAULT_BUS_OFF 0x100u

/** Frames one node may queue within one sample. */
#define TBM_BUS_OUTBOX 96

/** Timing and bus settings of a node (tbm_bus_init stores them resolved: no 0 left). */
typedef struct {
    tbm_bus_kind_t kind;           /**< classic or FD frames */
    uint32_t meas_timeout_us;      /**< SYNC -> complete measurements, us; 0: P / 4 */
    uint32_t step_timeout_us;      /**< wait for one upstream sequence (or the end of an iteration), us;
                                        0: P / (2 p_max M) */
    uint32_t sync_period_us;       /**< P: the supervisor's SYNC period, us; 0: the agent's Ts. A
                                        supervisor that paces SYNC by the agents (lockstep HIL) gives
                                        the longest time it may take */
    uint32_t sync_watchdog;        /**< SYNC periods without a valid SYNC before the safe stop,
                                        1..TBM_BUS_SYNC_WATCHDOG_MAX (default 3) */
    uint32_t stop_time_us;         /**< stop ramp from the last setpoints to 0, us (default 1 s) */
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
    int sample_finished_late;   /**< 1 if a SYNC ended the previous sample (substituted, setpoints sent) */
    int stop_started;           /**< tbm_bus_stop_t that began in this call (0: none) */
    int stop_setpoints;         /**< 1 if stop-ramp setpoints were queued (from the last ones down to 0,
                                     below T_min too: a stop overrides the lower limit) */
    int joined;                 /**< 1 if the node joined (held its drives' torques, 0 for a fresh node) */
    int trip_reset;             /**< 1 if a RESET cleared the latched trip (reason in reset_reason) */
    int reset_reason;           /**< tbm_reset_reason_t of that RESET */
    int agent_silent;           /**< agent declared silent in this call + 1 (0: none) */
    int fault_rx;               /**< 1 if a FAULT or TRIP of another node arrived */
    int fault_source;           /**< its source (agent id, TBM_PROTO_SUPERVISOR) */
    int fault_trip;             /**< 1 if it was a TRIP */
    int fault_code;             /**< its tbm_fault_t */
    int fault_detail;           /**< its detail */
    int drive_tpdo;             /**< 1 if a TPDO of an own CiA 402 drive arrived */
    int drive_fault;            /**< own motor (0-based, among all motors) + 1 of a CiA 402 drive fault
                                     begun in this call (FAULT DRIVE sent; 0: none) */
    int drive_trip;             /**< own motor (0-based, among all motors) + 1 that the trip rule tripped
                                     in this call (TRIP DRIVE_TORQUE sent; the last one if several; 0: none) */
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
    uint8_t join;                            /**< join a running controller at the sample start
                                                  (first SYNC without Reset, end of a stop) */
    uint8_t listen;                          /**< 1: joined in this sample; takes the others' sequences */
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
    uint32_t watchdog_us;                    /**< sync_watchdog P, us */
    uint32_t last_sync_us;                   /**< time of the last valid SYNC */
    uint8_t stop;                            /**< tbm_bus_stop_t */
    uint16_t trip_code;                      /**< code of the latched trip */
    uint32_t stop_start_us;                  /**< start of the stop ramp */
    uint32_t stop_sent_us;                   /**< time of the last stop setpoints */
    tbm_real_t stop_from_Nm[TBM_MAX_MOTORS];  /**< own setpoints when the stop began, N m */
    uint8_t ran;                             /**< 1 if the sample in progress began (measurements complete) */
    uint8_t heard[TBM_BUS_MAX_AGENTS];       /**< a sequence frame of agent j arrived in this sample */
    uint8_t silent[TBM_BUS_MAX_AGENTS];      /**< samples in a row without a sequence of agent j */
    uint8_t absent[TBM_BUS_MAX_AGENTS];      /**< 1: agent j declared silent, not waited for */
    uint8_t absent_held[TBM_MAX_MOTORS];     /**< 1: motor i's run-time limit is 0 because its agent is silent */
    tbm_real_t absent_saved_Nm[TBM_MAX_MOTORS]; /**< its limit before, restored when the agent is a member again */
    uint32_t rejects_reported;               /**< rejected frames at the last FAULT REJECTS */
    uint8_t bus_error_reported;              /**< 1: FAULT BUS_ERROR sent in this sample */
    uint8_t bus_off;                         /**< 1: the port reported bus-off, no restart yet (tbm_bus_bus_off) */
    uint32_t faults_rx;                      /**< FAULT and TRIP frames of other nodes received */
    uint8_t cia402;                          /**< 1: setting drives = cia402 (RPDO1 per own motor, not SETPOINT) */
    tbm_cia402_drive_t drive[TBM_MAX_MOTORS]; /**< own motors' CiA 402 drives (index: own motor, 0..n_own-1) */
    tbm_superv_config_t rule_cfg;            /**< the trip rule on the own motors (index: own motor) */
    tbm_superv_t rule;                       /**< its state (latched causes, time above 0.8 T_N) */
    tbm_real_t rule_torque_Nm[TBM_MAX_MOTORS]; /**< the torque each own drive was last checked at, N m */
    tbm_real_t meas_torque_Nm[TBM_MAX_MOTORS]; /**< native drives: each own drive's measured torque of the
                                                    last complete MEAS, N m (NaN: not measured) */
    uint16_t rule_sample;                    /**< sample of the rule's last step */
    uint8_t rule_armed;                      /**< 1 once the rule ran */
    tbm_nmt_t nmt;                           /**< CANopen NMT state (LEGACY: always operational) */
    uint8_t canopen;                         /**< 1: the CANOPEN profile */
    uint8_t hb_armed;                        /**< 1 once the heartbeat timer runs (first call with a time) */
    uint32_t hb_last_us;                     /**< time of the last heartbeat */
    tbm_bus_events_t ev;
} tbm_bus_node_t;

/** Defaults: classic CAN, timeouts derived (0), SYNC period the agent's Ts (0), watchdog
 *  TBM_BUS_SYNC_WATCHDOG_DEFAULT periods, stop ramp TBM_BUS_STOP_TIME_DEFAULT_US. */
void tbm_bus_settings_default(tbm_bus_settings_t *s);

/** Attach an initialised agent (tbm_agent_init) with the bus settings; TBM_ERR_SETTING if the
 *  identifier plan of its settings, with its CiA 402 drives, is not usable (tbm_idplan_init,
 *  tbm_idplan_set_drives), if its p_max
 *  exceeds TBM_PROTO_MAX_ITERATIONS or a setting is out of its range (a timeout or the SYNC period
 *  above TBM_BUS_TIMEOUT_MAX_US, the watchdog outside 1..TBM_BUS_SYNC_WATCHDOG_MAX, the stop time
 *  outside 1..TBM_BUS_TIMEOUT_MAX_US), TBM_ERR_TIMING if the timeouts do not fit in the SYNC
 *  period (file comment), TBM_ERR_SIZE if an agent's
 *  sequence needs more SEQ chunks than the protocol has on this bus kind, TBM_ERR_LIMITS if a
 *  motor's torque limits leave the range a SETPOINT frame carries (tbm_proto_setpoint_range()). */
tbm_err_t tbm_bus_init(tbm_bus_node_t *node, tbm_agent_t *agent, const tbm_bus_settings_t *s);

/** The node's CANopen NMT state (tbm_nmt_state_t; TBM_NMT_OPERATIONAL under the LEGACY plan,
 *  TBM_NMT_INITIALISING for NULL). */
tbm_nmt_state_t tbm_bus_nmt_state(const tbm_bus_node_t *node);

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

/**
 * The port reports that its CAN controller went bus-off (off = 1) or is back on the bus (off = 0,
 * the controller restarted: Linux CAN_ERR_RESTARTED after restart-ms). Bus-off stops the node at
 * once (TBM_BUS_STOP_BUS_OFF; the stop ramp of its setpoints, which the port cannot send while
 * off; a SYNC watchdog stop becomes one; a latched trip stays latched). Back on the bus: FAULT
 * BUS_ERROR with detail TBM_BUS_FAULT_BUS_OFF, and the first valid SYNC ends the stop with a
 * bumpless restart. A repeated report of the same state does nothing; a node that never saw a
 * CONFIG with its hash only notes the state (it sends nothing anyway).
 */
void tbm_bus_bus_off(tbm_bus_node_t *node, int off, uint32_t now_us);

/** Raise a trip locally (e.g. the drive supervision of Remark 1): send TRIP (code, detail) from
 *  this agent and latch it like a received one. TBM_ERR_NULL, TBM_ERR_SETTING for a code out of range. */
tbm_err_t tbm_bus_trip(tbm_bus_node_t *node, tbm_fault_t code, uint16_t detail, uint32_t now_us);

/** Rated torque T_N of own motor `motor` (0-based among all motors), N m, for the trip rule (file
 *  comment): TBM_ERR_NULL, TBM_ERR_SIZE for a motor the node does not own, TBM_ERR_PARAM for a value
 *  not finite or <= 0, TBM_ERR_LIMITS for a T_N below the motor's T_max (a setpoint the agent may
 *  command would trip PEAK by itself) or, with native drives, at or above the MEAS torque range's
 *  maximum (tbm_proto_drive_torque_range: a torque above T_N would arrive clamped at or below it).
 *  Call after tbm_bus_init, before the first SYNC. */
tbm_err_t tbm_bus_set_rated(tbm_bus_node_t *node, int motor, tbm_real_t T_N_Nm);

/** The node is about to stop on an error (the daemon before it exits, an image before it halts):
 *  queue FAULT NODE_ERROR with `detail` (e.g. the tbm_err_t) for the port to send. */
void tbm_bus_fail(tbm_bus_node_t *node, uint16_t detail);

/** Whether the node is stopping its drives (the watchdog's safe stop, a latched trip). */
tbm_bus_stop_t tbm_bus_stop_state(const tbm_bus_node_t *node);

/** 1 if the node has declared agent j silent (not waited for), else 0. */
int tbm_bus_agent_absent(const tbm_bus_node_t *node, int j);

/** Whether the node runs: its view of the supervisor's CONFIG. */
tbm_bus_config_t tbm_bus_config_state(const tbm_bus_node_t *node);

/** What the last call did; cleared at the start of every tbm_bus_on_frame / tbm_bus_poll. */
const tbm_bus_events_t *tbm_bus_events(const tbm_bus_node_t *node);

/** Own drive i (0..n_own-1, in own-motor order) of a node with drives = cia402; NULL for a node
 *  with native drives or i out of range. Its measured torque (0x6077) and motor speed (0x606C):
 *  tbm_cia402_torque_Nm / tbm_cia402_velocity_rad_s. */
const tbm_cia402_drive_t *tbm_bus_drive(const tbm_bus_node_t *node, int i);

/** Measured torque of own drive i (CiA 402 0x6077), N m; NaN when unknown (native drives, no or a
 *  stale TPDO, i out of range). For the per-motor trip rule in the node. */
tbm_real_t tbm_bus_drive_torque_Nm(const tbm_bus_node_t *node, int i);

/** Identifiers this node needs to receive (for kernel filters): writes at most max and returns how
 *  many there are (more than max means the list was too short). */
int tbm_bus_rx_ids(const tbm_bus_node_t *node, uint32_t *ids, int max);

#ifdef __cplusplus
}
#endif

#endif /* TBM_BUS_H */
