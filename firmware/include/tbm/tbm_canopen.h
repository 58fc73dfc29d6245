/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file tbm_canopen.h
 * @brief The CANopen (CiA 301) subset an agent node needs, and the identifier plan from the settings.
 *
 * Profile TBM_CAN_PROFILE_CANOPEN (the default, docs/protocol.md section 1): every agent is a
 * CANopen node with node-ID can_node_id + a, the supervisor sends on the PDOs of
 * can_supervisor_node_id. A node
 *  - sends its boot-up message (COB-ID 0x700 + node-ID, 1 byte 0x00) and enters pre-operational;
 *  - follows the NMT commands (COB-ID 0x000, 2 bytes: command specifier, node-ID or 0 = all):
 *    0x01 start (operational), 0x02 stop (stopped), 0x80 enter pre-operational, 0x81 reset node,
 *    0x82 reset communication (both: initialising, boot-up again, pre-operational);
 *  - sends its heartbeat (0x700 + node-ID, 1 byte: the state, tbm_canopen_nmt_code) every
 *    can_heartbeat_ms in every state but initialising;
 *  - sends an EMCY (0x080 + node-ID, 8 bytes, in pre-operational and operational) for each of its
 *    faults: error code (tbm_fault_emcy, little endian), error register, then the manufacturer-
 *    specific bytes: the project's fault code, the severity (1 trip, 0 fault), the detail (little
 *    endian) and 0;
 *  - sends and takes its PDOs (the project's frames, tbm_proto.h, all inside its own PDO range)
 *    only while operational.
 * The supervisor sends the CiA 301 SYNC (COB-ID 0x080, 1 byte: the counter 1..TBM_CO_SYNC_OVERFLOW,
 * tbm_canopen_sync_counter) before the project's sample message; the nodes do not need it (the
 * sample message carries the full sample number with E2E protection) and take it as known.
 * Not implemented: SDO (no object dictionary; a master's SDO request is not answered), PDO
 * mapping and communication parameters (the PDOs are fixed by the plan), LSS, TIME, node guarding,
 * heartbeat consumer, the EMCY inhibit time and error history.
 *
 * Pure functions of their arguments and caller-owned state: no clock, no I/O, no heap.
 */
#ifndef TBM_CANOPEN_H
#define TBM_CANOPEN_H

#include <stdint.h>
#include "tbm/tbm_proto.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TBM_CO_NMT_ID 0x000u          /**< NMT node control */
#define TBM_CO_SYNC_ID 0x080u         /**< SYNC */
#define TBM_CO_EMCY_BASE 0x080u       /**< EMCY: + node-ID */
#define TBM_CO_HEARTBEAT_BASE 0x700u  /**< heartbeat / boot-up: + node-ID */
#define TBM_CO_NODE_ID_MAX 127        /**< node-IDs are 1..127 */
#define TBM_CO_SYNC_OVERFLOW 240u     /**< synchronous counter overflow value (object 0x1019) */
#define TBM_CO_EMCY_LEN 8u

#define TBM_CO_NMT_START 0x01u        /**< NMT command specifiers */
#define TBM_CO_NMT_STOP 0x02u
#define TBM_CO_NMT_PRE_OPERATIONAL 0x80u
#define TBM_CO_NMT_RESET_NODE 0x81u
#define TBM_CO_NMT_RESET_COMM 0x82u

/**
 * The identifier plan of the settings (tbm_agent_settings_t can_*) for n_agents agents on bus kind
 * `kind`: the profile's defaults (tbm_proto_plan_default) with every base that is not 0 and the
 * node-IDs of the settings. TBM_ERR_SETTING if the plan is not usable: a node-ID outside 1..127 or
 * shared (CANOPEN), an identifier above 0x7FF or 0, two senders or classes on one identifier, or
 * (CANOPEN) an identifier outside its sender's own PDO range (function code 0x180..0x500 and the
 * sender's node-ID in the low 7 bits; so none is another node's SDO, PDO, EMCY or heartbeat, nor
 * NMT, SYNC or TIME); TBM_ERR_SIZE for n_agents outside 1..TBM_BUS_MAX_AGENTS.
 */
tbm_err_t tbm_idplan_init(tbm_idplan_t *plan, const tbm_agent_settings_t *s, tbm_bus_kind_t kind, int n_agents);

/** The checks of tbm_idplan_init on a plan (its n_agents, both bus kinds), and of its CiA 402 drives
 *  (n_drives > 0): their node-IDs within 1..127 and (CANOPEN) none of them the supervisor's or an
 *  agent's, and none of their PDO identifiers (tbm_idplan_drive_id) one of the plan's. */
tbm_err_t tbm_idplan_check(const tbm_idplan_t *plan);

/**
 * The CiA 402 drives of the settings into the plan: drives = cia402 puts node-IDs drive_node_id_base
 * .. + n_motors - 1 (one drive per motor), native none; then tbm_idplan_check. TBM_ERR_SETTING for
 * an unknown drives value, a node-ID outside 1..127 or a collision (the plan then has no drives),
 * TBM_ERR_SIZE for n_motors outside 1..TBM_MAX_MOTORS.
 */
tbm_err_t tbm_idplan_set_drives(tbm_idplan_t *plan, const tbm_agent_settings_t *s, int n_motors);

/** The identifier of motor m's drive PDO under the plan: its RPDO1 (tpdo 0, controller -> drive) or
 *  TPDO1 (tpdo 1, drive -> controller), CiA 301's predefined connection set of node-ID
 *  drive_node_id + m (tbm_cia402_rpdo_id / tbm_cia402_tpdo_id: the drive's own PDO range); 0 for a
 *  plan without drives or m outside 0..n_drives-1. */
uint32_t tbm_idplan_drive_id(const tbm_idplan_t *plan, int motor, int tpdo);

/** CANopen node-ID of a source (agent 0..n_agents-1, TBM_PROTO_SUPERVISOR) under a CANOPEN plan;
 *  0 for none (and under LEGACY). */
int tbm_canopen_node_id(const tbm_idplan_t *plan, int source);

/** NMT state machine of one node. */
typedef struct {
    uint8_t state;     /**< tbm_nmt_state_t */
    uint8_t node_id;   /**< 1..127 */
} tbm_nmt_t;

/** Power-on: initialising. */
void tbm_nmt_init(tbm_nmt_t *nmt, int node_id);

/** The boot-up message was sent: initialising -> pre-operational. */
void tbm_nmt_booted(tbm_nmt_t *nmt);

/**
 * Take an NMT command frame (COB-ID 0, 2 bytes, classic; its node-ID this node's or 0). Returns the
 * command specifier it carried out (TBM_CO_NMT_*; a reset leaves the node initialising: the caller
 * resets, sends the boot-up message and calls tbm_nmt_booted), 0 for a frame that is not an NMT
 * command for this node or an unknown command (ignored, as CiA 301 asks).
 */
int tbm_nmt_on_frame(tbm_nmt_t *nmt, const tbm_can_frame_t *f);

/** The CiA 301 code of a state on the heartbeat: 0x00 initialising (boot-up), 0x04 stopped,
 *  0x05 operational, 0x7F pre-operational; 0xFF for an unknown state. */
uint8_t tbm_canopen_nmt_code(tbm_nmt_state_t state);

/** Boot-up message of a node (0x700 + node-ID, 1 byte 0x00); 1, or -1 for a bad node-ID. */
int tbm_canopen_pack_bootup(int node_id, tbm_can_frame_t *out);

/** Heartbeat of a node in `state`; 1, or -1 for a bad node-ID or state. */
int tbm_canopen_pack_heartbeat(int node_id, tbm_nmt_state_t state, tbm_can_frame_t *out);

/** EMCY of a node for a fault (file comment; TBM_FAULT_NONE is the error reset, code 0x0000);
 *  1, or -1 for a bad node-ID or code. */
int tbm_canopen_pack_emcy(int node_id, tbm_fault_t code, int trip, uint16_t detail, tbm_can_frame_t *out);

/** CiA 301 SYNC with the counter (1..TBM_CO_SYNC_OVERFLOW), or without data for counter 0; 1, or -1
 *  for a counter above TBM_CO_SYNC_OVERFLOW. */
int tbm_canopen_pack_sync(uint8_t counter, tbm_can_frame_t *out);

/** NMT command (TBM_CO_NMT_*) to node-ID `node_id` (0: all nodes); 1, or -1 on bad arguments. */
int tbm_canopen_pack_nmt(uint8_t command, int node_id, tbm_can_frame_t *out);

/** The SYNC counter of sample k: k mod TBM_CO_SYNC_OVERFLOW + 1 (1..240, as a CiA 301 producer counts
 *  from 1 and wraps after the overflow value). */
uint8_t tbm_canopen_sync_counter(uint16_t sample);

/** Which CiA 301 service frame an identifier is (the node-ID in *node_id for EMCY and heartbeat,
 *  may be NULL); TBM_CO_FRAME_NONE for any other identifier (the PDOs, the plan's frames). */
tbm_co_frame_t tbm_canopen_classify(uint32_t id, int *node_id);

#ifdef __cplusplus
}
#endif

#endif /* TBM_CANOPEN_H */
