/* SPDX-License-Identifier: Apache-2.0 */
/* Generated from firmware/schema/tbm.toml by tools/gen_schema.py: do not edit.
 * Sizes, limits and the member layout of the public structs, so that a binding can check its
 * declarations member by member (tbm_abi.h). */
#include <stddef.h>

#include "tbm/tbm.h"

size_t tbm_abi_sizeof(tbm_abi_struct_t which)
{
    switch (which) {
    case TBM_ABI_MOTOR_PARAMS: return sizeof(tbm_motor_params_t);
    case TBM_ABI_PARAMS: return sizeof(tbm_params_t);
    case TBM_ABI_MODEL: return sizeof(tbm_model_t);
    case TBM_ABI_MODEL_WORK: return sizeof(tbm_model_work_t);
    case TBM_ABI_QP_CACHE: return sizeof(tbm_qp_cache_t);
    case TBM_ABI_QP_WORK: return sizeof(tbm_qp_work_t);
    case TBM_ABI_QP_SETUP_WORK: return sizeof(tbm_qp_setup_work_t);
    case TBM_ABI_QP_SOLUTION: return sizeof(tbm_qp_solution_t);
    case TBM_ABI_AGENT_SETTINGS: return sizeof(tbm_agent_settings_t);
    case TBM_ABI_MEAS: return sizeof(tbm_meas_t);
    case TBM_ABI_AGENT_SOLUTION: return sizeof(tbm_agent_solution_t);
    case TBM_ABI_AGENT: return sizeof(tbm_agent_t);
    case TBM_ABI_AGENT_BUILD: return sizeof(tbm_agent_build_t);
    case TBM_ABI_PLAUS: return sizeof(tbm_plaus_t);
    case TBM_ABI_SUPERV_CONFIG: return sizeof(tbm_superv_config_t);
    case TBM_ABI_SUPERV: return sizeof(tbm_superv_t);
    case TBM_ABI_AGENT_INFO: return sizeof(tbm_agent_info_t);
    case TBM_ABI_AGENT_CACHE_MEM: return sizeof(tbm_agent_cache_mem_t);
    case TBM_ABI_COORD: return sizeof(tbm_coord_t);
    case TBM_ABI_COORD_INFO: return sizeof(tbm_coord_info_t);
    case TBM_ABI_CAN_FRAME: return sizeof(tbm_can_frame_t);
    case TBM_ABI_PROTO_STATUS: return sizeof(tbm_status_t);
    case TBM_ABI_PROTO_MSG: return sizeof(tbm_msg_t);
    case TBM_ABI_IDPLAN: return sizeof(tbm_idplan_t);
    case TBM_ABI_PROTO_TX: return sizeof(tbm_proto_tx_t);
    case TBM_ABI_PROTO_RX: return sizeof(tbm_proto_rx_t);
    case TBM_ABI_MEAS_ASM: return sizeof(tbm_meas_asm_t);
    case TBM_ABI_BUS_NODE: return sizeof(tbm_bus_node_t);
    case TBM_ABI_BUS_SETTINGS: return sizeof(tbm_bus_settings_t);
    case TBM_ABI_CIA402_DRIVE: return sizeof(tbm_cia402_drive_t);
    case TBM_ABI_STRUCT_COUNT_:
    default: return 0;
    }
}

