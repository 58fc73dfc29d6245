# SPDX-License-Identifier: Apache-2.0
"""The schema of the controller for the rig.

Generated from firmware/schema/tbm.toml by tools/gen_schema.py: do not edit.

Enums (names in the C order; a value's Python name is its C name without the prefix, in lower
case), limits, flags, the controller settings and the ctypes declarations of the public
structs (as data: tbmhil.native builds and checks them). The overridable maxima (MAX_*_DEFAULT)
are the defaults of a build: take a loaded build's from the library (tbm_abi_limit).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

Dim = Callable[[Mapping[str, int]], int]


@dataclass(frozen=True)
class Setting:
    """One controller setting (tbm_setting_t): name, type, default, range, unit and help."""

    name: str
    type: str                  # int, double, bool, list
    default: float | tuple[int, ...]
    min: float
    max: float                 # inf: none
    min_open: bool
    max_open: bool
    bus_max: float             # what a bus node accepts (<= max)
    max_limit: str             # the ABI limit max is (a build's value: tbm_abi_limit), or ""
    unit: str
    help: str
    range: str                 # the range for people, with the default limits


@dataclass(frozen=True)
class Field:
    """A struct member: kind (int, double, real, uint8, uint16, uint32, uint64, long, enum, pointer, opaque,
    struct), the member struct's ABI id (kind struct) and the array sizes (outermost first)."""

    name: str
    kind: str
    struct: str
    dims: tuple[Dim, ...]


@dataclass(frozen=True)
class Struct:
    """A public struct: its C name, the binding's class name, opaque (storage only) or its members."""

    c: str
    py: str
    opaque: bool
    fields: tuple[Field, ...]


# ---- enums (C order) ----
# tbm_err_t
ERR_NAMES: tuple[str, ...] = (
    'ok',
    'null',
    'size',
    'param',
    'sample_time',
    'horizon',
    'partition',
    'weight',
    'limits',
    'not_convex',
    'numeric',
    'state',
    'mode',
    'setting',
    'config',
    'timing',
)
# tbm_mode_t
MODE_NAMES: tuple[str, ...] = (
    'sequential',
    'parallel',
    'decentralized',
    'centralized',
)
# tbm_agent_state_t
AGENT_STATE_NAMES: tuple[str, ...] = (
    'none',
    'built',
    'ready',
    'in_sample',
)
# tbm_qp_status_t
QP_STATUS_NAMES: tuple[str, ...] = (
    'certified',
    'uncertified',
    'nonfinite',
)
# tbm_bus_kind_t
BUS_KIND_NAMES: tuple[str, ...] = (
    'classic',
    'fd',
)
# tbm_msg_type_t
MSG_TYPE_NAMES: tuple[str, ...] = (
    'none',
    'trip',
    'fault',
    'sync',
    'meas',
    'seq',
    'setpoint',
    'status',
    'config',
    'reset',
)
# tbm_rx_class_t
RX_CLASS_NAMES: tuple[str, ...] = (
    'ok',
    'bad_crc',
    'bad_counter',
    'unknown_id',
    'bad_length',
    'past_sample',
    'stale_counter',
    'bad_fd',
)
# tbm_fault_t
FAULT_NAMES: tuple[str, ...] = (
    'none',
    'meas_timeout',
    'upstream_timeout',
    'qp_nonfinite',
    'bus_error',
    'rejects',
    'config',
    'supervisor',
    'sync_timeout',
    'agent_silent',
    'trip_latched',
    'node_error',
    'plausibility',
    'drive',
    'drive_torque',
)
# tbm_reset_reason_t
RESET_REASON_NAMES: tuple[str, ...] = (
    'none',
    'operator',
    'cause_cleared',
    'test',
)
# tbm_trip_cause_t
TRIP_CAUSE_NAMES: tuple[str, ...] = (
    'none',
    'overload',
    'peak',
    'overspeed',
    'drive_fault',
)
# tbm_bus_state_t
BUS_STATE_NAMES: tuple[str, ...] = (
    'idle',
    'meas',
    'wait_upstream',
    'wait_round',
)
# tbm_bus_stop_t
BUS_STOP_NAMES: tuple[str, ...] = (
    'none',
    'sync_loss',
    'trip',
    'bus_off',
)
# tbm_bus_config_t
BUS_CONFIG_NAMES: tuple[str, ...] = (
    'unknown',
    'ok',
    'mismatch',
)
# tbm_nmt_state_t
NMT_STATE_NAMES: tuple[str, ...] = (
    'initialising',
    'pre_operational',
    'operational',
    'stopped',
)
# tbm_can_profile_t
CAN_PROFILE_NAMES: tuple[str, ...] = (
    'canopen',
    'legacy',
)
# tbm_co_frame_t
CO_FRAME_NAMES: tuple[str, ...] = (
    'none',
    'nmt',
    'sync',
    'emcy',
    'heartbeat',
)
# tbm_setting_type_t
SETTING_TYPE_NAMES: tuple[str, ...] = (
    'int',
    'double',
    'bool',
    'list',
)
# tbm_drives_t
DRIVES_NAMES: tuple[str, ...] = (
    'native',
    'cia402',
)
# tbm_cia402_state_t
CIA402_STATE_NAMES: tuple[str, ...] = (
    'unknown',
    'not_ready',
    'switch_on_disabled',
    'ready',
    'switched_on',
    'operation_enabled',
    'quick_stop',
    'fault_reaction',
    'fault',
)
# tbm_cia402_fault_t
CIA402_FAULT_NAMES: tuple[str, ...] = (
    'none',
    'statusword',
    'silent',
    'dropped',
)

