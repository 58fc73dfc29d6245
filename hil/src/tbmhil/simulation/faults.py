# SPDX-License-Identifier: Apache-2.0
"""Fault injection: the `--fault SPEC` of `tbm-hil sim` and `tbm-hil run`, and the summary's
``fault_injection`` list.

SPEC is ``KIND[:ARG...][@T[+D]]`` (T, D in s of simulated time):

plant (`sim` and `run`)
  drive-fail:M@T             drive M (1-based) loses its torque capability: its torque is 0 from T
  drive-stuck:M:NM@T         drive M's torque is stuck at NM (N m) from T
  drive-overshoot:M:FACTOR@T drive M delivers FACTOR x its setpoint from T
  meas-glitch:SIGNAL:VALUE@T one sample of a measurement replaced by VALUE (SIGNAL omega_m, omega_p_<i>, load)
  load-step:NM@T             the load torque rises by NM (N m) from T (the load sensor measures it)
  drive-fault:M@T            CiA 402 drive M faults at T (statusword fault bit, no torque); with +D its cause
                             clears at T + D and a fault reset brings it back (`run --drives cia402` only)
bus (`run`; every frame passes the injector on the loopback bus, `run --loopback`)
  drop:P[:CLASS]             each frame (of CLASS: SEQ, MEAS, SETPOINT, SYNC) lost with probability P
  delay:MS                   every frame sent MS later
  corrupt:P                  each frame delivered with 1..3 flipped payload bits with probability P
  replay:P                   each frame delivered once more, up to one sample later, with probability P
  kill-agent:I@T             agent I (1-based) silent from T (with +D: restarted at T + D)
  restart-agent:I@T          agent I restarts at T (a new process: state lost, waits for CONFIG)
  babble:ID@T                a node floods the bus with frames of identifier ID (default D 0.1 s)
  spoof:ID@T                 a foreign node sends a well-formed frame of identifier ID (each sample for D)
  sync-loss@T                the supervisor sends no SYNC from T
  sync-jump:N@T              the supervisor sends one valid SYNC N samples ahead at T

Without @T a probabilistic bus fault acts from t = 0; the other kinds need @T. +D ends the fault at
T + D (default: the end of the run; one sample for meas-glitch, sync-jump and restart-agent).
"""

from __future__ import annotations

import argparse
import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

PLANT_KINDS = ("drive-fail", "drive-stuck", "drive-overshoot", "meas-glitch", "load-step", "drive-fault")
#: plant kinds that act on the simulated CiA 402 drives (bus/cia402.py), not on Plant.set_drive_fault
CIA402_KINDS = ("drive-fault",)
BUS_KINDS = ("drop", "delay", "corrupt", "replay", "kill-agent", "restart-agent", "babble", "spoof",
             "sync-loss", "sync-jump")
KINDS = PLANT_KINDS + BUS_KINDS
#: CLASS of drop: the protocol's message types (tbm_msg_type_t names, upper case)
DROP_CLASSES = ("SEQ", "MEAS", "SETPOINT", "SYNC")
#: kinds whose spec needs no @T (they act from t = 0 by default)
PROBABILISTIC = ("drop", "delay", "corrupt", "replay")
#: kinds that last one sample unless +D says otherwise
ONE_SAMPLE = ("meas-glitch", "sync-jump", "restart-agent", "spoof")
BABBLE_DEFAULT_S = 0.1
#: |omega_m - ref| band of recovered_at_s, rad/s (the gear-mesh ripple bound tests/test_sim.py uses for "settled")
RECOVERY_TOL_RAD_S = 0.1

_ARGS = {  # kind -> argument names (parsed in order)
    "drive-fail": ("motor",), "drive-stuck": ("motor", "value"), "drive-overshoot": ("motor", "value"),
    "meas-glitch": ("signal", "value"), "load-step": ("value",), "drive-fault": ("motor",),
    "drop": ("p", "cls?"), "delay": ("ms",), "corrupt": ("p",), "replay": ("p",),
    "kill-agent": ("agent",), "restart-agent": ("agent",), "babble": ("ident",), "spoof": ("ident",),
    "sync-loss": (), "sync-jump": ("value",),
}
FORMS = {"drive-fail": "drive-fail:M@T", "drive-stuck": "drive-stuck:M:NM@T",
         "drive-overshoot": "drive-overshoot:M:FACTOR@T", "meas-glitch": "meas-glitch:SIGNAL:VALUE@T",
         "load-step": "load-step:NM@T", "drive-fault": "drive-fault:M@T",
         "drop": "drop:P[:CLASS]", "delay": "delay:MS", "corrupt": "corrupt:P",
         "replay": "replay:P", "kill-agent": "kill-agent:I@T", "restart-agent": "restart-agent:I@T",
         "babble": "babble:ID@T", "spoof": "spoof:ID@T", "sync-loss": "sync-loss@T", "sync-jump": "sync-jump:N@T"}
