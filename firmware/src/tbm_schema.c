/* SPDX-License-Identifier: Apache-2.0 */
/* Generated from firmware/schema/tbm.toml by tools/gen_schema.py: do not edit.
 * The message tables of the enums and the settings table (tbm_settings.h reads it). */
#include <limits.h>
#include <math.h>
#include <stddef.h>

#include "tbm/tbm_agent.h"

/* Every text is an array of its own (a section of its own with -fdata-sections), so that an image
 * links only the texts it uses: a string literal would share one section with all the others. */

static const char msg_err_0[] = "ok";
static const char msg_err_1[] = "a required pointer argument is NULL";
static const char msg_err_2[] = "a dimension is < 1 or exceeds its compile-time maximum (TBM_MAX_*)";
static const char msg_err_3[] = "a physical parameter is non-finite or out of range";
static const char msg_err_4[] = "the sample time is outside [1 ms, 100 ms]";
static const char msg_err_5[] = "the horizon or the input-block layout is invalid";
static const char msg_err_6[] = "the motor-to-agent assignment is invalid";
static const char msg_err_7[] = "a cost weight is negative or non-finite";
static const char msg_err_8[] = "torque limits are invalid (need finite 0 <= min < max)";
static const char msg_err_9[] = "a QP Hessian is not symmetric positive definite";
static const char msg_err_10[] = "a non-finite number in an input or a result";
static const char msg_err_11[] = "call out of order";
static const char msg_err_12[] = "unknown coordination mode";
static const char msg_err_13[] = "a solver or coordination setting is out of range";
static const char msg_err_14[] = "agents or nodes built from different configurations (configuration hash mismatch)";
static const char msg_err_15[] = "the bus timeouts do not fit in the SYNC period";
static const char msg_err_unknown[] = "unknown error";
static const char *const err_msg[TBM_ERR_COUNT_] = {
    msg_err_0,
    msg_err_1,
    msg_err_2,
    msg_err_3,
    msg_err_4,
    msg_err_5,
    msg_err_6,
    msg_err_7,
    msg_err_8,
    msg_err_9,
    msg_err_10,
    msg_err_11,
    msg_err_12,
    msg_err_13,
    msg_err_14,
    msg_err_15,
};

const char *tbm_err_str(tbm_err_t err)
{
    if ((unsigned)err >= (unsigned)TBM_ERR_COUNT_) {
        return msg_err_unknown;
    }
    return err_msg[err];
}

static const char msg_mode_0[] = "sequential";
static const char msg_mode_1[] = "parallel";
static const char msg_mode_2[] = "decentralized";
static const char msg_mode_3[] = "centralized";
static const char msg_mode_unknown[] = "unknown";
static const char *const mode_msg[TBM_MODE_COUNT_] = {
    msg_mode_0,
    msg_mode_1,
    msg_mode_2,
    msg_mode_3,
};

const char *tbm_mode_str(tbm_mode_t mode)
{
    if ((unsigned)mode >= (unsigned)TBM_MODE_COUNT_) {
        return msg_mode_unknown;
    }
    return mode_msg[mode];
}

static const char msg_qp_status_0[] = "solved with the certified iteration count";
static const char msg_qp_status_1[] = "solved with fewer iterations than the a-priori bound";
static const char msg_qp_status_2[] = "a non-finite value appeared; returned the clamped warm start";
static const char msg_qp_status_unknown[] = "unknown status";
static const char *const qp_status_msg[TBM_QP_STATUS_COUNT_] = {
    msg_qp_status_0,
    msg_qp_status_1,
    msg_qp_status_2,
};

const char *tbm_qp_status_str(tbm_qp_status_t qp_status)
{
    if ((unsigned)qp_status >= (unsigned)TBM_QP_STATUS_COUNT_) {
        return msg_qp_status_unknown;
    }
    return qp_status_msg[qp_status];
}

static const char msg_rx_class_0[] = "accepted";
static const char msg_rx_class_1[] = "CRC mismatch";
static const char msg_rx_class_2[] = "alive counter repeated";
static const char msg_rx_class_3[] = "identifier (or chunk/page) not in the protocol";
static const char msg_rx_class_4[] = "length does not match the identifier";
static const char msg_rx_class_5[] = "sample counter from a past sample (or an unconfirmed SYNC jump)";
static const char msg_rx_class_6[] = "alive counter jumped (stale frame, frames lost or sender restarted)";
static const char msg_rx_class_7[] = "FD flag does not match the identifier";
static const char msg_rx_class_unknown[] = "unknown receive verdict";
static const char *const rx_class_msg[TBM_RX_CLASS_COUNT_] = {
    msg_rx_class_0,
    msg_rx_class_1,
    msg_rx_class_2,
    msg_rx_class_3,
    msg_rx_class_4,
    msg_rx_class_5,
    msg_rx_class_6,
    msg_rx_class_7,
};

