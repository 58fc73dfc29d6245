# SPDX-License-Identifier: Apache-2.0
"""The closed loop over CAN: the agents as tbm-agent processes on a SocketCAN bus (`tbm-hil run`).

:class:`BusController` is the loop's controller (loop.Controller): per sample k it sends SYNC(k)
(Reset at k = 0) and the MEAS(k) frames, collects every agent's SETPOINT(k) and STATUS page, and
returns the torques. Frames are python-can messages on the bus of BusConfig.can_interface()
(SocketCAN by default; any python-can interface through bus/canif.py, `tbm-hil run --interface`), encoded
and checked by tbmhil.bus.protocol (cantools from the DBC; the E2E CRC from the C library).

Timing (BusConfig.timing, `tbm-hil run --timing`):

* lockstep (default): the harness waits for the setpoints and the status of every agent (up to
  ``wait_s``; a missing one is a :class:`BusError` naming the agent and the sample), then the plant
  steps by Ts. The agents' own timeouts are generous (2000 ms) so that they never fire: the run is
  deterministic and equals `tbm-hil sim` up to the protocol's quantisation.
* realtime: sample k starts at t0 + k Ts (wall clock). Setpoints not complete by the deadline
  t_k + Ts - reserve (reserve: time for the plant step, 1.5 x the largest of the last 20 measured
  gaps between samples + 0.5 ms, at most Ts / 2; Ts / 4 before the first) are a deadline miss: the
  plant keeps that agent's last setpoints; frames of a sample that arrive after its deadline are
  ignored and counted (late_frames). A sample that cannot start on time (the harness overran its
  slot) starts late with a full window and is counted (overruns). Only SETPOINT frames are decoded
  within the window; SEQ, STATUS and FAULT frames are decoded in the slack after it. The agents'
  timeouts fit in Ts: step Ts / (2 p_max M), measurements Ts / 4.

In lockstep the harness and the agents it starts share one CPU (see run_bus).

Everything per sample is kept in arrays and put into the trace after the run (:meth:`series`):
frame counts per type (``bus.frames.*``), frames per sample, the worst-case bus load of those
frames, the round trip SYNC -> last SETPOINT frame, deadline misses, each agent's compute time
(STATUS page 1) and the convergence residual (page 0). Each agent sends one STATUS page per
sample, rotating 0..4, so page-borne values are exact at the samples whose page carried them and
held in between; see docs/hil.md.
"""

from __future__ import annotations

import os
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _schema as schema
from ..control import native
from ..output.trace import Trace
from ..simulation.faults import CIA402_KINDS, PlantFaults
from ..simulation.loop import SimConfig, StepResult, fault_summary, prepare, run_loop
from . import busload, canif, protocol, vm
from .agents import AgentError, AgentProcesses, AgentSpec, agent_argv, agent_path, check_agent, partition
from .canlog import CanLog, check_log_path

FloatArray = NDArray[np.float64]

#: How the harness paces the samples (BusConfig.timing, `tbm-hil run --timing`).
TIMINGS = ("lockstep", "realtime")
LOCKSTEP_AGENT_TIMEOUT_MS = 1500.0
# Lockstep paces SYNC by the agents, not by Ts: the agents are told a SYNC period this long, so that
# their SYNC watchdog (3 periods) never fires on a slow host and the timeouts above fit in it for
# any p_max (tbm_bus.h: measurement + 2 p_max step <= period).
LOCKSTEP_SYNC_PERIOD_MS = 60000.0
SEND_TIMEOUT_S = 2.0         # a full transmit queue for this long is a bus failure, not a wait
FRAME_TYPES = ("config", "sync", "meas", "seq", "setpoint", "status", "fault", "canopen")
#: with --drives cia402 the drives' RPDO1 / TPDO1 frames are counted as "pdo" (bus.frames.pdo)
PDO_TYPE = "pdo"
DRIVES_CIA402 = schema.DRIVES_NAMES.index("cia402")
#: bus faults the harness injects itself (its own SYNC frames): on SocketCAN too
HARNESS_FAULTS = ("sync-loss", "sync-jump")
#: bus faults on the agent processes the harness started (SIGKILL, the same command line again): SocketCAN too
PROCESS_FAULTS = ("kill-agent", "restart-agent")
#: bus faults of a foreign node: the harness opens a second socket on the bus and sends them from it: SocketCAN too
NODE_FAULTS = ("babble", "spoof")
#: every bus fault a SocketCAN run can inject (SocketCanFaults); the others (drop, delay, corrupt, replay) act
#: on frames between agents, which on SocketCAN never pass the harness: --loopback only
SOCKETCAN_FAULTS = HARNESS_FAULTS + PROCESS_FAULTS + NODE_FAULTS


class BusError(RuntimeError):
    """The run over the bus failed (a missing setpoint, a bus error); the message says where."""


def in_vm() -> bool:
    return os.environ.get(vm.IN_VM_ENV) == "1"


def transport_name(iface: str) -> str:
    return f"{iface} in a virtme-ng VM" if in_vm() else iface


@dataclass
class BusConfig:
    """The bus options of `tbm-hil run`."""

    iface: str = "vcan0"
    fd: bool = False
    timing: str = "lockstep"
    attach: bool = False
    candump: str | None = None              # a candump -l log: the same as a .log in `logs`
    logs: list[str] = field(default_factory=list)   # CAN logs, the format by extension (canlog.LOG_FORMATS)
    meas_timeout_ms: float | None = None    # agents' timeouts (default: by timing, see timeouts_ms)
    step_timeout_ms: float | None = None
    wait_s: float | None = None             # lockstep: the harness's wait per sample (default 10 s, 30 s in a VM)
    agent: str | None = None                # the daemon (default $TBM_AGENT or build/host/bin/tbm-agent)
    agent_log_dir: str | None = None        # keep the agents' stderr here (default: a temp dir, removed)
    pin_cpu: bool | None = None             # run harness and spawned agents on one CPU (default: lockstep only)
    loopback: bool = False                  # the agents as bus nodes in this process on the loopback bus
    # the python-can interface (tbm-hil run --interface ..., bus/canif.py); None: SocketCAN on iface, whose name is
    # then the channel; otherwise iface is the channel as text (for messages and the logs' channel column)
    can_if: canif.CanInterface | None = None

    def can_interface(self) -> canif.CanInterface:
        return self.can_if if self.can_if is not None else canif.CanInterface(channel=self.iface)

    @property
    def kind(self) -> str:
        return "fd" if self.fd else "classic"

    def log_paths(self) -> list[str]:
        """Every CAN log to write (--log, and --candump as a .log), each once."""
        out = list(self.logs) + ([self.candump] if self.candump else [])
        return list(dict.fromkeys(out))

    def sync_period_ms(self) -> float | None:
        """The SYNC period the agents assume (None: their Ts, i.e. real time)."""
        return LOCKSTEP_SYNC_PERIOD_MS if self.timing == "lockstep" else None

    def timeouts_ms(self, cfg: SimConfig) -> tuple[float, float]:
        """(measurement, step) timeouts of the agents, ms."""
        M = n_agents(cfg)
        if self.timing == "lockstep":
            meas, step = LOCKSTEP_AGENT_TIMEOUT_MS, LOCKSTEP_AGENT_TIMEOUT_MS
        else:
            meas = 1e3 * cfg.Ts_s / 4.0
            step = 1e3 * cfg.Ts_s / (2.0 * cfg.iterations * M)
        return (self.meas_timeout_ms if self.meas_timeout_ms is not None else meas,
                self.step_timeout_ms if self.step_timeout_ms is not None else step)

    def pin(self) -> bool:
        if self.loopback:
            return False
        return self.pin_cpu if self.pin_cpu is not None else self.timing == "lockstep"

    def lockstep_wait_s(self) -> float:
        return self.wait_s if self.wait_s is not None else (30.0 if in_vm() else 10.0)


def n_agents(cfg: SimConfig) -> int:
    return 1 if cfg.coordination == "centralized" else cfg.agents


def bus_of(kind: str, ci: canif.CanInterface | None = None) -> busload.Bus:
    """The bit rates the bus load is computed for: those the interface is opened with (--bitrate,
    --data-bitrate, python-can's configuration), else classic 500 kbit/s; FD 1 Mbit/s nominal, 5 Mbit/s data."""
    base = busload.FD_1M_5M if kind == "fd" else busload.CLASSIC_500K
    if ci is None or ci.interface in canif.KERNEL_BITRATE or ci.bitrate is None:
        return base
    if kind != "fd":
        return busload.Bus(f"classic {ci.bitrate / 1e3:g} kbit/s", float(ci.bitrate))
    data = float(ci.data_bitrate or base.data_bps or ci.bitrate)
    return busload.Bus(f"FD {ci.bitrate / 1e6:g}/{data / 1e6:g} Mbit/s", float(ci.bitrate), data)


