/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file tbm_cia402.h
 * @brief CiA 402 drives as the controller sees them: the power state machine from the
 *        controller's side, and the process data of one drive in cyclic synchronous torque mode.
 *
 * Each motor's drive is a CANopen device with its own node-ID (setting drive_node_id_base + the
 * motor's index, 0-based). Its PDOs use CiA 301's predefined connection set of that node-ID (the
 * layout's one source is the schema's [[proto.cia402]]; the macros are in tbm/tbm_schema.h):
 *
 *   RPDO1  0x200 + id, 5 bytes, controller -> drive, one per sample (with the setpoints):
 *          bytes 0-1  controlword 0x6040            UNSIGNED16, little endian
 *          bytes 2-3  target torque 0x6071          INTEGER16, per mille of the rated torque 0x6076
 *          byte  4    modes of operation 0x6060     INTEGER8, always 10 (cyclic synchronous torque)
 *   TPDO1  0x180 + id, 8 bytes, drive -> controller, on every SYNC:
 *          bytes 0-1  statusword 0x6041             UNSIGNED16
 *          bytes 2-3  torque actual value 0x6077    INTEGER16, per mille of 0x6076
 *          bytes 4-7  velocity actual value 0x606C  INTEGER32, TBM_CIA402_VELOCITY_UNIT_RAD_S rad/s
 *                     of the motor shaft per unit (0.001 rad/s; the drive's user unit, which its
 *                     factor group must be set to)
 *
 * The object dictionary the drives must have is firmware/proto/tbm_drive.eds (the HIL's simulated
 * drives load it). Torque conversion: per mille = T / T_N * 1000, rounded to the nearest (half away
 * from zero), then saturated to the motor's limits [T_min, T_max] converted the same way and
 * rounded inward (so that the drive never gets more than T_max); the limits must lie within the
 * INTEGER16 range. A torque that had to be moved by more than half a per mille counts as saturated.
 * All arithmetic is in tbm_real_t (no double on a single-precision MCU).
 * One per mille is T_N / 1000 (1.875 N m at T_N = 1875 N m). A non-finite torque sends 0 and is
 * counted (nonfinite).
 *
 * Power state machine (CiA 402, Fig. "state machine"; the controller drives it by the controlword
 * and reads it from the statusword): with enable set, the controller walks a drive
 *     Switch on disabled --Shutdown 0x06--> Ready to switch on --Switch on 0x07--> Switched on
 *     --Enable operation 0x0F--> Operation enabled
 * one transition per RPDO; from Quick stop active it sends Disable voltage (0x00, back to Switch
 * on disabled); from Fault it sends Fault reset (bit 7, a rising edge: 0x80 after a controlword
 * without it), at most TBM_CIA402_FAULT_RESETS_MAX times per fault episode. A drive that stays in
 * Fault after that keeps receiving 0x00 until tbm_cia402_clear_faults (an operator's reset). With
 * enable clear it sends Shutdown (torque off, the drive stays powered). The target torque is sent
 * only in Operation enabled with enable set; otherwise it is 0 and the setpoint counts as refused.
 *
 * A drive whose TPDO has not arrived in TBM_CIA402_TPDO_TIMEOUT_SAMPLES samples in a row (calls of
 * tbm_cia402_tick, one per sample, after that sample's TPDO would have arrived) is in state UNKNOWN
 * (fault reason SILENT): no torque until its TPDO is back.
 *
 * Pure: no clock, no heap, fixed sizes; the state is caller-owned.
 */
#ifndef TBM_CIA402_H
#define TBM_CIA402_H

#include <stdint.h>

#include "tbm/tbm_proto.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The PDO layouts (the COB-ID bases TBM_CIA402_RPDO1_BASE / TBM_CIA402_TPDO1_BASE, the lengths
 * TBM_CIA402_RPDO_LEN / TBM_CIA402_TPDO_LEN, each signal's first byte TBM_CIA402_<PDO>_<SIGNAL>_BYTE and
 * TBM_CIA402_MODE_CST) are the schema's [[proto.cia402]] (tbm/tbm_schema.h); the DBCs' drive messages are
 * generated from the same entries (tools/gen_dbc.py). */
/** CANopen node-IDs 1..127. */
#define TBM_CIA402_NODE_ID_MIN 1
#define TBM_CIA402_NODE_ID_MAX 127
/** rad/s of the motor shaft per unit of 0x606C (the schema's TBM_CIA402_TPDO_VELOCITY_PER_UNIT: 0.001). */
#define TBM_CIA402_VELOCITY_UNIT_RAD_S (1.0 / (double)TBM_CIA402_TPDO_VELOCITY_PER_UNIT)
/** Samples (tbm_cia402_tick calls) without a TPDO after which the drive's state is unknown. */
#define TBM_CIA402_TPDO_TIMEOUT_SAMPLES 3u
/** Rated torque 0x6076 when the setting drive_rated_torque_mNm is 0, mN m (TBM_SUPERV_T_N_DEFAULT_NM). */
#define TBM_CIA402_RATED_DEFAULT_MNM 1875000
/** Fault resets sent per fault episode before the controller gives up (tbm_cia402_clear_faults). */
#define TBM_CIA402_FAULT_RESETS_MAX 3u

/** Controlword 0x6040 commands (CiA 402; bits 0..3 and 7). */
#define TBM_CIA402_CW_DISABLE_VOLTAGE 0x0000u
#define TBM_CIA402_CW_SHUTDOWN 0x0006u
#define TBM_CIA402_CW_SWITCH_ON 0x0007u
#define TBM_CIA402_CW_ENABLE_OPERATION 0x000Fu
#define TBM_CIA402_CW_FAULT_RESET 0x0080u
/** Statusword 0x6041: the fault bit. */
#define TBM_CIA402_SW_FAULT 0x0008u

/* tbm_cia402_state_t, tbm_cia402_fault_t, tbm_drives_t and their *_str(): tbm/tbm_schema.h. */

/** One drive as the controller sees it (caller-owned; tbm_cia402_drive_init). */
typedef struct {
    uint8_t node_id;             /**< CANopen node-ID, 1..127 */
    tbm_real_t rated_Nm;         /**< rated torque T_N (0x6076), N m */
    int16_t lo_pm;               /**< lowest target torque, per mille (T_min rounded up) */
    int16_t hi_pm;               /**< highest target torque, per mille (T_max rounded down) */
    uint8_t state;               /**< tbm_cia402_state_t from the last statusword (UNKNOWN: none or stale) */
    uint16_t statusword;         /**< last statusword received */
    uint16_t controlword;        /**< last controlword sent */
    int16_t torque_pm;           /**< last actual torque 0x6077, per mille */
    int32_t velocity;            /**< last actual velocity 0x606C, units of TBM_CIA402_VELOCITY_UNIT_RAD_S */
    uint8_t have_tpdo;           /**< 1 once a TPDO arrived (and not timed out since) */
    uint8_t age;                 /**< tbm_cia402_tick calls since the last TPDO (saturating) */
    uint8_t fault_reason;        /**< tbm_cia402_fault_t of the last fault (NONE: never) */
    uint8_t fault_active;        /**< 1 while the fault episode lasts (until Operation enabled again) */
    uint8_t resets_left;         /**< fault resets still allowed in this episode */
    uint8_t fault_new;           /**< 1: a fault episode began since the last tbm_cia402_take_fault */
    uint32_t faults;             /**< fault episodes seen */
    uint32_t resets;             /**< fault resets sent */
    uint8_t target_pm_sent;      /**< 1: the last RPDO carried the offered target torque (Operation enabled, finite) */
    uint32_t refused;            /**< setpoints sent as 0 because the drive was not in Operation enabled */
    uint32_t nonfinite;          /**< non-finite setpoints sent as 0 */
    uint32_t saturated;          /**< setpoints clamped to [lo_pm, hi_pm] */
} tbm_cia402_drive_t;

/** Identifier of RPDO1 / TPDO1 of node-ID id (CiA 301 predefined connection set). */
uint32_t tbm_cia402_rpdo_id(int node_id);
uint32_t tbm_cia402_tpdo_id(int node_id);

/**
 * Set up drive d: node-ID (1..127), rated torque T_N (N m, finite, > 0) and the motor's torque
 * limits (N m, finite, T_min <= T_max); state UNKNOWN, counters 0. TBM_ERR_NULL, TBM_ERR_SETTING
 * (node-ID), TBM_ERR_PARAM (T_N) or TBM_ERR_LIMITS (limits, or limits whose per mille leave the
 * INTEGER16 range).
 */
tbm_err_t tbm_cia402_drive_init(tbm_cia402_drive_t *d, int node_id, tbm_real_t rated_Nm, tbm_real_t T_min_Nm,
                                tbm_real_t T_max_Nm);

/** The CiA 402 state a statusword encodes (bits 0-3, 5, 6); UNKNOWN for an undefined pattern. */
tbm_cia402_state_t tbm_cia402_decode(uint16_t statusword);

/**
 * Torque (N m) as per mille of rated_Nm, rounded to the nearest and saturated to [lo_pm, hi_pm]
 * (*clamped set to 1 if it had to, else 0; may be NULL). A non-finite torque or rated torque
 * gives 0 with *clamped = 1.
 */
int16_t tbm_cia402_torque_to_pm(tbm_real_t torque_Nm, tbm_real_t rated_Nm, int16_t lo_pm, int16_t hi_pm,
                                int *clamped);

/** Per mille of rated_Nm as N m. */
tbm_real_t tbm_cia402_pm_to_Nm(int16_t pm, tbm_real_t rated_Nm);

/**
 * The controlword to send next from the drive's state (file comment); enable 1: walk to and stay in
 * Operation enabled, 0: Shutdown. Counts a fault reset it chooses. Does not store it (the RPDO
 * does). NULL: TBM_CIA402_CW_DISABLE_VOLTAGE.
 */
uint16_t tbm_cia402_next_controlword(tbm_cia402_drive_t *d, int enable);

/**
 * RPDO1 of drive d for one sample: the next controlword and the target torque (N m; 0 unless the
 * drive is in Operation enabled and enable is set), mode 10. Writes *out (classic frame) and
 * returns 1, or 0 for a NULL argument.
 */
int tbm_cia402_pack_rpdo(tbm_cia402_drive_t *d, tbm_real_t torque_Nm, int enable, tbm_can_frame_t *out);

/**
 * A received frame: if it is d's TPDO1 (identifier and length 8), take statusword, actual torque
 * and velocity and return 1; a frame with d's TPDO identifier and another length is ignored and
 * returns -1; any other frame returns 0. A statusword with the fault bit (Fault, Fault reaction
 * active) begins a fault episode (faults + 1, fault_new, reason STATUSWORD) unless one is active;
 * Operation enabled ends it; leaving Operation enabled for another state while enabled begins one
 * with reason DROPPED.
 */
int tbm_cia402_on_tpdo(tbm_cia402_drive_t *d, const tbm_can_frame_t *f);

/** One sample passed (call once per sample, before its RPDO): a drive without a TPDO in
 *  TBM_CIA402_TPDO_TIMEOUT_SAMPLES samples in a row goes UNKNOWN and begins a fault episode (SILENT). */
void tbm_cia402_tick(tbm_cia402_drive_t *d);

/** 1 if a fault episode began since the last call (and clear that), else 0; reason in *reason. */
int tbm_cia402_take_fault(tbm_cia402_drive_t *d, tbm_cia402_fault_t *reason);

/** An operator's reset: allow TBM_CIA402_FAULT_RESETS_MAX fault resets again. */
void tbm_cia402_clear_faults(tbm_cia402_drive_t *d);

/** Measured drive torque (0x6077), N m; NaN when the drive's TPDO is missing or stale. */
tbm_real_t tbm_cia402_torque_Nm(const tbm_cia402_drive_t *d);

/** Measured motor-shaft speed (0x606C), rad/s; NaN when the drive's TPDO is missing or stale. */
tbm_real_t tbm_cia402_velocity_rad_s(const tbm_cia402_drive_t *d);

#ifdef __cplusplus
}
#endif

#endif /* TBM_CIA402_H */
