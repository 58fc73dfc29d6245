# SPDX-License-Identifier: Apache-2.0
"""The machine file: one TOML file describes a machine, and everything that builds a controller for
it reads the same file (the cache generator tools/gen_cache.py, `tbm-hil`, `tbm-agent`), so they
agree by construction.

    [machine]                 motors (n), Ts_s (s)
    [drive]                   cutterhead: J_m (kg m^2), b_m (N m s/rad), r_m (m)
    [motor]                   every motor: q, J_d, b_d, J_c, b_c, r_i, k_t, c_t, T_min_Nm, T_max_Nm, and
                              T_N_Nm (rated torque of the trip rule, N m; default 1875, >= T_max)
    [[motors]]                one motor's overrides: index (1-based) and any [motor] key
    [partition]               agents (M), agent_of_motor (1-based list; default: contiguous groups)
    [bus]                     kind ("classic" | "fd"), bitrate, data_bitrate (bit/s)
    [controller]              coordination, iterations (p_max), and any tbm_agent_settings_t field
                              by name (horizon, blocks, q_track, r_du, ...)

Every key is optional except machine.motors; what is missing is the library's default (Table 1 of
the design, tbm_params_default; tbm_agent_settings_default). An unknown table or key is an error,
never ignored.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import native

_TABLES = {"machine", "drive", "motor", "motors", "partition", "bus", "controller"}
_MACHINE_KEYS = {"name", "motors", "Ts_s"}
_DRIVE_KEYS = {"J_m", "b_m", "r_m"}
_BUS_KEYS = {"kind", "bitrate", "data_bitrate"}


class MachineError(ValueError):
    """A machine file that cannot describe a machine; the message names the file and the key."""


@dataclass
class Machine:
    """A machine as the controller is built for it."""

    path: Path
    name: str
    motors: int
    Ts_s: float
    drive: native.DriveParams
    agents: int
    coordination: str
    iterations: int
    agent_of_motor: list[int]                    # 0-based
    bus_kind: str = "classic"
    bitrate: int = 1_000_000
    data_bitrate: int = 5_000_000
    controller: dict[str, Any] = field(default_factory=dict)   # the other settings by field name

    def settings(self, lib: native.Lib | None = None) -> Any:
        """tbm_agent_settings_t of the machine (checked by the library)."""
        return native.default_settings(self.motors, self.agents, self.coordination, lib, Ts_s=self.Ts_s,
                                       max_iterations=self.iterations, agent_of_motor=self.agent_of_motor,
                                       **self.controller)

    def config_hash(self, lib: native.Lib | None = None) -> int:
        """tbm_agent_config_hash of the machine: what every agent built from this file carries."""
        return native.config_hash(self.drive, self.settings(lib), lib)


def _unknown(where: str, got: dict[str, Any], allowed: set[str], path: Path) -> None:
    extra = sorted(set(got) - allowed)
    if extra:
        raise MachineError(f"{path}: unknown key(s) in [{where}]: {', '.join(extra)} "
                           f"(allowed: {', '.join(sorted(allowed))})")


def _number(path: Path, where: str, key: str, v: Any) -> float:
    """A float key's value: a TOML integer or float (a bool or a string is an error)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MachineError(f"{path}: [{where}] {key} must be a number, got {v!r}")
    return float(v)