const char *tbm_rx_class_str(tbm_rx_class_t rx_class)
{
    if ((unsigned)rx_class >= (unsigned)TBM_RX_CLASS_COUNT_) {
        return msg_rx_class_unknown;
    }
    return rx_class_msg[rx_class];
}

static const char msg_fault_0[] = "no fault";
static const char msg_fault_1[] = "measurements incomplete at the deadline";
static const char msg_fault_2[] = "upstream sequence late; the shifted last one was used";
static const char msg_fault_3[] = "QP produced a non-finite value";
static const char msg_fault_4[] = "CAN bus error";
static const char msg_fault_5[] = "frames rejected by the E2E checks";
static const char msg_fault_6[] = "configuration mismatch between nodes";
static const char msg_fault_7[] = "stop requested by the supervisor";
static const char msg_fault_8[] = "no SYNC within the watchdog time; safe stop";
static const char msg_fault_9[] = "an agent is silent; going on without it";
static const char msg_fault_10[] = "trip latched; setpoints ramp to 0 until reset";
static const char msg_fault_11[] = "the node stops on an error";
static const char msg_fault_12[] = "implausible measurements";
static const char msg_fault_13[] = "a CiA 402 drive reports a fault";
static const char msg_fault_14[] = "drive torque above the rated limits (Remark 1)";
static const char msg_fault_unknown[] = "unknown fault";
static const char *const fault_msg[TBM_FAULT_CODE_COUNT_] = {
    msg_fault_0,
    msg_fault_1,
    msg_fault_2,
    msg_fault_3,
    msg_fault_4,
    msg_fault_5,
    msg_fault_6,
    msg_fault_7,
    msg_fault_8,
    msg_fault_9,
    msg_fault_10,
    msg_fault_11,
    msg_fault_12,
    msg_fault_13,
    msg_fault_14,
};

const char *tbm_fault_str(tbm_fault_t fault)
{
    if ((unsigned)fault >= (unsigned)TBM_FAULT_CODE_COUNT_) {
        return msg_fault_unknown;
    }
    return fault_msg[fault];
}

static const char msg_reset_reason_0[] = "no reason";
static const char msg_reset_reason_1[] = "acknowledged by the operator";
static const char msg_reset_reason_2[] = "the cause of the trip cleared";
static const char msg_reset_reason_3[] = "test";
static const char msg_reset_reason_unknown[] = "unknown reset reason";
static const char *const reset_reason_msg[TBM_RESET_REASON_COUNT_] = {
    msg_reset_reason_0,
    msg_reset_reason_1,
    msg_reset_reason_2,
    msg_reset_reason_3,
};

const char *tbm_reset_reason_str(tbm_reset_reason_t reset_reason)
{
    if ((unsigned)reset_reason >= (unsigned)TBM_RESET_REASON_COUNT_) {
        return msg_reset_reason_unknown;
    }
    return reset_reason_msg[reset_reason];
}

static const char msg_trip_cause_0[] = "not tripped";
static const char msg_trip_cause_1[] = "torque above 0.8 T_N for too long";
static const char msg_trip_cause_2[] = "torque above T_N";
static const char msg_trip_cause_3[] = "cutterhead overspeed";
static const char msg_trip_cause_4[] = "drive fault";
static const char msg_trip_cause_unknown[] = "unknown trip cause";
static const char *const trip_cause_msg[TBM_TRIP_CAUSE_COUNT_] = {
    msg_trip_cause_0,
    msg_trip_cause_1,
    msg_trip_cause_2,
    msg_trip_cause_3,
    msg_trip_cause_4,
};

const char *tbm_trip_cause_str(tbm_trip_cause_t trip_cause)
{
    if ((unsigned)trip_cause >= (unsigned)TBM_TRIP_CAUSE_COUNT_) {
        return msg_trip_cause_unknown;
    }
    return trip_cause_msg[trip_cause];
}

static const char msg_nmt_state_0[] = "initialising";
static const char msg_nmt_state_1[] = "pre-operational";
static const char msg_nmt_state_2[] = "operational";
static const char msg_nmt_state_3[] = "stopped";
static const char msg_nmt_state_unknown[] = "unknown NMT state";
static const char *const nmt_state_msg[TBM_NMT_STATE_COUNT_] = {
    msg_nmt_state_0,
    msg_nmt_state_1,
    msg_nmt_state_2,
    msg_nmt_state_3,
};