long tbm_abi_limit(tbm_abi_limit_t which)
{
    switch (which) {
    case TBM_ABI_REAL_SIZE: return (long)sizeof(tbm_real_t);
    case TBM_ABI_MAX_MOTORS: return TBM_MAX_MOTORS;
    case TBM_ABI_MAX_AGENTS: return TBM_MAX_AGENTS;
    case TBM_ABI_MAX_BLOCKS: return TBM_MAX_BLOCKS;
    case TBM_ABI_MAX_NZ: return TBM_MAX_NZ;
    case TBM_ABI_MAX_HORIZON: return TBM_MAX_HORIZON;
    case TBM_ABI_MAX_NX: return TBM_MAX_NX;
    case TBM_ABI_MAX_NY: return TBM_MAX_NY;
    case TBM_ABI_MAX_NU: return TBM_MAX_NU;
    case TBM_ABI_MAX_NP: return TBM_MAX_NP;
    case TBM_ABI_PLAUS_MAX_SIGNALS: return TBM_PLAUS_MAX_SIGNALS;
    case TBM_ABI_MODEL_AUG_MAX: return TBM_MODEL_AUG_MAX;
    case TBM_ABI_VERSION: return TBM_VERSION_MAJOR * 10000L + TBM_VERSION_MINOR * 100L + TBM_VERSION_PATCH;
    case TBM_ABI_PROTO_VALUES_CLASSIC: return TBM_PROTO_VALUES_CLASSIC;
    case TBM_ABI_PROTO_VALUES_FD: return TBM_PROTO_VALUES_FD;
    case TBM_ABI_PROTO_STATUS_PAGES: return TBM_PROTO_STATUS_PAGES;
    case TBM_ABI_BUS_MAX_AGENTS: return TBM_BUS_MAX_AGENTS;
    case TBM_ABI_PROTO_VERSION: return TBM_PROTO_VERSION;
    case TBM_ABI_PROTO_CONFIG_PERIOD: return (long)TBM_PROTO_CONFIG_PERIOD;
    case TBM_ABI_PROTO_MAX_ITERATIONS: return TBM_PROTO_MAX_ITERATIONS;
    case TBM_ABI_CAN_MAX_LEN: return TBM_CAN_MAX_LEN;
    case TBM_ABI_BUS_TIMEOUT_MIN_US: return (long)TBM_BUS_TIMEOUT_MIN_US;
    case TBM_ABI_BUS_TIMEOUT_MAX_US: return (long)TBM_BUS_TIMEOUT_MAX_US;
    case TBM_ABI_SETTING_COUNT: return TBM_SETTING_COUNT;
    case TBM_ABI_ERR_COUNT: return TBM_ERR_COUNT_;
    case TBM_ABI_MODE_COUNT: return TBM_MODE_COUNT_;
    case TBM_ABI_AGENT_STATE_COUNT: return TBM_AGENT_STATE_COUNT_;
    case TBM_ABI_QP_STATUS_COUNT: return TBM_QP_STATUS_COUNT_;
    case TBM_ABI_MSG_TYPE_COUNT: return TBM_MSG_TYPE_COUNT_;
    case TBM_ABI_RX_CLASS_COUNT: return TBM_RX_CLASS_COUNT_;
    case TBM_ABI_FAULT_CODE_COUNT: return TBM_FAULT_CODE_COUNT_;
    case TBM_ABI_RESET_REASON_COUNT: return TBM_RESET_REASON_COUNT_;
    case TBM_ABI_TRIP_CAUSE_COUNT: return TBM_TRIP_CAUSE_COUNT_;
    case TBM_ABI_BUS_STATE_COUNT: return TBM_BUS_STATE_COUNT_;
    case TBM_ABI_BUS_STOP_COUNT: return TBM_BUS_STOP_COUNT_;
    case TBM_ABI_BUS_CONFIG_COUNT: return TBM_BUS_CONFIG_COUNT_;
    case TBM_ABI_NMT_STATE_COUNT: return TBM_NMT_STATE_COUNT_;
    case TBM_ABI_CAN_PROFILE_COUNT: return TBM_CAN_PROFILE_COUNT_;
    case TBM_ABI_CO_FRAME_COUNT: return TBM_CO_FRAME_COUNT_;
    case TBM_ABI_SETTING_TYPE_COUNT: return TBM_SETTING_TYPE_COUNT_;
    case TBM_ABI_DRIVES_COUNT: return TBM_DRIVES_COUNT_;
    case TBM_ABI_CIA402_STATE_COUNT: return TBM_CIA402_STATE_COUNT_;
    case TBM_ABI_CIA402_FAULT_COUNT: return TBM_CIA402_FAULT_COUNT_;
    case TBM_ABI_LIMIT_COUNT_:
    default: return -1;
    }
}