def validate_run(cfg: SimConfig, bc: BusConfig, check_daemon: bool = True) -> None:
    """Everything `tbm-hil run` can check before it touches the bus (ValueError with the reason)."""
    cfg.validate()
    if bc.timing not in TIMINGS:
        raise ValueError(f"unknown --timing {bc.timing!r}; choose from {', '.join(TIMINGS)}")
    if cfg.scenario == "openloop":
        raise ValueError("the openloop scenario has no controller, so nothing runs over the bus; use `tbm-hil sim`")
    if cfg.double:
        raise ValueError("--double: the agent daemon is built with the float library (build/host/bin/tbm-agent); "
                         "--double applies to `tbm-hil sim` only")
    M = n_agents(cfg)
    lim = native.limits()
    if M > lim["bus_max_agents"] or M > lim["max_agents"]:
        raise ValueError(f"--agents {M}: the bus addresses at most {min(lim['bus_max_agents'], lim['max_agents'])} "
                         "agents")
    if cfg.motors > lim["max_motors"]:
        raise ValueError(f"--motors {cfg.motors}: this build carries at most {lim['max_motors']} motors")
    ts = native.SETTINGS["Ts_s"]
    if not ts.min <= cfg.Ts_s <= ts.max:
        raise ValueError(f"--Ts {cfg.Ts_s:g}: the agents accept {ts.range} s")
    if "max_iterations" in cfg.controller:
        raise ValueError("--set max_iterations: use --iterations")
    if "Ts_s" in cfg.controller:
        raise ValueError("--set Ts_s: use --Ts (the plant and the agents share it)")
    for path in bc.log_paths():
        log_format(path, bc)    # an unknown extension fails here, before the run
    ci = bc.can_interface()
    if ci.socketcan and (not bc.iface or len(bc.iface) > 15 or "/" in bc.iface):
        raise ValueError(f"--bus {bc.iface!r}: not a network interface name (1..15 characters)")
    if not ci.socketcan and not bc.attach and check_daemon and not bc.loopback:
        what = (f"--interface {ci.interface}" if ci.origin.get("interface") == "option"
                else f"interface {ci.interface} (python-can's configuration)")
        raise ValueError(f"{what}: tbm-agent speaks SocketCAN only (firmware/port/linux), so "
                         f"tbm-hil run cannot start agents on {ci.name}; use --attach with the agents already on "
                         "that bus (drive controllers, MCU boards), or --interface socketcan")
    for name, v in (("--meas-timeout-ms", bc.meas_timeout_ms), ("--step-timeout-ms", bc.step_timeout_ms)):
        lo_ms, hi_ms = lim["bus_timeout_min_us"] / 1e3, lim["bus_timeout_max_us"] / 1e3
        if v is not None and not lo_ms <= v <= hi_ms:
            raise ValueError(f"{name} {v:g}: need {lo_ms:g}..{hi_ms:g} ms")
    if bc.wait_s is not None and not bc.wait_s > 0:
        raise ValueError("--wait must be > 0")
    if bc.timing == "realtime":
        meas, step = bc.timeouts_ms(cfg)
        if step * 2 * cfg.iterations * M > 1e3 * cfg.Ts_s * 1.0001 or meas > 1e3 * cfg.Ts_s:
            print(f"tbm-hil: warning: realtime agent timeouts (measurements {meas:g} ms, step {step:g} ms x "
                  f"2 p_max M = {2 * cfg.iterations * M}) do not fit in Ts = {1e3 * cfg.Ts_s:g} ms (an agent "
                  f"refuses timeouts beyond measurement + 2 p_max step = Ts)", file=sys.stderr)
    cia = int(cfg.controller.get("drives", 0)) == DRIVES_CIA402
    for f in cfg.faults:
        if f.kind in CIA402_KINDS and not cia:
            raise ValueError(f"--fault {f.spec!r}: acts on the simulated CiA 402 drives: needs --drives cia402")
    if cia:
        d = native.SETTINGS["drive_node_id_base"].default
        base = int(cfg.controller.get("drive_node_id_base", d if isinstance(d, (int, float)) else 0))
        if base + cfg.motors - 1 > 127:
            raise ValueError(f"--drives cia402: node-IDs {base}..{base + cfg.motors - 1} of the drives leave 1..127 "
                             "(--set drive_node_id_base)")
    if bc.loopback and bc.attach:
        raise ValueError("--loopback runs the agents in this process: no --attach")
    wire = [f for f in cfg.faults if not f.plant and f.kind not in SOCKETCAN_FAULTS]
    if wire and not bc.loopback:
        raise ValueError(f"--fault {wire[0].spec!r}: this fault acts on every frame on the wire or on an agent, "
                         "which needs --loopback (on SocketCAN the agents talk to each other directly)")
    if any(not f.plant for f in cfg.faults) and bc.timing == "lockstep":
        raise ValueError("bus faults need --timing realtime (lockstep waits for every setpoint; a lost one "
                         "ends the run)")
    proc = [f for f in cfg.faults if f.kind in PROCESS_FAULTS]
    if proc and bc.attach:
        raise ValueError(f"--fault {proc[0].spec!r}: the harness kills and restarts the agent processes it "
                         "started itself: not with --attach (use --loopback, or let tbm-hil run start the agents)")
    if not bc.attach and check_daemon and not bc.loopback:
        check_agent(agent_path(bc.agent))
    try:   # the library's checks of the settings the agents will get
        native.default_settings(cfg.motors, M, cfg.coordination, Ts_s=cfg.Ts_s, max_iterations=cfg.iterations,
                                **cfg.overrides())
    except native.TbmError as e:
        raise ValueError(f"the controller settings are rejected by the library: {e}") from None
    try:   # the identifier plan with the drives (tbm_idplan_init, tbm_idplan_set_drives)
        plan_of(cfg, bc.kind)
    except native.TbmError as e:
        raise ValueError(f"the identifier plan of the settings is not usable (can_*, drives, drive_node_id_base: "
                         f"docs/protocol.md, node-ID allocation): {e}") from None


def plan_of(cfg: SimConfig, kind: str) -> Any:
    """The identifier plan of the run's settings (the can_* settings and the CiA 402 drives; native.id_plan)."""
    M = n_agents(cfg)
    s = native.default_settings(cfg.motors, M, cfg.coordination, Ts_s=cfg.Ts_s, max_iterations=cfg.iterations,
                                **cfg.overrides())
    return native.id_plan(s, kind, M, cfg.motors)


def _type_by_id(plan: Any) -> dict[int, str]:
    """Frame type of every identifier of the plan (TRIP and RESET count as fault frames: the safety
    traffic); the CiA 301 service frames (NMT, SYNC, EMCY, heartbeat) are "canopen"."""
    out = {}
    for ident, (t, _src) in native.frame_classes(plan=plan).items():
        out[ident] = "fault" if t in ("trip", "reset") else t
    return out


@dataclass
class _Agent:
    """What the harness knows of one agent (index a, 0-based)."""

    index: int
    motors: list[int]                       # 0-based, ascending (the SETPOINT order)
    last_setpoint: FloatArray = field(default_factory=lambda: np.zeros(0))
    status: dict[str, Any] = field(default_factory=dict)   # latest value of every STATUS field
    misses: int = 0