const char *tbm_nmt_state_str(tbm_nmt_state_t nmt_state)
{
    if ((unsigned)nmt_state >= (unsigned)TBM_NMT_STATE_COUNT_) {
        return msg_nmt_state_unknown;
    }
    return nmt_state_msg[nmt_state];
}

static const char msg_can_profile_0[] = "canopen";
static const char msg_can_profile_1[] = "legacy";
static const char msg_can_profile_unknown[] = "unknown profile";
static const char *const can_profile_msg[TBM_CAN_PROFILE_COUNT_] = {
    msg_can_profile_0,
    msg_can_profile_1,
};

const char *tbm_can_profile_str(tbm_can_profile_t can_profile)
{
    if ((unsigned)can_profile >= (unsigned)TBM_CAN_PROFILE_COUNT_) {
        return msg_can_profile_unknown;
    }
    return can_profile_msg[can_profile];
}

static const char msg_drives_0[] = "native";
static const char msg_drives_1[] = "cia402";
static const char msg_drives_unknown[] = "unknown";
static const char *const drives_msg[TBM_DRIVES_COUNT_] = {
    msg_drives_0,
    msg_drives_1,
};

const char *tbm_drives_str(tbm_drives_t drives)
{
    if ((unsigned)drives >= (unsigned)TBM_DRIVES_COUNT_) {
        return msg_drives_unknown;
    }
    return drives_msg[drives];
}

static const char msg_cia402_state_0[] = "unknown";
static const char msg_cia402_state_1[] = "not_ready_to_switch_on";
static const char msg_cia402_state_2[] = "switch_on_disabled";
static const char msg_cia402_state_3[] = "ready_to_switch_on";
static const char msg_cia402_state_4[] = "switched_on";
static const char msg_cia402_state_5[] = "operation_enabled";
static const char msg_cia402_state_6[] = "quick_stop_active";
static const char msg_cia402_state_7[] = "fault_reaction_active";
static const char msg_cia402_state_8[] = "fault";
static const char msg_cia402_state_unknown[] = "unknown";
static const char *const cia402_state_msg[TBM_CIA402_STATE_COUNT_] = {
    msg_cia402_state_0,
    msg_cia402_state_1,
    msg_cia402_state_2,
    msg_cia402_state_3,
    msg_cia402_state_4,
    msg_cia402_state_5,
    msg_cia402_state_6,
    msg_cia402_state_7,
    msg_cia402_state_8,
};

const char *tbm_cia402_state_str(tbm_cia402_state_t cia402_state)
{
    if ((unsigned)cia402_state >= (unsigned)TBM_CIA402_STATE_COUNT_) {
        return msg_cia402_state_unknown;
    }
    return cia402_state_msg[cia402_state];
}

static const char msg_cia402_fault_0[] = "none";
static const char msg_cia402_fault_1[] = "statusword";
static const char msg_cia402_fault_2[] = "silent";
static const char msg_cia402_fault_3[] = "dropped";
static const char msg_cia402_fault_unknown[] = "unknown";
static const char *const cia402_fault_msg[TBM_CIA402_FAULT_COUNT_] = {
    msg_cia402_fault_0,
    msg_cia402_fault_1,
    msg_cia402_fault_2,
    msg_cia402_fault_3,
};

const char *tbm_cia402_fault_str(tbm_cia402_fault_t cia402_fault)
{
    if ((unsigned)cia402_fault >= (unsigned)TBM_CIA402_FAULT_COUNT_) {
        return msg_cia402_fault_unknown;
    }
    return cia402_fault_msg[cia402_fault];
}

