/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file tbm_schema.h
 * @brief The schema of the library: limits, enums, flags, the settings table and the messages.
 *
 * Generated from firmware/schema/tbm.toml by tools/gen_schema.py: do not edit.
 * The schema is the one source of these names, values and texts (docs/controller.md, "The
 * schema"); the module headers include this file instead of defining them.
 */
#ifndef TBM_SCHEMA_H
#define TBM_SCHEMA_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* ---- limits (the overridable maxima: override with -D; see tbm_config.h) ------------------ */

/** Maximum number of motors n driving the cutterhead. */
#ifndef TBM_MAX_MOTORS
#define TBM_MAX_MOTORS 32
#endif
/** Maximum number of MPC agents M (an agent owns at least one motor). */
#ifndef TBM_MAX_AGENTS
#define TBM_MAX_AGENTS TBM_MAX_MOTORS
#endif
/** Maximum number of input blocks N of the control horizon. */
#ifndef TBM_MAX_BLOCKS
#define TBM_MAX_BLOCKS 16
#endif
/** Maximum decision variables of one agent's QP (own motors x blocks). */
#ifndef TBM_MAX_NZ
#define TBM_MAX_NZ 64
#endif
/** Maximum prediction horizon Hp, samples. */
#ifndef TBM_MAX_HORIZON
#define TBM_MAX_HORIZON 1000
#endif
/** Version of the protocol (the DBC's VERSION line); part of the configuration hash. */
#define TBM_PROTO_VERSION 4
/** The supervisor repeats CONFIG before every SYNC whose sample number is a multiple of this. */
#define TBM_PROTO_CONFIG_PERIOD 100u
/** Agents addressable on one bus (the per-agent identifier ranges of tbm_proto.h). */
#define TBM_BUS_MAX_AGENTS 16
/** Source of the supervisor's frames (TRIP) in tbm_msg_t.source; agents are 0..TBM_BUS_MAX_AGENTS - 1. */
#define TBM_PROTO_SUPERVISOR 0xFFu
/** Largest payload: CAN FD. */
#define TBM_CAN_MAX_LEN 64
/** Values per classic frame of a chunked message (bytes 4..7, 16 bit each). */
#define TBM_PROTO_VALUES_CLASSIC 2
/** Values per FD frame of a chunked message (bytes 4..63, 16 bit each). */
#define TBM_PROTO_VALUES_FD 30
/** Status pages 0..5 of an agent (the fields of tbm_status_t). */
#define TBM_PROTO_STATUS_PAGES 6
/** Status pages 0..4 rotate, one per sample; page 5 (the compute count) goes out every sample in addition, from a node whose port counts instructions (tbm_port_instructions). */
#define TBM_PROTO_STATUS_ROTATION 5
/** Highest coordination iteration a SEQ frame carries (4 bits): p_max over the bus. */
#define TBM_PROTO_MAX_ITERATIONS 15
/** Highest chunk index of a SEQ frame (5 bits): a sequence has at most 32 chunks. */
#define TBM_PROTO_SEQ_MAX_CHUNKS 32
/** CANopen default base of TRIP of the supervisor: its TPDO1. */
#define TBM_CANOPEN_BASE_TRIP 0x180
/** CANopen default base of FAULT/TRIP of an agent: its TPDO1. */
#define TBM_CANOPEN_BASE_FAULT 0x180
/** CANopen default base of CONFIG: the RPDO1 COB-ID of the supervisor's node (nobody else sends there). */
#define TBM_CANOPEN_BASE_CONFIG 0x200
/** CANopen default base of the sample message (SYNC of the protocol): the supervisor's TPDO2. */
#define TBM_CANOPEN_BASE_SYNC 0x280
/** CANopen default base of SETPOINT of an agent (classic and FD): its TPDO2. */
#define TBM_CANOPEN_BASE_SETPOINT 0x280
/** CANopen default base of MEAS (classic and FD): the RPDO2 COB-ID of the supervisor's node. */
#define TBM_CANOPEN_BASE_MEAS 0x300
/** CANopen default base of SEQ of an agent (classic and FD): its TPDO3. */
#define TBM_CANOPEN_BASE_SEQ 0x380
/** CANopen default base of RESET: the supervisor's TPDO3. */
#define TBM_CANOPEN_BASE_RESET 0x380
/** CANopen default base of STATUS of an agent: its TPDO4. */
#define TBM_CANOPEN_BASE_STATUS 0x480
/** CANopen default node-ID of the supervisor (tbm_proto_plan_default; the setting can_supervisor_node_id). */
#define TBM_CANOPEN_SUPERVISOR_NODE_DEFAULT 1
/** CANopen default node-ID of agent 0 (tbm_proto_plan_default; the setting can_node_id). */
#define TBM_CANOPEN_NODE_DEFAULT 2
/** CANopen default heartbeat producer time, ms (tbm_proto_plan_default; the setting can_heartbeat_ms). */
#define TBM_CANOPEN_HEARTBEAT_DEFAULT_MS 100
/** Shortest measurement or step timeout of a bus node, us. */
#define TBM_BUS_TIMEOUT_MIN_US 1u
/** Longest measurement or step timeout of a bus node, us (one minute). */
#define TBM_BUS_TIMEOUT_MAX_US 60000000u
/** A SYNC at most this many samples ahead of the current one is accepted at once (SYNCs lost in between); a larger or a backward jump needs TBM_PROTO_SYNC_CONFIRM consistent SYNCs in a row (or Reset). */
#define TBM_PROTO_SYNC_MAX_GAP 16u
/** Consistent SYNCs in a row (each 1..TBM_PROTO_SYNC_MAX_GAP after the previous) that confirm a jump of the sample numbering. */
#define TBM_PROTO_SYNC_CONFIRM 3u
/** Default SYNC watchdog of a bus node: no SYNC for this many SYNC periods means safe stop (tbm_bus_settings_t.sync_watchdog). */
#define TBM_BUS_SYNC_WATCHDOG_DEFAULT 3u
/** Largest SYNC watchdog of a bus node, SYNC periods. */
#define TBM_BUS_SYNC_WATCHDOG_MAX 1000u
/** Default time of a node's stop ramp from the last setpoints to 0, us (tbm_bus_settings_t.stop_time_us). */
#define TBM_BUS_STOP_TIME_DEFAULT_US 1000000u
/** Samples in a row without a sequence of an agent after which the others declare it silent and stop waiting for it. */
#define TBM_BUS_SILENT_SAMPLES 2
/** CiA 301 predefined connection set: RPDO1 COB-ID base (+ node-ID). */
#define TBM_CIA402_RPDO1_BASE 0x200u
/** RPDO byte of Controlword 0x6040 (UNSIGNED16, little endian). */
#define TBM_CIA402_RPDO_CONTROLWORD_BYTE 0u
/** RPDO byte of TargetTorque 0x6071 (INTEGER16, little endian). */
#define TBM_CIA402_RPDO_TARGET_TORQUE_BYTE 2u
/** RPDO byte of ModesOfOperation 0x6060 (INTEGER8, little endian). */
#define TBM_CIA402_RPDO_MODE_BYTE 4u
/** ModesOfOperation 0x6060: CYCLIC_SYNC_TORQUE. */
#define TBM_CIA402_MODE_CST 10
/** RPDO1 payload length, bytes (the end of its last signal). */
#define TBM_CIA402_RPDO_LEN 5u
/** CiA 301 predefined connection set: TPDO1 COB-ID base (+ node-ID). */
#define TBM_CIA402_TPDO1_BASE 0x180u
/** TPDO byte of Statusword 0x6041 (UNSIGNED16, little endian). */
#define TBM_CIA402_TPDO_STATUSWORD_BYTE 0u
/** TPDO byte of TorqueActual 0x6077 (INTEGER16, little endian). */
#define TBM_CIA402_TPDO_TORQUE_BYTE 2u
/** TPDO byte of VelocityActual 0x606C (INTEGER32, little endian). */
#define TBM_CIA402_TPDO_VELOCITY_BYTE 4u
/** Units of VelocityActual 0x606C per rad/s. */
#define TBM_CIA402_TPDO_VELOCITY_PER_UNIT 1000
/** TPDO1 payload length, bytes (the end of its last signal). */
#define TBM_CIA402_TPDO_LEN 8u

/* ---- enums ------------------------------------------------------------------------------ */

/**
 * Error codes of every fallible library call; 0 is success. The library never prints or exits:
 * callers map a code to text with tbm_err_str().
 */
typedef enum {
    TBM_OK = 0,          /**< success */
    TBM_ERR_NULL,        /**< a required pointer argument is NULL */
    TBM_ERR_SIZE,        /**< a dimension is < 1 or exceeds its compile-time maximum TBM_MAX_* */
    TBM_ERR_PARAM,       /**< a physical parameter is non-finite or out of its range */
    TBM_ERR_SAMPLE_TIME, /**< the sample time is outside [1 ms, 100 ms] */
    TBM_ERR_HORIZON,     /**< horizon or input-block layout invalid */
    TBM_ERR_PARTITION,   /**< motor-to-agent assignment invalid (agent without motors, bad index) */
    TBM_ERR_WEIGHT,      /**< a cost weight is negative or non-finite */
    TBM_ERR_LIMITS,      /**< torque limits invalid (need 0 <= min < max, finite) */
    TBM_ERR_NOT_CONVEX,  /**< a QP Hessian is not positive definite */
    TBM_ERR_NUMERIC,     /**< a non-finite number in an input or a result */
    TBM_ERR_STATE,       /**< call out of order (e.g. iterate before begin) */
    TBM_ERR_MODE,        /**< unknown coordination mode */
    TBM_ERR_SETTING,     /**< a solver or coordination setting is out of range */
    TBM_ERR_CONFIG,      /**< agents (or nodes) built from different configurations */
    TBM_ERR_TIMING,      /**< bus timeouts that do not fit in the SYNC period (tbm_bus_init) */
    TBM_ERR_COUNT_       /**< number of codes (not an error) */
} tbm_err_t;

/** Coordination mode of Algorithm 1 and its comparison variants. */
typedef enum {
    TBM_MODE_SEQUENTIAL = 0, /**< agents solve in order 1..M, each with this iteration's upstream sequences */
    TBM_MODE_PARALLEL,       /**< Jacobi: every agent solves from the previous iteration's sequences */
    TBM_MODE_DECENTRALIZED,  /**< each agent's prediction ignores the other agents' inputs */
    TBM_MODE_CENTRALIZED,    /**< one agent owns every motor: the reference optimum */
    TBM_MODE_COUNT_          /**< number of modes (not a mode) */
} tbm_mode_t;

/** Where an agent is in its life cycle (tbm_agent_state()). */
typedef enum {
    TBM_AGENT_NONE = 0,    /**< not initialised (or tbm_agent_init failed) */
    TBM_AGENT_BUILT,       /**< initialised; the first tbm_agent_begin resets it from the measurement */
    TBM_AGENT_READY,       /**< between samples */
    TBM_AGENT_IN_SAMPLE,   /**< after tbm_agent_begin, until tbm_agent_commit or tbm_agent_skip */
    TBM_AGENT_STATE_COUNT_ /**< number of states (not a state) */
} tbm_agent_state_t;

/** Solver status of one solve (separate from tbm_err_t, which reports misuse). */
typedef enum {
    TBM_QP_CERTIFIED = 0, /**< ran at least the a-priori iteration count for the cache's accuracy */
    TBM_QP_UNCERTIFIED,   /**< ran fewer iterations than the bound asks for: accuracy not guaranteed */
    TBM_QP_NONFINITE,     /**< a non-finite value appeared; the solution is the clamped warm start */
    TBM_QP_STATUS_COUNT_  /**< number of statuses (not a status) */
} tbm_qp_status_t;

/** Bus flavour, chosen at run time. */
typedef enum {
    TBM_BUS_CLASSIC = 0, /**< classic CAN: 8-byte frames */
    TBM_BUS_FD           /**< CAN FD: 64-byte frames (the data-heavy messages have an FD variant) */
} tbm_bus_kind_t;

/** Logical message types. */
typedef enum {
    TBM_MSG_NONE = 0,   /**< no message */
    TBM_MSG_TRIP,       /**< stop now (supervisor or agent) */
    TBM_MSG_FAULT,      /**< an agent reports a fault without stopping */
    TBM_MSG_SYNC,       /**< start of sample k */
    TBM_MSG_MEAS,       /**< measurements and reference of sample k (chunked) */
    TBM_MSG_SEQ,        /**< an agent's torque sequence of iteration p (chunked) */
    TBM_MSG_SETPOINT,   /**< an agent's applied torque setpoints to its drives (chunked) */
    TBM_MSG_STATUS,     /**< an agent's status page */
    TBM_MSG_CONFIG,     /**< the configuration the supervisor expects (protocol version, hash) */
    TBM_MSG_RESET,      /**< the supervisor clears a latched trip, with a reason (tbm_reset_reason_t) */
    TBM_MSG_TYPE_COUNT_ /**< number of message types (not a type) */
} tbm_msg_type_t;

/** Receiver verdicts; every rejection class is counted separately. */
typedef enum {
    TBM_RX_OK = 0,        /**< accepted */
    TBM_RX_BAD_CRC,       /**< CRC-8 mismatch */
    TBM_RX_BAD_COUNTER,   /**< alive counter repeated (delta 0) */
    TBM_RX_UNKNOWN_ID,    /**< identifier (or MEAS chunk / STATUS page) not in the protocol */
    TBM_RX_BAD_LENGTH,    /**< length does not match the identifier */
    TBM_RX_PAST_SAMPLE,   /**< sample counter from a past sample, or a SYNC outside the window not (yet) confirmed */
    TBM_RX_STALE_COUNTER, /**< alive counter jumped by 4..15 (old frame, frames lost, restart); resynchronised */
    TBM_RX_BAD_FD,        /**< FD flag does not match the identifier */
    TBM_RX_CLASS_COUNT_   /**< number of verdicts (not a verdict) */
} tbm_rx_class_t;

/** Fault codes (FAULT and TRIP frames; the DBC's value table of Code). */
typedef enum {
    TBM_FAULT_NONE = 0,         /**< no fault */
    TBM_FAULT_MEAS_TIMEOUT,     /**< SYNC without complete measurements in time */
    TBM_FAULT_UPSTREAM_TIMEOUT, /**< an upstream sequence missed its deadline; the shifted last one was used */
    TBM_FAULT_QP_NONFINITE,     /**< a QP produced a non-finite value */
    TBM_FAULT_BUS_ERROR,        /**< the CAN controller reported a bus error */
    TBM_FAULT_REJECTS,          /**< frames rejected by the E2E checks */
    TBM_FAULT_CONFIG,           /**< configuration mismatch between nodes */
    TBM_FAULT_SUPERVISOR,       /**< stop requested by the supervisor */
    TBM_FAULT_SYNC_TIMEOUT,     /**< no SYNC for sync_watchdog periods: safe stop (detail: SYNC periods missed) */
    TBM_FAULT_AGENT_SILENT,     /**< an agent sent no sequence for TBM_BUS_SILENT_SAMPLES samples; not waited for (detail: agent id) */
    TBM_FAULT_TRIP_LATCHED,     /**< a trip is latched: setpoints ramp to 0 until RESET (detail: the trip's code) */
    TBM_FAULT_NODE_ERROR,       /**< the node stops on an error (detail: the tbm_err_t or the port's error) */
    TBM_FAULT_PLAUSIBILITY,     /**< a measured signal failed its plausibility checks k samples in a row (detail: the signal, tbm_plaus.h) */
    TBM_FAULT_DRIVE,            /**< a CiA 402 drive of this agent faulted or went silent (detail: motor (0-based) << 8 | tbm_cia402_fault_t, tbm_cia402.h) */
    TBM_FAULT_DRIVE_TORQUE,     /**< the node's trip rule (Remark 1, tbm_superv.h) tripped an own motor on its drive's torque: sent as TRIP (detail: motor (0-based) << 8 | tbm_trip_cause_t) */
    TBM_FAULT_CODE_COUNT_       /**< number of fault codes (not a code) */
} tbm_fault_t;

/** Why the supervisor clears a latched trip (RESET frame, Reason signal). */
typedef enum {
    TBM_RESET_NONE = 0,      /**< no reason given: a RESET without a reason is ignored */
    TBM_RESET_OPERATOR,      /**< an operator acknowledged the trip */
    TBM_RESET_CAUSE_CLEARED, /**< the supervisor saw the cause of the trip go away */
    TBM_RESET_TEST,          /**< a test or commissioning step */
    TBM_RESET_REASON_COUNT_  /**< number of reasons (not a reason) */
} tbm_reset_reason_t;

/** Why the supervisor (tbm_superv.h) tripped a motor. */
typedef enum {
    TBM_TRIP_NONE = 0,    /**< not tripped */
    TBM_TRIP_OVERLOAD,    /**< measured torque above overload_fraction T_N for longer than overload_time_s */
    TBM_TRIP_PEAK,        /**< measured torque above T_N (or not finite) */
    TBM_TRIP_OVERSPEED,   /**< omega_m above the output limit plus the overspeed margin (every motor trips) */
    TBM_TRIP_DRIVE_FAULT, /**< the motor's CiA 402 drive reports a fault (statusword bit 3; tbm_superv_drive_fault) */
    TBM_TRIP_CAUSE_COUNT_ /**< number of causes (not a cause) */
} tbm_trip_cause_t;

/** Where a node is within the sample. */
typedef enum {
    TBM_BUS_IDLE = 0,      /**< waiting for SYNC */
    TBM_BUS_MEAS,          /**< collecting measurements */
    TBM_BUS_WAIT_UPSTREAM, /**< waiting for the sequences this agent needs for iteration p */
    TBM_BUS_WAIT_ROUND,    /**< sent SEQ(p), waiting for the rest of iteration p */
    TBM_BUS_STATE_COUNT_   /**< number of states (not a state) */
} tbm_bus_state_t;

/** Whether a node is stopping its drives (tbm_bus_stop_state()): its setpoints ramp to 0 and stay there. */
typedef enum {
    TBM_BUS_STOP_NONE = 0,  /**< running */
    TBM_BUS_STOP_SYNC_LOSS, /**< safe stop of the SYNC watchdog: ends at the next valid SYNC (bumpless restart) */
    TBM_BUS_STOP_TRIP,      /**< a trip is latched: ends only with a RESET frame with a reason, then at the next SYNC */
    TBM_BUS_STOP_BUS_OFF,   /**< the port reported bus-off (tbm_bus_bus_off): ends at the first valid SYNC after the CAN controller restarted (bumpless restart) */
    TBM_BUS_STOP_COUNT_     /**< number of stop states (not a state) */
} tbm_bus_stop_t;

/** The node's view of the bus configuration (tbm_bus_config_state()). */
typedef enum {
    TBM_BUS_CONFIG_UNKNOWN = 0, /**< no CONFIG seen yet: the node is off */
    TBM_BUS_CONFIG_OK,          /**< the last CONFIG carried this node's hash: the node runs */
    TBM_BUS_CONFIG_MISMATCH,    /**< the last CONFIG carried another hash: off, FAULT CONFIG sent */
    TBM_BUS_CONFIG_COUNT_       /**< number of views (not a view) */
} tbm_bus_config_t;

/**
 * CiA 301 NMT state of a CANopen node (tbm_canopen.h); the heartbeat carries its CiA code
 * (tbm_canopen_nmt_code: 0x00 boot-up, 0x04 stopped, 0x05 operational, 0x7F pre-operational).
 */
typedef enum {
    TBM_NMT_INITIALISING = 0, /**< after power-on or a reset: sends the boot-up message, then pre-operational */
    TBM_NMT_PRE_OPERATIONAL,  /**< NMT, heartbeat and EMCY only: no PDO (no protocol frame) is sent or taken */
    TBM_NMT_OPERATIONAL,      /**< PDOs too: the node takes part in the control */
    TBM_NMT_STOPPED,          /**< NMT and heartbeat only */
    TBM_NMT_STATE_COUNT_      /**< number of states (not a state) */
} tbm_nmt_state_t;

/** Identifier plan and node profile on the bus (the can_profile setting; tbm_canopen.h). */
typedef enum {
    TBM_CAN_PROFILE_CANOPEN = 0, /**< CiA 301: every node a CANopen node (NMT, heartbeat, EMCY), its data in the PDOs of its node-ID */
    TBM_CAN_PROFILE_LEGACY,      /**< the identifier plan of protocol version 2 (fixed per-class bases + agent index, no NMT) */
    TBM_CAN_PROFILE_COUNT_       /**< number of profiles (not a profile) */
} tbm_can_profile_t;

/** CiA 301 service frames a CANopen node sends or takes besides the PDOs (tbm_canopen_classify()). */
typedef enum {
    TBM_CO_FRAME_NONE = 0,  /**< not a service frame (a PDO, or another identifier) */
    TBM_CO_FRAME_NMT,       /**< NMT node control, COB-ID 0x000 */
    TBM_CO_FRAME_SYNC,      /**< CiA 301 SYNC, COB-ID 0x080, 0 or 1 byte (the counter) */
    TBM_CO_FRAME_EMCY,      /**< emergency of node n, COB-ID 0x080 + n */
    TBM_CO_FRAME_HEARTBEAT, /**< heartbeat or boot-up of node n, COB-ID 0x700 + n */
    TBM_CO_FRAME_COUNT_     /**< number of kinds (not a kind) */
} tbm_co_frame_t;

/** C type of a setting (tbm_setting_t.type). */
typedef enum {
    TBM_SETTING_INT = 0,    /**< an int field; integral values within [min, max] */
    TBM_SETTING_DOUBLE,     /**< a double field; finite values within [min, max] (or the open interval) */
    TBM_SETTING_BOOL,       /**< an int field holding 0 or 1 */
    TBM_SETTING_LIST,       /**< an int array with its count in another int field; every entry within [min, max] */
    TBM_SETTING_TYPE_COUNT_ /**< number of types (not a type) */
} tbm_setting_type_t;

/** How a node talks to its drives (setting `drives`). */
typedef enum {
    TBM_DRIVES_NATIVE = 0, /**< the project's SETPOINT frames (N m), one group per agent */
    TBM_DRIVES_CIA402,     /**< CiA 402 drives: RPDO1 (controlword, target torque in per mille of T_N) per motor, TPDO1 back (tbm_cia402.h) */
    TBM_DRIVES_COUNT_      /**< number of drive protocols (not a protocol) */
} tbm_drives_t;

/** The CiA 402 power state of a drive as the controller decodes it from the statusword 0x6041 (tbm_cia402_decode). */
typedef enum {
    TBM_CIA402_UNKNOWN = 0,        /**< no statusword yet, its TPDO timed out, or a bit pattern CiA 402 does not define */
    TBM_CIA402_NOT_READY,          /**< Not ready to switch on (xxxx xxxx x0xx 0000) */
    TBM_CIA402_SWITCH_ON_DISABLED, /**< Switch on disabled (xxxx xxxx x1xx 0000) */
    TBM_CIA402_READY,              /**< Ready to switch on (xxxx xxxx x01x 0001) */
    TBM_CIA402_SWITCHED_ON,        /**< Switched on (xxxx xxxx x01x 0011) */
    TBM_CIA402_OPERATION_ENABLED,  /**< Operation enabled (xxxx xxxx x01x 0111): the only state in which torque is sent */
    TBM_CIA402_QUICK_STOP,         /**< Quick stop active (xxxx xxxx x00x 0111) */
    TBM_CIA402_FAULT_REACTION,     /**< Fault reaction active (xxxx xxxx x0xx 1111) */
    TBM_CIA402_FAULT,              /**< Fault (xxxx xxxx x0xx 1000) */
    TBM_CIA402_STATE_COUNT_        /**< number of states (not a state) */
} tbm_cia402_state_t;

/** Why the controller saw a CiA 402 drive fail (tbm_cia402_drive_t.fault_reason). */
typedef enum {
    TBM_CIA402_FAULT_NONE = 0,   /**< no fault seen */
    TBM_CIA402_FAULT_STATUSWORD, /**< the statusword's fault bit (Fault or Fault reaction active) */
    TBM_CIA402_FAULT_SILENT,     /**< no TPDO for TBM_CIA402_TPDO_TIMEOUT_SAMPLES samples: the state is unknown */
    TBM_CIA402_FAULT_DROPPED,    /**< the drive left Operation enabled without being told to (quick stop, switch-on disabled) */
    TBM_CIA402_FAULT_COUNT_      /**< number of reasons (not a reason) */
} tbm_cia402_fault_t;

/** Structs whose size and members a binding can query (tbm_abi.h). */
typedef enum {
    TBM_ABI_MOTOR_PARAMS = 0, /**< tbm_motor_params_t */
    TBM_ABI_PARAMS,           /**< tbm_params_t */
    TBM_ABI_MODEL,            /**< tbm_model_t */
    TBM_ABI_MODEL_WORK,       /**< tbm_model_work_t */
    TBM_ABI_QP_CACHE,         /**< tbm_qp_cache_t */
    TBM_ABI_QP_WORK,          /**< tbm_qp_work_t */
    TBM_ABI_QP_SETUP_WORK,    /**< tbm_qp_setup_work_t */
    TBM_ABI_QP_SOLUTION,      /**< tbm_qp_solution_t */
    TBM_ABI_AGENT_SETTINGS,   /**< tbm_agent_settings_t */
    TBM_ABI_MEAS,             /**< tbm_meas_t */
    TBM_ABI_AGENT_SOLUTION,   /**< tbm_agent_solution_t */
    TBM_ABI_AGENT,            /**< tbm_agent_t */
    TBM_ABI_AGENT_BUILD,      /**< tbm_agent_build_t (opaque: size only) */
    TBM_ABI_PLAUS,            /**< tbm_plaus_t */
    TBM_ABI_SUPERV_CONFIG,    /**< tbm_superv_config_t */
    TBM_ABI_SUPERV,           /**< tbm_superv_t */
    TBM_ABI_AGENT_INFO,       /**< tbm_agent_info_t */
    TBM_ABI_AGENT_CACHE_MEM,  /**< tbm_agent_cache_mem_t (opaque: size only) */
    TBM_ABI_COORD,            /**< tbm_coord_t (opaque: size only) */
    TBM_ABI_COORD_INFO,       /**< tbm_coord_info_t */
    TBM_ABI_CAN_FRAME,        /**< tbm_can_frame_t */
    TBM_ABI_PROTO_STATUS,     /**< tbm_status_t */
    TBM_ABI_PROTO_MSG,        /**< tbm_msg_t */
    TBM_ABI_IDPLAN,           /**< tbm_idplan_t */
    TBM_ABI_PROTO_TX,         /**< tbm_proto_tx_t */
    TBM_ABI_PROTO_RX,         /**< tbm_proto_rx_t */
    TBM_ABI_MEAS_ASM,         /**< tbm_meas_asm_t */
    TBM_ABI_BUS_NODE,         /**< tbm_bus_node_t (opaque: size only) */
    TBM_ABI_BUS_SETTINGS,     /**< tbm_bus_settings_t */
    TBM_ABI_CIA402_DRIVE,     /**< tbm_cia402_drive_t */
    TBM_ABI_STRUCT_COUNT_     /**< number of structs (not a struct) */
} tbm_abi_struct_t;

/** Compile-time values of this build (tbm_abi_limit). */
typedef enum {
    TBM_ABI_REAL_SIZE = 0,        /**< sizeof(tbm_real_t) */
    TBM_ABI_MAX_MOTORS,           /**< TBM_MAX_MOTORS */
    TBM_ABI_MAX_AGENTS,           /**< TBM_MAX_AGENTS */
    TBM_ABI_MAX_BLOCKS,           /**< TBM_MAX_BLOCKS */
    TBM_ABI_MAX_NZ,               /**< TBM_MAX_NZ */
    TBM_ABI_MAX_HORIZON,          /**< TBM_MAX_HORIZON */
    TBM_ABI_MAX_NX,               /**< TBM_MAX_NX */
    TBM_ABI_MAX_NY,               /**< TBM_MAX_NY */
    TBM_ABI_MAX_NU,               /**< TBM_MAX_NU */
    TBM_ABI_MAX_NP,               /**< TBM_MAX_NP */
    TBM_ABI_PLAUS_MAX_SIGNALS,    /**< TBM_PLAUS_MAX_SIGNALS */
    TBM_ABI_MODEL_AUG_MAX,        /**< TBM_MODEL_AUG_MAX */
    TBM_ABI_VERSION,              /**< major * 10000 + minor * 100 + patch */
    TBM_ABI_PROTO_VALUES_CLASSIC, /**< TBM_PROTO_VALUES_CLASSIC */
    TBM_ABI_PROTO_VALUES_FD,      /**< TBM_PROTO_VALUES_FD */
    TBM_ABI_PROTO_STATUS_PAGES,   /**< TBM_PROTO_STATUS_PAGES */
    TBM_ABI_BUS_MAX_AGENTS,       /**< TBM_BUS_MAX_AGENTS */
    TBM_ABI_PROTO_VERSION,        /**< TBM_PROTO_VERSION */
    TBM_ABI_PROTO_CONFIG_PERIOD,  /**< (long)TBM_PROTO_CONFIG_PERIOD */
    TBM_ABI_PROTO_MAX_ITERATIONS, /**< TBM_PROTO_MAX_ITERATIONS */
    TBM_ABI_CAN_MAX_LEN,          /**< TBM_CAN_MAX_LEN */
    TBM_ABI_BUS_TIMEOUT_MIN_US,   /**< (long)TBM_BUS_TIMEOUT_MIN_US */
    TBM_ABI_BUS_TIMEOUT_MAX_US,   /**< (long)TBM_BUS_TIMEOUT_MAX_US */
    TBM_ABI_SETTING_COUNT,        /**< settings of the settings table (tbm_schema_setting) */
    TBM_ABI_ERR_COUNT,            /**< values of tbm_err_t */
    TBM_ABI_MODE_COUNT,           /**< values of tbm_mode_t */
    TBM_ABI_AGENT_STATE_COUNT,    /**< values of tbm_agent_state_t */
    TBM_ABI_QP_STATUS_COUNT,      /**< values of tbm_qp_status_t */
    TBM_ABI_MSG_TYPE_COUNT,       /**< values of tbm_msg_type_t */
    TBM_ABI_RX_CLASS_COUNT,       /**< values of tbm_rx_class_t */
    TBM_ABI_FAULT_CODE_COUNT,     /**< values of tbm_fault_t */
    TBM_ABI_RESET_REASON_COUNT,   /**< values of tbm_reset_reason_t */
    TBM_ABI_TRIP_CAUSE_COUNT,     /**< values of tbm_trip_cause_t */
    TBM_ABI_BUS_STATE_COUNT,      /**< values of tbm_bus_state_t */
    TBM_ABI_BUS_STOP_COUNT,       /**< values of tbm_bus_stop_t */
    TBM_ABI_BUS_CONFIG_COUNT,     /**< values of tbm_bus_config_t */
    TBM_ABI_NMT_STATE_COUNT,      /**< values of tbm_nmt_state_t */
    TBM_ABI_CAN_PROFILE_COUNT,    /**< values of tbm_can_profile_t */
    TBM_ABI_CO_FRAME_COUNT,       /**< values of tbm_co_frame_t */
    TBM_ABI_SETTING_TYPE_COUNT,   /**< values of tbm_setting_type_t */
    TBM_ABI_DRIVES_COUNT,         /**< values of tbm_drives_t */
    TBM_ABI_CIA402_STATE_COUNT,   /**< values of tbm_cia402_state_t */
    TBM_ABI_CIA402_FAULT_COUNT,   /**< values of tbm_cia402_fault_t */
    TBM_ABI_LIMIT_COUNT_          /**< number of values (not a value) */
} tbm_abi_limit_t;

/* ---- flags ------------------------------------------------------------------------------ */

/** Flags of a SEQ frame (tbm_msg_t.flags; byte 3, bits 5..7; chunk index in bits 0..4). */
#define TBM_SEQ_FLAG_CONVERGED 0x20u   /**< sender's ||u^p - u^(p-1)||_inf <= eps */
#define TBM_SEQ_FLAG_SUBSTITUTED 0x40u /**< sender used a substituted (shifted) upstream sequence */
#define TBM_SEQ_FLAG_FINAL 0x80u       /**< sender stops iterating after this sequence */

/** Flags of SYNC (tbm_msg_t.flags; byte 1, high nibble). */
#define TBM_SYNC_FLAG_RESET 0x1u /**< agents restart from the measurement (bumpless reset) */

/* ---- settings table (tbm_settings.h) ------------------------------------------------------ */

/** Settings of tbm_agent_settings_t settable by name (tbm_schema_setting()). */
#define TBM_SETTING_COUNT 40

/** One setting of tbm_agent_settings_t: where it is, its range, its default and its text. */
typedef struct {
    const char *name;           /**< the field's name, e.g. "horizon" */
    tbm_setting_type_t type;    /**< C type and rules of the value */
    size_t offset;              /**< offsetof the field in tbm_agent_settings_t */
    size_t count_offset;        /**< LIST: offsetof its entry count (an int field) */
    int max_count;              /**< LIST: most entries (the field's array size) */
    double min;                 /**< lower bound (LIST: of each entry) */
    double max;                 /**< upper bound (LIST: of each entry); HUGE_VAL: none */
    int min_open;               /**< 1: min itself is out of range */
    int max_open;               /**< 1: max itself is out of range */
    double bus_max;             /**< upper bound a bus node accepts (tbm_bus_init); max if the same */
    double def;                 /**< default (not LIST) */
    const int *def_list;        /**< LIST: the default entries */
    int def_count;              /**< LIST: their number */
    tbm_err_t error;            /**< tbm_agent_settings_check's verdict for a value out of range */
} tbm_setting_t;

/** The text of a setting for people (a separate table, so that an image that shows none links none). */
typedef struct {
    const char *unit;           /**< unit, "" if none */
    const char *help;           /**< one line for --help */
} tbm_setting_text_t;

/** Setting `index` (0 .. TBM_SETTING_COUNT - 1) of the table, in the schema's order; NULL out of range. */
const tbm_setting_t *tbm_schema_setting(int index);

/** The unit and help of setting `index`; NULL out of range. */
const tbm_setting_text_t *tbm_schema_setting_text(int index);

/* ---- messages ----------------------------------------------------------------------------- */

/** Message for an error code; never NULL ("unknown error" for a code out of range). */
const char *tbm_err_str(tbm_err_t err);

/** Name of a mode (the names the daemon and the rig accept); never NULL ("unknown"). */
const char *tbm_mode_str(tbm_mode_t mode);

/** Message for a solver status; never NULL. */
const char *tbm_qp_status_str(tbm_qp_status_t qp_status);

/** Message for a receiver verdict; never NULL. */
const char *tbm_rx_class_str(tbm_rx_class_t rx_class);

/** Message for a fault code; never NULL. */
const char *tbm_fault_str(tbm_fault_t fault);

/** Message for a reset reason; never NULL. */
const char *tbm_reset_reason_str(tbm_reset_reason_t reset_reason);

/** Message for a trip cause; never NULL. */
const char *tbm_trip_cause_str(tbm_trip_cause_t trip_cause);

/** Name of an NMT state; never NULL. */
const char *tbm_nmt_state_str(tbm_nmt_state_t nmt_state);

/** Name of a profile; never NULL. */
const char *tbm_can_profile_str(tbm_can_profile_t can_profile);

/** Name of a drive protocol ("native", "cia402"); never NULL ("unknown"). */
const char *tbm_drives_str(tbm_drives_t drives);

/** Name of a CiA 402 state, e.g. "operation_enabled"; never NULL ("unknown"). */
const char *tbm_cia402_state_str(tbm_cia402_state_t cia402_state);

/** Name of a drive fault reason; never NULL ("unknown"). */
const char *tbm_cia402_fault_str(tbm_cia402_fault_t cia402_fault);

/** The CiA 301 EMCY error code of a fault code (the schema's emcy) and, in *error_register (may be NULL), its error register; 0x1000 (generic error) and 0x01 for a code out of range. */
uint16_t tbm_fault_emcy(tbm_fault_t fault, uint8_t *error_register);

#ifdef __cplusplus
}
#endif

#endif /* TBM_SCHEMA_H */
