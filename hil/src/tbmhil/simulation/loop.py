# SPDX-License-Identifier: Apache-2.0
"""Closed loop: scenario -> plant -> controller -> trace.

Each sample k the controller reads the measurements at t_k (pinion speeds, cutterhead speed,
load torque) and the reference, decides the n torque setpoints, and the plant integrates over
[t_k, t_k + Ts) with those setpoints behind the drives' first-order lag (Remark 5).

The controller is anything with `reset` and `step` (the `Controller` protocol below): the C
controller in this process (`InProcessController`, used by `tbm-hil sim`) or the agents over CAN
(`tbmhil.bus.harness.BusController`, used by `tbm-hil run`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control import native
from ..output.trace import Progress, Trace
from ..params import MeshNonlinearity
from .faults import CIA402_KINDS, Fault, PlantFaults, report, validate_faults
from .plant import DRIVE_STALE_TIMEOUT_S
from .scenarios import SCENARIOS, Scenario, make_scenario

PLANTS = ("linear", "nonlinear")
FloatArray = NDArray[np.float64]


@dataclass
class SimConfig:
    """One simulation run (the options shared by `tbm-hil sim` and `tbm-hil run`)."""

    scenario: str = "set3"
    coordination: str = "sequential"
    iterations: int = 3
    motors: int = 4
    agents: int = 2
    duration_s: float | None = None
    seed: int = 0
    plant: str = "nonlinear"
    torque_Nm: float | None = None
    load_Nm: float | None = None
    load_period_s: float | None = None
    profile_csv: str | None = None
    Ts_s: float = 0.01
    drive_tau_s: float = 0.002
    substeps: int = 20
    double: bool = False
    fd: bool = False            # CAN FD frames between the agents (sim: the in-process nodes' frames too)
    controller: dict[str, Any] = field(default_factory=dict)  # overrides of tbm_agent_settings_t fields
    progress: bool = False
    drive_stale_timeout_s: float = DRIVE_STALE_TIMEOUT_S   # the plant's drives: stale setpoint -> 0 N m
    faults: list[Fault] = field(default_factory=list)       # --fault (simulation/faults.py)
    fault_seed: int = 0                                     # the bus faults' random draws
    machine: str | None = None  # machine file (control/machine.py): the drive's parameters come from it
    partition: list[int] | None = None  # the agent (0-based) of each motor; None: contiguous groups

    def overrides(self) -> dict[str, Any]:
        """The settings overrides of native.default_settings: the controller's and the partition."""
        return {**self.controller, **({"agent_of_motor": list(self.partition)} if self.partition else {})}
    # Drive failures (motor 1-based, t_s): from t_s on that motor's run-time torque limit is 0
    # (tbm_agent_set_limits on every agent; the in-process controller only).
    drive_fail: list[tuple[int, float]] = field(default_factory=list)
    rated_torque_Nm: float | None = None   # T_N of every motor for the supervisor (None: 1875 N m)

    def validate(self) -> None:
        for motor, _ in self.drive_fail:
            if not 1 <= motor <= self.motors:
                raise ValueError(f"drive-fail motor must be within 1..{self.motors}, got {motor}")
        if self.scenario not in SCENARIOS:
            raise ValueError(f"unknown scenario {self.scenario!r}; choose from {', '.join(SCENARIOS)}")
        if self.coordination not in native.COORDINATIONS:
            raise ValueError(f"unknown coordination {self.coordination!r}; "
                             f"choose from {', '.join(native.COORDINATIONS)}")
        if self.plant not in PLANTS:
            raise ValueError(f"unknown plant {self.plant!r}; choose from {', '.join(PLANTS)}")
        p_max = native.limits()["proto_max_iterations"]
        if not 1 <= self.iterations <= p_max:
            raise ValueError(f"iterations must be within 1..{p_max} (the SEQ frame's iteration field), "
                             f"got {self.iterations}")
        n_max = native.limits()["max_motors"]
        if not 1 <= self.motors <= n_max:
            raise ValueError(f"motors must be within 1..{n_max} (this build), got {self.motors}")
        if self.coordination != "centralized" and not 1 <= self.agents <= self.motors:
            raise ValueError(f"agents must be within 1..motors ({self.motors}), got {self.agents}")
        bus_max = native.limits()["bus_max_agents"]
        if self.coordination != "centralized" and self.agents > bus_max:
            raise ValueError(f"agents must be at most {bus_max}, the agents one bus addresses, got {self.agents}")
        if self.torque_Nm is not None and self.scenario != "openloop":
            raise ValueError("--torque applies to the openloop scenario only")
        if "max_iterations" in self.controller:   # the C field of `iterations`
            raise ValueError("--set max_iterations: use --iterations")
        if "Ts_s" in self.controller:
            raise ValueError("--set Ts_s: use --Ts (the plant and the controller share it)")
        if not self.drive_stale_timeout_s > 0.0:
            raise ValueError(f"--drive-timeout must be > 0 s, got {self.drive_stale_timeout_s}")
        if self.partition is not None and len(self.partition) != self.motors:
            raise ValueError(f"the partition names the agent of {len(self.partition)} motors, not {self.motors}")