/* CiA 301 EMCY error code and error register of each fault code (the schema's emcy, emcy_reg). */
static const uint16_t fault_emcy[TBM_FAULT_CODE_COUNT_] = {
    0x0000u,  /* NONE */
    0x8250u,  /* MEAS_TIMEOUT */
    0x8250u,  /* UPSTREAM_TIMEOUT */
    0x6100u,  /* QP_NONFINITE */
    0x8100u,  /* BUS_ERROR */
    0x8200u,  /* REJECTS */
    0x6300u,  /* CONFIG */
    0x9000u,  /* SUPERVISOR */
    0x8100u,  /* SYNC_TIMEOUT */
    0x8130u,  /* AGENT_SILENT */
    0x9000u,  /* TRIP_LATCHED */
    0x6000u,  /* NODE_ERROR */
    0xFF00u,  /* PLAUSIBILITY */
    0x5000u,  /* DRIVE */
    0x8311u,  /* DRIVE_TORQUE */
};
static const uint8_t fault_emcy_reg[TBM_FAULT_CODE_COUNT_] = {
    0x00u,  /* NONE */
    0x11u,  /* MEAS_TIMEOUT */
    0x11u,  /* UPSTREAM_TIMEOUT */
    0x01u,  /* QP_NONFINITE */
    0x11u,  /* BUS_ERROR */
    0x11u,  /* REJECTS */
    0x01u,  /* CONFIG */
    0x01u,  /* SUPERVISOR */
    0x11u,  /* SYNC_TIMEOUT */
    0x11u,  /* AGENT_SILENT */
    0x01u,  /* TRIP_LATCHED */
    0x01u,  /* NODE_ERROR */
    0x81u,  /* PLAUSIBILITY */
    0x01u,  /* DRIVE */
    0x01u,  /* DRIVE_TORQUE */
};

uint16_t tbm_fault_emcy(tbm_fault_t fault, uint8_t *error_register)
{
    const int ok = (unsigned)fault < (unsigned)TBM_FAULT_CODE_COUNT_;
    if (error_register != NULL) {
        *error_register = ok ? fault_emcy_reg[fault] : (uint8_t)0x01u;
    }
    return ok ? fault_emcy[fault] : (uint16_t)0x1000u;
}