_SPEC = re.compile(r"^(?P<body>[^@]+?)(?:@(?P<at>[^+]+)(?:\+(?P<dur>.+))?)?$")
_SIGNAL = re.compile(r"^(omega_m|load|omega_p_(?P<i>[1-9]\d*))$")


@dataclass(frozen=True)
class Fault:
    """One parsed --fault SPEC (motor, agent: 1-based as in the spec)."""

    spec: str
    kind: str
    at_s: float = 0.0
    duration_s: float | None = None   # None: the kind's default (to the end, or one sample)
    p: float = 0.0
    cls: str | None = None
    ms: float = 0.0
    motor: int = 0
    agent: int = 0
    ident: int = 0
    value: float = 0.0
    signal: str = ""

    @property
    def plant(self) -> bool:
        return self.kind in PLANT_KINDS

    def end_s(self, run_end_s: float, Ts_s: float) -> float:
        """When the fault is over (exclusive)."""
        if self.duration_s is not None:
            return self.at_s + self.duration_s
        if self.kind in ONE_SAMPLE:
            return self.at_s + Ts_s
        if self.kind == "babble":
            return self.at_s + BABBLE_DEFAULT_S
        return max(run_end_s, self.at_s)

    def active(self, t_s: float, run_end_s: float, Ts_s: float) -> bool:
        return self.at_s - 1e-9 <= t_s < self.end_s(run_end_s, Ts_s) - 1e-9


def _num(text: str, what: str, spec: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"--fault {spec!r}: {what} is not a number: {text!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"--fault {spec!r}: {what} must be finite, got {text}")
    return v


def _int(text: str, what: str, spec: str, lo: int, hi: int) -> int:
    try:
        v = int(text, 0)
    except ValueError:
        raise ValueError(f"--fault {spec!r}: {what} is not an integer: {text!r}") from None
    if not lo <= v <= hi:
        raise ValueError(f"--fault {spec!r}: {what} must be within {lo}..{hi}, got {v}")
    return v


def parse_fault(text: str) -> Fault:
    """A Fault from SPEC (the module comment); ValueError saying what is wrong."""
    spec = text.strip()
    mo = _SPEC.match(spec)
    if not mo:
        raise ValueError(f"--fault {text!r}: expected KIND[:ARG...][@T[+D]]")
    kind, *args = mo["body"].split(":")
    if kind not in KINDS:
        raise ValueError(f"--fault {text!r}: unknown kind {kind!r}; choose from {', '.join(KINDS)}")
    names = _ARGS[kind]
    need = [n for n in names if not n.endswith("?")]
    if not len(need) <= len(args) <= len(names):
        raise ValueError(f"--fault {text!r}: {kind} takes {FORMS[kind]}")
    kw: dict[str, Any] = {}
    for name, a in zip(names, args):
        name = name.rstrip("?")
        if name == "motor":
            kw["motor"] = _int(a, "motor M", spec, 1, 32)
        elif name == "agent":
            kw["agent"] = _int(a, "agent I", spec, 1, 16)
        elif name == "ident":
            kw["ident"] = _int(a, "identifier ID", spec, 0, 0x7FF)
        elif name == "p":
            p = _num(a, "probability P", spec)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"--fault {text!r}: probability P must be within 0..1, got {a}")
            kw["p"] = p
        elif name == "cls":
            if a.upper() not in DROP_CLASSES:
                raise ValueError(f"--fault {text!r}: CLASS must be one of {', '.join(DROP_CLASSES)}, got {a!r}")
            kw["cls"] = a.upper()
        elif name == "ms":
            ms = _num(a, "delay MS", spec)
            if not 0.0 <= ms <= 1e4:
                raise ValueError(f"--fault {text!r}: delay MS must be within 0..10000, got {a}")
            kw["ms"] = ms
        elif name == "signal":
            if not _SIGNAL.match(a):
                raise ValueError(f"--fault {text!r}: SIGNAL must be omega_m, omega_p_<i> (i = 1..n) or load, got {a!r}")
            kw["signal"] = a
        elif name == "value":
            kw["value"] = _num(a, "the value", spec)
    if kind == "drive-stuck" and kw["value"] < 0:
        raise ValueError(f"--fault {text!r}: the stuck torque must be >= 0 N m")
    if kind == "drive-overshoot" and kw["value"] < 0:
        raise ValueError(f"--fault {text!r}: FACTOR must be >= 0")
    if kind == "sync-jump":
        n = kw["value"]
        if n != int(n) or not 1 <= n <= 0xFFFF:
            raise ValueError(f"--fault {text!r}: N must be an integer within 1..65535 samples, got {n:g}")
    if mo["at"] is None:
        if kind not in PROBABILISTIC:
            raise ValueError(f"--fault {text!r}: {kind} needs @T (the time of the fault, s)")
        at = 0.0
    else:
        at = _num(mo["at"], "T", spec)
        if at < 0:
            raise ValueError(f"--fault {text!r}: T must be >= 0 s, got {mo['at']}")
    dur = None
    if mo["dur"] is not None:
        dur = _num(mo["dur"], "D", spec)
        if not dur > 0:
            raise ValueError(f"--fault {text!r}: D must be > 0 s, got {mo['dur']}")
        if kind == "meas-glitch":
            raise ValueError(f"--fault {text!r}: a meas-glitch is one sample (no +D)")
    return Fault(spec=spec, kind=kind, at_s=at, duration_s=dur, **kw)