@dataclass
class StepResult:
    """What a controller did in one sample."""

    torque_Nm: FloatArray
    iterations_used: int = 0
    qp_residual: float = 0.0
    extra: dict[str, float] = field(default_factory=dict)  # more per-sample values for the trace
    fresh: NDArray[np.bool_] | None = None   # per motor: a setpoint arrived for this sample (None: all)


class Controller(Protocol):
    def reset(self, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float) -> None: ...

    def step(self, k: int, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float) -> StepResult: ...


class InProcessController:
    """The C controller in this process through the binding (tbm_coord_step): the agents' bus nodes
    on the library's loopback bus, exchanging the frames they exchange over CAN."""

    def __init__(self, cfg: SimConfig, drive: native.DriveParams, lib: native.Lib) -> None:
        self.c = native.Coordinator(drive, agents=cfg.agents, coordination=cfg.coordination, lib=lib,
                                    Ts_s=cfg.Ts_s, bus="fd" if cfg.fd else "classic",
                                    max_iterations=cfg.iterations, **cfg.overrides())
        self.Ts = cfg.Ts_s
        self.detections: list[dict[str, Any]] = []
        self.fault_frames = 0
        self._drive_torque: FloatArray | None = None

    def meta(self) -> dict[str, Any]:
        return controller_meta(self.c)

    def reset(self, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float) -> None:
        self.c.reset()   # the next step's SYNC carries Reset: every agent restarts from its measurement

    def set_limits(self, T_max_now_Nm: ArrayLike) -> None:
        """Run-time torque limits of every motor (0: a failed drive), from the next step on."""
        self.c.set_limits(T_max_now_Nm)

    def measure_drives(self, torque_Nm: ArrayLike) -> None:
        """The drives' measured torques (the plant's T_d, N m) for the next step's MEAS: what the
        nodes' trip rule checks (tbm_bus.h)."""
        self._drive_torque = np.asarray(torque_Nm, dtype=np.float64).copy()

    def step(self, k: int, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float) -> StepResult:
        u, info = self.c.step(omega_p, omega_m, load_Nm, ref, self._drive_torque)
        if info.faults:
            self.detections.append({"at_s": k * self.Ts, "by": f"agents: {info.faults} FAULT frame(s) on the "
                                                                "in-process bus (tbm_coord)"})
        self.fault_frames += info.faults
        return StepResult(u, info.iterations_used, info.qp_residual, {"conv_residual_Nm": info.conv_residual_Nm,
                                                                       "count.fault_frames": self.fault_frames})

    def fault_events(self) -> tuple[dict[int, float], list[dict[str, Any]], list[dict[str, Any]]]:
        """(bus faults' injection times: none here, the nodes' detections, the supervisor's: none)."""
        return {}, self.detections, []