static const char name_Ts_s[] = "Ts_s";
static const char unit_Ts_s[] = "s";
static const char help_Ts_s[] = "sample time, s";
static const char name_horizon[] = "horizon";
static const char unit_horizon[] = "samples";
static const char help_horizon[] = "prediction horizon Hp, samples (the blocks, unless set, follow it: tbm_settings_default_blocks)";
static const char name_block_len[] = "block_len";
static const char unit_block_len[] = "samples";
static const char help_block_len[] = "input blocks, samples each, comma-separated (sets the number of blocks N); sum <= horizon";
static const char name_q_track[] = "q_track";
static const char unit_q_track[] = "1/(rad/s)^2";
static const char help_q_track[] = "tracking weight Qy, per (rad/s)^2";
static const char name_r_du[] = "r_du";
static const char unit_r_du[] = "1/(scaled torque)^2";
static const char help_r_du[] = "input-move weight R, per (scaled torque)^2";
static const char name_w_share[] = "w_share";
static const char unit_w_share[] = "1/(scaled torque)^2";
static const char help_w_share[] = "torque-sharing weight (0: off)";
static const char name_w_sync[] = "w_sync";
static const char unit_w_sync[] = "1/(rad/s)^2";
static const char help_w_sync[] = "motor-speed sync weight, per (rad/s)^2 (0: off)";
static const char name_terminal_cost[] = "terminal_cost";
static const char unit_terminal_cost[] = "";
static const char help_terminal_cost[] = "Riccati terminal cost (0/1)";
static const char name_correction_gain[] = "correction_gain";
static const char unit_correction_gain[] = "";
static const char help_correction_gain[] = "output-error correction gain";
static const char name_correction_motor_side[] = "correction_motor_side";
static const char unit_correction_motor_side[] = "";
static const char help_correction_motor_side[] = "weight of the motor-side cutterhead-speed estimate";
static const char name_qp_accuracy[] = "qp_accuracy";
static const char unit_qp_accuracy[] = "";
static const char help_qp_accuracy[] = "QP accuracy eps (relative), 0 < eps < 1";
static const char name_qp_iterations[] = "qp_iterations";
static const char unit_qp_iterations[] = "";
static const char help_qp_iterations[] = "fixed QP iterations (0: the bound of qp_accuracy)";
static const char name_qp_max_iterations[] = "qp_max_iterations";
static const char unit_qp_max_iterations[] = "";
static const char help_qp_max_iterations[] = "cap of the bound when qp_iterations = 0 (then >= 1)";
static const char name_qp_online[] = "qp_online";
static const char unit_qp_online[] = "";
static const char help_qp_online[] = "stop each solve at the count its warm start certifies for qp_accuracy, at most the bound (0/1)";
static const char name_max_iterations[] = "max_iterations";
static const char unit_max_iterations[] = "";
static const char help_max_iterations[] = "p_max, coordination iterations (same as --iterations)";
static const char name_conv_tol_Nm[] = "conv_tol_Nm";
static const char unit_conv_tol_Nm[] = "N m";
static const char help_conv_tol_Nm[] = "convergence tolerance eps, N m";
static const char name_seq_aggregate[] = "seq_aggregate";
static const char unit_seq_aggregate[] = "";
static const char help_seq_aggregate[] = "SEQ frames carry the first block per motor and block means after it (0/1; equal motors only)";
static const char name_status_period[] = "status_period";
static const char unit_status_period[] = "samples";
static const char help_status_period[] = "samples between two STATUS pages of an agent (1: a page every sample)";
static const char name_plaus_samples[] = "plaus_samples";
static const char unit_plaus_samples[] = "samples";
static const char help_plaus_samples[] = "implausible samples of one signal in a row that raise the plausibility fault (k)";
static const char name_plaus_omega_m_max_rad_s[] = "plaus_omega_m_max_rad_s";
static const char unit_plaus_omega_m_max_rad_s[] = "rad/s";
static const char help_plaus_omega_m_max_rad_s[] = "range of omega_m, |omega_m| <= this (omega_p,i: i_m,i times it); default twice the design's 7 rad/s";
static const char name_plaus_load_max_Nm[] = "plaus_load_max_Nm";
static const char unit_plaus_load_max_Nm[] = "N m";
static const char help_plaus_load_max_Nm[] = "range of the load, |T_L| <= this; 0: twice the load all drives hold at T_max";
static const char name_plaus_rate_factor[] = "plaus_rate_factor";
static const char unit_plaus_rate_factor[] = "";
static const char help_plaus_rate_factor[] = "margin on the speeds' rate bound (full torque against the largest load on the rigid machine)";
static const char name_plaus_load_rise_s[] = "plaus_load_rise_s";
static const char unit_plaus_load_rise_s[] = "s";
static const char help_plaus_load_rise_s[] = "the fastest a load can sweep its whole range (its rate bound: plaus_load_max over this)";
static const char name_plaus_cross_tol_rad_s[] = "plaus_cross_tol_rad_s";
static const char unit_plaus_cross_tol_rad_s[] = "rad/s";
static const char help_plaus_cross_tol_rad_s[] = "|omega_m - mean omega_p,i / i_m,i| allowed (and omega_m's ripple per sample): the gear-mesh ripple";
static const char name_drives[] = "drives";
static const char unit_drives[] = "";
static const char help_drives[] = "drive protocol: 0 native (SETPOINT frames), 1 cia402 (RPDO1/TPDO1 per motor)";
static const char name_drive_node_id_base[] = "drive_node_id_base";
static const char unit_drive_node_id_base[] = "";
static const char help_drive_node_id_base[] = "CANopen node-ID of motor 1's CiA 402 drive; motor i has base + i - 1 (at most 127)";
static const char name_drive_rated_torque_mNm[] = "drive_rated_torque_mNm";
static const char unit_drive_rated_torque_mNm[] = "mN m";
static const char help_drive_rated_torque_mNm[] = "rated torque T_N of every motor as CiA 402 0x6076, mN m; 0: 1875000 (T_N of the design)";
static const char name_can_profile[] = "can_profile";
static const char unit_can_profile[] = "";
static const char help_can_profile[] = "identifier plan: 0 canopen (CiA 301 nodes), 1 legacy (protocol v2)";
static const char name_can_node_id[] = "can_node_id";
static const char unit_can_node_id[] = "";
static const char help_can_node_id[] = "CANopen node-ID N of agent 0; agent a is N + a (<= 127)";
static const char name_can_supervisor_node_id[] = "can_supervisor_node_id";
static const char unit_can_supervisor_node_id[] = "";
static const char help_can_supervisor_node_id[] = "CANopen node-ID S of the supervisor's PDOs";
static const char name_can_heartbeat_ms[] = "can_heartbeat_ms";
static const char unit_can_heartbeat_ms[] = "ms";
static const char help_can_heartbeat_ms[] = "CANopen heartbeat producer time, ms (0: none; not hashed)";
static const char name_can_base_trip[] = "can_base_trip";
static const char unit_can_base_trip[] = "";
static const char help_can_base_trip[] = "id base, 0: the profile's: TRIP of the supervisor (canopen 0x180 + S; legacy 0x010)";
static const char name_can_base_sync[] = "can_base_sync";
static const char unit_can_base_sync[] = "";
static const char help_can_base_sync[] = "id base, 0: the profile's: the sample message SYNC (canopen 0x280 + S; legacy 0x080)";
static const char name_can_base_meas[] = "can_base_meas";
static const char unit_can_base_meas[] = "";
static const char help_can_base_meas[] = "id base, 0: the profile's: MEAS (canopen 0x300 + S; legacy 0x180, FD 0x1C0)";
static const char name_can_base_config[] = "can_base_config";
static const char unit_can_base_config[] = "";
static const char help_can_base_config[] = "id base, 0: the profile's: CONFIG (canopen 0x200 + S; legacy 0x07F)";
static const char name_can_base_reset[] = "can_base_reset";
static const char unit_can_base_reset[] = "";
static const char help_can_base_reset[] = "id base, 0: the profile's: RESET (canopen 0x380 + S; legacy 0x021)";
static const char name_can_base_seq[] = "can_base_seq";
static const char unit_can_base_seq[] = "";
static const char help_can_base_seq[] = "id base, 0: the profile's: SEQ of agent a (canopen 0x380 + N; legacy 0x200 + a, FD 0x240 + a)";
static const char name_can_base_setpoint[] = "can_base_setpoint";
static const char unit_can_base_setpoint[] = "";
static const char help_can_base_setpoint[] = "id base, 0: the profile's: SETPOINT of agent a (canopen 0x280 + N; legacy 0x100 + a, FD 0x140 + a)";
static const char name_can_base_status[] = "can_base_status";
static const char unit_can_base_status[] = "";
static const char help_can_base_status[] = "id base, 0: the profile's: STATUS of agent a (canopen 0x480 + N; legacy 0x600 + a)";
static const char name_can_base_fault[] = "can_base_fault";
static const char unit_can_base_fault[] = "";
static const char help_can_base_fault[] = "id base, 0: the profile's: FAULT of agent a (canopen 0x180 + N; legacy 0x011 + a)";
static const int block_len_default[] = {1, 2, 4, 8, 16, 32, 48, 64, 64, 61};