# CiA 301 EMCY (error code, error register) of each fault code, in the C order
FAULT_EMCY: tuple[tuple[int, int], ...] = (
    (0x0000, 0x00),  # NONE
    (0x8250, 0x11),  # MEAS_TIMEOUT
    (0x8250, 0x11),  # UPSTREAM_TIMEOUT
    (0x6100, 0x01),  # QP_NONFINITE
    (0x8100, 0x11),  # BUS_ERROR
    (0x8200, 0x11),  # REJECTS
    (0x6300, 0x01),  # CONFIG
    (0x9000, 0x01),  # SUPERVISOR
    (0x8100, 0x11),  # SYNC_TIMEOUT
    (0x8130, 0x11),  # AGENT_SILENT
    (0x9000, 0x01),  # TRIP_LATCHED
    (0x6000, 0x01),  # NODE_ERROR
    (0xFF00, 0x81),  # PLAUSIBILITY
    (0x5000, 0x01),  # DRIVE
    (0x8311, 0x01),  # DRIVE_TORQUE
)

# ---- limits (the overridable maxima: defaults) ----
MAX_MOTORS_DEFAULT = 32
MAX_AGENTS_DEFAULT = 32
MAX_BLOCKS_DEFAULT = 16
MAX_NZ_DEFAULT = 64
MAX_HORIZON_DEFAULT = 1000
PROTO_VERSION = 4
PROTO_CONFIG_PERIOD = 100
BUS_MAX_AGENTS = 16
PROTO_SUPERVISOR = 255
CAN_MAX_LEN = 64
PROTO_VALUES_CLASSIC = 2
PROTO_VALUES_FD = 30
PROTO_STATUS_PAGES = 6
PROTO_STATUS_ROTATION = 5
PROTO_MAX_ITERATIONS = 15
PROTO_SEQ_MAX_CHUNKS = 32
CANOPEN_BASE_TRIP = 384
CANOPEN_BASE_FAULT = 384
CANOPEN_BASE_CONFIG = 512
CANOPEN_BASE_SYNC = 640
CANOPEN_BASE_SETPOINT = 640
CANOPEN_BASE_MEAS = 768
CANOPEN_BASE_SEQ = 896
CANOPEN_BASE_RESET = 896
CANOPEN_BASE_STATUS = 1152
CANOPEN_SUPERVISOR_NODE_DEFAULT = 1
CANOPEN_NODE_DEFAULT = 2
CANOPEN_HEARTBEAT_DEFAULT_MS = 100
BUS_TIMEOUT_MIN_US = 1
BUS_TIMEOUT_MAX_US = 60000000
PROTO_SYNC_MAX_GAP = 16
PROTO_SYNC_CONFIRM = 3
BUS_SYNC_WATCHDOG_DEFAULT = 3
BUS_SYNC_WATCHDOG_MAX = 1000
BUS_STOP_TIME_DEFAULT_US = 1000000
BUS_SILENT_SAMPLES = 2
CIA402_RPDO1_BASE = 512
CIA402_RPDO_CONTROLWORD_BYTE = 0
CIA402_RPDO_TARGET_TORQUE_BYTE = 2
CIA402_RPDO_MODE_BYTE = 4
CIA402_MODE_CST = 10
CIA402_RPDO_LEN = 5
CIA402_TPDO1_BASE = 384
CIA402_TPDO_STATUSWORD_BYTE = 0
CIA402_TPDO_TORQUE_BYTE = 2
CIA402_TPDO_VELOCITY_BYTE = 4
CIA402_TPDO_VELOCITY_PER_UNIT = 1000
CIA402_TPDO_LEN = 8

# ---- flags ----
SEQ_FLAG_CONVERGED = 0x20
SEQ_FLAG_SUBSTITUTED = 0x40
SEQ_FLAG_FINAL = 0x80
SYNC_FLAG_RESET = 0x1

# ---- ABI (tbm_abi_struct_t, tbm_abi_limit_t order) ----
ABI_STRUCTS: tuple[str, ...] = (
    'motor_params',
    'params',
    'model',
    'model_work',
    'qp_cache',
    'qp_work',
    'qp_setup_work',
    'qp_solution',
    'agent_settings',
    'meas',
    'agent_solution',
    'agent',
    'agent_build',
    'plaus',
    'superv_config',
    'superv',
    'agent_info',
    'agent_cache_mem',
    'coord',
    'coord_info',
    'can_frame',
    'proto_status',
    'proto_msg',
    'idplan',
    'proto_tx',
    'proto_rx',
    'meas_asm',
    'bus_node',
    'bus_settings',
    'cia402_drive',
)
ABI_LIMITS: tuple[str, ...] = (
    'real_size',
    'max_motors',
    'max_agents',
    'max_blocks',
    'max_nz',
    'max_horizon',
    'max_nx',
    'max_ny',
    'max_nu',
    'max_np',
    'plaus_max_signals',
    'model_aug_max',
    'version',
    'proto_values_classic',
    'proto_values_fd',
    'proto_status_pages',
    'bus_max_agents',
    'proto_version',
    'proto_config_period',
    'proto_max_iterations',
    'can_max_len',
    'bus_timeout_min_us',
    'bus_timeout_max_us',
    'setting_count',
    'err_count',
    'mode_count',
    'agent_state_count',
    'qp_status_count',
    'msg_type_count',
    'rx_class_count',
    'fault_code_count',
    'reset_reason_count',
    'trip_cause_count',
    'bus_state_count',
    'bus_stop_count',
    'bus_config_count',
    'nmt_state_count',
    'can_profile_count',
    'co_frame_count',
    'setting_type_count',
    'drives_count',
    'cia402_state_count',
    'cia402_fault_count',
)