typedef struct {
    const char *name;
    size_t offset;
    size_t size;
} abi_field_t;

/* sizeof a member without an object: the operand of sizeof is not evaluated */
#define ABI_FIELD(T, f) {#f, offsetof(T, f), sizeof(((T *)0)->f)}

static const abi_field_t motor_params_fields[] = {
    ABI_FIELD(tbm_motor_params_t, q),
    ABI_FIELD(tbm_motor_params_t, J_d),
    ABI_FIELD(tbm_motor_params_t, b_d),
    ABI_FIELD(tbm_motor_params_t, J_c),
    ABI_FIELD(tbm_motor_params_t, b_c),
    ABI_FIELD(tbm_motor_params_t, r_i),
    ABI_FIELD(tbm_motor_params_t, k_t),
    ABI_FIELD(tbm_motor_params_t, c_t),
    ABI_FIELD(tbm_motor_params_t, T_min_Nm),
    ABI_FIELD(tbm_motor_params_t, T_max_Nm),
};

static const abi_field_t params_fields[] = {
    ABI_FIELD(tbm_params_t, n_motors),
    ABI_FIELD(tbm_params_t, J_m),
    ABI_FIELD(tbm_params_t, b_m),
    ABI_FIELD(tbm_params_t, r_m),
    ABI_FIELD(tbm_params_t, motor),
};

static const abi_field_t model_fields[] = {
    ABI_FIELD(tbm_model_t, n_motors),
    ABI_FIELD(tbm_model_t, n_x),
    ABI_FIELD(tbm_model_t, Ts_s),
    ABI_FIELD(tbm_model_t, i_m),
    ABI_FIELD(tbm_model_t, Ac),
    ABI_FIELD(tbm_model_t, Bc),
    ABI_FIELD(tbm_model_t, Ec),
    ABI_FIELD(tbm_model_t, A),
    ABI_FIELD(tbm_model_t, B),
    ABI_FIELD(tbm_model_t, E),
};

static const abi_field_t model_work_fields[] = {
    ABI_FIELD(tbm_model_work_t, aug),
    ABI_FIELD(tbm_model_work_t, ex),
    ABI_FIELD(tbm_model_work_t, m),
};

static const abi_field_t qp_cache_fields[] = {
    ABI_FIELD(tbm_qp_cache_t, n),
    ABI_FIELD(tbm_qp_cache_t, H),
    ABI_FIELD(tbm_qp_cache_t, lb),
    ABI_FIELD(tbm_qp_cache_t, ub),
    ABI_FIELD(tbm_qp_cache_t, step),
    ABI_FIELD(tbm_qp_cache_t, metric),
    ABI_FIELD(tbm_qp_cache_t, beta),
    ABI_FIELD(tbm_qp_cache_t, scaled),
    ABI_FIELD(tbm_qp_cache_t, L),
    ABI_FIELD(tbm_qp_cache_t, mu),
    ABI_FIELD(tbm_qp_cache_t, lambda_min),
    ABI_FIELD(tbm_qp_cache_t, lambda_max),
    ABI_FIELD(tbm_qp_cache_t, diam2),
    ABI_FIELD(tbm_qp_cache_t, accuracy),
    ABI_FIELD(tbm_qp_cache_t, bound_iterations),
    ABI_FIELD(tbm_qp_cache_t, online_t0),
    ABI_FIELD(tbm_qp_cache_t, online_growth),
    ABI_FIELD(tbm_qp_cache_t, kron_m),
    ABI_FIELD(tbm_qp_cache_t, kron_nb),
    ABI_FIELD(tbm_qp_cache_t, kron_bw),
    ABI_FIELD(tbm_qp_cache_t, kron_a),
    ABI_FIELD(tbm_qp_cache_t, kron_b),
    ABI_FIELD(tbm_qp_cache_t, metric_m),
    ABI_FIELD(tbm_qp_cache_t, pm_step),
    ABI_FIELD(tbm_qp_cache_t, pm_k),
    ABI_FIELD(tbm_qp_cache_t, pm_r),
    ABI_FIELD(tbm_qp_cache_t, pm_delta),
    ABI_FIELD(tbm_qp_cache_t, pm_gamma),
};

