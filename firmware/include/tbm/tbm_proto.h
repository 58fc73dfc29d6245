/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file tbm_proto.h
 * @brief CAN protocol of the controller: frames of firmware/proto/tbm.dbc with E2E protection.
 *
 * Every frame is defined in the DBC file firmware/proto/tbm.dbc (the single source of truth); the
 * signal layouts (start bit, length, factor, offset) used here are generated from it
 * (firmware/src/tbm_codec.c by tools/gen_codec.py). This module adds what the DBC cannot say:
 *
 * - E2E protection in the spirit of AUTOSAR profiles 1/2: byte 0 of every frame is a CRC-8
 *   (SAE J1850 polynomial 0x1D, init 0xFF, final XOR 0xFF) over the 11-bit identifier (two bytes,
 *   little endian) followed by payload bytes 1..len-1; the low nibble of byte 1 is an alive
 *   counter, incremented (mod 16) per identifier for every frame sent.
 * - The sample counter: SYNC carries the full 16-bit sample number, every other frame its low
 *   8 bits (byte 2), which is enough to reject a frame from a past sample.
 * - Chunking: logical messages longer than one frame (measurements of n motors, a torque
 *   sequence, a group of setpoints) are split into chunks numbered in byte 3.
 * - Classic CAN (8-byte frames) or CAN FD (64-byte frames), chosen at run time: the data-heavy
 *   messages (MEAS, SEQ, SETPOINT) have an FD variant with its own identifier.
 *
 * Identifiers (11 bit; lower = higher priority = more critical) come from an identifier plan
 * (tbm_idplan_t, held by tx and rx; tbm_canopen.h builds it from the settings): per message class a
 * base, plus the sender's offset. Profile CANOPEN (the default): the offset is the sender's CANopen
 * node-ID and every identifier lies in the sender's own PDO range, e.g. SEQ of agent a at
 * 0x380 + node-ID (TPDO3), the FD variant on the same identifier (the bus kind decides). Profile
 * LEGACY (protocol version 2): the offset is the agent index (0 for the supervisor) and
 *   0x010 TRIP (supervisor), 0x011 + a TRIP/FAULT of agent a, 0x021 RESET (supervisor: clears a
 *   latched trip), 0x07F CONFIG, 0x080 SYNC,
 *   0x100 + a SETPOINT of agent a (0x140 + a FD), 0x180 MEAS (0x1C0 FD),
 *   0x200 + a SEQ of agent a (0x240 + a FD), 0x600 + a STATUS of agent a.
 * (The DBC firmware/proto/tbm.dbc holds the layouts under the legacy identifiers.)
 * Lengths: the classic frames have the DBC's, fixed per identifier (SYNC 4, TRIP/FAULT/RESET 6,
 * the others 8). The FD frames (MEAS_FD, SEQ_FD, SETPOINT_FD; DBC length 64) are right-sized: a
 * chunk goes out in the smallest CAN FD length (8, 12, 16, 20, 24, 32, 48, 64) holding its header
 * and values, and the receiver accepts any of those lengths up to 64 (check 3), decoding the value
 * slots within the frame (tbm_msg_t.n_values). CONFIG, SYNC, TRIP/FAULT, RESET and STATUS are
 * classic frames on either bus kind.
 *
 * Configuration: the supervisor sends CONFIG (the protocol version and tbm_proto_config_hash() of
 * the configuration it expects) before the SYNC of its first sample and of every
 * TBM_PROTO_CONFIG_PERIOD-th sample. CONFIG has a lower identifier than SYNC, so it wins the
 * arbitration when both are pending.
 *
 * Receiver checks of tbm_proto_decode(), in this order (the first failing one is the verdict):
 *   1. identifier in the plan, else TBM_RX_UNKNOWN_ID;  2. FD flag as in the DBC, else TBM_RX_BAD_FD;
 *   3. length as in the DBC (FD: a CAN FD length from 8 bytes up to it), else TBM_RX_BAD_LENGTH;
 *   4. CRC, else TBM_RX_BAD_CRC;
 *   5. multiplexer value (MEAS chunk, STATUS page) defined in the DBC, else TBM_RX_UNKNOWN_ID;
 *   6. alive counter: delta = (counter - last) mod 16 of this identifier; the first frame of an
 *      identifier is accepted; delta 0 (repeated) is TBM_RX_BAD_COUNTER; delta 1..3 (up to two
 *      frames lost) is accepted; delta 4..15 (an old frame, many lost, or a restarted sender) is
 *      TBM_RX_STALE_COUNTER and resynchronises (last = counter), so that the next frame of a
 *      restarted sender is accepted again;
 *   7. sample: a SYNC with TBM_SYNC_FLAG_RESET, or while rx->sync_any is set (the receiver knows
 *      no numbering yet), is accepted whatever its sample. Else, with d = (sample - current_sample)
 *      mod 65536: d = 0 (the current sample again) is TBM_RX_PAST_SAMPLE; 1 <= d <=
 *      TBM_PROTO_SYNC_MAX_GAP (SYNCs lost in between) is accepted; any other d (a jump forward
 *      beyond the gap, or backward) is TBM_RX_PAST_SAMPLE unless it is the TBM_PROTO_SYNC_CONFIRM-th
 *      of consecutive rejected SYNCs that each follow the previous one by 1..TBM_PROTO_SYNC_MAX_GAP
 *      (a supervisor that really renumbered): that one is accepted. An accepted SYNC within the
 *      window ends any confirmation in progress, so a single wrong SYNC (e.g. 32767 ahead) is
 *      rejected and never moves the receiver's numbering, and a wrong SYNC with Reset is followed
 *      by the genuine numbering after TBM_PROTO_SYNC_CONFIRM SYNCs.
 *      MEAS, SEQ, SETPOINT and STATUS must not be older than the low 8 bits of
 *      current_sample (8-bit wrap-aware: d = (sample - current) mod 256, past if d >= 128);
 *      TRIP, FAULT and RESET are never rejected for their sample (fail-safe), nor is CONFIG (it is
 *      not sample data); else TBM_RX_PAST_SAMPLE.
 * last is updated by every frame that passes checks 1..5 and is not a repeat (also when step 7
 * rejects it: the sender did send it).
 * The transmitter increments the counter of an identifier for every frame it packs, so every
 * packed frame must be sent (send one status page per sample with tbm_proto_pack_status_page()).
 *
 * Pure functions of their arguments and the caller-owned tx/rx state: no clock, no I/O.
 */