class BusController:
    """The agents on the bus as the loop's controller (see the module comment)."""

    def __init__(self, cfg: SimConfig, bc: BusConfig, bus: Any, owners: Sequence[Sequence[int]], steps: int,
                 initial_torque_Nm: ArrayLike, config_hash: int, log: CanLog | None = None,
                 procs: AgentProcesses | None = None, expect_counts: bool = False,
                 alive: Callable[[], None] | None = None) -> None:
        self.cfg, self.bc, self.bus, self.log, self.procs = cfg, bc, bus, log, procs
        # PIL: the agents send STATUS page 5 (their instruction count) every sample from sample 1 on;
        # lockstep then waits for it too, so that it is never late
        self.expect_counts = expect_counts
        self.alive = alive
        self.config_hash = int(config_hash)   # native.config_hash of what the agents must run
        self.config_period = native.limits()["proto_config_period"]
        self.kind = bc.kind
        self.K = int(steps)
        self.n = cfg.motors
        self.Ts = cfg.Ts_s
        self.realtime = bc.timing == "realtime"
        self.busmodel = bus_of(self.kind, bc.can_if)
        u0 = np.asarray(initial_torque_Nm, dtype=np.float64)
        self.agents = [_Agent(a, list(m), last_setpoint=u0[list(m)].copy()) for a, m in enumerate(owners)]
        self.M = len(self.agents)
        self.plan = plan_of(cfg, self.kind)
        self.enc = protocol.Encoder(self.plan)
        self.rx = protocol.Receiver(self.plan)
        self.types = _type_by_id(self.plan)
        # CANopen: what the nodes said as CANopen nodes (heartbeats, EMCY), by node-ID
        self.co_nmt: dict[int, str] = {}
        self.co_heartbeats = 0
        self.co_bootups = 0
        self.co_emcy: list[dict[str, Any]] = []
        self._ftime: dict[tuple[int, bool], float] = {}
        self.period = -1                  # the sample whose SYNC went out last (-1: before the first)
        self.open = False                 # setpoints of `period` still accepted (before its deadline)
        self.frames_tx = 0
        self.frames_rx = 0
        self.error_frames = 0
        self.frame_types: tuple[str, ...] = FRAME_TYPES
        self.tx_by_type = {t: 0 for t in self.frame_types}
        self.rx_by_type = {t: 0 for t in self.frame_types}
        self.shapes: list[tuple[int, bool]] = []
        self.late: dict[str, int] = {"setpoint": 0, "seq": 0, "status": 0}
        self.foreign = 0
        self.faults: list[dict[str, Any]] = []
        self.config_refused: dict[int, int] = {}   # agent -> low 16 bits of its own configuration hash
        self.overruns = 0
        K = self.K
        nan = np.full
        self.s_frames = {t: np.zeros(K) for t in self.frame_types}
        self.s_rejected = np.zeros(K)
        self.s_bus_time = np.zeros(K)
        self.s_round_trip = nan(K, np.nan)
        self.s_miss = np.zeros(K)
        self.s_wall = nan(K, np.nan)      # each sample's SYNC time (the bus's clock: Unix s, or virtual)
        self.s_seq_iter = np.zeros(K)
        self.s_page0_iter = np.zeros(K)
        self.s_conv = nan((self.M, K), np.nan)
        self.s_qp = nan((self.M, K), np.nan)
        self.s_compute = nan((self.M, K), np.nan)
        self.s_count = nan((self.M, K), np.nan)
        self._cnt_done = [False] * self.M
        self._t_sync = 0.0
        self._sp: list[list[protocol.Message]] = [[] for _ in range(self.M)]
        self._sp_done = [False] * self.M
        self._st_done = [False] * self.M
        self._t0 = 0.0
        self._t_return: float | None = None
        self._gaps: deque[float] = deque(maxlen=20)
        self.t_start_wall = time.time()
        self.t_end_wall = self.t_start_wall
        self.primed_attempts = 0
        self._priming = False
        self._deferred: list[tuple[protocol.Frame, float, int, bool, bool]] = []
        self._deadline_wall = 0.0         # realtime: the current sample's deadline (Unix time, s)
        # the clocks: the bus's own (the loopback bus's virtual time) or the system's
        self._clock = getattr(bus, "monotonic", time.monotonic)
        self._stamp = getattr(bus, "wall", time.time)
        # a received frame's time: its timestamp where that is the system's (SocketCAN's kernel receive time) or the
        # bus's own clock (the loopback bus); else (pcan, kvaser, ...: the device's clock) the time it is read here
        self._rx_stamped = hasattr(bus, "wall") or canif.kernel_timestamps(bus)
        # faults (simulation/faults.py): the harness's own (sync-loss, sync-jump) and what it saw
        self.faults_cfg = list(cfg.faults)
        self.fault_injected: dict[int, float] = {}      # index among the bus faults -> first time it acted
        self.detections: list[dict[str, Any]] = []      # FAULT/TRIP frames of the nodes: {at_s, by}
        self.supervisor: list[dict[str, Any]] = []      # what the harness saw: {at_s, by}
        self._bus_faults = [f for f in cfg.faults if not f.plant]
        self.s_counts: dict[str, FloatArray] = {}
        # --drives cia402 (attach_drives): the simulated CiA 402 drives and the plant they measure
        self.drives: Any = None
        self.plant: Any = None
        self._sync_lost = False
        self._collect: list[protocol.Frame] | None = None
        self.plant_faults: PlantFaults | None = None   # drive-fault acts on the CiA 402 drives (run_bus sets it)
        # SocketCAN (not --loopback): kill-agent, restart-agent, babble, spoof (run_bus sets it)
        self.injector: SocketCanFaults | None = None

    def attach_plant(self, plant: Any) -> None:
        """The plant whose drive torques (plant.torque_drive, N m) the MEAS frames carry as the drives'
        measured torques (the machine's measurement source; without it MEAS says "not measured")."""
        self.plant = plant

    def attach_drives(self, drives: Any, plant: Any) -> None:
        """The plant's drives are CiA 402 devices (tbmhil.bus.cia402.DriveBank): the agents' RPDOs go to
        them, their TPDOs go out at every SYNC, and their torque commands are the plant's setpoints."""
        self.drives, self.plant = drives, plant
        self.frame_types = FRAME_TYPES + (PDO_TYPE,)
        for d in (self.tx_by_type, self.rx_by_type):
            d[PDO_TYPE] = 0
        self.s_frames[PDO_TYPE] = np.zeros(self.K)
        for i in list(drives.rpdo_ids) + list(drives.tpdo_ids):
            self.types[i] = PDO_TYPE

    def send_raw(self, can_id: int, data: bytes) -> None:
        """A classic frame of one of the simulated drives (their canopen network's output): collected
        while the sample's frames are built (the TPDOs right after SYNC), else sent now."""
        f = protocol.Frame(int(can_id), bytes(data))
        if self._collect is not None:
            self._collect.append(f)
        else:
            self._send([f])
    # -- frames ---------------------------------------------------------------------------------

    def _frame_time(self, f: protocol.Frame) -> float:
        key = (len(f.data), f.fd)
        t = self._ftime.get(key)
        if t is None:
            t = self._ftime[key] = self.busmodel.frame_time_s(*key)
        return t

    def _account(self, f: protocol.Frame) -> str:
        typ = self.types.get(f.id, "") or ("canopen" if protocol.service(f)[0] != "none" else "")
        self.shapes.append((len(f.data), f.fd))
        if 0 <= self.period < self.K and not self._priming:
            if typ:
                self.s_frames[typ][self.period] += 1
            self.s_bus_time[self.period] += self._frame_time(f)
        return typ

    def _send(self, frames: Sequence[protocol.Frame]) -> None:
        import can
        for f in frames:
            msg = f.to_can(channel=self.bc.iface)
            t = self._stamp()
            give_up = time.monotonic() + SEND_TIMEOUT_S
            while True:
                try:
                    self.bus.send(msg, timeout=0.05)
                    break
                except can.CanError as e:
                    if time.monotonic() > give_up:
                        raise BusError(f"cannot send frame 0x{f.id:03X} on {self.bc.iface} for {SEND_TIMEOUT_S:g} s: "
                                       f"{e}") from None
                    time.sleep(0.001)
            if self.log is not None:
                self.log.add(t, f, rx=False)
            self.frames_tx += 1
            typ = self._account(f)
            if typ:
                self.tx_by_type[typ] += 1

    @staticmethod
    def _full_sample(lo: int, period: int) -> int:
        """The full sample number of a frame's 8-bit sample counter (the latest k <= period with those bits)."""
        cur = max(period, 0)
        return cur - ((cur - lo) & 0xFF)

    def _on_message(self, m: Any) -> None:
        """A received frame: logged and counted at once; checked and decoded at once (lockstep, and SETPOINT
        frames in realtime) or after the sample's deadline (realtime: SEQ, STATUS, FAULT, with the sample
        context of their arrival), so that the harness's decoding stays out of the deadline's way."""
        if m.is_error_frame:
            self.error_frames += 1
            return
        f = protocol.Frame.from_can(m)
        ts = float(m.timestamp) if self._rx_stamped else self._stamp()
        if self.injector is not None:
            self.injector.on_frame(f)
        if self.log is not None:
            self.log.add(ts, f, rx=True)
        self.frames_rx += 1
        typ = self._account(f)
        if typ:
            self.rx_by_type[typ] += 1
        if self.drives is not None and typ == PDO_TYPE:
            self._on_pdo(f, ts)
            return
        late = False
        if typ in self.late and len(f.data) > 2:
            # byte 2: the sample counter's low 8 bits (tbm_proto.h common header). A frame of a sample whose
            # deadline has passed is late, whatever the receiver says of it (an old sample, or a stale alive
            # counter when a newer frame of the same identifier overtook it).
            # realtime: a frame that arrived (kernel time) by the deadline is in time, even if read later
            in_time = self.open or (self.realtime and ts <= self._deadline_wall)
            late = not (self._full_sample(f.data[2], self.period) == self.period and in_time)
            if late:
                self.late[typ] += 1
        if typ == "canopen":
            self._on_service(f)
            return
        if self.realtime and typ != "setpoint":
            self._deferred.append((f, ts, self.period, late, self._priming))
            return
        self._process(f, ts, self.period, late, self._priming)

    def _on_pdo(self, f: protocol.Frame, ts: float) -> None:
        """An agent's RPDO1 to a drive: the drive takes it (canopen) while the sample is open; a late
        one still reaches the drive (as on a real bus) and is counted late. An agent's setpoints are
        complete when every one of its drives has its RPDO of the sample."""
        motor = self.drives.on_frame(f.id, f.data, ts)
        if motor is None or self._priming:
            return
        if not self.open:
            self.late["setpoint"] += 1
            return
        k = self.period
        for a in self.agents:
            if motor in a.motors and not self._sp_done[a.index] and all(self.drives.received(m) for m in a.motors):
                self._sp_done[a.index] = True
                if all(self._sp_done) and 0 <= k < self.K:
                    self.s_round_trip[k] = (ts - self._t_sync) * 1e6

    def _on_service(self, f: protocol.Frame) -> None:
        """A CiA 301 frame of a node (CANopen plan): its heartbeat's NMT state, its EMCY (decoded: the
        CiA 301 code, the error register and the project's fault code in the manufacturer bytes)."""
        kind, node = protocol.service(f)
        if kind == "heartbeat" and len(f.data) == 1:
            states = {0x00: "initialising", 0x04: "stopped", 0x05: "operational", 0x7F: "pre_operational"}
            state = states.get(f.data[0], f"0x{f.data[0]:02X}")
            if f.data[0] == 0:
                self.co_bootups += 1
            else:
                self.co_heartbeats += 1
            self.co_nmt[node] = state
        elif kind == "emcy" and len(f.data) == 8:
            code = f.data[3]
            self.co_emcy.append({"node": node, "error_code": f"0x{int.from_bytes(f.data[0:2], 'little'):04X}",
                                 "error_register": f.data[2],
                                 "fault": protocol.FAULT_CODES[code] if code < len(protocol.FAULT_CODES) else code,
                                 "trip": bool(f.data[4]), "detail": int.from_bytes(f.data[5:7], "little")})

    def _process_deferred(self) -> None:
        todo, self._deferred = self._deferred, []
        for item in todo:
            self._process(*item)

    def _process(self, f: protocol.Frame, ts: float, period: int, late: bool, priming: bool) -> None:
        verdict, msg = self.rx.accept(f, current_sample=max(period, 0) & 0xFFFF)
        if verdict != "ok" or msg is None:
            if 0 <= period < self.K and not priming:
                self.s_rejected[period] += 1
                self.supervisor.append({"at_s": period * self.Ts, "by": f"supervisor: frame 0x{f.id:03X} "
                                                                        f"rejected ({verdict})"})
            return
        t = msg.type
        if t in ("config", "sync", "meas"):
            self.foreign += 1
            if self.foreign == 1:
                print(f"tbm-hil: warning: another node sends {msg.name} on {self.bc.iface} "
                      "(a second harness?)", file=sys.stderr)
            return
        if t in ("fault", "trip"):
            ag = "supervisor" if msg.source == protocol.SUPERVISOR else f"agent {msg.source + 1}"
            code = protocol.FAULT_CODES[msg.code] if msg.code < len(protocol.FAULT_CODES) else str(msg.code)
            rec = {"sample": self._full_sample(msg.sample, period), "source": ag, "type": t, "code": code,
                   "detail": msg.detail}
            self.faults.append(rec)
            self.detections.append({"at_s": max(period, 0) * self.Ts, "by": f"{ag}: {t.upper()} {code} "
                                                                           f"(detail {msg.detail})"})
            if len(self.faults) <= 10:
                print(f"tbm-hil: {t} from {ag} at sample {rec['sample']}: {code} (detail {msg.detail})",
                      file=sys.stderr)
            if code == "config" and msg.source != protocol.SUPERVISOR:
                self.config_refused[msg.source] = msg.detail
            return
        a = msg.source
        if not 0 <= a < self.M:
            self.foreign += 1
            return
        k = -1 if priming else self._full_sample(msg.sample, period)   # priming: no sample of the run
        current = not late
        if t == "seq":
            if current and 0 <= k < self.K:
                self.s_seq_iter[k] = max(self.s_seq_iter[k], msg.iteration)
        elif t == "setpoint":
            if not current:
                return
            self._sp[a].append(msg)
            if not self._sp_done[a]:
                vals = protocol.join_chunks(self._sp[a], len(self.agents[a].motors))
                if vals is not None:
                    self._sp_done[a] = True
                    self.agents[a].last_setpoint = np.asarray(vals, dtype=np.float64)
                    if all(self._sp_done) and 0 <= k < self.K:
                        self.s_round_trip[k] = (ts - self._t_sync) * 1e6
        elif t == "status":
            st = self.agents[a].status
            page = msg.chunk
            fields = _PAGE_FIELDS[page]
            for name in fields:
                st[name] = msg.status[name]
            if page in (2, 3):
                st.setdefault("rejects", [0] * len(protocol.RX_CLASSES))
                for c in _PAGE_REJECTS[page]:
                    st["rejects"][c] = msg.status["rejects"][c]
            if 0 <= k < self.K:
                if page == 0:
                    self.s_page0_iter[k] = max(self.s_page0_iter[k], msg.status["iterations_used"])
                    self.s_conv[a, k] = msg.status["conv_residual_Nm"]
                elif page == 1:
                    self.s_qp[a, k] = msg.status["qp_residual"]
                    if k >= 1:
                        self.s_compute[a, k - 1] = msg.status["compute_us"]  # the sample before the page's
                elif page == COUNT_PAGE and k >= 1:
                    self.s_count[a, k - 1] = msg.status["compute_count"]   # likewise
            if current and page == COUNT_PAGE:
                self._cnt_done[a] = True
            elif current:
                self._st_done[a] = True

    def _drain(self) -> None:
        while True:
            m = self.bus.recv(timeout=0.0)
            if m is None:
                return
            self._on_message(m)

    def _recv_until(self, t_end: float, done: Any = None) -> bool:
        """Receive until monotonic time t_end or until done() (True then); checks the agents every 0.5 s.
        What is queued already is always read, even when t_end has passed."""
        while True:
            if done is not None and done():
                return True
            left = t_end - self._clock()
            if left <= 0:
                self._drain()
                return done() if done is not None else False
            m = self.bus.recv(timeout=min(left, 0.5))
            if m is not None:
                self._on_message(m)
            elif self.procs is not None:
                self.procs.check_alive()
            elif self.alive is not None:
                self.alive()

    # -- the Controller protocol ----------------------------------------------------------------

    def _sample_frames(self, k: int, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float) -> list[Any]:
        """CONFIG (first sample and every CONFIG_PERIOD), SYNC and MEAS of sample k, packed by the C library."""
        frames = []
        if k == 0 or k % self.config_period == 0:
            if self.enc.canopen:
                # NMT start of all nodes before every CONFIG: a node that (re)booted joins with it
                frames.append(self.enc.nmt(native.NMT_START, 0))
            frames.append(self.enc.config(k, self.config_hash))
        t = k * self.Ts
        lost = False
        for j, fl in enumerate(self._bus_faults):
            if fl.kind == "sync-loss" and fl.active(t, self.K * self.Ts, self.Ts):
                self.fault_injected.setdefault(j, t)
                lost = True
        if not lost:
            if self.enc.canopen:
                frames.append(self.enc.co_sync(k))   # CiA 301 SYNC (counter), for CANopen devices
            frames.append(self.enc.sync(k, reset=(k == 0)))
            frames += self._drives_sync(k)
        before = self.enc.saturated
        # the drives' measured torques: the plant's drive torques T_d (the lagged actual torque, not the
        # setpoint) at SYNC(k), what the nodes' trip rule checks (None without a plant: not measured)
        td = None if self.plant is None else [float(v) for v in np.asarray(self.plant.torque_drive).ravel()]
        frames += self.enc.meas(self.kind, k, float(omega_m), float(ref), float(load_Nm),
                                [float(v) for v in np.asarray(omega_p).ravel()], td)
        for j, fl in enumerate(self._bus_faults):
            if fl.kind == "sync-jump" and fl.active(t, self.K * self.Ts, self.Ts):
                self.fault_injected.setdefault(j, t)
                frames.append(self.enc.sync(k + int(fl.value)))   # valid: the supervisor's own counter and CRC
        if before == 0 and self.enc.saturated:
            print(f"tbm-hil: warning: sample {k}: measurement(s) outside their DBC range, sent clamped "
                  "(counted in the summary's meas_saturated)", file=sys.stderr)
        return frames

    def _drives_sync(self, k: int) -> list[protocol.Frame]:
        """The drives' TPDO1 at SYNC(k), sent right after it: the plant's drive torques and motor speeds."""
        if self.drives is None:
            return []
        p = self.plant
        if self.plant_faults is not None:
            self.plant_faults.cia402(k * self.Ts, self.drives)
        self._collect = []
        try:
            self.drives.sync(k * self.Ts, p.torque_drive, np.asarray(p.params.q) * p.omega_p)
            return self._collect
        finally:
            self._collect = None

    def _open(self, k: int) -> None:
        self.period = k
        self.open = True
        if self.drives is not None:
            self.drives.begin_sample()
        self._sp = [[] for _ in range(self.M)]
        self._sp_done = [False] * self.M
        # the setting status_period P: agent a sends its STATUS page in the samples with (k + a) mod P = 0
        # (tbm_bus.c); in the others lockstep does not wait for one
        P = max(1, int(self.cfg.controller.get("status_period", 1)))
        self._st_done = [(k + a) % P != 0 for a in range(self.M)]
        self._cnt_done = [False] * self.M

    def _complete(self) -> bool:
        """Lockstep: every agent's setpoints and STATUS page of the sample (and page 5 with expect_counts,
        from sample 1 on); realtime: the setpoints."""
        counts = not self.expect_counts or self.period < 1 or self._priming or all(self._cnt_done)
        return all(self._sp_done) and (self.realtime or (all(self._st_done) and counts))

    def reset(self, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float) -> None:
        """With bc.attach: make sure every agent hears us (see prime); spawned agents need nothing."""
        if self.bc.attach:
            self.prime(omega_p, omega_m, load_Nm, ref)
        self.t_start_wall = time.time()

    def prime(self, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float, attempts: int = 3) -> None:
        """A warm-up sample 0 before the run, repeated until every agent answers.

        Agents that heard an earlier harness remember its alive counters: the first frame of each of
        our identifiers may be rejected (a repeat or a stale counter, tbm_proto.h), which resynchronises
        them. The real run then starts again at SYNC(0) with Reset, so the warm-up leaves no trace in
        the agents' state (a reset restarts from the measurements)."""
        wait = min(self.bc.lockstep_wait_s(), 5.0)
        self._priming = True              # frames counted in the totals, not in sample 0's columns
        try:
            for attempt in range(1, attempts + 1):
                self.primed_attempts = attempt
                self._open(0)
                self._t_sync = self._stamp()
                self._send(self._sample_frames(0, omega_p, omega_m, load_Nm, ref))
                if self._recv_until(self._clock() + wait, lambda: self._complete() or bool(self.config_refused)):
                    if self.config_refused:
                        raise BusError(self._config_message())
                    self._recv_until(self._clock() + 0.05)
                    return
        finally:
            self._priming = False
            self.period = -1
            self.open = False
            self.s_seq_iter[:1] = 0
            self.s_page0_iter[:1] = 0
            self.s_round_trip[:1] = np.nan
            self.s_conv[:, :1] = np.nan
            self.s_qp[:, :1] = np.nan
        missing = [a.index + 1 for a in self.agents if not self._sp_done[a.index]]
        raise BusError(f"--attach: agent(s) {', '.join(map(str, missing))} did not answer a SYNC/MEAS of sample 0 "
                       f"on {self.bc.iface} in {attempts} attempts of {wait:g} s: are they running with "
                       f"--agents {self.M} --n-motors {self.n} --mode {self.cfg.coordination}"
                       f"{' --fd' if self.bc.fd else ''} on {self.bc.iface}?")

    def step(self, k: int, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float) -> StepResult:
        now = self._clock()
        if self.realtime:
            if k == 0:
                self._t0 = now
                if self.injector is not None:
                    self.injector.at_sample(0)
            else:
                if self._t_return is not None:
                    self._gaps.append(now - self._t_return)
                self._process_deferred()  # in the slack of period k-1
                t_k = self._t0 + k * self.Ts
                if self._clock() > t_k + 0.1 * self.Ts:
                    # the harness (plant step, decoding) overran its slot: this sample starts now, with a full
                    # period (the schedule moves on from here)
                    self.overruns += 1
                    self._t0 += self._clock() - t_k
                if self.injector is not None:
                    # the faults of sample k act in the slack of period k-1, before SYNC(k): a killed agent is
                    # reaped (silent) before it
                    self.injector.at_sample(k)
                self._recv_until(self._t0 + k * self.Ts)   # the rest of period k-1: late frames counted there
            t_k = self._t0 + k * self.Ts
            reserve = (min(0.5 * self.Ts, 1.5 * max(self._gaps) + 5e-4) if self._gaps else 0.25 * self.Ts)
            deadline = t_k + self.Ts - reserve
            self._deadline_wall = self._stamp() + (deadline - self._clock())
        else:
            self._drain()                 # whatever is queued (nothing, normally)
            deadline = now + self.bc.lockstep_wait_s()
        self._open(k)
        self._t_sync = self._stamp()
        if 0 <= k < self.K:
            self.s_wall[k] = self._t_sync
        self._send(self._sample_frames(k, omega_p, omega_m, load_Nm, ref))
        done = self._recv_until(deadline, lambda: self._complete() or bool(self.config_refused))
        if self.config_refused:
            raise BusError(self._config_message())
        if not done and not self.realtime:
            raise BusError(self._missing_message(k))
        if not all(self._sp_done):
            for a in self.agents:
                if not self._sp_done[a.index]:
                    a.misses += 1
                    self.supervisor.append({"at_s": k * self.Ts, "by": f"supervisor: no setpoint of agent "
                                                                       f"{a.index + 1} by the deadline"})
            self.s_miss[k] = sum(1 for d in self._sp_done if not d)
        self.open = False
        u = np.zeros(self.n)
        fresh = np.ones(self.n, dtype=bool)
        for a in self.agents:
            u[a.motors] = a.last_setpoint
            fresh[a.motors] = self._sp_done[a.index]
        if self.drives is not None:
            # the drives' torque commands (0 outside Operation enabled); a drive without its RPDO keeps its target
            u = np.asarray(self.drives.commands(), dtype=np.float64)
            fresh = np.array([self.drives.received(i) for i in range(self.n)], dtype=bool)
        self._t_return = self._clock()
        extra = self._counters(k) if self.faults_cfg else {}
        return StepResult(u, int(self.s_seq_iter[k]), 0.0, extra, fresh)

    def _counters(self, k: int) -> dict[str, float]:
        """Cumulative counters at the end of sample k (the trace's count.* columns, for fault_injection)."""
        c: dict[str, float] = {"harness.rejected": float(np.sum(self.s_rejected[: k + 1])),
                               "harness.deadline_misses": float(np.count_nonzero(self.s_miss[: k + 1])),
                               "harness.late_frames": float(sum(self.late.values())),
                               "harness.fault_frames": float(len(self.faults)),
                               "harness.foreign_frames": float(self.foreign)}
        for a in self.agents:
            for name in ("timeouts", "substituted", "bus_errors", "faults", "saturated"):
                if name in a.status:
                    c[f"agent{a.index + 1}.{name}"] = float(a.status[name])
            for i, v in enumerate(a.status.get("rejects", [])):
                if protocol.RX_CLASSES[i] != "ok":
                    c[f"agent{a.index + 1}.rejects.{protocol.RX_CLASSES[i]}"] = float(v)
        lb = getattr(self.bus, "counts", None)
        if self.injector is not None:
            lb = self.injector.counts       # the same names as the loopback bus's
        if isinstance(lb, dict):
            for name, v in lb.items():
                if name != "frames":
                    c[f"bus.{name}"] = float(v)
        return {f"count.{name}": v for name, v in c.items()}

    def take_drive_faults(self) -> list[tuple[int, float]]:
        """(motor 0-based, t_s) of the drive faults (statusword fault bit) since the last call, for the
        machine's supervisor (simulation/loop.py: tbm_superv_drive_fault)."""
        if self.drives is None:
            return []
        out = []
        for ev in self.drives.take_faults():
            out.append((ev.motor, ev.at_s))
            self.supervisor.append({"at_s": ev.at_s, "by": f"supervisor: drive {ev.motor + 1} fault ({ev.reason})"})
        return out

    def fault_events(self) -> tuple[dict[int, float], list[dict[str, Any]], list[dict[str, Any]]]:
        """(the bus faults' first action times by index among the bus faults, the nodes' FAULT/TRIP
        frames, what the supervisor saw), for faults.report."""
        inj = dict(self.fault_injected)
        lb = getattr(self.bus, "injected", None)
        if isinstance(lb, dict):
            # the loopback bus numbers its own faults (the bus faults but the harness's own)
            wire = [j for j, f in enumerate(self._bus_faults) if f.kind not in HARNESS_FAULTS]
            for j, t in lb.items():
                inj[wire[j]] = min(t, inj.get(wire[j], t))
        if self.injector is not None:
            for j, t in self.injector.injected.items():
                inj[j] = min(t, inj.get(j, t))
        return inj, sorted(self.detections, key=lambda d: float(d["at_s"])), \
            sorted(self.supervisor, key=lambda d: float(d["at_s"]))

    def _config_message(self) -> str:
        want = int(native.load().dll.tbm_proto_config_hash(self.config_hash))
        who = "; ".join(f"agent {a + 1} has configuration hash ...{h:04X}"
                        for a, h in sorted(self.config_refused.items()))
        return (f"the agents refuse the configuration (FAULT CONFIG): {who}, the harness expects 0x{want:08X} "
                f"(drive parameters, --set settings, --iterations, --Ts, --coordination and the partition must "
                f"be the same on both sides; protocol version {native.limits()['proto_version']})")

    def _missing_message(self, k: int) -> str:
        parts = []
        for a in self.agents:
            what = [w for w, d in (("SETPOINT", self._sp_done[a.index]), ("STATUS", self._st_done[a.index])) if not d]
            if what:
                got = len(self._sp[a.index])
                parts.append(f"agent {a.index + 1} sent no complete {' and no '.join(what)} for sample {k} "
                             f"({got} setpoint frame(s) of sample {k} received)")
        return (f"lockstep: {'; '.join(parts)} within {self.bc.lockstep_wait_s():g} s on {self.bc.iface} "
                f"({self.frames_rx} frames received so far)")

    def finish(self) -> None:
        """After the last sample: the rest of its period (realtime), a short drain (lockstep)."""
        if self.realtime:
            self._recv_until(self._t0 + self.K * self.Ts)
        else:
            self._recv_until(self._clock() + 0.02)
        self._process_deferred()
        self.open = False
        self.t_end_wall = time.time()

    # -- results --------------------------------------------------------------------------------

    def series(self) -> dict[str, FloatArray]:
        """Per-sample columns for the trace (names under bus.*, grouped under /bus in the rerun trace)."""
        out: dict[str, FloatArray] = {}
        for t in self.frame_types:
            out[f"bus.frames.{t}"] = self.s_frames[t].copy()
        out["bus.frames.rejected"] = self.s_rejected.copy()
        out["bus.frames_per_sample"] = np.sum([self.s_frames[t] for t in self.frame_types], axis=0)
        out["bus.load_pct"] = 100.0 * self.s_bus_time / self.Ts
        out["bus.round_trip_us"] = self.s_round_trip.copy()
        out["bus.deadline_miss"] = self.s_miss.copy()
        for a in range(self.M):
            out[f"bus.compute_us.agent{a + 1}"] = _hold(self.s_compute[a])
            if self.expect_counts:
                out[f"bus.instructions.agent{a + 1}"] = self.s_count[a].copy()   # every sample, NaN: unknown
        out["conv_residual_Nm"] = _max_held(self.s_conv)
        return out

    def iterations_used(self) -> NDArray[np.int64]:
        """Per sample: the STATUS page 0 iterations where an agent sent page 0 for it, else the largest SEQ
        iteration of the sample seen on the bus, else the last known value."""
        out = np.zeros(self.K, dtype=np.int64)
        last = 0
        for k in range(self.K):
            v = self.s_page0_iter[k] or self.s_seq_iter[k]
            if v:
                last = int(v)
            out[k] = last
        return out

    def qp_residual(self) -> FloatArray:
        """Per sample: the largest STATUS page 1 QP residual over the agents (held between pages, 0 before)."""
        return np.nan_to_num(_max_held(self.s_qp), nan=0.0)

    def stats(self) -> dict[str, Any]:
        """Run totals for the summary."""
        duration = self.K * self.Ts
        wall = max(self.t_end_wall - self.t_start_wall, 1e-9)
        harness_rej = {c: n for c, n in self.rx.counts.items() if c != "ok" and n}
        agents_rej: dict[str, dict[str, int]] = {}
        agent_status: dict[str, dict[str, Any]] = {}
        for a in self.agents:
            rej = a.status.get("rejects", [0] * len(protocol.RX_CLASSES))
            agents_rej[str(a.index + 1)] = {c: int(rej[i]) for i, c in enumerate(protocol.RX_CLASSES)
                                            if c != "ok" and rej[i]}
            agent_status[str(a.index + 1)] = {k: a.status[k] for k in ("timeouts", "substituted", "bus_errors",
                                                                       "faults", "saturated") if k in a.status}
        loads = {}
        for b in busload.BUSES:
            if b.fd or not self.bc.fd:
                loads[b.name] = busload.frames_load_pct(self.shapes, duration, b)
        return {
            "frames_tx": self.frames_tx, "frames_rx": self.frames_rx,
            "frames_by_type": {"tx": dict(self.tx_by_type), "rx": dict(self.rx_by_type)},
            "frames_rejected": {"harness": harness_rej, "agents": agents_rej,
                                "total": sum(harness_rej.values()) + sum(sum(v.values()) for v in agents_rej.values())},
            "error_frames": self.error_frames,
            "bus_load_pct": busload.frames_load_pct(self.shapes, duration, self.busmodel),
            "bus_load_bitrate": self.busmodel.name,
            "bus_load_pct_by_bitrate": loads,
            "bus_load_pct_wall": busload.frames_load_pct(self.shapes, wall, self.busmodel),
            "deadline_misses": int(np.count_nonzero(self.s_miss)),
            "deadline_misses_by_agent": {str(a.index + 1): a.misses for a in self.agents},
            "late_frames": dict(self.late, total=sum(self.late.values())),
            "overruns": self.overruns,
            "foreign_frames": self.foreign,
            "faults": len(self.faults), "fault_list": self.faults[:50],
            "agent_status": agent_status,
            "meas_saturated": self.enc.saturated,
            "drives": self.drives.summary() if self.drives is not None else {"protocol": "native"},
            "canopen": {"profile": native.CAN_PROFILES[int(self.plan.profile)],
                        "supervisor_node_id": int(self.plan.supervisor_node_id),
                        "node_ids": {str(a.index + 1): native.canopen_node_id(self.plan, a.index)
                                     for a in self.agents},
                        "nmt": {str(k): v for k, v in sorted(self.co_nmt.items())},
                        "heartbeats": self.co_heartbeats, "bootups": self.co_bootups,
                        "emcy": len(self.co_emcy), "emcy_list": self.co_emcy[:50]},
            "wall_time_s": wall,
            "realtime_factor": duration / wall,
        }