def glitch(signal: str, value: float, at_s: float) -> Fault:
    """The meas-glitch fault: at the sample at at_s the controller reads `value` instead of `signal`
    (omega_m, load or omega_p_<i>, 1-based); the same Fault as `--fault meas-glitch:SIGNAL:VALUE@T`."""
    return parse_fault(f"meas-glitch:{signal}:{float(value)!r}@{float(at_s)!r}")


def fault_arg(text: str) -> Fault:
    """argparse type of --fault."""
    try:
        return parse_fault(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e).removeprefix(f"--fault {text!r}: ")) from None


def validate_faults(faults: list[Fault], motors: int, agents: int, duration_s: float) -> None:
    """Checks that need the run's size (ValueError)."""
    for f in faults:
        if f.motor > motors:
            raise ValueError(f"--fault {f.spec!r}: motor {f.motor}: the machine has {motors} motors")
        if f.agent > agents:
            raise ValueError(f"--fault {f.spec!r}: agent {f.agent}: the run has {agents} agents")
        mo = _SIGNAL.match(f.signal) if f.signal else None
        if mo and mo["i"] and int(mo["i"]) > motors:
            raise ValueError(f"--fault {f.spec!r}: {f.signal}: the machine has {motors} pinions")
        if f.at_s >= duration_s:
            raise ValueError(f"--fault {f.spec!r}: T = {f.at_s:g} s is not within the run (0..{duration_s:g} s)")


# -- the plant side -------------------------------------------------------------------------------

class PlantFaults:
    """The plant-side faults of a run, applied by the loop each sample k (t = k Ts)."""

    def __init__(self, faults: list[Fault], Ts_s: float, run_end_s: float) -> None:
        self.faults = [f for f in faults if f.plant]
        self.Ts, self.end = Ts_s, run_end_s
        self.injected: dict[int, float] = {}   # index in faults -> first time it acted, s

    def _on(self, f: Fault, t: float) -> bool:
        return f.active(t, self.end, self.Ts)

    def _mark(self, f: Fault, t: float) -> None:
        self.injected.setdefault(self.faults.index(f), t)

    def load(self, t: float, load_Nm: float) -> float:
        out = load_Nm
        for f in self.faults:
            if f.kind == "load-step" and self._on(f, t):
                self._mark(f, t)
                out += f.value
        return out

    def measure(self, t: float, omega_p: NDArray[np.float64], omega_m: float,
                load_Nm: float) -> tuple[NDArray[np.float64], float, float]:
        """The measurements the controller reads (one sample replaced by a meas-glitch)."""
        wp = omega_p
        for f in self.faults:
            if f.kind == "meas-glitch" and self._on(f, t):
                self._mark(f, t)
                if f.signal == "omega_m":
                    omega_m = f.value
                elif f.signal == "load":
                    load_Nm = f.value
                else:
                    wp = np.array(wp, dtype=np.float64)
                    wp[int(f.signal.rsplit("_", 1)[1]) - 1] = f.value
        return wp, omega_m, load_Nm

    def drives(self, t: float, plant: Any) -> None:
        """Set the drive faults active at t on the plant (Plant.set_drive_fault)."""
        for i in range(plant.n):
            mode, value = "ok", 0.0
            for f in self.faults:
                if f.motor == i + 1 and f.kind.startswith("drive-") and f.kind not in CIA402_KINDS and self._on(f, t):
                    self._mark(f, t)
                    mode, value = f.kind.removeprefix("drive-"), f.value
            plant.set_drive_fault(i, mode, value)


    def cia402(self, t: float, drives: Any) -> None:
        """The drive-fault faults at t on the simulated CiA 402 drives (cia402.DriveBank): the cause of
        the fault is present while the fault is active."""
        for i, d in enumerate(drives.drives):
            on = False
            for f in self.faults:
                if f.kind in CIA402_KINDS and f.motor == i + 1 and self._on(f, t):
                    self._mark(f, t)
                    on = True
            d.set_fault(on)