def controller_meta(c: native.Coordinator) -> dict[str, Any]:
    """Settings and per-agent QP facts of a controller, for the summary."""
    return {"agents": len(c.agents), "controller": native.settings_dict(c.settings),
            "config_hash": f"0x{c.config_hash:08X}",   # tbm_agent_config_hash, what tbm-agent --print-config shows
            "qp": [{"n_z": f.n_z, "condition": f.condition, "L": f.L, "mu": f.mu,
                    "bound_iterations": f.bound_iterations, "qp_iterations": f.qp_iterations,
                    "certified": f.certified} for f in c.facts()]}


def prepare(cfg: SimConfig, bus_faults: bool = False) -> tuple[native.Lib, native.DriveParams, Scenario, Any]:
    """The library, the parameters, the scenario and its plant (in the initial state); bus faults in
    cfg.faults only with bus_faults (`tbm-hil run`)."""
    cfg.validate()
    if any(not f.plant for f in cfg.faults) and not bus_faults:
        bad = next(f for f in cfg.faults if not f.plant)
        raise ValueError(f"--fault {bad.spec!r}: a bus fault needs `tbm-hil run` (the in-process controller's "
                         "frames never leave the library)")
    lib = native.load(cfg.double)
    if cfg.machine:
        from ..control import machine
        drive = machine.load(cfg.machine, lib).drive
        if drive.plant.n != cfg.motors:
            raise ValueError(f"the machine file {cfg.machine} has {drive.plant.n} motors, not {cfg.motors}")
    else:
        drive = native.default_params(cfg.motors, lib)
    scen = make_scenario(cfg.scenario, params=drive.plant, duration_s=cfg.duration_s, Ts_s=cfg.Ts_s,
                         seed=cfg.seed, torque_Nm=cfg.torque_Nm, load_Nm=cfg.load_Nm,
                         load_period_s=cfg.load_period_s, profile_csv=cfg.profile_csv)
    nonlinear = MeshNonlinearity() if cfg.plant == "nonlinear" else None
    plant = scen.make_plant(nonlinear=nonlinear, drive_tau_s=cfg.drive_tau_s, substeps=cfg.substeps,
                            drive_stale_timeout_s=cfg.drive_stale_timeout_s)
    validate_faults(cfg.faults, cfg.motors, 1 if cfg.coordination == "centralized" else cfg.agents, scen.duration_s)
    return lib, drive, scen, plant