_PAGE_FIELDS = {0: ("mode", "converged", "iterations_used", "conv_residual_Nm"), 1: ("qp_residual", "compute_us"),
                2: (), 3: ("faults",), 4: ("timeouts", "substituted", "bus_errors", "saturated"),
                5: ("compute_count",)}
#: The STATUS page with the instruction count (not in the rotation; tbm_proto.h).
COUNT_PAGE = schema.PROTO_STATUS_ROTATION
_RXI = {c: i for i, c in enumerate(protocol.RX_CLASSES)}
_PAGE_REJECTS = {2: [_RXI[c] for c in ("bad_crc", "bad_counter", "stale_counter", "unknown_id")],
                 3: [_RXI[c] for c in ("bad_length", "bad_fd", "past_sample")]}


def _hold(x: FloatArray) -> FloatArray:
    """Forward-fill NaN (values held between the samples that carried them); NaN before the first."""
    y = np.array(x, dtype=np.float64)
    last = np.nan
    for k in range(y.shape[0]):
        if np.isnan(y[k]):
            y[k] = last
        else:
            last = y[k]
    return y


def _max_held(x: FloatArray) -> FloatArray:
    """Per sample, the largest over the rows (agents) of each row's held values; NaN where none is known."""
    held = np.array([_hold(row) for row in x]).reshape(x.shape)
    out = np.full(x.shape[1], np.nan)
    known = ~np.all(np.isnan(held), axis=0)
    out[known] = np.nanmax(held[:, known], axis=0)
    return out