#if TBM_MAX_HORIZON < 300
#error "the default of horizon (300) exceeds TBM_MAX_HORIZON of this build"
#endif
#if TBM_MAX_BLOCKS < 10
#error "the default of block_len has 10 entries: TBM_MAX_BLOCKS must be at least 10"
#endif
#if TBM_MAX_HORIZON < 64
#error "the default of block_len (64) exceeds TBM_MAX_HORIZON of this build"
#endif

static const tbm_setting_t settings[TBM_SETTING_COUNT] = {
    {
        .name = name_Ts_s,
        .type = TBM_SETTING_DOUBLE,
        .offset = offsetof(tbm_agent_settings_t, Ts_s),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.001,
        .max = 0.1,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 0.1,
        .def = 0.01,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SAMPLE_TIME,
    },
    {
        .name = name_horizon,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, horizon),
        .count_offset = 0u,
        .max_count = 0,
        .min = 1.0,
        .max = (double)TBM_MAX_HORIZON,
        .min_open = 0,
        .max_open = 0,
        .bus_max = (double)TBM_MAX_HORIZON,
        .def = 300.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_HORIZON,
    },
    {
        .name = name_block_len,
        .type = TBM_SETTING_LIST,
        .offset = offsetof(tbm_agent_settings_t, block_len),
        .count_offset = offsetof(tbm_agent_settings_t, n_blocks),
        .max_count = TBM_MAX_BLOCKS,
        .min = 1.0,
        .max = (double)TBM_MAX_HORIZON,
        .min_open = 0,
        .max_open = 0,
        .bus_max = (double)TBM_MAX_HORIZON,
        .def = 0.0,
        .def_list = block_len_default,
        .def_count = 10,
        .error = TBM_ERR_HORIZON,
    },
    {
        .name = name_q_track,
        .type = TBM_SETTING_DOUBLE,
        .offset = offsetof(tbm_agent_settings_t, q_track),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = HUGE_VAL,
        .min_open = 0,
        .max_open = 0,
        .bus_max = HUGE_VAL,
        .def = 1.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_WEIGHT,
    },
    {
        .name = name_r_du,
        .type = TBM_SETTING_DOUBLE,
        .offset = offsetof(tbm_agent_settings_t, r_du),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = HUGE_VAL,
        .min_open = 0,
        .max_open = 0,
        .bus_max = HUGE_VAL,
        .def = 10.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_WEIGHT,
    },
    {
        .name = name_w_share,
        .type = TBM_SETTING_DOUBLE,
        .offset = offsetof(tbm_agent_settings_t, w_share),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = HUGE_VAL,
        .min_open = 0,
        .max_open = 0,
        .bus_max = HUGE_VAL,
        .def = 1.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_WEIGHT,
    },
    {
        .name = name_w_sync,
        .type = TBM_SETTING_DOUBLE,
        .offset = offsetof(tbm_agent_settings_t, w_sync),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = HUGE_VAL,
        .min_open = 0,
        .max_open = 0,
        .bus_max = HUGE_VAL,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_WEIGHT,
    },
    {
        .name = name_terminal_cost,
        .type = TBM_SETTING_BOOL,
        .offset = offsetof(tbm_agent_settings_t, terminal_cost),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 1.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 1.0,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_correction_gain,
        .type = TBM_SETTING_DOUBLE,
        .offset = offsetof(tbm_agent_settings_t, correction_gain),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 1.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 1.0,
        .def = 1.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_correction_motor_side,
        .type = TBM_SETTING_DOUBLE,
        .offset = offsetof(tbm_agent_settings_t, correction_motor_side),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 1.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 1.0,
        .def = 1.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_qp_accuracy,
        .type = TBM_SETTING_DOUBLE,
        .offset = offsetof(tbm_agent_settings_t, qp_accuracy),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 1.0,
        .min_open = 1,
        .max_open = 1,
        .bus_max = 1.0,
        .def = 0.0001,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_qp_iterations,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, qp_iterations),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = (double)INT_MAX,
        .min_open = 0,
        .max_open = 0,
        .bus_max = (double)INT_MAX,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_qp_max_iterations,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, qp_max_iterations),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = (double)INT_MAX,
        .min_open = 0,
        .max_open = 0,
        .bus_max = (double)INT_MAX,
        .def = 1000.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_qp_online,
        .type = TBM_SETTING_BOOL,
        .offset = offsetof(tbm_agent_settings_t, qp_online),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 1.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 1.0,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_max_iterations,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, max_iterations),
        .count_offset = 0u,
        .max_count = 0,
        .min = 1.0,
        .max = (double)INT_MAX,
        .min_open = 0,
        .max_open = 0,
        .bus_max = (double)TBM_PROTO_MAX_ITERATIONS,
        .def = 3.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_conv_tol_Nm,
        .type = TBM_SETTING_DOUBLE,
        .offset = offsetof(tbm_agent_settings_t, conv_tol_Nm),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = HUGE_VAL,
        .min_open = 0,
        .max_open = 0,
        .bus_max = HUGE_VAL,
        .def = 0.1,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_seq_aggregate,
        .type = TBM_SETTING_BOOL,
        .offset = offsetof(tbm_agent_settings_t, seq_aggregate),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 1.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 1.0,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_status_period,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, status_period),
        .count_offset = 0u,
        .max_count = 0,
        .min = 1.0,
        .max = 100.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 100.0,
        .def = 1.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_plaus_samples,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, plaus_samples),
        .count_offset = 0u,
        .max_count = 0,
        .min = 1.0,
        .max = 1000.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 1000.0,
        .def = 3.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_plaus_omega_m_max_rad_s,
        .type = TBM_SETTING_DOUBLE,
        .offset = offsetof(tbm_agent_settings_t, plaus_omega_m_max_rad_s),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = HUGE_VAL,
        .min_open = 1,
        .max_open = 0,
        .bus_max = HUGE_VAL,
        .def = 14.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_plaus_load_max_Nm,
        .type = TBM_SETTING_DOUBLE,
        .offset = offsetof(tbm_agent_settings_t, plaus_load_max_Nm),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = HUGE_VAL,
        .min_open = 0,
        .max_open = 0,
        .bus_max = HUGE_VAL,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_plaus_rate_factor,
        .type = TBM_SETTING_DOUBLE,
        .offset = offsetof(tbm_agent_settings_t, plaus_rate_factor),
        .count_offset = 0u,
        .max_count = 0,
        .min = 1.0,
        .max = HUGE_VAL,
        .min_open = 0,
        .max_open = 0,
        .bus_max = HUGE_VAL,
        .def = 4.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_plaus_load_rise_s,
        .type = TBM_SETTING_DOUBLE,
        .offset = offsetof(tbm_agent_settings_t, plaus_load_rise_s),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = HUGE_VAL,
        .min_open = 1,
        .max_open = 0,
        .bus_max = HUGE_VAL,
        .def = 0.05,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_plaus_cross_tol_rad_s,
        .type = TBM_SETTING_DOUBLE,
        .offset = offsetof(tbm_agent_settings_t, plaus_cross_tol_rad_s),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = HUGE_VAL,
        .min_open = 1,
        .max_open = 0,
        .bus_max = HUGE_VAL,
        .def = 1.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_drives,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, drives),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 1.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 1.0,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_drive_node_id_base,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, drive_node_id_base),
        .count_offset = 0u,
        .max_count = 0,
        .min = 1.0,
        .max = 127.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 127.0,
        .def = 32.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_drive_rated_torque_mNm,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, drive_rated_torque_mNm),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = (double)INT_MAX,
        .min_open = 0,
        .max_open = 0,
        .bus_max = (double)INT_MAX,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_can_profile,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, can_profile),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 1.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 1.0,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_can_node_id,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, can_node_id),
        .count_offset = 0u,
        .max_count = 0,
        .min = 1.0,
        .max = 127.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 127.0,
        .def = 2.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_can_supervisor_node_id,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, can_supervisor_node_id),
        .count_offset = 0u,
        .max_count = 0,
        .min = 1.0,
        .max = 127.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 127.0,
        .def = 1.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_can_heartbeat_ms,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, can_heartbeat_ms),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 65535.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 65535.0,
        .def = 100.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_can_base_trip,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, can_base_trip),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 2047.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 2047.0,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_can_base_sync,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, can_base_sync),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 2047.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 2047.0,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_can_base_meas,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, can_base_meas),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 2047.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 2047.0,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_can_base_config,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, can_base_config),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 2047.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 2047.0,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_can_base_reset,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, can_base_reset),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 2047.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 2047.0,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_can_base_seq,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, can_base_seq),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 2047.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 2047.0,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_can_base_setpoint,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, can_base_setpoint),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 2047.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 2047.0,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_can_base_status,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, can_base_status),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 2047.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 2047.0,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
    {
        .name = name_can_base_fault,
        .type = TBM_SETTING_INT,
        .offset = offsetof(tbm_agent_settings_t, can_base_fault),
        .count_offset = 0u,
        .max_count = 0,
        .min = 0.0,
        .max = 2047.0,
        .min_open = 0,
        .max_open = 0,
        .bus_max = 2047.0,
        .def = 0.0,
        .def_list = NULL,
        .def_count = 0,
        .error = TBM_ERR_SETTING,
    },
};