static const abi_field_t qp_work_fields[] = {
    ABI_FIELD(tbm_qp_work_t, y),
    ABI_FIELD(tbm_qp_work_t, z_prev),
    ABI_FIELD(tbm_qp_work_t, g),
};

static const abi_field_t qp_setup_work_fields[] = {
    ABI_FIELD(tbm_qp_setup_work_t, a),
};

static const abi_field_t qp_solution_fields[] = {
    ABI_FIELD(tbm_qp_solution_t, z),
    ABI_FIELD(tbm_qp_solution_t, residual),
    ABI_FIELD(tbm_qp_solution_t, iterations),
    ABI_FIELD(tbm_qp_solution_t, status),
};

static const abi_field_t agent_settings_fields[] = {
    ABI_FIELD(tbm_agent_settings_t, mode),
    ABI_FIELD(tbm_agent_settings_t, n_agents),
    ABI_FIELD(tbm_agent_settings_t, agent_of_motor),
    ABI_FIELD(tbm_agent_settings_t, Ts_s),
    ABI_FIELD(tbm_agent_settings_t, horizon),
    ABI_FIELD(tbm_agent_settings_t, n_blocks),
    ABI_FIELD(tbm_agent_settings_t, block_len),
    ABI_FIELD(tbm_agent_settings_t, q_track),
    ABI_FIELD(tbm_agent_settings_t, r_du),
    ABI_FIELD(tbm_agent_settings_t, w_share),
    ABI_FIELD(tbm_agent_settings_t, w_sync),
    ABI_FIELD(tbm_agent_settings_t, terminal_cost),
    ABI_FIELD(tbm_agent_settings_t, correction_gain),
    ABI_FIELD(tbm_agent_settings_t, correction_motor_side),
    ABI_FIELD(tbm_agent_settings_t, qp_accuracy),
    ABI_FIELD(tbm_agent_settings_t, qp_iterations),
    ABI_FIELD(tbm_agent_settings_t, qp_max_iterations),
    ABI_FIELD(tbm_agent_settings_t, qp_online),
    ABI_FIELD(tbm_agent_settings_t, max_iterations),
    ABI_FIELD(tbm_agent_settings_t, conv_tol_Nm),
    ABI_FIELD(tbm_agent_settings_t, seq_aggregate),
    ABI_FIELD(tbm_agent_settings_t, status_period),
    ABI_FIELD(tbm_agent_settings_t, plaus_samples),
    ABI_FIELD(tbm_agent_settings_t, plaus_omega_m_max_rad_s),
    ABI_FIELD(tbm_agent_settings_t, plaus_load_max_Nm),
    ABI_FIELD(tbm_agent_settings_t, plaus_rate_factor),
    ABI_FIELD(tbm_agent_settings_t, plaus_load_rise_s),
    ABI_FIELD(tbm_agent_settings_t, plaus_cross_tol_rad_s),
    ABI_FIELD(tbm_agent_settings_t, drives),
    ABI_FIELD(tbm_agent_settings_t, drive_node_id_base),
    ABI_FIELD(tbm_agent_settings_t, drive_rated_torque_mNm),
    ABI_FIELD(tbm_agent_settings_t, can_profile),
    ABI_FIELD(tbm_agent_settings_t, can_node_id),
    ABI_FIELD(tbm_agent_settings_t, can_supervisor_node_id),
    ABI_FIELD(tbm_agent_settings_t, can_heartbeat_ms),
    ABI_FIELD(tbm_agent_settings_t, can_base_trip),
    ABI_FIELD(tbm_agent_settings_t, can_base_sync),
    ABI_FIELD(tbm_agent_settings_t, can_base_meas),
    ABI_FIELD(tbm_agent_settings_t, can_base_config),
    ABI_FIELD(tbm_agent_settings_t, can_base_reset),
    ABI_FIELD(tbm_agent_settings_t, can_base_seq),
    ABI_FIELD(tbm_agent_settings_t, can_base_setpoint),
    ABI_FIELD(tbm_agent_settings_t, can_base_status),
    ABI_FIELD(tbm_agent_settings_t, can_base_fault),
};