def load(path: str | Path, lib: native.Lib | None = None) -> Machine:
    """Read and check a machine file (MachineError with the file and the key on any problem)."""
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise MachineError(f"{p}: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise MachineError(f"{p}: not TOML: {e}") from None
    return from_dict(doc, p, lib)


def from_dict(doc: dict[str, Any], path: Path, lib: native.Lib | None = None) -> Machine:
    lib = lib or native.load()
    extra = sorted(set(doc) - _TABLES)
    if extra:
        raise MachineError(f"{path}: unknown table(s) {', '.join(extra)} (allowed: {', '.join(sorted(_TABLES))})")
    m = dict(doc.get("machine", {}))
    _unknown("machine", m, _MACHINE_KEYS, path)
    if "motors" not in m:
        raise MachineError(f"{path}: [machine] motors is required")
    n = m["motors"]
    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= lib.limits["max_motors"]:
        raise MachineError(f"{path}: [machine] motors must be an integer within 1..{lib.limits['max_motors']}, "
                           f"got {n!r}")
    drive = native.default_params(n, lib)
    d = dict(doc.get("drive", {}))
    _unknown("drive", d, _DRIVE_KEYS, path)
    for k, v in d.items():
        setattr(drive.plant, k, _number(path, "drive", k, v))
    motor_keys = set(native.MOTOR_FIELDS) | {"T_N_Nm"}
    common = dict(doc.get("motor", {}))
    _unknown("motor", common, motor_keys, path)
    per = doc.get("motors", [])
    if not isinstance(per, list):
        raise MachineError(f"{path}: motors must be an array of tables ([[motors]])")
    overrides: list[tuple[int, dict[str, Any]]] = [(i, common) for i in range(n)]
    for entry in per:
        e = dict(entry)
        idx = e.pop("index", None)
        if not isinstance(idx, int) or not 1 <= idx <= n:
            raise MachineError(f"{path}: [[motors]] needs index within 1..{n}, got {idx!r}")
        _unknown(f"motors index {idx}", e, motor_keys, path)
        overrides.append((idx - 1, e))
    # T_N of a motor without T_N_Nm: the library's default (TBM_SUPERV_T_N_DEFAULT_NM)
    sup = native.Supervisor(drive, lib)
    rated = np.array([float(sup.cfg.T_N_Nm[i]) for i in range(n)])
    for i, o in overrides:
        for k, v in o.items():
            arr = (rated if k == "T_N_Nm" else drive.T_min_Nm if k == "T_min_Nm" else drive.T_max_Nm if k == "T_max_Nm"
                   else getattr(drive.plant, k))
            arr[i] = _number(path, "motor", k, v)
    if any("T_N_Nm" in o for _, o in overrides):
        try:
            native.Supervisor(drive, lib, rated)   # finite, > 0 (tbm_superv_set_rated); >= T_max: the nodes
        except native.TbmError as e:
            raise MachineError(f"{path}: [motor] T_N_Nm is rejected by the library: {e}") from None
        drive.T_N_Nm = rated
    try:
        native.to_c_params(drive, lib)   # tbm_params_check: the library's ranges
    except native.TbmError as e:
        raise MachineError(f"{path}: the drive parameters are rejected by the library: {e}") from None

    c = dict(doc.get("controller", {}))
    coordination = str(c.pop("coordination", "sequential"))
    iterations = int(c.pop("iterations", 3))
    part = dict(doc.get("partition", {}))
    _unknown("partition", part, {"agents", "agent_of_motor"}, path)
    agents = 1 if coordination == "centralized" else int(part.get("agents", 2 if n > 1 else 1))
    owners = part.get("agent_of_motor")
    if owners is None:
        agent_of_motor = [(i * agents) // n for i in range(n)]
    else:
        if not isinstance(owners, list) or len(owners) != n or not all(isinstance(a, int) for a in owners):
            raise MachineError(f"{path}: [partition] agent_of_motor needs {n} integers (1-based agents)")
        agent_of_motor = [a - 1 for a in owners]
    b = dict(doc.get("bus", {}))
    _unknown("bus", b, _BUS_KEYS, path)
    kind = str(b.get("kind", "classic"))
    if kind not in native.BUS_KINDS:
        raise MachineError(f"{path}: [bus] kind must be one of {', '.join(native.BUS_KINDS)}, got {kind!r}")
    mach = Machine(path=path, name=str(m.get("name", path.stem)), motors=n,
                   Ts_s=_number(path, "machine", "Ts_s", m.get("Ts_s", 0.01)),
                   drive=drive, agents=agents, coordination=coordination, iterations=iterations,
                   agent_of_motor=agent_of_motor, bus_kind=kind, bitrate=int(b.get("bitrate", 1_000_000)),
                   data_bitrate=int(b.get("data_bitrate", 5_000_000)), controller=c)
    try:
        mach.settings(lib)
    except (native.TbmError, ValueError) as e:
        raise MachineError(f"{path}: the controller settings are rejected: {e}") from None
    return mach