# ---- controller settings (tbm_schema_setting order) ----
SETTINGS: tuple[Setting, ...] = (
    Setting('Ts_s', 'double', default=0.01,
            min=0.001, max=0.1, min_open=False, max_open=False, bus_max=0.1, max_limit='',
            unit='s', range='0.001..0.1',
            help='sample time, s'),
    Setting('horizon', 'int', default=300.0,
            min=1.0, max=1000.0, min_open=False, max_open=False, bus_max=1000.0, max_limit='max_horizon',
            unit='samples', range='1..1000',
            help='prediction horizon Hp, samples (the blocks, unless set, follow it: tbm_settings_default_blocks)'),
    Setting('block_len', 'list', default=(1, 2, 4, 8, 16, 32, 48, 64, 64, 61),
            min=1.0, max=1000.0, min_open=False, max_open=False, bus_max=1000.0, max_limit='max_horizon',
            unit='samples', range='1..1000',
            help='input blocks, samples each, comma-separated (sets the number of blocks N); sum <= horizon'),
    Setting('q_track', 'double', default=1.0,
            min=0.0, max=float("inf"), min_open=False, max_open=False, bus_max=float("inf"), max_limit='',
            unit='1/(rad/s)^2', range='>= 0',
            help='tracking weight Qy, per (rad/s)^2'),
    Setting('r_du', 'double', default=10.0,
            min=0.0, max=float("inf"), min_open=False, max_open=False, bus_max=float("inf"), max_limit='',
            unit='1/(scaled torque)^2', range='>= 0',
            help='input-move weight R, per (scaled torque)^2'),
    Setting('w_share', 'double', default=1.0,
            min=0.0, max=float("inf"), min_open=False, max_open=False, bus_max=float("inf"), max_limit='',
            unit='1/(scaled torque)^2', range='>= 0',
            help='torque-sharing weight (0: off)'),
    Setting('w_sync', 'double', default=0.0,
            min=0.0, max=float("inf"), min_open=False, max_open=False, bus_max=float("inf"), max_limit='',
            unit='1/(rad/s)^2', range='>= 0',
            help='motor-speed sync weight, per (rad/s)^2 (0: off)'),
    Setting('terminal_cost', 'bool', default=0.0,
            min=0.0, max=1.0, min_open=False, max_open=False, bus_max=1.0, max_limit='',
            unit='', range='0..1',
            help='Riccati terminal cost (0/1)'),
    Setting('correction_gain', 'double', default=1.0,
            min=0.0, max=1.0, min_open=False, max_open=False, bus_max=1.0, max_limit='',
            unit='', range='0..1',
            help='output-error correction gain'),
    Setting('correction_motor_side', 'double', default=1.0,
            min=0.0, max=1.0, min_open=False, max_open=False, bus_max=1.0, max_limit='',
            unit='', range='0..1',
            help='weight of the motor-side cutterhead-speed estimate'),
    Setting('qp_accuracy', 'double', default=0.0001,
            min=0.0, max=1.0, min_open=True, max_open=True, bus_max=1.0, max_limit='',
            unit='', range='(0, 1)',
            help='QP accuracy eps (relative), 0 < eps < 1'),
    Setting('qp_iterations', 'int', default=0.0,
            min=0.0, max=2147483647.0, min_open=False, max_open=False, bus_max=2147483647.0, max_limit='',
            unit='', range='>= 0',
            help='fixed QP iterations (0: the bound of qp_accuracy)'),
    Setting('qp_max_iterations', 'int', default=1000.0,
            min=0.0, max=2147483647.0, min_open=False, max_open=False, bus_max=2147483647.0, max_limit='',
            unit='', range='>= 0',
            help='cap of the bound when qp_iterations = 0 (then >= 1)'),
    Setting('qp_online', 'bool', default=0.0,
            min=0.0, max=1.0, min_open=False, max_open=False, bus_max=1.0, max_limit='',
            unit='', range='0..1',
            help='stop each solve at the count its warm start certifies for qp_accuracy, at most the bound (0/1)'),
    Setting('max_iterations', 'int', default=3.0,
            min=1.0, max=2147483647.0, min_open=False, max_open=False, bus_max=15.0, max_limit='',
            unit='', range='>= 1',
            help='p_max, coordination iterations (same as --iterations)'),
    Setting('conv_tol_Nm', 'double', default=0.1,
            min=0.0, max=float("inf"), min_open=False, max_open=False, bus_max=float("inf"), max_limit='',
            unit='N m', range='>= 0',
            help='convergence tolerance eps, N m'),
    Setting('seq_aggregate', 'bool', default=0.0,
            min=0.0, max=1.0, min_open=False, max_open=False, bus_max=1.0, max_limit='',
            unit='', range='0..1',
            help='SEQ frames carry the first block per motor and block means after it (0/1; equal motors only)'),
    Setting('status_period', 'int', default=1.0,
            min=1.0, max=100.0, min_open=False, max_open=False, bus_max=100.0, max_limit='',
            unit='samples', range='1..100',
            help='samples between two STATUS pages of an agent (1: a page every sample)'),
    Setting('plaus_samples', 'int', default=3.0,
            min=1.0, max=1000.0, min_open=False, max_open=False, bus_max=1000.0, max_limit='',
            unit='samples', range='1..1000',
            help='implausible samples of one signal in a row that raise the plausibility fault (k)'),
    Setting('plaus_omega_m_max_rad_s', 'double', default=14.0,
            min=0.0, max=float("inf"), min_open=True, max_open=False, bus_max=float("inf"), max_limit='',
            unit='rad/s', range='> 0',
            help="range of omega_m, |omega_m| <= this (omega_p,i: i_m,i times it); default twice the design's 7 rad/s"),
    Setting('plaus_load_max_Nm', 'double', default=0.0,
            min=0.0, max=float("inf"), min_open=False, max_open=False, bus_max=float("inf"), max_limit='',
            unit='N m', range='>= 0',
            help='range of the load, |T_L| <= this; 0: twice the load all drives hold at T_max'),
    Setting('plaus_rate_factor', 'double', default=4.0,
            min=1.0, max=float("inf"), min_open=False, max_open=False, bus_max=float("inf"), max_limit='',
            unit='', range='>= 1',
            help="margin on the speeds' rate bound (full torque against the largest load on the rigid machine)"),
    Setting('plaus_load_rise_s', 'double', default=0.05,
            min=0.0, max=float("inf"), min_open=True, max_open=False, bus_max=float("inf"), max_limit='',
            unit='s', range='> 0',
            help='the fastest a load can sweep its whole range (its rate bound: plaus_load_max over this)'),
    Setting('plaus_cross_tol_rad_s', 'double', default=1.0,
            min=0.0, max=float("inf"), min_open=True, max_open=False, bus_max=float("inf"), max_limit='',
            unit='rad/s', range='> 0',
            help="|omega_m - mean omega_p,i / i_m,i| allowed (and omega_m's ripple per sample): the gear-mesh ripple"),
    Setting('drives', 'int', default=0.0,
            min=0.0, max=1.0, min_open=False, max_open=False, bus_max=1.0, max_limit='',
            unit='', range='0..1',
            help='drive protocol: 0 native (SETPOINT frames), 1 cia402 (RPDO1/TPDO1 per motor)'),
    Setting('drive_node_id_base', 'int', default=32.0,
            min=1.0, max=127.0, min_open=False, max_open=False, bus_max=127.0, max_limit='',
            unit='', range='1..127',
            help="CANopen node-ID of motor 1's CiA 402 drive; motor i has base + i - 1 (at most 127)"),
    Setting('drive_rated_torque_mNm', 'int', default=0.0,
            min=0.0, max=2147483647.0, min_open=False, max_open=False, bus_max=2147483647.0, max_limit='',
            unit='mN m', range='>= 0',
            help='rated torque T_N of every motor as CiA 402 0x6076, mN m; 0: 1875000 (T_N of the design)'),
    Setting('can_profile', 'int', default=0.0,
            min=0.0, max=1.0, min_open=False, max_open=False, bus_max=1.0, max_limit='',
            unit='', range='0..1',
            help='identifier plan: 0 canopen (CiA 301 nodes), 1 legacy (protocol v2)'),
    Setting('can_node_id', 'int', default=2.0,
            min=1.0, max=127.0, min_open=False, max_open=False, bus_max=127.0, max_limit='',
            unit='', range='1..127',
            help='CANopen node-ID N of agent 0; agent a is N + a (<= 127)'),
    Setting('can_supervisor_node_id', 'int', default=1.0,
            min=1.0, max=127.0, min_open=False, max_open=False, bus_max=127.0, max_limit='',
            unit='', range='1..127',
            help="CANopen node-ID S of the supervisor's PDOs"),
    Setting('can_heartbeat_ms', 'int', default=100.0,
            min=0.0, max=65535.0, min_open=False, max_open=False, bus_max=65535.0, max_limit='',
            unit='ms', range='0..65535',
            help='CANopen heartbeat producer time, ms (0: none; not hashed)'),
    Setting('can_base_trip', 'int', default=0.0,
            min=0.0, max=2047.0, min_open=False, max_open=False, bus_max=2047.0, max_limit='',
            unit='', range='0..2047',
            help="id base, 0: the profile's: TRIP of the supervisor (canopen 0x180 + S; legacy 0x010)"),
    Setting('can_base_sync', 'int', default=0.0,
            min=0.0, max=2047.0, min_open=False, max_open=False, bus_max=2047.0, max_limit='',
            unit='', range='0..2047',
            help="id base, 0: the profile's: the sample message SYNC (canopen 0x280 + S; legacy 0x080)"),
    Setting('can_base_meas', 'int', default=0.0,
            min=0.0, max=2047.0, min_open=False, max_open=False, bus_max=2047.0, max_limit='',
            unit='', range='0..2047',
            help="id base, 0: the profile's: MEAS (canopen 0x300 + S; legacy 0x180, FD 0x1C0)"),
    Setting('can_base_config', 'int', default=0.0,
            min=0.0, max=2047.0, min_open=False, max_open=False, bus_max=2047.0, max_limit='',
            unit='', range='0..2047',
            help="id base, 0: the profile's: CONFIG (canopen 0x200 + S; legacy 0x07F)"),
    Setting('can_base_reset', 'int', default=0.0,
            min=0.0, max=2047.0, min_open=False, max_open=False, bus_max=2047.0, max_limit='',
            unit='', range='0..2047',
            help="id base, 0: the profile's: RESET (canopen 0x380 + S; legacy 0x021)"),
    Setting('can_base_seq', 'int', default=0.0,
            min=0.0, max=2047.0, min_open=False, max_open=False, bus_max=2047.0, max_limit='',
            unit='', range='0..2047',
            help="id base, 0: the profile's: SEQ of agent a (canopen 0x380 + N; legacy 0x200 + a, FD 0x240 + a)"),
    Setting('can_base_setpoint', 'int', default=0.0,
            min=0.0, max=2047.0, min_open=False, max_open=False, bus_max=2047.0, max_limit='',
            unit='', range='0..2047',
            help="id base, 0: the profile's: SETPOINT of agent a (canopen 0x280 + N; legacy 0x100 + a, FD 0x140 + a)"),
    Setting('can_base_status', 'int', default=0.0,
            min=0.0, max=2047.0, min_open=False, max_open=False, bus_max=2047.0, max_limit='',
            unit='', range='0..2047',
            help="id base, 0: the profile's: STATUS of agent a (canopen 0x480 + N; legacy 0x600 + a)"),
    Setting('can_base_fault', 'int', default=0.0,
            min=0.0, max=2047.0, min_open=False, max_open=False, bus_max=2047.0, max_limit='',
            unit='', range='0..2047',
            help="id base, 0: the profile's: FAULT of agent a (canopen 0x180 + N; legacy 0x011 + a)"),
)