# -- bus faults on SocketCAN ----------------------------------------------------------------------


class SocketCanFaults:
    """The bus faults of a SocketCAN run that the harness can inject honestly (not --loopback), with the
    loopback bus's meaning (bus/loopback.py):

    * kill-agent:I@T: SIGKILL to agent I's process, reaped (a dead node: silent); with +D it is started again
      at T + D with its command line (restart-agent:I@T: killed and started at once, a new process). A new
      process waits for the next CONFIG with its hash (every proto_config_period samples) and rejoins at a SYNC.
    * babble:ID@T (+D, default 0.1 s): a second socket floods frames of identifier ID with random payloads
      (the loopback bus's babble_frame), one per frame time of the modelled bus (busload.bus_of), sent by the
      kernel's broadcast manager where python-can has it (SocketCAN BCM). vcan has no arbitration: the flood
      loads every receiver of ID, it does not hold frames of higher identifiers back.
    * spoof:ID@T (+D, default one sample): the second socket sends one well-formed frame of identifier ID per
      sample (loopback.spoof_frame: the C codec with the spoofer's own alive counters).

    A fault acts at the start of the first sample k with k Ts >= T (in the slack after the deadline of k - 1,
    before SYNC(k)), as the loopback bus's timers act before the harness's SYNC at the same time;
    injected is k Ts. Frames between the agents never pass the harness on SocketCAN, so drop, delay,
    corrupt and replay stay --loopback only (validate_run)."""

    BABBLE_FRAMES = 32   # payloads the broadcast manager cycles through

    def __init__(self, faults: Sequence[Any], Ts_s: float, steps: int, procs: AgentProcesses | None,
                 node_bus: Any, drive: native.DriveParams, fd: bool, seed: int, model: busload.Bus) -> None:
        from .loopback import babble_frame
        self.faults = list(faults)          # the run's bus faults (BusController._bus_faults): indices match
        self.Ts, self.K, self.procs, self.node_bus = Ts_s, int(steps), procs, node_bus
        self.drive, self.fd, self.model = drive, fd, model
        self.rng = np.random.default_rng(seed)
        self.classes = native.frame_classes()
        self.enc = protocol.Encoder()       # the spoofer's own alive counters
        self.injected: dict[int, float] = {}
        self.counts = {k: 0 for k in ("killed", "restarted", "babbled", "spoofed")}
        self.actions: list[dict[str, Any]] = []   # what was done when (the summary's socketcan_faults)
        self.babbling: dict[int, set[bytes]] = {}   # identifier -> its payloads, while it babbles
        self.tasks: dict[int, Any] = {}
        self._babble_frame = babble_frame
        self.events: list[tuple[int, int, str]] = []
        run_end = self.K * Ts_s
        for j, f in enumerate(self.faults):
            if f.kind == "kill-agent":
                self._at(f.at_s, j, "kill")
                if f.duration_s is not None:
                    self._at(f.at_s + f.duration_s, j, "restart")
            elif f.kind == "restart-agent":
                self._at(f.at_s, j, "restart")
            elif f.kind == "babble":
                self._at(f.at_s, j, "babble")
                self._at(f.end_s(run_end, Ts_s), j, "babble-end")
            elif f.kind == "spoof":
                t, end = f.at_s, f.end_s(run_end, Ts_s)
                while t < end - 1e-9:
                    self._at(t, j, "spoof")
                    t += Ts_s
        self.events.sort()

    def _at(self, t_s: float, j: int, what: str) -> None:
        self.events.append((int(np.ceil(t_s / self.Ts - 1e-9)), j, what))

    def at_sample(self, k: int) -> None:
        """Everything due by sample k (before its SYNC)."""
        while self.events and self.events[0][0] <= k:
            _, j, what = self.events.pop(0)
            self._fire(k, j, what)

    def _fire(self, k: int, j: int, what: str) -> None:
        f = self.faults[j]
        t_wall = time.time()
        if what == "kill" or (what == "restart" and f.kind == "restart-agent"):
            self.injected.setdefault(j, k * self.Ts)
        if what in ("kill", "restart"):
            assert self.procs is not None   # run_bus refuses process faults without the agents it started
            if what == "kill":
                self.procs.kill(f.agent)
                self.counts["killed"] += 1
            else:
                self.procs.restart(f.agent)
                self.counts["restarted"] += 1
            self.actions.append({"spec": f.spec, "action": what, "agent": f.agent, "sample": k,
                                 "took_s": time.time() - t_wall})
        elif what == "babble":
            frames = [self._babble_frame(self.rng, f.ident, self.fd) for _ in range(self.BABBLE_FRAMES)]
            period = self.model.frame_time_s(len(frames[0].data), self.fd)
            self.babbling[f.ident] = {bytes(fr.data) for fr in frames}
            self.tasks[j] = self.node_bus.send_periodic([fr.to_can() for fr in frames], period)
            self.injected.setdefault(j, k * self.Ts)
            self.actions.append({"spec": f.spec, "action": what, "sample": k, "period_s": period})
        elif what == "babble-end":
            self._stop(j)
            self.actions.append({"spec": f.spec, "action": what, "sample": k})
        elif what == "spoof":
            from .loopback import spoof_frame
            fr = spoof_frame(self.enc, self.classes, f.ident, k, self.fd, self.drive)
            if fr is not None:
                self.node_bus.send(fr.to_can(), timeout=SEND_TIMEOUT_S)
                self.injected.setdefault(j, k * self.Ts)
                self.counts["spoofed"] += 1

    def _stop(self, j: int) -> None:
        task = self.tasks.pop(j, None)
        if task is not None:
            task.stop()
        self.babbling.pop(self.faults[j].ident, None)

    def on_frame(self, f: protocol.Frame) -> None:
        """A frame the harness received: the babbler's are counted (babbled: the frames it saw of the flood)."""
        pays = self.babbling.get(f.id)
        if pays is not None and bytes(f.data) in pays:
            self.counts["babbled"] += 1

    def close(self) -> None:
        for j in list(self.tasks):
            self._stop(j)