static const tbm_setting_text_t setting_text[TBM_SETTING_COUNT] = {
    {unit_Ts_s, help_Ts_s},
    {unit_horizon, help_horizon},
    {unit_block_len, help_block_len},
    {unit_q_track, help_q_track},
    {unit_r_du, help_r_du},
    {unit_w_share, help_w_share},
    {unit_w_sync, help_w_sync},
    {unit_terminal_cost, help_terminal_cost},
    {unit_correction_gain, help_correction_gain},
    {unit_correction_motor_side, help_correction_motor_side},
    {unit_qp_accuracy, help_qp_accuracy},
    {unit_qp_iterations, help_qp_iterations},
    {unit_qp_max_iterations, help_qp_max_iterations},
    {unit_qp_online, help_qp_online},
    {unit_max_iterations, help_max_iterations},
    {unit_conv_tol_Nm, help_conv_tol_Nm},
    {unit_seq_aggregate, help_seq_aggregate},
    {unit_status_period, help_status_period},
    {unit_plaus_samples, help_plaus_samples},
    {unit_plaus_omega_m_max_rad_s, help_plaus_omega_m_max_rad_s},
    {unit_plaus_load_max_Nm, help_plaus_load_max_Nm},
    {unit_plaus_rate_factor, help_plaus_rate_factor},
    {unit_plaus_load_rise_s, help_plaus_load_rise_s},
    {unit_plaus_cross_tol_rad_s, help_plaus_cross_tol_rad_s},
    {unit_drives, help_drives},
    {unit_drive_node_id_base, help_drive_node_id_base},
    {unit_drive_rated_torque_mNm, help_drive_rated_torque_mNm},
    {unit_can_profile, help_can_profile},
    {unit_can_node_id, help_can_node_id},
    {unit_can_supervisor_node_id, help_can_supervisor_node_id},
    {unit_can_heartbeat_ms, help_can_heartbeat_ms},
    {unit_can_base_trip, help_can_base_trip},
    {unit_can_base_sync, help_can_base_sync},
    {unit_can_base_meas, help_can_base_meas},
    {unit_can_base_config, help_can_base_config},
    {unit_can_base_reset, help_can_base_reset},
    {unit_can_base_seq, help_can_base_seq},
    {unit_can_base_setpoint, help_can_base_setpoint},
    {unit_can_base_status, help_can_base_status},
    {unit_can_base_fault, help_can_base_fault},
};

const tbm_setting_t *tbm_schema_setting(int index)
{
    if (index < 0 || index >= TBM_SETTING_COUNT) {
        return NULL;
    }
    return &settings[index];
}

const tbm_setting_text_t *tbm_schema_setting_text(int index)
{
    if (index < 0 || index >= TBM_SETTING_COUNT) {
        return NULL;
    }
    return &setting_text[index];
}