# ---- what a build must agree on: the fixed limits and the enum counts (tbm_abi_limit) ----
ABI_FIXED: dict[str, int] = {
    'proto_values_classic': 2,
    'proto_values_fd': 30,
    'proto_status_pages': 6,
    'bus_max_agents': 16,
    'proto_version': 4,
    'proto_config_period': 100,
    'proto_max_iterations': 15,
    'can_max_len': 64,
    'bus_timeout_min_us': 1,
    'bus_timeout_max_us': 60000000,
    'setting_count': 40,
    'err_count': 16,
    'mode_count': 4,
    'agent_state_count': 4,
    'qp_status_count': 3,
    'msg_type_count': 10,
    'rx_class_count': 8,
    'fault_code_count': 15,
    'reset_reason_count': 4,
    'trip_cause_count': 5,
    'bus_state_count': 4,
    'bus_stop_count': 4,
    'bus_config_count': 3,
    'nmt_state_count': 4,
    'can_profile_count': 2,
    'co_frame_count': 5,
    'setting_type_count': 4,
    'drives_count': 2,
    'cia402_state_count': 9,
    'cia402_fault_count': 4,
}

# ---- STATUS page signals of the DBC -> tbm_status_t members ("rejects.<rx class>") ----
STATUS_SIGNALS: dict[str, str] = {
    'Mode': 'mode',
    'Converged': 'converged',
    'Iterations': 'iterations_used',
    'ConvResidual': 'conv_residual_Nm',
    'QpResidual': 'qp_residual',
    'ComputeTime': 'compute_us',
    'RejCrc': 'rejects.bad_crc',
    'RejRepeated': 'rejects.bad_counter',
    'RejStale': 'rejects.stale_counter',
    'RejUnknownId': 'rejects.unknown_id',
    'RejLength': 'rejects.bad_length',
    'RejFd': 'rejects.bad_fd',
    'RejPastSample': 'rejects.past_sample',
    'Faults': 'faults',
    'Timeouts': 'timeouts',
    'Substituted': 'substituted',
    'BusErrors': 'bus_errors',
    'Saturated': 'saturated',
    'ComputeCount': 'compute_count',
}