def run_loop(cfg: SimConfig, drive: native.DriveParams, scen: Scenario, plant: Any,
             ctrl: Controller | None, meta: dict[str, Any], label: str = "sim",
             plant_faults: PlantFaults | None = None, live: Any = None) -> Trace:
    """Run the scenario with `ctrl` (None: the scenario's open-loop torques) and return its trace.

    live: an output.live.LiveStream that gets every sample as it completes (the live rerun view)."""
    n, K = cfg.motors, scen.steps
    meta = {"scenario": cfg.scenario, "plant": cfg.plant, "seed": cfg.seed, "Ts_s": cfg.Ts_s,
            "duration_s": scen.duration_s, "motors": n, "description": scen.description,
            **({"load_period_s": scen.load_period_s} if cfg.scenario == "set3" else {}),
            **({"machine": cfg.machine} if cfg.machine else {}), **meta}
    if ctrl is None:
        meta.update(coordination="none", iterations=0, agents=0)
    omega_m = np.empty(K)
    omega_p = np.empty((K, n))
    torque_set = np.empty((K, n))
    torque_drive = np.empty((K, n))
    iters = np.zeros(K, dtype=np.int64)
    qp_res = np.zeros(K)
    solve_us = np.zeros(K)
    extra: dict[str, FloatArray] = {}
    ref = scen.reference_rad_s
    load = np.array(scen.load_Nm, dtype=np.float64)
    pf = plant_faults if plant_faults is not None else PlantFaults(cfg.faults, cfg.Ts_s, scen.duration_s)
    no_sp = np.zeros((K, n))
    stale = np.zeros((K, n))

    open_loop_torque = scen.torque_Nm
    if ctrl is not None:
        ctrl.reset(plant.omega_p, plant.omega_m, float(load[0]), float(ref[0]))
    elif open_loop_torque is None:
        raise ValueError(f"scenario {cfg.scenario!r} has no open-loop torques: it needs a controller")
    progress = Progress(K, f"{label} {cfg.scenario}", enabled=cfg.progress)
    if live is not None:
        live.bind(dict(t_s=scen.time_s, omega_m_ref=ref, omega_m=omega_m, omega_p=omega_p, torque_set=torque_set,
                       torque_drive=torque_drive, load_Nm=load, iterations_used=iters, qp_residual=qp_res,
                       solve_time_us=solve_us, i_m=drive.plant.i_m, torque_min_Nm=drive.T_min_Nm,
                       torque_max_Nm=drive.T_max_Nm, meta=meta))
    fail_at: dict[int, list[int]] = {}
    for motor, t_s in cfg.drive_fail:
        fail_at.setdefault(int(round(t_s / cfg.Ts_s)), []).append(motor - 1)
    limits = np.array(drive.T_max_Nm, dtype=np.float64)
    # The machine's supervisor (tbm_superv.h, in C): trips on the drives' measured torques and
    # omega_m, the output limit on the reference, the setpoints outside [0, T_max] counted.
    superv = native.Supervisor(drive, native.load(cfg.double),
                               None if cfg.rated_torque_Nm is None else [cfg.rated_torque_Nm] * n)
    for k in range(K):
        t_k = k * cfg.Ts_s
        wp = plant.omega_p
        wm = plant.omega_m
        omega_p[k] = wp
        omega_m[k] = wm
        torque_drive[k] = plant.torque_drive
        load[k] = pf.load(t_k, float(load[k]))
        fresh = None
        if ctrl is None:
            assert open_loop_torque is not None
            u = open_loop_torque[k]
        else:
            if k in fail_at:
                limits[fail_at[k]] = 0.0
                set_limits = getattr(ctrl, "set_limits", None)
                if set_limits is None:
                    raise ValueError("drive failures need the in-process controller")
                set_limits(limits)
            # what the controller reads, not the plant's state: the meas-glitch faults
            # (--fault meas-glitch, faults.glitch)
            mwp, mwm, mload = pf.measure(t_k, wp, wm, float(load[k]))
            # the drives' measured torques (the lagged actual T_d) for the nodes' trip rule: the
            # in-process controller's MEAS (the bus harness reads them from its plant)
            measure_drives = getattr(ctrl, "measure_drives", None)
            if measure_drives is not None:
                measure_drives(plant.torque_drive)
            t0 = time.perf_counter()
            r = ctrl.step(k, mwp, mwm, mload, superv.ref(float(ref[k])))
            solve_us[k] = (time.perf_counter() - t0) * 1e6
            # CiA 402 drives (tbm-hil run --drives cia402): a drive's fault reaches the supervisor
            for motor, at_s in getattr(ctrl, "take_drive_faults", lambda: [])():
                superv.drive_fault(motor, at_s)
            u = r.torque_Nm
            fresh = r.fresh
            iters[k] = r.iterations_used
            qp_res[k] = r.qp_residual
            for name, value in r.extra.items():
                extra.setdefault(name, np.zeros(K))[k] = value
        torque_set[k] = u
        if ctrl is not None:
            superv.check_setpoints(u)
        pf.drives(t_k, plant)
        plant.step(u, float(load[k]), fresh)
        superv.step((k + 1) * cfg.Ts_s, cfg.Ts_s, plant.torque_drive, plant.omega_m)
        if fresh is not None:
            no_sp[k] = ~fresh
        stale[k] = plant.stale
        progress.update(k + 1)
        if live is not None:
            live.update(k, force=k == K - 1)
    progress.close()
    # the supervisor's trips (tbm_superv.h); summarize() adds the TRIP frames of a bus run
    meta.update(supervisor_trips=superv.trips, supervisor_violations=superv.violations,
                ref_clamped=superv.ref_clamped)
    if cfg.faults or no_sp.any() or stale.any():
        for i in range(n):
            extra[f"drive.no_setpoint.m{i + 1}"] = no_sp[:, i]
            extra[f"drive.stale.m{i + 1}"] = stale[:, i]
    if not cfg.faults:
        extra = {k: v for k, v in extra.items() if not k.startswith("count.")}
    trace = Trace(meta=meta, t_s=scen.time_s, omega_m_ref=ref, omega_m=omega_m, omega_p=omega_p,
                 i_m=drive.plant.i_m, torque_set=torque_set, torque_drive=torque_drive,
                 torque_min_Nm=drive.T_min_Nm, torque_max_Nm=drive.T_max_Nm, load_Nm=load,
                 iterations_used=iters, qp_residual=qp_res, solve_time_us=solve_us, extra=extra)
    if cfg.faults:
        fault_summary(trace, cfg, pf, ctrl)
    return trace