static const abi_field_t meas_fields[] = {
    ABI_FIELD(tbm_meas_t, omega_p_rad_s),
    ABI_FIELD(tbm_meas_t, omega_m_rad_s),
    ABI_FIELD(tbm_meas_t, load_Nm),
    ABI_FIELD(tbm_meas_t, omega_ref_rad_s),
    ABI_FIELD(tbm_meas_t, drive_torque_Nm),
};

static const abi_field_t agent_solution_fields[] = {
    ABI_FIELD(tbm_agent_solution_t, z),
    ABI_FIELD(tbm_agent_solution_t, delta_Nm),
    ABI_FIELD(tbm_agent_solution_t, qp_residual),
    ABI_FIELD(tbm_agent_solution_t, qp_status),
    ABI_FIELD(tbm_agent_solution_t, qp_iterations),
    ABI_FIELD(tbm_agent_solution_t, y_err),
};

static const abi_field_t agent_fields[] = {
    ABI_FIELD(tbm_agent_t, settings),
    ABI_FIELD(tbm_agent_t, sol),
    ABI_FIELD(tbm_agent_t, cache),
    ABI_FIELD(tbm_agent_t, work),
};

static const abi_field_t plaus_fields[] = {
    ABI_FIELD(tbm_plaus_t, last),
    ABI_FIELD(tbm_plaus_t, cand),
    ABI_FIELD(tbm_plaus_t, held),
    ABI_FIELD(tbm_plaus_t, cand_ok),
    ABI_FIELD(tbm_plaus_t, last_cause),
    ABI_FIELD(tbm_plaus_t, rejected),
    ABI_FIELD(tbm_plaus_t, rejected_total),
    ABI_FIELD(tbm_plaus_t, fault_events),
    ABI_FIELD(tbm_plaus_t, fault),
    ABI_FIELD(tbm_plaus_t, fault_signal),
    ABI_FIELD(tbm_plaus_t, started),
};

static const abi_field_t superv_config_fields[] = {
    ABI_FIELD(tbm_superv_config_t, n_motors),
    ABI_FIELD(tbm_superv_config_t, T_N_Nm),
    ABI_FIELD(tbm_superv_config_t, T_max_Nm),
    ABI_FIELD(tbm_superv_config_t, overload_Nm),
    ABI_FIELD(tbm_superv_config_t, overload_time_us),
    ABI_FIELD(tbm_superv_config_t, omega_min_rad_s),
    ABI_FIELD(tbm_superv_config_t, omega_max_rad_s),
    ABI_FIELD(tbm_superv_config_t, overspeed_margin_rad_s),
};

static const abi_field_t superv_fields[] = {
    ABI_FIELD(tbm_superv_t, cause),
    ABI_FIELD(tbm_superv_t, at_us),
    ABI_FIELD(tbm_superv_t, over_us),
    ABI_FIELD(tbm_superv_t, tripped),
    ABI_FIELD(tbm_superv_t, trips),
    ABI_FIELD(tbm_superv_t, ref_clamped),
    ABI_FIELD(tbm_superv_t, violations),
};