#ifndef TBM_PROTO_H
#define TBM_PROTO_H

#include <stdint.h>
#include "tbm/tbm_agent.h"

#ifdef __cplusplus
extern "C" {
#endif

/*
 * The protocol's constants (TBM_PROTO_VERSION, TBM_PROTO_CONFIG_PERIOD, TBM_BUS_MAX_AGENTS,
 * TBM_PROTO_SUPERVISOR, TBM_CAN_MAX_LEN, TBM_PROTO_VALUES_CLASSIC / _FD, TBM_PROTO_STATUS_PAGES,
 * TBM_PROTO_MAX_ITERATIONS, TBM_PROTO_SEQ_MAX_CHUNKS), its enums (tbm_bus_kind_t, tbm_msg_type_t,
 * tbm_rx_class_t, tbm_fault_t), the flags TBM_SEQ_FLAG_* and TBM_SYNC_FLAG_* and the messages
 * tbm_rx_class_str() and tbm_fault_str() are in tbm/tbm_schema.h, generated from
 * firmware/schema/tbm.toml (from which firmware/proto/tbm.dbc is generated too).
 */

/** Most frames one logical message can need (a classic MEAS of TBM_MAX_MOTORS motors: 2 + n; a
 *  classic SEQ). */
#define TBM_PROTO_MAX_FRAMES                                                                   \
    (TBM_PROTO_SEQ_MAX_CHUNKS > TBM_MAX_MOTORS + 2 ? TBM_PROTO_SEQ_MAX_CHUNKS : TBM_MAX_MOTORS + 2)

/** One CAN frame, standard 11-bit identifier. */
typedef struct {
    uint32_t id;                     /**< identifier */
    uint8_t len;                     /**< payload length, bytes */
    uint8_t fd;                      /**< 1: CAN FD frame (len may exceed 8) */
    uint8_t data[TBM_CAN_MAX_LEN];
} tbm_can_frame_t;

/** Status of an agent (STATUS pages 0..5: 0 mode, converged, iterations, conv. residual; 1 QP residual,
 *  compute time; 2 rejects CRC, repeated, stale, unknown id; 3 rejects length, FD, past sample, faults;
 *  4 timeouts, substituted, bus errors, saturated values; 5 compute count). Pages 0..4 rotate
 *  (TBM_PROTO_STATUS_ROTATION); page 5 is sent every sample by a node whose port counts instructions.
 *  Values saturate on the bus (docs/protocol.md). */
typedef struct {
    uint8_t mode;                           /**< tbm_mode_t */
    uint8_t iterations_used;                /**< coordination iterations of the last sample */
    uint8_t converged;                      /**< 1 if the last sample stopped on eps */
    tbm_real_t conv_residual_Nm;            /**< ||u_i^p - u_i^(p-1)||_inf, N m */
    tbm_real_t qp_residual;                 /**< last QP residual */
    uint32_t compute_us;                    /**< compute time of the last sample, us */
    uint32_t compute_count;                 /**< instructions (or cycles) of the last sample's compute;
                                                 0: the port does not count (tbm_port_instructions) */
    uint8_t rejects[TBM_RX_CLASS_COUNT_];   /**< saturating counters per rejection class (index 0 unused) */
    uint8_t timeouts;                       /**< saturating count of step timeouts */
    uint8_t substituted;                    /**< saturating count of substituted upstream sequences */
    uint8_t bus_errors;                     /**< saturating count of CAN error frames */
    uint8_t faults;                         /**< saturating count of FAULT frames sent */
    uint8_t saturated;                      /**< saturating count of SEQ / SETPOINT values sent clamped
                                                 to their DBC range (or NaN): tbm_proto_tx_t.saturated */
} tbm_status_t;

/** A decoded frame, values in physical units (rad/s, N m, scaled torque for SEQ). */
typedef struct {
    tbm_msg_type_t type;
    uint8_t source;          /**< agent id (SEQ, SETPOINT, STATUS, FAULT/TRIP of agents), 0xFF supervisor */
    uint8_t fd;              /**< 1 if the FD variant */
    uint16_t sample;         /**< full sample number (SYNC) or the low 8 bits (others) */
    uint8_t chunk;           /**< chunk index (MEAS, SEQ, SETPOINT) or page (STATUS) */
    uint8_t iteration;       /**< SEQ: iteration p (1..15) */
    uint8_t flags;           /**< SEQ: TBM_SEQ_FLAG_*; SYNC: TBM_SYNC_FLAG_*; TRIP/FAULT: 1 = trip */
    uint8_t n_values;        /**< value slots within the frame (SEQ, SETPOINT: 2 classic, up to 30 FD as
                                  its length holds, padding zero; MEAS: the values the chunk defines
                                  within the frame, see tbm_proto_meas_add) */
    tbm_real_t values[TBM_PROTO_VALUES_FD];
    uint16_t code;           /**< TRIP/FAULT: tbm_fault_t; RESET: tbm_reset_reason_t */
    uint16_t detail;         /**< TRIP/FAULT/RESET: code-specific detail */
    uint8_t version;         /**< CONFIG: protocol version */
    uint32_t hash;           /**< CONFIG: configuration hash */
    tbm_status_t status;     /**< STATUS: the fields of this page (others zero) */
} tbm_msg_t;

/** Identifier plan (docs/protocol.md, section 1): the identifier of message class `type` from a
 *  source is base[type] + the source's offset (+ fd_offset for the FD variant of MEAS, SEQ and
 *  SETPOINT). Offsets: CANOPEN agent a node_id + a, supervisor supervisor_node_id; LEGACY agent a
 *  a, supervisor 0. base[TBM_MSG_TRIP] is the supervisor's TRIP/FAULT, base[TBM_MSG_FAULT] the
 *  agents'. Build it with tbm_proto_plan_default() or tbm_idplan_init() (tbm_canopen.h, which
 *  checks it); a plain value, copied into tx and rx. */
typedef struct {
    uint16_t base[TBM_MSG_TYPE_COUNT_];   /**< per tbm_msg_type_t (NONE unused) */
    uint16_t fd_offset;                   /**< FD variant: + this (LEGACY 0x40, CANOPEN 0) */
    uint8_t profile;                      /**< tbm_can_profile_t */
    uint8_t kind;                         /**< tbm_bus_kind_t: the variant a shared identifier carries on receive */
    uint8_t node_id;                      /**< CANopen node-ID of agent 0 */
    uint8_t supervisor_node_id;           /**< CANopen node-ID of the supervisor */
    uint8_t n_agents;                     /**< agents on the bus (1..TBM_BUS_MAX_AGENTS) */
    uint16_t heartbeat_ms;                /**< CANopen heartbeat producer time, ms (0: none) */
    uint8_t drive_node_id;                /**< CiA 402 drives (setting drives = cia402, tbm_idplan_set_drives):
                                               node-ID of motor 0's drive; 0: no drives on the bus */
    uint8_t n_drives;                     /**< drives, node-IDs drive_node_id .. + n_drives - 1 (one per motor) */
} tbm_idplan_t;

/** The plan of a profile with its default bases and node-IDs (CANOPEN: supervisor node 1, agents
 *  2.., heartbeat 100 ms) for TBM_BUS_MAX_AGENTS agents on bus kind `kind`. An unknown profile
 *  gives CANOPEN. */
void tbm_proto_plan_default(tbm_idplan_t *plan, tbm_can_profile_t profile, tbm_bus_kind_t kind);

/** The identifier of a message type from a source (agent 0..n_agents-1, TBM_PROTO_SUPERVISOR) on a
 *  bus kind under a plan (NULL: the CANOPEN default plan); 0 if there is no such identifier. */
uint32_t tbm_proto_plan_id(const tbm_idplan_t *plan, tbm_msg_type_t type, tbm_bus_kind_t kind, int source);

/** The message type, source and variant (*fd) of identifier `id` under a plan; where both variants
 *  share the identifier (CANOPEN), prefer_fd chooses. TBM_MSG_NONE if the plan has no such
 *  identifier (the CANopen service frames of tbm_canopen.h are not in the plan). */
tbm_msg_type_t tbm_proto_plan_find(const tbm_idplan_t *plan, uint32_t id, int prefer_fd, int *source, int *fd);

/** Transmit state: alive counters per identifier, and what the packing had to clamp. */
typedef struct {
    tbm_idplan_t plan;              /**< the identifiers it packs (tbm_proto_tx_init: CANOPEN default) */
    uint8_t counter[0x800];
    /** Values of MEAS, SEQ and SETPOINT frames packed since tbm_proto_tx_init that lay outside their
     *  DBC range (sent saturated) or were NaN (sent as 0). STATUS values saturate by design (a huge
     *  residual reads as the largest value) and are not counted. */
    uint32_t saturated;
} tbm_proto_tx_t;

/** Receive state: last alive counter per identifier and the rejection counters. */
typedef struct {
    tbm_idplan_t plan;             /**< the identifiers it accepts (tbm_proto_rx_init: CANOPEN default, classic) */
    uint8_t last_counter[0x800];   /**< 0xFF: nothing received yet */
    uint32_t rejects[TBM_RX_CLASS_COUNT_];  /**< index TBM_RX_OK counts accepted frames */
    uint8_t sync_any;              /**< 1: accept the next SYNC whatever its sample (no numbering
                                        known yet; a bus node sets it until its first SYNC); cleared
                                        by every accepted SYNC; tbm_proto_rx_init sets 0 */
    uint8_t sync_confirm;          /**< rejected SYNCs in a row that confirm a jump (rule 7) */
    uint16_t sync_candidate;       /**< sample of the last of them */
} tbm_proto_rx_t;

/** Reassembly of the chunked measurements of one sample. */
typedef struct {
    uint8_t sample_lo;
    uint8_t fd;              /**< bus kind of the chunks collected (fixed by the first chunk) */
    int n_motors;            /**< 0: begin() got an invalid count; nothing completes */
    uint64_t have;           /**< bit c set when chunk c arrived (classic: up to 34 chunks) */
    uint64_t need;           /**< all chunk bits of n motors on that bus kind (0 before the first chunk) */
    tbm_meas_t meas;
} tbm_meas_asm_t;

/** Reset tx state (all counters 0, the CANOPEN default plan). */
void tbm_proto_tx_init(tbm_proto_tx_t *tx);
/** Reset rx state (nothing received, counters 0, the CANOPEN default plan on classic CAN). */
void tbm_proto_rx_init(tbm_proto_rx_t *rx);
/** Use `plan` (copied) for the identifiers of tx / rx (keeps the counters). */
void tbm_proto_tx_set_plan(tbm_proto_tx_t *tx, const tbm_idplan_t *plan);
void tbm_proto_rx_set_plan(tbm_proto_rx_t *rx, const tbm_idplan_t *plan);

/** CRC-8 of the E2E protection over the identifier's two low bytes (little endian) and data[1..len-1]. */
uint8_t tbm_proto_crc8(uint32_t id, const uint8_t *data, uint8_t len);

/** Frames a message needs on this bus kind: SEQ and SETPOINT of `values` values, MEAS of `values`
 *  motors, STATUS all pages, CONFIG/SYNC/TRIP/FAULT 1; -1 if the message cannot carry that many. */
int tbm_proto_frames_needed(tbm_bus_kind_t kind, tbm_msg_type_t type, int values);

/** Range of the torque setpoints a SETPOINT frame carries (same on both bus kinds), N m: a motor
 *  whose limits leave it is rejected by tbm_bus_init() instead of being clamped on the bus. */
void tbm_proto_setpoint_range(tbm_real_t *min_Nm, tbm_real_t *max_Nm);

/** Range of the drives' measured torques a MEAS frame carries, N m (the same on both bus kinds;
 *  beyond it a torque is sent clamped, counted): a rated torque T_N at or above max_Nm could never
 *  be exceeded on the wire, so tbm_bus_set_rated() refuses it for native drives. */
void tbm_proto_drive_torque_range(tbm_real_t *min_Nm, tbm_real_t *max_Nm);

/** SYNC of sample `sample`; returns the number of frames written (1) or -1 on bad arguments. */
int tbm_proto_pack_sync(tbm_proto_tx_t *tx, uint16_t sample, uint8_t flags, tbm_can_frame_t *out);

/** Measurements of n motors (omega_m, reference, load, per motor the pinion speed and the drive's
 *  measured torque: m->drive_torque_Nm, NaN sent as "not measured" and decoded as NaN); returns
 *  frames written, -1 if max is too small. */
int tbm_proto_pack_meas(tbm_proto_tx_t *tx, tbm_bus_kind_t kind, uint16_t sample, const tbm_meas_t *m, int n_motors,
                        tbm_can_frame_t *out, int max);

/** Agent `agent`'s sequence z (n_z scaled torques in [0, 1]) of iteration p (1..15) with TBM_SEQ_FLAG_* flags. */
int tbm_proto_pack_seq(tbm_proto_tx_t *tx, tbm_bus_kind_t kind, int agent, uint16_t sample, int iteration,
                       uint8_t flags, const tbm_real_t *z, int n_z, tbm_can_frame_t *out, int max);

/**
 * Aggregated sequences (the setting seq_aggregate, docs/protocol.md): the SEQ of an agent owning
 * n_own motors over n_blocks blocks carries the first block per motor (n_own values: the others
 * commit them as its applied torques) and, for every later block, the mean of its motors' values
 * (n_blocks - 1): n_own + n_blocks - 1 values instead of n_own n_blocks. With equal motors the
 * receivers' prediction sees the others only through their sums per block (Hc U = (Hc_a S) (x) 1),
 * which the means carry exactly up to the quantisation: |error of a block sum| <= n_own / 2 LSB, the
 * bound of n_own values quantised one by one.
 */
/** Values of the SEQ of an agent with n_own motors and n_blocks blocks (aggregate 0: n_own n_blocks);
 *  -1 on bad arguments. */
int tbm_proto_seq_values(int n_own, int n_blocks, int aggregate);
/** z (block-major, n_own n_blocks scaled torques) -> the aggregated values (tbm_proto_seq_values(.., 1)
 *  of them); returns their count or -1. */
int tbm_proto_seq_aggregate(const tbm_real_t *z, int n_own, int n_blocks, tbm_real_t *out);
/** The aggregated values -> a sequence z (n_own n_blocks) with the first block as sent and every
 *  later block's motors at the block's mean; returns n_own n_blocks or -1. */
int tbm_proto_seq_expand(const tbm_real_t *v, int n_own, int n_blocks, tbm_real_t *z);

/** Agent `agent`'s applied setpoints (count torques, N m, own-motor order). */
int tbm_proto_pack_setpoint(tbm_proto_tx_t *tx, tbm_bus_kind_t kind, int agent, uint16_t sample,
                            const tbm_real_t *torque_Nm, int count, tbm_can_frame_t *out, int max);

/** Agent status, all pages (TBM_PROTO_STATUS_PAGES classic frames on either bus kind). */
int tbm_proto_pack_status(tbm_proto_tx_t *tx, int agent, uint16_t sample, const tbm_status_t *st,
                          tbm_can_frame_t *out, int max);

/** One status page (0 .. TBM_PROTO_STATUS_PAGES - 1), e.g. page = sample % TBM_PROTO_STATUS_PAGES
 *  every sample; returns 1 or -1 on bad arguments. */
int tbm_proto_pack_status_page(tbm_proto_tx_t *tx, int agent, uint16_t sample, int page, const tbm_status_t *st,
                               tbm_can_frame_t *out);

/** The configuration hash on the bus: the agents' tbm_agent_config_hash() combined with
 *  TBM_PROTO_VERSION, so that nodes of another protocol version never match. */
uint32_t tbm_proto_config_hash(uint32_t agent_config_hash);

/** CONFIG before the SYNC of `sample`: TBM_PROTO_VERSION and the hash (tbm_proto_config_hash());
 *  returns 1 or -1 on bad arguments. */
int tbm_proto_pack_config(tbm_proto_tx_t *tx, uint16_t sample, uint32_t hash, tbm_can_frame_t *out);

/** RESET from the supervisor: clears a latched trip for `reason` (TBM_RESET_NONE is refused: -1);
 *  returns 1 or -1 on bad arguments. */
int tbm_proto_pack_reset(tbm_proto_tx_t *tx, uint16_t sample, tbm_reset_reason_t reason, uint16_t detail,
                         tbm_can_frame_t *out);

/** FAULT (trip = 0) or TRIP (trip = 1) from `source` (agent id, or 0xFF for the supervisor). */
int tbm_proto_pack_fault(tbm_proto_tx_t *tx, int source, uint16_t sample, int trip, tbm_fault_t code,
                         uint16_t detail, tbm_can_frame_t *out);

/**
 * Check and decode one received frame (the checks of the file comment). current_sample is the
 * receiver's sample number (frames of other types with a sample counter older than its low 8 bits,
 * or a SYNC not newer than it, are TBM_RX_PAST_SAMPLE). Counts the verdict in rx->rejects and
 * returns it; msg (may be NULL) is valid only for TBM_RX_OK.
 */
tbm_rx_class_t tbm_proto_decode(tbm_proto_rx_t *rx, const tbm_can_frame_t *f, uint16_t current_sample,
                                tbm_msg_t *msg);

/** Start collecting the measurements of sample_lo for n motors (1..TBM_MAX_MOTORS). */
void tbm_proto_meas_begin(tbm_meas_asm_t *a, uint8_t sample_lo, int n_motors);
/** Add one decoded MEAS message (others, and MEAS of another sample, are ignored); returns 1 when
 *  this message completes the measurement set (once per set), else 0. A chunk of the other bus
 *  kind restarts the collection. */
int tbm_proto_meas_add(tbm_meas_asm_t *a, const tbm_msg_t *msg);

/** Identifier of a message type from a source on a bus kind under tx's plan (agent id 0..15;
 *  TRIP/FAULT 0xFF = the supervisor; ignored for SYNC, MEAS); 0 if there is no such identifier. */
uint32_t tbm_proto_id(const tbm_proto_tx_t *tx, tbm_msg_type_t type, tbm_bus_kind_t kind, int source);

#ifdef __cplusplus
}
#endif

#endif /* TBM_PROTO_H */