# ---- the public structs, from their header definitions ----
STRUCTS: dict[str, Struct] = {
    'motor_params': Struct('tbm_motor_params_t', 'MotorParams', False, (
        Field('q', 'double', '', ()),
        Field('J_d', 'double', '', ()),
        Field('b_d', 'double', '', ()),
        Field('J_c', 'double', '', ()),
        Field('b_c', 'double', '', ()),
        Field('r_i', 'double', '', ()),
        Field('k_t', 'double', '', ()),
        Field('c_t', 'double', '', ()),
        Field('T_min_Nm', 'double', '', ()),
        Field('T_max_Nm', 'double', '', ()),
    )),
    'params': Struct('tbm_params_t', 'Params', False, (
        Field('n_motors', 'int', '', ()),
        Field('J_m', 'double', '', ()),
        Field('b_m', 'double', '', ()),
        Field('r_m', 'double', '', ()),
        Field('motor', 'struct', 'motor_params', (lambda L: L["max_motors"],)),
    )),
    'model': Struct('tbm_model_t', 'Model', False, (
        Field('n_motors', 'int', '', ()),
        Field('n_x', 'int', '', ()),
        Field('Ts_s', 'double', '', ()),
        Field('i_m', 'double', '', (lambda L: L["max_motors"],)),
        Field('Ac', 'double', '', (lambda L: L["max_nx"] * L["max_nx"],)),
        Field('Bc', 'double', '', (lambda L: L["max_nx"] * L["max_motors"],)),
        Field('Ec', 'double', '', (lambda L: L["max_nx"],)),
        Field('A', 'double', '', (lambda L: L["max_nx"] * L["max_nx"],)),
        Field('B', 'double', '', (lambda L: L["max_nx"] * L["max_motors"],)),
        Field('E', 'double', '', (lambda L: L["max_nx"],)),
    )),
    'model_work': Struct('tbm_model_work_t', 'ModelWork', False, (
        Field('aug', 'double', '', (lambda L: L["model_aug_max"] * L["model_aug_max"],)),
        Field('ex', 'double', '', (lambda L: L["model_aug_max"] * L["model_aug_max"],)),
        Field('m', 'double', '', (lambda L: 3, lambda L: L["model_aug_max"] * L["model_aug_max"],)),
    )),
    'qp_cache': Struct('tbm_qp_cache_t', 'QPCache', False, (
        Field('n', 'int', '', ()),
        Field('H', 'real', '', (lambda L: L["max_nz"] * L["max_nz"],)),
        Field('lb', 'real', '', (lambda L: L["max_nz"],)),
        Field('ub', 'real', '', (lambda L: L["max_nz"],)),
        Field('step', 'real', '', (lambda L: L["max_nz"],)),
        Field('metric', 'real', '', (lambda L: L["max_nz"],)),
        Field('beta', 'real', '', ()),
        Field('scaled', 'int', '', ()),
        Field('L', 'double', '', ()),
        Field('mu', 'double', '', ()),
        Field('lambda_min', 'double', '', ()),
        Field('lambda_max', 'double', '', ()),
        Field('diam2', 'double', '', ()),
        Field('accuracy', 'double', '', ()),
        Field('bound_iterations', 'int', '', ()),
        Field('online_t0', 'real', '', ()),
        Field('online_growth', 'real', '', ()),
        Field('kron_m', 'int', '', ()),
        Field('kron_nb', 'int', '', ()),
        Field('kron_bw', 'int', '', ()),
        Field('kron_a', 'real', '', (lambda L: L["max_blocks"] * L["max_blocks"],)),
        Field('kron_b', 'real', '', (lambda L: L["max_blocks"] * L["max_blocks"],)),
        Field('metric_m', 'int', '', ()),
        Field('pm_step', 'real', '', (lambda L: L["max_blocks"],)),
        Field('pm_k', 'real', '', (lambda L: L["max_blocks"],)),
        Field('pm_r', 'real', '', (lambda L: L["max_blocks"],)),
        Field('pm_delta', 'real', '', (lambda L: L["max_blocks"],)),
        Field('pm_gamma', 'real', '', (lambda L: L["max_blocks"],)),
    )),
    'qp_work': Struct('tbm_qp_work_t', 'QPWork', False, (
        Field('y', 'real', '', (lambda L: L["max_nz"],)),
        Field('z_prev', 'real', '', (lambda L: L["max_nz"],)),
        Field('g', 'real', '', (lambda L: L["max_nz"],)),
    )),
    'qp_setup_work': Struct('tbm_qp_setup_work_t', 'QPSetupWork', False, (
        Field('a', 'double', '', (lambda L: L["max_nz"] * L["max_nz"],)),
    )),
    'qp_solution': Struct('tbm_qp_solution_t', 'QPSolution', False, (
        Field('z', 'real', '', (lambda L: L["max_nz"],)),
        Field('residual', 'real', '', ()),
        Field('iterations', 'int', '', ()),
        Field('status', 'enum', '', ()),
    )),
    'agent_settings': Struct('tbm_agent_settings_t', 'Settings', False, (
        Field('mode', 'enum', '', ()),
        Field('n_agents', 'int', '', ()),
        Field('agent_of_motor', 'int', '', (lambda L: L["max_motors"],)),
        Field('Ts_s', 'double', '', ()),
        Field('horizon', 'int', '', ()),
        Field('n_blocks', 'int', '', ()),
        Field('block_len', 'int', '', (lambda L: L["max_blocks"],)),
        Field('q_track', 'double', '', ()),
        Field('r_du', 'double', '', ()),
        Field('w_share', 'double', '', ()),
        Field('w_sync', 'double', '', ()),
        Field('terminal_cost', 'int', '', ()),
        Field('correction_gain', 'double', '', ()),
        Field('correction_motor_side', 'double', '', ()),
        Field('qp_accuracy', 'double', '', ()),
        Field('qp_iterations', 'int', '', ()),
        Field('qp_max_iterations', 'int', '', ()),
        Field('qp_online', 'int', '', ()),
        Field('max_iterations', 'int', '', ()),
        Field('conv_tol_Nm', 'double', '', ()),
        Field('seq_aggregate', 'int', '', ()),
        Field('status_period', 'int', '', ()),
        Field('plaus_samples', 'int', '', ()),
        Field('plaus_omega_m_max_rad_s', 'double', '', ()),
        Field('plaus_load_max_Nm', 'double', '', ()),
        Field('plaus_rate_factor', 'double', '', ()),
        Field('plaus_load_rise_s', 'double', '', ()),
        Field('plaus_cross_tol_rad_s', 'double', '', ()),
        Field('drives', 'int', '', ()),
        Field('drive_node_id_base', 'int', '', ()),
        Field('drive_rated_torque_mNm', 'int', '', ()),
        Field('can_profile', 'int', '', ()),
        Field('can_node_id', 'int', '', ()),
        Field('can_supervisor_node_id', 'int', '', ()),
        Field('can_heartbeat_ms', 'int', '', ()),
        Field('can_base_trip', 'int', '', ()),
        Field('can_base_sync', 'int', '', ()),
        Field('can_base_meas', 'int', '', ()),
        Field('can_base_config', 'int', '', ()),
        Field('can_base_reset', 'int', '', ()),
        Field('can_base_seq', 'int', '', ()),
        Field('can_base_setpoint', 'int', '', ()),
        Field('can_base_status', 'int', '', ()),
        Field('can_base_fault', 'int', '', ()),
    )),
    'meas': Struct('tbm_meas_t', 'Meas', False, (
        Field('omega_p_rad_s', 'real', '', (lambda L: L["max_motors"],)),
        Field('omega_m_rad_s', 'real', '', ()),
        Field('load_Nm', 'real', '', ()),
        Field('omega_ref_rad_s', 'real', '', ()),
        Field('drive_torque_Nm', 'real', '', (lambda L: L["max_motors"],)),
    )),
    'agent_solution': Struct('tbm_agent_solution_t', 'AgentSolution', False, (
        Field('z', 'real', '', (lambda L: L["max_nz"],)),
        Field('delta_Nm', 'real', '', ()),
        Field('qp_residual', 'real', '', ()),
        Field('qp_status', 'enum', '', ()),
        Field('qp_iterations', 'int', '', ()),
        Field('y_err', 'real', '', (lambda L: L["max_ny"],)),
    )),
    'agent': Struct('tbm_agent_t', 'Agent', False, (
        Field('settings', 'struct', 'agent_settings', ()),
        Field('sol', 'struct', 'agent_solution', ()),
        Field('cache', 'pointer', '', ()),
        Field('work', 'opaque', '', ()),
    )),
    'agent_build': Struct('tbm_agent_build_t', 'AgentBuild', True, (
    )),
    'plaus': Struct('tbm_plaus_t', 'Plaus', False, (
        Field('last', 'real', '', (lambda L: L["plaus_max_signals"],)),
        Field('cand', 'real', '', (lambda L: L["plaus_max_signals"],)),
        Field('held', 'int', '', (lambda L: L["plaus_max_signals"],)),
        Field('cand_ok', 'uint8', '', (lambda L: L["plaus_max_signals"],)),
        Field('last_cause', 'uint8', '', (lambda L: L["plaus_max_signals"],)),
        Field('rejected', 'uint32', '', (lambda L: L["plaus_max_signals"],)),
        Field('rejected_total', 'uint32', '', ()),
        Field('fault_events', 'uint32', '', ()),
        Field('fault', 'int', '', ()),
        Field('fault_signal', 'int', '', ()),
        Field('started', 'int', '', ()),
    )),
    'superv_config': Struct('tbm_superv_config_t', 'SupervConfig', False, (
        Field('n_motors', 'int', '', ()),
        Field('T_N_Nm', 'real', '', (lambda L: L["max_motors"],)),
        Field('T_max_Nm', 'real', '', (lambda L: L["max_motors"],)),
        Field('overload_Nm', 'real', '', (lambda L: L["max_motors"],)),
        Field('overload_time_us', 'uint32', '', ()),
        Field('omega_min_rad_s', 'real', '', ()),
        Field('omega_max_rad_s', 'real', '', ()),
        Field('overspeed_margin_rad_s', 'real', '', ()),
    )),
    'superv': Struct('tbm_superv_t', 'Superv', False, (
        Field('cause', 'enum', '', (lambda L: L["max_motors"],)),
        Field('at_us', 'uint32', '', (lambda L: L["max_motors"],)),
        Field('over_us', 'uint32', '', (lambda L: L["max_motors"],)),
        Field('tripped', 'int', '', ()),
        Field('trips', 'uint32', '', ()),
        Field('ref_clamped', 'uint32', '', ()),
        Field('violations', 'uint32', '', ()),
    )),
    'agent_info': Struct('tbm_agent_info_t', 'AgentInfo', False, (
        Field('id', 'int', '', ()),
        Field('n_motors', 'int', '', ()),
        Field('n_agents', 'int', '', ()),
        Field('n_blocks', 'int', '', ()),
        Field('n_own', 'int', '', ()),
        Field('n_z', 'int', '', ()),
        Field('n_u', 'int', '', ()),
        Field('offset', 'int', '', ()),
        Field('n_x', 'int', '', ()),
        Field('n_p', 'int', '', ()),
        Field('own_motor', 'int', '', (lambda L: L["max_motors"],)),
        Field('agent_offset', 'int', '', (lambda L: L["max_agents"] + 1,)),
        Field('T_min_Nm', 'real', '', (lambda L: L["max_motors"],)),
        Field('T_max_Nm', 'real', '', (lambda L: L["max_motors"],)),
        Field('q', 'real', '', (lambda L: L["max_motors"],)),
        Field('conv_tol_Nm', 'real', '', ()),
        Field('config_hash', 'uint32', '', ()),
        Field('Ts_us', 'uint32', '', ()),
        Field('L', 'double', '', ()),
        Field('mu', 'double', '', ()),
        Field('condition', 'double', '', ()),
        Field('bound_iterations', 'long', '', ()),
        Field('qp_iterations', 'int', '', ()),
        Field('certified', 'int', '', ()),
    )),
    'agent_cache_mem': Struct('tbm_agent_cache_mem_t', 'AgentCacheMem', True, (
    )),
    'coord': Struct('tbm_coord_t', 'Coord', True, (
    )),
    'coord_info': Struct('tbm_coord_info_t', 'CoordInfo', False, (
        Field('iterations_used', 'int', '', ()),
        Field('converged', 'int', '', ()),
        Field('conv_residual_Nm', 'real', '', ()),
        Field('qp_residual', 'real', '', ()),
        Field('qp_status', 'enum', '', ()),
        Field('frames', 'int', '', ()),
        Field('faults', 'int', '', ()),
        Field('meas_saturated', 'int', '', ()),
    )),
    'can_frame': Struct('tbm_can_frame_t', 'CanFrame', False, (
        Field('id', 'uint32', '', ()),
        Field('len', 'uint8', '', ()),
        Field('fd', 'uint8', '', ()),
        Field('data', 'uint8', '', (lambda L: L["can_max_len"],)),
    )),
    'proto_status': Struct('tbm_status_t', 'ProtoStatus', False, (
        Field('mode', 'uint8', '', ()),
        Field('iterations_used', 'uint8', '', ()),
        Field('converged', 'uint8', '', ()),
        Field('conv_residual_Nm', 'real', '', ()),
        Field('qp_residual', 'real', '', ()),
        Field('compute_us', 'uint32', '', ()),
        Field('compute_count', 'uint32', '', ()),
        Field('rejects', 'uint8', '', (lambda L: L["rx_class_count"],)),
        Field('timeouts', 'uint8', '', ()),
        Field('substituted', 'uint8', '', ()),
        Field('bus_errors', 'uint8', '', ()),
        Field('faults', 'uint8', '', ()),
        Field('saturated', 'uint8', '', ()),
    )),
    'proto_msg': Struct('tbm_msg_t', 'ProtoMsg', False, (
        Field('type', 'enum', '', ()),
        Field('source', 'uint8', '', ()),
        Field('fd', 'uint8', '', ()),
        Field('sample', 'uint16', '', ()),
        Field('chunk', 'uint8', '', ()),
        Field('iteration', 'uint8', '', ()),
        Field('flags', 'uint8', '', ()),
        Field('n_values', 'uint8', '', ()),
        Field('values', 'real', '', (lambda L: L["proto_values_fd"],)),
        Field('code', 'uint16', '', ()),
        Field('detail', 'uint16', '', ()),
        Field('version', 'uint8', '', ()),
        Field('hash', 'uint32', '', ()),
        Field('status', 'struct', 'proto_status', ()),
    )),
    'idplan': Struct('tbm_idplan_t', 'IdPlan', False, (
        Field('base', 'uint16', '', (lambda L: L["msg_type_count"],)),
        Field('fd_offset', 'uint16', '', ()),
        Field('profile', 'uint8', '', ()),
        Field('kind', 'uint8', '', ()),
        Field('node_id', 'uint8', '', ()),
        Field('supervisor_node_id', 'uint8', '', ()),
        Field('n_agents', 'uint8', '', ()),
        Field('heartbeat_ms', 'uint16', '', ()),
        Field('drive_node_id', 'uint8', '', ()),
        Field('n_drives', 'uint8', '', ()),
    )),
    'proto_tx': Struct('tbm_proto_tx_t', 'ProtoTx', False, (
        Field('plan', 'struct', 'idplan', ()),
        Field('counter', 'uint8', '', (lambda L: 0x800,)),
        Field('saturated', 'uint32', '', ()),
    )),
    'proto_rx': Struct('tbm_proto_rx_t', 'ProtoRx', False, (
        Field('plan', 'struct', 'idplan', ()),
        Field('last_counter', 'uint8', '', (lambda L: 0x800,)),
        Field('rejects', 'uint32', '', (lambda L: L["rx_class_count"],)),
        Field('sync_any', 'uint8', '', ()),
        Field('sync_confirm', 'uint8', '', ()),
        Field('sync_candidate', 'uint16', '', ()),
    )),
    'meas_asm': Struct('tbm_meas_asm_t', 'MeasAsm', False, (
        Field('sample_lo', 'uint8', '', ()),
        Field('fd', 'uint8', '', ()),
        Field('n_motors', 'int', '', ()),
        Field('have', 'uint64', '', ()),
        Field('need', 'uint64', '', ()),
        Field('meas', 'struct', 'meas', ()),
    )),
    'bus_node': Struct('tbm_bus_node_t', 'BusNode', True, (
    )),
    'bus_settings': Struct('tbm_bus_settings_t', 'BusSettings', False, (
        Field('kind', 'enum', '', ()),
        Field('meas_timeout_us', 'uint32', '', ()),
        Field('step_timeout_us', 'uint32', '', ()),
        Field('sync_period_us', 'uint32', '', ()),
        Field('sync_watchdog', 'uint32', '', ()),
        Field('stop_time_us', 'uint32', '', ()),
    )),
    'cia402_drive': Struct('tbm_cia402_drive_t', 'Cia402Drive', False, (
        Field('node_id', 'uint8', '', ()),
        Field('rated_Nm', 'real', '', ()),
        Field('lo_pm', 'int16', '', ()),
        Field('hi_pm', 'int16', '', ()),
        Field('state', 'uint8', '', ()),
        Field('statusword', 'uint16', '', ()),
        Field('controlword', 'uint16', '', ()),
        Field('torque_pm', 'int16', '', ()),
        Field('velocity', 'int32', '', ()),
        Field('have_tpdo', 'uint8', '', ()),
        Field('age', 'uint8', '', ()),
        Field('fault_reason', 'uint8', '', ()),
        Field('fault_active', 'uint8', '', ()),
        Field('resets_left', 'uint8', '', ()),
        Field('fault_new', 'uint8', '', ()),
        Field('faults', 'uint32', '', ()),
        Field('resets', 'uint32', '', ()),
        Field('target_pm_sent', 'uint8', '', ()),
        Field('refused', 'uint32', '', ()),
        Field('nonfinite', 'uint32', '', ()),
        Field('saturated', 'uint32', '', ()),
    )),
}