# -- one run --------------------------------------------------------------------------------------


@dataclass
class BusRun:
    """The result of :func:`run_bus`: the trace and what went wrong at the end (agents' exits)."""

    trace: Trace
    agent_failures: list[str]
    agent_exit_codes: dict[int, int | None]


def _agent_processes(cfg: SimConfig, bc: BusConfig, owners: list[list[int]],
                     cpus: set[int] | None) -> AgentProcesses:
    exe = agent_path(bc.agent)
    check_agent(exe)
    meas_ms, step_ms = bc.timeouts_ms(cfg)
    M = len(owners)
    ids = list(range(1, M + 1))
    # the agents build their caches at start, all at once, each at a cost that grows with n (n = 32: 1.5 s
    # on the host, 0.04 s at n = 8): 16 agents of n = 32 were not ready within 480 s in the VM
    ready_s = (60.0 if in_vm() else 20.0) * max(1.0, M / 2) * max(1.0, cfg.motors / 8)
    procs = AgentProcesses([], ids, log_dir=bc.agent_log_dir, ready_timeout_s=ready_s, cpus=cpus)
    procs.argvs = [agent_argv(exe, AgentSpec(i, tuple(m + 1 for m in owners[i - 1])), iface=bc.iface, fd=bc.fd,
                              agents=M, n_motors=cfg.motors, coordination=cfg.coordination,
                              iterations=cfg.iterations, meas_timeout_ms=meas_ms, step_timeout_ms=step_ms,
                              sync_period_ms=bc.sync_period_ms(),
                              ready_file=procs.ready_file(i), Ts_s=cfg.Ts_s, controller=cfg.controller,
                              partition=cfg.partition, machine=cfg.machine)
                   for i in ids]
    return procs