static const abi_field_t agent_info_fields[] = {
    ABI_FIELD(tbm_agent_info_t, id),
    ABI_FIELD(tbm_agent_info_t, n_motors),
    ABI_FIELD(tbm_agent_info_t, n_agents),
    ABI_FIELD(tbm_agent_info_t, n_blocks),
    ABI_FIELD(tbm_agent_info_t, n_own),
    ABI_FIELD(tbm_agent_info_t, n_z),
    ABI_FIELD(tbm_agent_info_t, n_u),
    ABI_FIELD(tbm_agent_info_t, offset),
    ABI_FIELD(tbm_agent_info_t, n_x),
    ABI_FIELD(tbm_agent_info_t, n_p),
    ABI_FIELD(tbm_agent_info_t, own_motor),
    ABI_FIELD(tbm_agent_info_t, agent_offset),
    ABI_FIELD(tbm_agent_info_t, T_min_Nm),
    ABI_FIELD(tbm_agent_info_t, T_max_Nm),
    ABI_FIELD(tbm_agent_info_t, q),
    ABI_FIELD(tbm_agent_info_t, conv_tol_Nm),
    ABI_FIELD(tbm_agent_info_t, config_hash),
    ABI_FIELD(tbm_agent_info_t, Ts_us),
    ABI_FIELD(tbm_agent_info_t, L),
    ABI_FIELD(tbm_agent_info_t, mu),
    ABI_FIELD(tbm_agent_info_t, condition),
    ABI_FIELD(tbm_agent_info_t, bound_iterations),
    ABI_FIELD(tbm_agent_info_t, qp_iterations),
    ABI_FIELD(tbm_agent_info_t, certified),
};

static const abi_field_t coord_info_fields[] = {
    ABI_FIELD(tbm_coord_info_t, iterations_used),
    ABI_FIELD(tbm_coord_info_t, converged),
    ABI_FIELD(tbm_coord_info_t, conv_residual_Nm),
    ABI_FIELD(tbm_coord_info_t, qp_residual),
    ABI_FIELD(tbm_coord_info_t, qp_status),
    ABI_FIELD(tbm_coord_info_t, frames),
    ABI_FIELD(tbm_coord_info_t, faults),
    ABI_FIELD(tbm_coord_info_t, meas_saturated),
};

static const abi_field_t can_frame_fields[] = {
    ABI_FIELD(tbm_can_frame_t, id),
    ABI_FIELD(tbm_can_frame_t, len),
    ABI_FIELD(tbm_can_frame_t, fd),
    ABI_FIELD(tbm_can_frame_t, data),
};

static const abi_field_t proto_status_fields[] = {
    ABI_FIELD(tbm_status_t, mode),
    ABI_FIELD(tbm_status_t, iterations_used),
    ABI_FIELD(tbm_status_t, converged),
    ABI_FIELD(tbm_status_t, conv_residual_Nm),
    ABI_FIELD(tbm_status_t, qp_residual),
    ABI_FIELD(tbm_status_t, compute_us),
    ABI_FIELD(tbm_status_t, compute_count),
    ABI_FIELD(tbm_status_t, rejects),
    ABI_FIELD(tbm_status_t, timeouts),
    ABI_FIELD(tbm_status_t, substituted),
    ABI_FIELD(tbm_status_t, bus_errors),
    ABI_FIELD(tbm_status_t, faults),
    ABI_FIELD(tbm_status_t, saturated),
};

static const abi_field_t proto_msg_fields[] = {
    ABI_FIELD(tbm_msg_t, type),
    ABI_FIELD(tbm_msg_t, source),
    ABI_FIELD(tbm_msg_t, fd),
    ABI_FIELD(tbm_msg_t, sample),
    ABI_FIELD(tbm_msg_t, chunk),
    ABI_FIELD(tbm_msg_t, iteration),
    ABI_FIELD(tbm_msg_t, flags),
    ABI_FIELD(tbm_msg_t, n_values),
    ABI_FIELD(tbm_msg_t, values),
    ABI_FIELD(tbm_msg_t, code),
    ABI_FIELD(tbm_msg_t, detail),
    ABI_FIELD(tbm_msg_t, version),
    ABI_FIELD(tbm_msg_t, hash),
    ABI_FIELD(tbm_msg_t, status),
};