def fault_summary(trace: Trace, cfg: SimConfig, pf: PlantFaults, ctrl: Any) -> None:
    """trace.meta["fault_injection"] (faults.report) from the plant's and the controller's records."""
    bus_inj, nodes, sup = ctrl.fault_events() if hasattr(ctrl, "fault_events") else ({}, [], [])
    injected: dict[int, float] = {}
    plant_idx = [j for j, f in enumerate(cfg.faults) if f.plant]
    bus_idx = [j for j, f in enumerate(cfg.faults) if not f.plant]
    for local, t in pf.injected.items():
        injected[plant_idx[local]] = t
    for local, t in bus_inj.items():
        injected[bus_idx[local]] = t
    counters = {k.removeprefix("count."): v for k, v in trace.extra.items() if k.startswith("count.")}
    for i in range(trace.n_motors):
        col = trace.extra.get(f"drive.stale.m{i + 1}")
        if col is not None:
            counters[f"plant.stale_samples.m{i + 1}"] = np.cumsum(col)
    trace.meta["fault_injection"] = report(trace, cfg.faults, injected, nodes, sup, counters)
    trace.meta["faults"] = [f.spec for f in cfg.faults]
    trace.meta["fault_seed"] = cfg.fault_seed
    trace.meta["drive_stale_timeout_s"] = cfg.drive_stale_timeout_s


def build_sim(cfg: SimConfig) -> tuple[native.DriveParams, Scenario, Any, InProcessController | None, dict[str, Any]]:
    """Everything a run in this process needs; bad settings fail here, before the run."""
    for f in cfg.faults:
        if f.kind in CIA402_KINDS:
            raise ValueError(f"--fault {f.spec!r}: acts on simulated CiA 402 drives: `tbm-hil run --drives cia402`")
    lib, drive, scen, plant = prepare(cfg)
    meta: dict[str, Any] = {"precision": "double" if lib.double else "float", "transport": "in-process"}
    ctrl: InProcessController | None = None
    if scen.torque_Nm is None:
        ctrl = InProcessController(cfg, drive, lib)
        meta.update(coordination=cfg.coordination, iterations=cfg.iterations, **ctrl.meta())
    return drive, scen, plant, ctrl, meta


def run_sim(cfg: SimConfig) -> Trace:
    """Run one scenario with the controller in this process (open loop for `openloop`)."""
    drive, scen, plant, ctrl, meta = build_sim(cfg)
    return run_loop(cfg, drive, scen, plant, ctrl, meta)