def open_bus(bc: BusConfig) -> Any:
    """The python-can bus of bc.can_interface() (bus/canif.py)."""
    import can
    ci = bc.can_interface()
    try:
        return canif.open_bus(ci, bc.fd)
    except (OSError, ValueError, can.CanError) as e:
        what = f"SocketCAN interface {ci.channel}" if ci.socketcan else f"the {ci.interface} interface {ci.name}"
        raise BusError(f"cannot open {what}{' (FD)' if bc.fd else ''}: {e}") from None


def log_format(path: str, bc: BusConfig) -> str:
    """The format a log is written in: its extension's (canlog.LOG_FORMATS); --candump FILE: candump."""
    return ".log" if path == bc.candump else check_log_path(path)


def write_logs(log: CanLog, bc: BusConfig) -> None:
    """Every CAN log of the run, with python-can's writer of its format."""
    for path in bc.log_paths():
        log.write(path, log_format(path, bc))


def run_bus(cfg: SimConfig, bc: BusConfig, bus: Any = None, expect_counts: bool = False,
            alive: Callable[[], None] | None = None, live: Any = None) -> BusRun:
    """Run the scenario closed loop with the agents on the bus (spawned, or attached to with bc.attach).

    ``bus``: an open python-can bus to use instead of opening bc.iface; then no agents are started
    (whatever answers on that bus is the controller: a test double, agents attached to, or the PIL relay of
    tbmhil.bus.pil with ``expect_counts`` (STATUS page 5 every sample) and ``alive`` (raises if an agent died)).
    ``live``: an output.live.LiveStream that gets the samples as they complete. A realtime run on a bus with the
    system's clock (not the loopback bus's virtual one) records each sample's SYNC time: trace.wall_time_s."""
    validate_run(cfg, bc, check_daemon=bus is None)
    sock_faults = [f for f in cfg.faults if not bc.loopback and f.kind in PROCESS_FAULTS + NODE_FAULTS]
    if sock_faults and bus is not None:
        raise ValueError(f"--fault {sock_faults[0].spec!r}: needs the SocketCAN bus and the agents tbm-hil run "
                         "starts (or --loopback)")
    lib, drive, scen, plant = prepare(cfg, bus_faults=True)
    M = n_agents(cfg)
    owners = partition(cfg.motors, M, cfg.coordination, cfg.partition)
    meas_ms, step_ms = bc.timeouts_ms(cfg)
    log = CanLog(bc.iface) if bc.log_paths() else None
    opened_here = bus is None and not bc.loopback     # the python-can bus of bc.can_interface()
    settings = native.default_settings(cfg.motors, M, cfg.coordination, lib, Ts_s=cfg.Ts_s,
                                       max_iterations=cfg.iterations, **cfg.overrides())
    if bc.loopback and bus is None:
        from .loopback import LoopbackBus
        bus = LoopbackBus(drive, settings, bc.kind, int(round(meas_ms * 1e3)), int(round(step_ms * 1e3)), cfg.Ts_s,
                          [f for f in cfg.faults if not f.plant and f.kind not in HARNESS_FAULTS],
                          seed=cfg.fault_seed, run_end_s=scen.duration_s, lib=lib,
                          sync_period_us=int(round(1e3 * (bc.sync_period_ms() or 0.0))))
    meta: dict[str, Any] = {
        "precision": "float",
        "transport": "loopback (virtual time)" if bc.loopback else transport_name(bc.can_interface().name),
        "iface": bc.iface, "timing": bc.timing,
        "fd": bc.fd, "bus_kind": bc.kind, "attach": bc.attach, "coordination": cfg.coordination,
        "iterations": cfg.iterations, "agents": M, "partition": [[m + 1 for m in o] for o in owners],
        "agent_timeouts_ms": {"meas": meas_ms, "step": step_ms}, "controller": native.settings_dict(settings),
    }
    if opened_here:
        meta["can"] = bc.can_interface().summary(bc.fd)    # python-can's interface, channel, bit rates
    if bc.timing == "lockstep":
        meta["lockstep_wait_s"] = bc.lockstep_wait_s()
    procs: AgentProcesses | None = None
    spawn = bus is None and not bc.attach
    own_bus = bus is None or bc.loopback
    if bus is None:
        bus = open_bus(bc)
    # the wall-clock timeline: realtime on a bus with the system's clock (the loopback bus's is virtual)
    wall_clock = bc.timing == "realtime" and not hasattr(bus, "wall")
    ctrl: BusController | None = None
    injector: SocketCanFaults | None = None
    node_bus: Any = None
    exit_codes: dict[int, int | None] = {}
    failures: list[str] = []
    # Lockstep: the harness and the agents share one CPU. vcan delivers a frame to every socket in one softirq,
    # so on one CPU no agent can answer a frame before every agent holds it. With several CPUs a SEQ of agent 1
    # could reach agent 2 before the harness's last MEAS chunk; tbm_bus now keeps such a sequence (it used to
    # drop it and time out), and the pin stays as a guard for determinism (docs/hil.md).
    old_affinity = os.sched_getaffinity(0) if bc.pin() and hasattr(os, "sched_getaffinity") else None
    cpus = {min(old_affinity)} if old_affinity else None
    if cpus:
        os.sched_setaffinity(0, cpus)
        meta["cpu_pinned"] = sorted(cpus)
    try:
        if spawn:
            procs = _agent_processes(cfg, bc, owners, cpus)
            procs.start()
        ctrl = BusController(cfg, bc, bus, owners, scen.steps, plant.torque_drive,
                             native.config_hash(drive, settings, lib), log, procs, expect_counts, alive)
        ctrl.attach_plant(plant)
        if int(settings.drives) == DRIVES_CIA402:
            from .cia402 import DriveBank
            ctrl.attach_drives(DriveBank.from_settings(settings, cfg.motors, [float(v) for v in drive.T_max_Nm],
                                                       ctrl.send_raw, lib), plant)
        if sock_faults:
            if any(f.kind in NODE_FAULTS for f in sock_faults):
                node_bus = open_bus(bc)     # the foreign node: its frames reach the harness's socket too
            injector = ctrl.injector = SocketCanFaults(ctrl._bus_faults, cfg.Ts_s, scen.steps, procs, node_bus,
                                                       drive, bc.fd, cfg.fault_seed, ctrl.busmodel)
        if live is not None and wall_clock:
            live.wall_source = lambda: ctrl.s_wall if ctrl is not None else np.zeros(0)
        try:
            pf = PlantFaults(cfg.faults, cfg.Ts_s, scen.duration_s)
            ctrl.plant_faults = pf
            trace = run_loop(cfg, drive, scen, plant, ctrl, meta, label=f"run ({bc.timing}, {bc.kind})",
                             plant_faults=pf, live=live)
            ctrl.finish()
        except (BusError, AgentError) as e:
            detail = ""
            if procs is not None and not isinstance(e, AgentError):
                detail = "\n" + "\n".join(procs.describe(i) for i in procs.ids)
            raise type(e)(f"{e}{detail}") from None
    finally:
        try:
            if injector is not None:
                injector.close()
            if node_bus is not None:
                node_bus.shutdown()
            if procs is not None:
                exit_codes = procs.stop()
                failures = procs.failures()
                procs.cleanup()
        finally:
            if old_affinity:
                os.sched_setaffinity(0, old_affinity)
            if own_bus:
                bus.shutdown()
            if log is not None:
                write_logs(log, bc)
    assert ctrl is not None
    trace.extra.update(ctrl.series())
    if wall_clock:
        trace.wall_time_s = ctrl.s_wall.copy()
    trace.iterations_used = ctrl.iterations_used()
    trace.qp_residual = ctrl.qp_residual()
    trace.meta.update(ctrl.stats())
    if hasattr(bus, "stats"):
        trace.meta.update(bus.stats())
    if cfg.faults:
        fault_summary(trace, cfg, pf, ctrl)   # again, with what arrived after the last sample
    trace.meta["agent_exit_codes"] = {str(i): rc for i, rc in exit_codes.items()}
    if injector is not None:
        trace.meta["socketcan_faults"] = {"counts": dict(injector.counts), "actions": injector.actions[:50]}
    if bc.attach and ctrl.primed_attempts:
        trace.meta["attach_prime_attempts"] = ctrl.primed_attempts
    if log is not None:
        trace.meta["can_logs"] = [{"path": str(p), "format": log_format(p, bc), "frames": len(log)}
                                  for p in bc.log_paths()]
    return BusRun(trace, failures, exit_codes)