static const abi_field_t idplan_fields[] = {
    ABI_FIELD(tbm_idplan_t, base),
    ABI_FIELD(tbm_idplan_t, fd_offset),
    ABI_FIELD(tbm_idplan_t, profile),
    ABI_FIELD(tbm_idplan_t, kind),
    ABI_FIELD(tbm_idplan_t, node_id),
    ABI_FIELD(tbm_idplan_t, supervisor_node_id),
    ABI_FIELD(tbm_idplan_t, n_agents),
    ABI_FIELD(tbm_idplan_t, heartbeat_ms),
    ABI_FIELD(tbm_idplan_t, drive_node_id),
    ABI_FIELD(tbm_idplan_t, n_drives),
};

static const abi_field_t proto_tx_fields[] = {
    ABI_FIELD(tbm_proto_tx_t, plan),
    ABI_FIELD(tbm_proto_tx_t, counter),
    ABI_FIELD(tbm_proto_tx_t, saturated),
};

static const abi_field_t proto_rx_fields[] = {
    ABI_FIELD(tbm_proto_rx_t, plan),
    ABI_FIELD(tbm_proto_rx_t, last_counter),
    ABI_FIELD(tbm_proto_rx_t, rejects),
    ABI_FIELD(tbm_proto_rx_t, sync_any),
    ABI_FIELD(tbm_proto_rx_t, sync_confirm),
    ABI_FIELD(tbm_proto_rx_t, sync_candidate),
};

static const abi_field_t meas_asm_fields[] = {
    ABI_FIELD(tbm_meas_asm_t, sample_lo),
    ABI_FIELD(tbm_meas_asm_t, fd),
    ABI_FIELD(tbm_meas_asm_t, n_motors),
    ABI_FIELD(tbm_meas_asm_t, have),
    ABI_FIELD(tbm_meas_asm_t, need),
    ABI_FIELD(tbm_meas_asm_t, meas),
};

static const abi_field_t bus_settings_fields[] = {
    ABI_FIELD(tbm_bus_settings_t, kind),
    ABI_FIELD(tbm_bus_settings_t, meas_timeout_us),
    ABI_FIELD(tbm_bus_settings_t, step_timeout_us),
    ABI_FIELD(tbm_bus_settings_t, sync_period_us),
    ABI_FIELD(tbm_bus_settings_t, sync_watchdog),
    ABI_FIELD(tbm_bus_settings_t, stop_time_us),
};

static const abi_field_t cia402_drive_fields[] = {
    ABI_FIELD(tbm_cia402_drive_t, node_id),
    ABI_FIELD(tbm_cia402_drive_t, rated_Nm),
    ABI_FIELD(tbm_cia402_drive_t, lo_pm),
    ABI_FIELD(tbm_cia402_drive_t, hi_pm),
    ABI_FIELD(tbm_cia402_drive_t, state),
    ABI_FIELD(tbm_cia402_drive_t, statusword),
    ABI_FIELD(tbm_cia402_drive_t, controlword),
    ABI_FIELD(tbm_cia402_drive_t, torque_pm),
    ABI_FIELD(tbm_cia402_drive_t, velocity),
    ABI_FIELD(tbm_cia402_drive_t, have_tpdo),
    ABI_FIELD(tbm_cia402_drive_t, age),
    ABI_FIELD(tbm_cia402_drive_t, fault_reason),
    ABI_FIELD(tbm_cia402_drive_t, fault_active),
    ABI_FIELD(tbm_cia402_drive_t, resets_left),
    ABI_FIELD(tbm_cia402_drive_t, fault_new),
    ABI_FIELD(tbm_cia402_drive_t, faults),
    ABI_FIELD(tbm_cia402_drive_t, resets),
    ABI_FIELD(tbm_cia402_drive_t, target_pm_sent),
    ABI_FIELD(tbm_cia402_drive_t, refused),
    ABI_FIELD(tbm_cia402_drive_t, nonfinite),
    ABI_FIELD(tbm_cia402_drive_t, saturated),
};