# -- the summary ----------------------------------------------------------------------------------

def _max_abs(x: NDArray[np.float64]) -> float | None:
    return float(np.max(np.abs(x))) if x.size else None


def report(trace: Any, faults: list[Fault], injected: dict[int, float],
           detections: list[dict[str, Any]], supervisor: list[dict[str, Any]],
           counters: dict[str, NDArray[np.float64]]) -> list[dict[str, Any]]:
    """The summary's fault_injection list, one entry per fault (docs/faults.md says what each field means).

    injected: fault index -> first time it acted (s); detections: FAULT/TRIP frames of the nodes
    ({at_s, by}); supervisor: what the harness saw ({at_s, by}); counters: cumulative per-sample
    series (K,) whose change over the fault's window is reported when it is not zero."""
    t = trace.t_s
    K = t.shape[0]
    Ts = float(t[1] - t[0]) if K > 1 else float(trace.meta.get("Ts_s", 0.01))
    run_end = float(t[-1]) + Ts
    err = np.abs(trace.omega_m - trace.omega_m_ref)
    fresh = np.ones((K, trace.n_motors), dtype=bool)
    for i in range(trace.n_motors):
        col = trace.extra.get(f"drive.no_setpoint.m{i + 1}")
        if col is not None:
            fresh[:, i] = col == 0
    out = []
    for j, f in enumerate(faults):
        inj = injected.get(j)
        entry: dict[str, Any] = {"spec": f.spec, "kind": f.kind, "injected_at_s": inj}
        if inj is None:
            entry.update(detected_at_s=None, detected_by=None, note="never acted within the run")
            out.append(entry)
            continue
        clear = f.end_s(run_end, Ts)
        k0 = max(int(np.searchsorted(t, inj + 1e-9)) - 1, 0)   # the sample in which it first acted
        k1 = int(np.searchsorted(t, clear - 1e-9))
        k1 = max(k1, k0 + 1)
        node = next((d for d in detections if d["at_s"] >= inj - 1e-9), None)
        sup = next((d for d in supervisor if d["at_s"] >= inj - 1e-9), None)
        first = min((d for d in (node, sup) if d is not None), key=lambda d: d["at_s"], default=None)
        entry["cleared_at_s"] = None if clear >= run_end else clear
        entry["detected_at_s"] = None if first is None else first["at_s"]
        entry["detected_by"] = None if first is None else first["by"]
        entry["detected_by_nodes"] = node
        entry["detected_by_supervisor"] = sup
        entry["samples_without_setpoint"] = {str(i + 1): int(np.count_nonzero(~fresh[k0:, i]))
                                             for i in range(trace.n_motors)}
        entry["max_abs_err_omega_m"] = {"during": _max_abs(err[k0:k1]), "after": _max_abs(err[k1:])}
        outside = np.nonzero(err[k0:] > RECOVERY_TOL_RAD_S)[0]
        if outside.size == 0:
            entry["recovered_at_s"] = float(t[k0])
        elif k0 + int(outside[-1]) + 1 < K:
            entry["recovered_at_s"] = float(t[k0 + int(outside[-1]) + 1])
        else:
            entry["recovered_at_s"] = None
        moved = {}
        for name, series in counters.items():   # from the sample before the fault to the end of the run
            d = float(series[K - 1] - (series[k0 - 1] if k0 > 0 else 0.0))
            if d:
                moved[name] = int(d) if d == int(d) else d
        entry["counters"] = moved
        out.append(entry)
    return out