static const struct {
    const abi_field_t *fields;
    int count;
} abi_fields[TBM_ABI_STRUCT_COUNT_] = {
    {motor_params_fields, (int)(sizeof(motor_params_fields) / sizeof(motor_params_fields[0]))},
    {params_fields, (int)(sizeof(params_fields) / sizeof(params_fields[0]))},
    {model_fields, (int)(sizeof(model_fields) / sizeof(model_fields[0]))},
    {model_work_fields, (int)(sizeof(model_work_fields) / sizeof(model_work_fields[0]))},
    {qp_cache_fields, (int)(sizeof(qp_cache_fields) / sizeof(qp_cache_fields[0]))},
    {qp_work_fields, (int)(sizeof(qp_work_fields) / sizeof(qp_work_fields[0]))},
    {qp_setup_work_fields, (int)(sizeof(qp_setup_work_fields) / sizeof(qp_setup_work_fields[0]))},
    {qp_solution_fields, (int)(sizeof(qp_solution_fields) / sizeof(qp_solution_fields[0]))},
    {agent_settings_fields, (int)(sizeof(agent_settings_fields) / sizeof(agent_settings_fields[0]))},
    {meas_fields, (int)(sizeof(meas_fields) / sizeof(meas_fields[0]))},
    {agent_solution_fields, (int)(sizeof(agent_solution_fields) / sizeof(agent_solution_fields[0]))},
    {agent_fields, (int)(sizeof(agent_fields) / sizeof(agent_fields[0]))},
    {NULL, 0},
    {plaus_fields, (int)(sizeof(plaus_fields) / sizeof(plaus_fields[0]))},
    {superv_config_fields, (int)(sizeof(superv_config_fields) / sizeof(superv_config_fields[0]))},
    {superv_fields, (int)(sizeof(superv_fields) / sizeof(superv_fields[0]))},
    {agent_info_fields, (int)(sizeof(agent_info_fields) / sizeof(agent_info_fields[0]))},
    {NULL, 0},
    {NULL, 0},
    {coord_info_fields, (int)(sizeof(coord_info_fields) / sizeof(coord_info_fields[0]))},
    {can_frame_fields, (int)(sizeof(can_frame_fields) / sizeof(can_frame_fields[0]))},
    {proto_status_fields, (int)(sizeof(proto_status_fields) / sizeof(proto_status_fields[0]))},
    {proto_msg_fields, (int)(sizeof(proto_msg_fields) / sizeof(proto_msg_fields[0]))},
    {idplan_fields, (int)(sizeof(idplan_fields) / sizeof(idplan_fields[0]))},
    {proto_tx_fields, (int)(sizeof(proto_tx_fields) / sizeof(proto_tx_fields[0]))},
    {proto_rx_fields, (int)(sizeof(proto_rx_fields) / sizeof(proto_rx_fields[0]))},
    {meas_asm_fields, (int)(sizeof(meas_asm_fields) / sizeof(meas_asm_fields[0]))},
    {NULL, 0},
    {bus_settings_fields, (int)(sizeof(bus_settings_fields) / sizeof(bus_settings_fields[0]))},
    {cia402_drive_fields, (int)(sizeof(cia402_drive_fields) / sizeof(cia402_drive_fields[0]))},
};

int tbm_abi_field_count(tbm_abi_struct_t which)
{
    if ((unsigned)which >= (unsigned)TBM_ABI_STRUCT_COUNT_) {
        return 0;
    }
    return abi_fields[which].count;
}

tbm_err_t tbm_abi_field(tbm_abi_struct_t which, int index, const char **name, size_t *offset, size_t *size)
{
    const abi_field_t *f;
    if (name == NULL || offset == NULL || size == NULL) {
        return TBM_ERR_NULL;
    }
    if (index < 0 || index >= tbm_abi_field_count(which)) {
        return TBM_ERR_SIZE;
    }
    f = &abi_fields[which].fields[index];
    *name = f->name;
    *offset = f->offset;
    *size = f->size;
    return TBM_OK;
}
