# SPDX-License-Identifier: Apache-2.0
"""ctypes binding of the C controller library (firmware/include/tbm/*.h).

The rig drives the very code that is cross-compiled to the drive controllers. The public structs
are declared from ``_schema.STRUCTS``, which tools/gen_schema.py generates from their header
definitions; the array sizes come from the loaded build (``tbm_abi_limit``). :func:`load` checks
every declaration member by member against the C compiler's layout (``tbm_abi_field``: name,
offset, size) and its size (``tbm_abi_sizeof``), so a header change that the declarations do not
follow (a reordered, resized, added or removed member) fails at load. Enums, limits and the
setting names come from the schema (``_schema``), never from a copy here.

The library file is ``$TBM_LIB`` (float build) or ``$TBM_LIB_DOUBLE`` (double build), else the
package's own copy (tbmhil/_lib/, in a wheel), else ``build/host/libtbm.so`` and
``build/host-double/libtbm.so`` of the checkout (tbmhil._resources).
"""

from __future__ import annotations

import ctypes as C
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, NamedTuple, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _resources
from .. import _schema as schema
from ..params import PlantParams

FloatArray = NDArray[np.float64]

#: The coordination variants, in tbm_mode_t order (the C calls them modes: tbm_agent_settings_t.mode).
COORDINATIONS = schema.MODE_NAMES
QP_STATUS = schema.QP_STATUS_NAMES    # tbm_qp_status_t

# enum tbm_abi_struct_t / tbm_abi_limit_t (tbm_abi.h), in their C order
_ABI_STRUCTS = schema.ABI_STRUCTS
_ABI_LIMITS = schema.ABI_LIMITS

# tbm_motor_params_t members, in header order (all double)
MOTOR_FIELDS = tuple(f.name for f in schema.STRUCTS["motor_params"].fields)
# The controller settings by name (the library's settings table, tbm_settings.h), in table order
SETTINGS = {s.name: s for s in schema.SETTINGS}
# the scalar ones (every setting but the lists)
SETTINGS_FIELDS = tuple(s.name for s in schema.SETTINGS if s.type != "list")
# Names the rig accepted before the schema named the setting after its field
SETTING_ALIASES = {"blocks": "block_len"}

_CTYPES: dict[str, Any] = {"int": C.c_int, "double": C.c_double, "uint8": C.c_uint8, "uint16": C.c_uint16,
                           "uint32": C.c_uint32, "uint64": C.c_uint64, "int16": C.c_int16, "int32": C.c_int32,
                           "long": C.c_long, "enum": C.c_int, "pointer": C.c_void_p}


class TbmError(RuntimeError):
    """A library call returned an error code (tbm_err_t)."""

    def __init__(self, code: int, message: str, call: str) -> None:
        super().__init__(f"{call}: {message} (tbm_err_t {code})")
        self.code = code
        self.call = call


def _default_path(double: bool) -> Path:
    return _resources.library_path(double)


class Lib:
    """One loaded build of the library with its struct declarations."""

    # The struct classes (Params, Settings, Meas, Agent, CanFrame, ...) are set at load from the
    # schema's declarations (_schema.STRUCTS, setattr below), so their names are not known here.
    def __getattr__(self, name: str) -> Any:
        raise AttributeError(f"{type(self).__name__} has no struct or attribute {name!r}")

    def __init__(self, path: Path) -> None:
        if not path.exists():
            raise FileNotFoundError(f"C library {path} not found: run `make` first (or set TBM_LIB)")
        self.path = path
        self.dll = C.CDLL(str(path))
        d = self.dll
        d.tbm_abi_limit.restype = C.c_long
        d.tbm_abi_limit.argtypes = [C.c_int]
        d.tbm_abi_sizeof.restype = C.c_size_t
        d.tbm_abi_sizeof.argtypes = [C.c_int]
        d.tbm_abi_field_count.restype = C.c_int
        d.tbm_abi_field_count.argtypes = [C.c_int]
        d.tbm_abi_field.restype = C.c_int
        d.tbm_abi_field.argtypes = [C.c_int, C.c_int, C.POINTER(C.c_char_p), C.POINTER(C.c_size_t),
                                    C.POINTER(C.c_size_t)]
        self.limits = {name: int(d.tbm_abi_limit(i)) for i, name in enumerate(_ABI_LIMITS)}
        lim = self.limits
        self.double = lim["real_size"] == 8
        real = C.c_double if self.double else C.c_float
        self.real = real
        self.np_real = np.float64 if self.double else np.float32
        # the C layout of every struct: sizeof and (name, offset, size) of each member
        self.c_layout = {sid: (int(d.tbm_abi_sizeof(i)), _c_fields(d, i)) for i, sid in enumerate(_ABI_STRUCTS)}
        self.structs = declare_structs(self.c_layout, lim, real)
        for sid, cls in self.structs.items():
            setattr(self, schema.STRUCTS[sid].py, cls)
        self.sizes = {sid: (C.sizeof(self.structs[sid]), self.c_layout[sid][0]) for sid in _ABI_STRUCTS}
        problems = check_layout(self.structs, self.c_layout) + check_constants(lim)
        if problems:
            raise RuntimeError(f"binding out of date with {path}: " + "; ".join(problems)
                               + " (regenerate with tools/gen_schema.py and rebuild the library)")
        dbl, i32, u32 = C.c_double, C.c_int, C.c_uint32

        P = C.POINTER
        real_p = P(real)
        dbl_p = P(dbl)
        protos: dict[str, tuple[Any, list[Any]]] = {
            "tbm_err_str": (C.c_char_p, [i32]),
            "tbm_qp_status_str": (C.c_char_p, [i32]),
            "tbm_mode_str": (C.c_char_p, [i32]),
            "tbm_params_default": (i32, [P(self.Params), i32]),
            "tbm_params_check": (i32, [P(self.Params)]),
            "tbm_model_build": (i32, [P(self.Model), P(self.Params), dbl, P(self.ModelWork)]),
            "tbm_model_expm": (i32, [dbl_p, dbl_p, i32, P(self.ModelWork)]),
            "tbm_qp_setup": (i32, [P(self.QPCache), i32, dbl_p, dbl_p, dbl_p, dbl, P(self.QPSetupWork)]),
            "tbm_qp_iteration_bound": (C.c_long, [dbl, dbl, dbl]),
            "tbm_qp_solve": (i32, [P(self.QPCache), real_p, real_p, i32, P(self.QPWork), P(self.QPSolution)]),
            "tbm_agent_settings_default": (i32, [P(self.Settings), i32, i32, i32]),
            "tbm_agent_settings_check": (i32, [P(self.Settings), i32]),
            "tbm_agent_config_hash": (i32, [P(self.Params), P(self.Settings), P(C.c_uint32)]),
            "tbm_agent_init": (i32, [P(self.Agent), P(self.AgentCacheMem), i32, P(self.Params), P(self.Settings),
                                     P(self.AgentBuild)]),
            "tbm_agent_state": (i32, [P(self.Agent)]),
            "tbm_agent_cache_layout": (C.c_uint32, []),
            "tbm_agent_attach_mem": (i32, [P(self.Agent), P(self.AgentCacheMem)]),
            "tbm_agent_last_qp": (i32, [P(self.Agent), real_p, real_p, real_p, real_p]),
            "tbm_agent_gradient_maps": (i32, [P(self.Agent), real_p, real_p, real_p]),
            "tbm_agent_model_state": (i32, [P(self.Agent), real_p]),
            "tbm_agent_reset": (i32, [P(self.Agent), P(self.Meas)]),
            "tbm_agent_begin": (i32, [P(self.Agent), P(self.Meas)]),
            "tbm_agent_iterate": (i32, [P(self.Agent), real_p, real_p]),
            "tbm_agent_commit": (i32, [P(self.Agent), real_p]),
            "tbm_agent_skip": (i32, [P(self.Agent), real_p]),
            "tbm_agent_first_torques": (i32, [P(self.Agent), real_p]),
            "tbm_agent_set_limits": (i32, [P(self.Agent), real_p]),
            "tbm_agent_limits": (i32, [P(self.Agent), real_p]),
            "tbm_agent_plaus": (i32, [P(self.Agent), P(self.Plaus)]),
            "tbm_superv_config_default": (i32, [P(self.SupervConfig), P(self.Params)]),
            "tbm_superv_set_rated": (i32, [P(self.SupervConfig), i32, real]),
            "tbm_superv_init": (None, [P(self.Superv)]),
            "tbm_superv_step": (i32, [P(self.Superv), P(self.SupervConfig), u32, u32, real_p, real]),
            "tbm_superv_ref": (real, [P(self.Superv), P(self.SupervConfig), real]),
            "tbm_superv_check_setpoints": (i32, [P(self.Superv), P(self.SupervConfig), real_p]),
            "tbm_superv_drive_fault": (i32, [P(self.Superv), P(self.SupervConfig), i32, u32]),
            "tbm_trip_cause_str": (C.c_char_p, [i32]),
            "tbm_agent_info": (i32, [P(self.Agent), P(self.AgentInfo)]),
            "tbm_coord_init": (i32, [P(self.Coord), P(P(self.Agent)), i32, i32]),
            "tbm_coord_reset": (i32, [P(self.Coord)]),
            "tbm_coord_step": (i32, [P(self.Coord), P(self.Meas), real_p, P(self.CoordInfo)]),
            "tbm_settings_find": (i32, [C.c_char_p]),
            "tbm_settings_set": (i32, [P(self.Settings), i32, dbl]),
            "tbm_settings_set_list": (i32, [P(self.Settings), i32, P(i32), i32]),
            "tbm_settings_check": (i32, [P(self.Settings), P(i32)]),
        }
        for fname, (res, args) in protos.items():
            fn = getattr(d, fname)
            fn.restype = res
            fn.argtypes = args
        names = tuple(d.tbm_mode_str(i).decode() for i in range(len(COORDINATIONS)))
        if names != COORDINATIONS:   # the names are the library's (tbm_mode_t order)
            raise RuntimeError(f"binding out of date: coordinations {COORDINATIONS} here, {names} in {path}")
        _declare_proto(self)   # the CAN protocol's prototypes (section at the end of this file)

    # -- helpers -----------------------------------------------------------------------------

    def err_str(self, code: int) -> str:
        return str(self.dll.tbm_err_str(code).decode())

    def check(self, code: int, call: str) -> None:
        if code != 0:
            raise TbmError(code, self.err_str(code), call)

    def real_array(self, values: ArrayLike, n: int | None = None) -> Any:
        a = np.ascontiguousarray(values, dtype=self.np_real).ravel()
        if n is not None and a.size < n:
            raise ValueError(f"expected at least {n} values, got {a.size}")
        return a

    def ptr(self, a: NDArray[Any]) -> Any:
        return a.ctypes.data_as(C.POINTER(self.real))


CLayout = dict[str, tuple[int, list[tuple[str, int, int]]]]


def _c_fields(dll: Any, which: int) -> list[tuple[str, int, int]]:
    """(name, offsetof, sizeof) of every member of struct `which` in the loaded build (tbm_abi_field)."""
    out = []
    name, off, size = C.c_char_p(), C.c_size_t(), C.c_size_t()
    for i in range(int(dll.tbm_abi_field_count(which))):
        if dll.tbm_abi_field(which, i, C.byref(name), C.byref(off), C.byref(size)) != 0:
            raise RuntimeError(f"tbm_abi_field({which}, {i}) failed")
        out.append(((name.value or b"").decode(), int(off.value), int(size.value)))
    return out


def declare_structs(c_layout: CLayout, limits: dict[str, int], real: Any) -> dict[str, type[C.Structure]]:
    """ctypes classes of the public structs from their generated declarations (_schema.STRUCTS):
    array sizes from the build's limits, opaque structs and members (the agent's workspace) as
    8-byte aligned storage of the C size."""
    out: dict[str, type[C.Structure]] = {}
    for sid, st in schema.STRUCTS.items():
        size, members = c_layout[sid]
        if st.opaque:
            fields: list[tuple[str, Any]] = [("storage", C.c_double * ((size + 7) // 8))]
        else:
            c_size = {n: s for n, _, s in members}
            fields = []
            for f in st.fields:
                if f.kind == "opaque":
                    n = c_size.get(f.name, 0)
                    t: Any = C.c_double * (n // 8) if n % 8 == 0 else C.c_uint8 * n
                else:
                    t = out[f.struct] if f.kind == "struct" else real if f.kind == "real" else _CTYPES[f.kind]
                    for dim in reversed(f.dims):
                        t = t * dim(limits)
                fields.append((f.name, t))
        out[sid] = type(st.py, (C.Structure,), {"_fields_": fields})
    return out


def check_layout(structs: dict[str, type[C.Structure]], c_layout: CLayout) -> list[str]:
    """What differs between the declarations and the C layout: each member's name (in order),
    offset and size, and each struct's size. Empty when they agree."""
    problems = []
    for sid, st in schema.STRUCTS.items():
        cls = structs[sid]
        c_size, c_members = c_layout[sid]
        if not st.opaque:
            names = [f[0] for f in cls._fields_]
            here = [(name, getattr(cls, name).offset, getattr(cls, name).size) for name in names]
            if [m[0] for m in here] != [m[0] for m in c_members]:
                problems.append(f"{st.c} has the members {', '.join(m[0] for m in here)} here, "
                                f"{', '.join(m[0] for m in c_members)} in C")
                continue
            for (name, off, size), (_, c_off, c_sz) in zip(here, c_members):
                if (off, size) != (c_off, c_sz):
                    problems.append(f"{st.c}.{name} is at offset {off} ({size} bytes) here, "
                                    f"at {c_off} ({c_sz} bytes) in C")
        if C.sizeof(cls) != c_size:
            problems.append(f"{st.c} is {C.sizeof(cls)} bytes here, {c_size} in C")
    return problems


def check_constants(limits: dict[str, int]) -> list[str]:
    """The fixed constants and enum counts of the schema against the build's (tbm_abi_limit)."""
    return [f"{name} is {value} here, {limits.get(name)} in C" for name, value in schema.ABI_FIXED.items()
            if limits.get(name) != value]


@lru_cache(maxsize=None)
def load(double: bool = False) -> Lib:
    """The float (default) or double build of the library."""
    return Lib(_default_path(double))


def _dptr(a: NDArray[np.float64]) -> Any:
    return a.ctypes.data_as(C.POINTER(C.c_double))


# -- parameters and model ----------------------------------------------------------------------


@dataclass
class DriveParams:
    """Drive parameters as the C library holds them: the plant part and the torque limits."""

    plant: PlantParams
    T_min_Nm: FloatArray
    T_max_Nm: FloatArray
    #: rated torque T_N of each motor for the trip rule, N m (the machine file's T_N_Nm; None: the
    #: library's default, 1875 N m): the nodes' (tbm_bus_set_rated) and the harness supervisor's.
    #: Not a tbm_motor_params_t field: the model does not use it.
    T_N_Nm: FloatArray | None = None

    @property
    def n(self) -> int:
        return self.plant.n


def default_params(n: int, lib: Lib | None = None) -> DriveParams:
    """Table 1 of the design for n motors, from the C library (tbm_params_default)."""
    lib = lib or load()
    cp = lib.Params()
    lib.check(lib.dll.tbm_params_default(C.byref(cp), int(n)), "tbm_params_default")
    return from_c_params(cp)


def from_c_params(cp: Any) -> DriveParams:
    n = int(cp.n_motors)
    per = {f: np.array([getattr(cp.motor[i], f) for i in range(n)]) for f in MOTOR_FIELDS}
    plant = PlantParams(n=n, J_m=cp.J_m, b_m=cp.b_m, r_m=cp.r_m,
                        **{f: per[f] for f in MOTOR_FIELDS if f not in ("T_min_Nm", "T_max_Nm")})
    return DriveParams(plant=plant, T_min_Nm=per["T_min_Nm"], T_max_Nm=per["T_max_Nm"])


def to_c_params(p: DriveParams, lib: Lib | None = None) -> Any:
    lib = lib or load()
    cp = lib.Params()
    n = p.plant.n
    if not 1 <= n <= lib.limits["max_motors"]:
        raise ValueError(f"{n} motors: this build supports 1..{lib.limits['max_motors']}")
    cp.n_motors = n
    cp.J_m, cp.b_m, cp.r_m = p.plant.J_m, p.plant.b_m, p.plant.r_m
    for i in range(n):
        for f in MOTOR_FIELDS:
            src = p.T_min_Nm if f == "T_min_Nm" else p.T_max_Nm if f == "T_max_Nm" else getattr(p.plant, f)
            setattr(cp.motor[i], f, float(src[i]))
    lib.check(lib.dll.tbm_params_check(C.byref(cp)), "tbm_params_check")
    return cp


@dataclass
class Model:
    """Continuous and ZOH-discretised linear model (15)-(17), double precision."""

    n: int
    Ts_s: float
    i_m: FloatArray
    Ac: FloatArray
    Bc: FloatArray
    Ec: FloatArray
    A: FloatArray
    B: FloatArray
    E: FloatArray


def build_model(p: DriveParams, Ts_s: float = 0.01, lib: Lib | None = None) -> Model:
    """tbm_model_build: the model of p discretised exactly at Ts_s."""
    lib = lib or load()
    cp = to_c_params(p, lib)
    m = lib.Model()
    work = lib.ModelWork()
    lib.check(lib.dll.tbm_model_build(C.byref(m), C.byref(cp), float(Ts_s), C.byref(work)), "tbm_model_build")
    n, nx = m.n_motors, m.n_x

    def mat(field: Any, r: int, c: int) -> FloatArray:
        return np.array(field[: r * c], dtype=np.float64).reshape(r, c)

    return Model(n=n, Ts_s=m.Ts_s, i_m=np.array(m.i_m[:n]), Ac=mat(m.Ac, nx, nx), Bc=mat(m.Bc, nx, n),
                 Ec=mat(m.Ec, nx, 1), A=mat(m.A, nx, nx), B=mat(m.B, nx, n), E=mat(m.E, nx, 1))


def expm(a: ArrayLike, lib: Lib | None = None) -> FloatArray:
    """tbm_model_expm (scaling and squaring, Taylor), for the test vectors."""
    lib = lib or load()
    a = np.ascontiguousarray(a, dtype=np.float64)
    n = a.shape[0]
    if a.shape != (n, n):
        raise ValueError(f"expm needs a square matrix, got shape {a.shape}")
    out = np.zeros_like(a)
    work = lib.ModelWork()
    lib.check(lib.dll.tbm_model_expm(_dptr(out), _dptr(a), n, C.byref(work)), "tbm_model_expm")
    return out


# -- box QP --------------------------------------------------------------------------------------


class QPResult(NamedTuple):
    z: FloatArray
    residual: float
    status: str
    iterations: int
    bound_iterations: int
    L: float
    mu: float


def qp_iteration_bound(L: float, mu: float, eps: float, lib: Lib | None = None) -> int:
    """tbm_qp_iteration_bound: iterations for f - f* <= eps L/2 D^2."""
    lib = lib or load()
    return int(lib.dll.tbm_qp_iteration_bound(float(L), float(mu), float(eps)))


def solve_box_qp(H: ArrayLike, f: ArrayLike, lb: ArrayLike, ub: ArrayLike, iterations: int,
                 x0: ArrayLike | None = None, *, accuracy: float = 1e-4, lib: Lib | None = None) -> QPResult:
    """min 1/2 z'Hz + f'z s.t. lb <= z <= ub with the library's fixed-iteration solver.

    Returns the solution and its residual ||z - clamp(z - (Hz + f))||_inf (plus the status, the
    a-priori iteration bound for `accuracy` and the L, mu the solver used).
    """
    lib = lib or load()
    H = np.ascontiguousarray(H, dtype=np.float64)
    n = H.shape[0]
    if H.shape != (n, n):
        raise ValueError(f"H must be square, got shape {H.shape}")
    if not 1 <= n <= lib.limits["max_nz"]:
        raise ValueError(f"n = {n}: this build solves 1..{lib.limits['max_nz']} variables")
    vecs = []
    for name, v in (("f", f), ("lb", lb), ("ub", ub)):
        a = np.ascontiguousarray(v, dtype=np.float64).ravel()
        if a.shape != (n,):
            raise ValueError(f"{name} must have {n} entries, got shape {a.shape}")
        vecs.append(a)
    fv, lbv, ubv = vecs
    if int(iterations) < 0:
        raise ValueError("iterations must be >= 0")
    cache = lib.QPCache()
    setup = lib.QPSetupWork()
    lib.check(lib.dll.tbm_qp_setup(C.byref(cache), n, _dptr(H), _dptr(lbv), _dptr(ubv), float(accuracy),
                                   C.byref(setup)), "tbm_qp_setup")
    fr = lib.real_array(fv)
    z0 = None if x0 is None else lib.real_array(np.asarray(x0, dtype=np.float64).ravel(), n)
    work = lib.QPWork()
    sol = lib.QPSolution()
    lib.check(lib.dll.tbm_qp_solve(C.byref(cache), lib.ptr(fr), None if z0 is None else lib.ptr(z0),
                                   int(iterations), C.byref(work), C.byref(sol)), "tbm_qp_solve")
    return QPResult(z=np.array(sol.z[:n], dtype=np.float64), residual=float(sol.residual),
                    status=QP_STATUS[sol.status], iterations=int(sol.iterations),
                    bound_iterations=int(cache.bound_iterations), L=float(cache.L), mu=float(cache.mu))


# -- agents and the in-process controller ----------------------------------------------------------


def setting_range(meta: schema.Setting, lib: Lib, bus: bool = False) -> str:
    """A setting's range in the loaded build (the limits it names are the build's)."""
    hi = meta.bus_max if bus else meta.max
    if meta.max_limit and hi == meta.max:
        hi = float(lib.limits[meta.max_limit])
    lo = f"{meta.min:g}"
    if meta.min_open or meta.max_open:
        return f"{lo} {'<' if meta.min_open else '<='} value {'<' if meta.max_open else '<='} {hi:g}"
    if hi == float("inf") or hi >= 2**31 - 1:
        return f">= {lo}"
    return f"{lo}..{hi:g}"


def set_setting(s: Any, key: str, value: Any, lib: Lib | None = None) -> None:
    """Set one controller setting of s by name, through the library's settings table
    (tbm_settings_set / tbm_settings_set_list: the ranges are the library's). A list setting takes
    a sequence of integers. Raises ValueError for an unknown name, TbmError for a refused value."""
    lib = lib or load()
    name = SETTING_ALIASES.get(key, key)
    index = int(lib.dll.tbm_settings_find(name.encode()))
    if index < 0:
        raise ValueError(f"unknown controller setting {key!r}; known: {', '.join(SETTINGS)}")
    meta = schema.SETTINGS[index]
    if meta.type == "list":
        entries = [int(v) for v in value]
        arr = (C.c_int * max(1, len(entries)))(*entries)
        code = int(lib.dll.tbm_settings_set_list(C.byref(s), index, arr, len(entries)))
    else:
        code = int(lib.dll.tbm_settings_set(C.byref(s), index, float(value)))
    if code != 0:
        what = "entries" if meta.type == "list" else "range"
        raise TbmError(code, f"{lib.err_str(code)}: {meta.name} = {value!r} ({what} {setting_range(meta, lib)})",
                       "tbm_settings_set")


def default_settings(n: int, agents: int, coordination: str, lib: Lib | None = None, **overrides: Any) -> Any:
    """tbm_agent_settings_default, then overrides by setting name (SETTINGS; `blocks` is block_len),
    set through the library (set_setting), and `agent_of_motor` = list of 0-based agent indices."""
    lib = lib or load()
    if coordination not in COORDINATIONS:
        raise ValueError(f"unknown coordination {coordination!r}; choose from {', '.join(COORDINATIONS)}")
    s = lib.Settings()
    lib.check(lib.dll.tbm_agent_settings_default(C.byref(s), int(n), int(agents), COORDINATIONS.index(coordination)),
              "tbm_agent_settings_default")
    for key, value in overrides.items():
        if key == "agent_of_motor":
            owners = [int(a) for a in value]
            if len(owners) != n:
                raise ValueError(f"agent_of_motor needs {n} entries, got {len(owners)}")
            for i, a in enumerate(owners):
                s.agent_of_motor[i] = a
        else:
            set_setting(s, key, value, lib)
    lib.check(lib.dll.tbm_agent_settings_check(C.byref(s), int(n)), "tbm_agent_settings_check")
    return s


def settings_dict(s: Any) -> dict[str, Any]:
    """The settings as plain Python values (for summaries and logs)."""
    out: dict[str, Any] = {k: getattr(s, k) for k in SETTINGS_FIELDS}
    out["mode"] = COORDINATIONS[s.mode]
    out["n_agents"] = s.n_agents
    out["blocks"] = list(s.block_len[: s.n_blocks])
    return out


@dataclass
class AgentFacts:
    n_z: int
    L: float
    mu: float
    condition: float
    bound_iterations: int
    qp_iterations: int
    certified: bool
    config_hash: int


class StepInfo(NamedTuple):
    iterations_used: int
    converged: bool
    conv_residual_Nm: float
    qp_residual: float
    qp_status: str
    frames: int = 0
    faults: int = 0
    meas_saturated: int = 0


def config_hash(params: DriveParams, settings: Any, lib: Lib | None = None) -> int:
    """tbm_agent_config_hash: what every agent of one controller must share (parameters, settings)."""
    lib = lib or load()
    cp = to_c_params(params, lib)
    h = C.c_uint32()
    lib.check(lib.dll.tbm_agent_config_hash(C.byref(cp), C.byref(settings), C.byref(h)), "tbm_agent_config_hash")
    return int(h.value)


class Agent:
    """One MPC agent (tbm_agent_t and the storage of its cache) with the library's step functions."""

    def __init__(self, params: DriveParams, settings: Any, agent_id: int, lib: Lib | None = None,
                 build: Any = None) -> None:
        self.lib = lib = lib or load()
        self.n = params.n
        self._cparams = to_c_params(params, lib)
        self.c = lib.Agent()
        self.cache = lib.AgentCacheMem()
        build = build if build is not None else lib.AgentBuild()
        lib.check(lib.dll.tbm_agent_init(C.byref(self.c), C.byref(self.cache), int(agent_id), C.byref(self._cparams),
                                         C.byref(settings), C.byref(build)), "tbm_agent_init")
        info = self.info()
        self.id = int(agent_id)
        self.n_z = int(info.n_z)
        self.n_u = int(info.n_u)
        self.n_x = int(info.n_x)
        self.n_p = int(info.n_p)
        self.offset = int(info.offset)
        self.own_motors = [int(info.own_motor[i]) for i in range(info.n_own)]
        self._meas = lib.Meas()
        self._out = np.zeros(self.n_z, dtype=lib.np_real)
        self._torque = np.zeros(lib.limits["max_motors"], dtype=lib.np_real)

    def info(self) -> Any:
        info = self.lib.AgentInfo()
        self.lib.check(self.lib.dll.tbm_agent_info(C.byref(self.c), C.byref(info)), "tbm_agent_info")
        return info

    def facts(self) -> AgentFacts:
        info = self.info()
        return AgentFacts(n_z=info.n_z, L=info.L, mu=info.mu, condition=info.condition,
                          bound_iterations=int(info.bound_iterations), qp_iterations=info.qp_iterations,
                          certified=bool(info.certified), config_hash=int(info.config_hash))

    def _fill(self, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float,
              drive_torque_Nm: ArrayLike | None = None) -> Any:
        """The tbm_meas_t of these measurements; drive_torque_Nm (n values, N m) the drives' measured
        torques (None: not measured, NaN; the agent ignores them, MEAS carries them to the nodes)."""
        m = self._meas
        wp = np.asarray(omega_p, dtype=np.float64).ravel()
        if wp.shape != (self.n,):
            raise ValueError(f"omega_p needs {self.n} values, got shape {wp.shape}")
        td = (np.full(self.n, np.nan) if drive_torque_Nm is None
              else np.asarray(drive_torque_Nm, dtype=np.float64).ravel())
        if td.shape != (self.n,):
            raise ValueError(f"drive_torque_Nm needs {self.n} values, got shape {td.shape}")
        for i in range(self.n):
            m.omega_p_rad_s[i] = wp[i]
            m.drive_torque_Nm[i] = td[i]
        m.omega_m_rad_s, m.load_Nm, m.omega_ref_rad_s = omega_m, load_Nm, ref
        return m

    def reset(self, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float) -> None:
        m = self._fill(omega_p, omega_m, load_Nm, ref)
        self.lib.check(self.lib.dll.tbm_agent_reset(C.byref(self.c), C.byref(m)), "tbm_agent_reset")

    def begin(self, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float) -> None:
        m = self._fill(omega_p, omega_m, load_Nm, ref)
        self.lib.check(self.lib.dll.tbm_agent_begin(C.byref(self.c), C.byref(m)), "tbm_agent_begin")

    def iterate(self, U: ArrayLike) -> NDArray[Any]:
        """One coordination iteration with the global sequences U; returns the own sequence."""
        u = self.lib.real_array(U, self.n_u)
        self.lib.check(self.lib.dll.tbm_agent_iterate(C.byref(self.c), self.lib.ptr(u), self.lib.ptr(self._out)),
                       "tbm_agent_iterate")
        return self._out.copy()

    def commit(self, torques_Nm: ArrayLike) -> None:
        t = self.lib.real_array(torques_Nm, self.n)
        self.lib.check(self.lib.dll.tbm_agent_commit(C.byref(self.c), self.lib.ptr(t)), "tbm_agent_commit")

    def skip(self, torques_Nm: ArrayLike) -> None:
        """A sample without a solve: advance the model with the torques the drives kept."""
        t = self.lib.real_array(torques_Nm, self.n)
        self.lib.check(self.lib.dll.tbm_agent_skip(C.byref(self.c), self.lib.ptr(t)), "tbm_agent_skip")

    def set_limits(self, T_max_now_Nm: ArrayLike) -> None:
        """Run-time torque limits of every motor (n values, N m, within [0, T_max]; 0 for a failed
        drive): the QP box of the next solves (tbm_agent_set_limits)."""
        t = self.lib.real_array(T_max_now_Nm, self.n)
        self.lib.check(self.lib.dll.tbm_agent_set_limits(C.byref(self.c), self.lib.ptr(t)), "tbm_agent_set_limits")

    def limits(self) -> FloatArray:
        """The run-time torque limits in force (tbm_agent_limits), N m."""
        t = np.zeros(self.lib.limits["max_motors"], dtype=self.lib.np_real)
        self.lib.check(self.lib.dll.tbm_agent_limits(C.byref(self.c), self.lib.ptr(t)), "tbm_agent_limits")
        return t[: self.n].astype(np.float64)

    def plaus(self) -> dict[str, Any]:
        """The agent's plausibility checks (tbm_agent_plaus): samples rejected per signal (omega_p_1..n,
        omega_m, load) and in total, fault raises, and whether a signal is in fault now."""
        st = self.lib.Plaus()
        self.lib.check(self.lib.dll.tbm_agent_plaus(C.byref(self.c), C.byref(st)), "tbm_agent_plaus")
        names = [f"omega_p_{i + 1}" for i in range(self.n)] + ["omega_m", "load"]
        return {"rejected": {nm: int(st.rejected[i]) for i, nm in enumerate(names)},
                "rejected_total": int(st.rejected_total), "fault_events": int(st.fault_events),
                "fault": bool(st.fault), "fault_signal": names[st.fault_signal] if st.fault else None}

    def first_torques(self) -> FloatArray:
        self.lib.check(self.lib.dll.tbm_agent_first_torques(C.byref(self.c), self.lib.ptr(self._torque)),
                       "tbm_agent_first_torques")
        return self._torque[: len(self.own_motors)].astype(np.float64)

    @property
    def sequence(self) -> FloatArray:
        """Own sequence (scaled torques, block-major)."""
        return np.array(self.c.sol.z[: self.n_z], dtype=np.float64)

    @property
    def delta_Nm(self) -> float:
        return float(self.c.sol.delta_Nm)

    @property
    def qp_residual(self) -> float:
        return float(self.c.sol.qp_residual)

    @property
    def qp_status(self) -> str:
        return str(QP_STATUS[self.c.sol.qp_status])

    def current_qp(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The QP of the last iteration as the solver saw it: H, f, lb, ub (float64 copies)."""
        n = self.n_z
        H, f, lb, ub = (np.zeros(k, dtype=self.lib.np_real) for k in (n * n, n, n, n))
        p = self.lib.ptr
        self.lib.check(self.lib.dll.tbm_agent_last_qp(C.byref(self.c), p(H), p(f), p(lb), p(ub)), "tbm_agent_last_qp")
        return (H.astype(np.float64).reshape(n, n), f.astype(np.float64), lb.astype(np.float64),
                ub.astype(np.float64))

    def gradient_maps(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Hc (n_z x n_u), F (n_z x n_p) and L_y ((n+1) x (n+1)) of the agent's gradient (float64 copies)."""
        ny = self.n + 1
        Hc, F, Ly = (np.zeros(k, dtype=self.lib.np_real) for k in (self.n_z * self.n_u, self.n_z * self.n_p, ny * ny))
        p = self.lib.ptr
        self.lib.check(self.lib.dll.tbm_agent_gradient_maps(C.byref(self.c), p(Hc), p(F), p(Ly)),
                       "tbm_agent_gradient_maps")
        return (Hc.astype(np.float64).reshape(self.n_z, self.n_u), F.astype(np.float64).reshape(self.n_z, self.n_p),
                Ly.astype(np.float64).reshape(ny, ny))

    def model_state(self) -> FloatArray:
        """x(k|k-1) of the agent's independent model."""
        x = np.zeros(self.n_x, dtype=self.lib.np_real)
        self.lib.check(self.lib.dll.tbm_agent_model_state(C.byref(self.c), self.lib.ptr(x)), "tbm_agent_model_state")
        return x.astype(np.float64)


class Coordinator:
    """M agents as bus nodes on the library's loopback bus (tbm_coord_t): the whole controller in
    one process, on the same frames as over CAN (`bus` = "classic" or "fd")."""

    def __init__(self, params: DriveParams, *, agents: int = 2, coordination: str = "sequential",
                 lib: Lib | None = None, bus: str = "classic", **settings: Any) -> None:
        self.lib = lib = lib or load()
        self.n = params.n
        self.coordination = coordination
        self.bus = bus
        if coordination == "centralized":
            agents = 1
        if bus not in BUS_KINDS:
            raise ValueError(f"unknown bus kind {bus!r}; choose from {', '.join(BUS_KINDS)}")
        max_agents = lib.limits["bus_max_agents"]
        if agents > max_agents:
            raise ValueError(f"{agents} agents: one bus addresses at most {max_agents}")
        self.settings = default_settings(self.n, agents, coordination, lib, **settings)
        self.config_hash = config_hash(params, self.settings, lib)
        build = lib.AgentBuild()
        self.agents = [Agent(params, self.settings, i, lib, build) for i in range(self.settings.n_agents)]
        ptrs = (C.POINTER(lib.Agent) * len(self.agents))(*[C.pointer(a.c) for a in self.agents])
        self._ptrs = ptrs
        self.c = lib.Coord()
        lib.check(lib.dll.tbm_coord_init(C.byref(self.c), ptrs, len(self.agents), BUS_KINDS.index(bus)),
                  "tbm_coord_init")
        self._meas = lib.Meas()
        self._torque = np.zeros(lib.limits["max_motors"], dtype=lib.np_real)
        self._info = lib.CoordInfo()

    def _fill(self, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float,
              drive_torque_Nm: ArrayLike | None = None) -> Any:
        return self.agents[0]._fill(omega_p, omega_m, load_Nm, ref, drive_torque_Nm)

    def reset(self) -> None:
        """Bumpless restart: the next step resets every agent from its measurement (SYNC with Reset).
        The first step after construction always does."""
        self.lib.check(self.lib.dll.tbm_coord_reset(C.byref(self.c)), "tbm_coord_reset")

    def step(self, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float,
             drive_torque_Nm: ArrayLike | None = None) -> tuple[FloatArray, StepInfo]:
        """One sample: the n torque setpoints (N m) as the drives receive them, and what the
        coordination did. drive_torque_Nm: the drives' measured torques the MEAS carries to the
        nodes' trip rule (None: not measured; the nodes then check their own setpoints)."""
        m = self._fill(omega_p, omega_m, load_Nm, ref, drive_torque_Nm)
        self.lib.check(self.lib.dll.tbm_coord_step(C.byref(self.c), C.byref(m), self.lib.ptr(self._torque),
                                                   C.byref(self._info)), "tbm_coord_step")
        i = self._info
        return (self._torque[: self.n].astype(np.float64),
                StepInfo(int(i.iterations_used), bool(i.converged), float(i.conv_residual_Nm),
                         float(i.qp_residual), QP_STATUS[i.qp_status], int(i.frames), int(i.faults),
                         int(i.meas_saturated)))

    def set_limits(self, T_max_now_Nm: ArrayLike) -> None:
        """Run-time torque limits (N m per motor; 0 for a failed drive) on every agent, from the
        next step on: the others take over within their limits (tbm_agent_set_limits)."""
        for a in self.agents:
            a.set_limits(T_max_now_Nm)

    def facts(self) -> list[AgentFacts]:
        return [a.facts() for a in self.agents]


def _us(t_s: float) -> int:
    """A time in s as the C clocks take it: integer us, wrapping at 2^32 (tbm_superv.h, tbm_bus.h)."""
    return round(t_s * 1e6) & 0xFFFFFFFF


class Supervisor:
    """The machine's supervisor (tbm_superv.h) as the harness runs it: the trip rule on the drives'
    measured torques and omega_m, the output limit on the reference, the setpoint violations."""

    def __init__(self, params: DriveParams, lib: Lib | None = None, T_N_Nm: ArrayLike | None = None) -> None:
        self.lib = lib = lib or load()
        self.n = params.n
        self._cparams = to_c_params(params, lib)
        self.cfg = lib.SupervConfig()
        lib.check(lib.dll.tbm_superv_config_default(C.byref(self.cfg), C.byref(self._cparams)),
                  "tbm_superv_config_default")
        if T_N_Nm is None:
            T_N_Nm = params.T_N_Nm   # the machine file's, if it has any
        if T_N_Nm is not None:
            for i, v in enumerate(np.asarray(T_N_Nm, dtype=np.float64).ravel()[: self.n]):
                lib.check(lib.dll.tbm_superv_set_rated(C.byref(self.cfg), i, float(v)), "tbm_superv_set_rated")
        self.st = lib.Superv()
        lib.dll.tbm_superv_init(C.byref(self.st))
        self.trips: list[dict[str, Any]] = []

    def ref(self, ref_rad_s: float) -> float:
        """The reference within the output limit (clamps counted)."""
        return float(self.lib.dll.tbm_superv_ref(C.byref(self.st), C.byref(self.cfg), ref_rad_s))

    def step(self, t_s: float, dt_s: float, torque_meas_Nm: ArrayLike, omega_m: float) -> None:
        """One sample at t_s lasting dt_s (s): the rule in C, whose clock is integer us (tbm_superv.h;
        t_us wraps like a node's now_us, the trips keep t_s)."""
        before = [int(self.st.cause[i]) for i in range(self.n)]
        t = self.lib.real_array(torque_meas_Nm, self.n)
        if not dt_s >= 0.0 or not math.isfinite(dt_s):
            raise ValueError(f"tbm_superv_step: bad dt_s {dt_s}")
        if self.lib.dll.tbm_superv_step(C.byref(self.st), C.byref(self.cfg), _us(t_s), round(dt_s * 1e6),
                                        self.lib.ptr(t), omega_m) < 0:
            raise ValueError("tbm_superv_step: bad arguments")
        for i in range(self.n):
            c = int(self.st.cause[i])
            if c != before[i] and c != 0:
                self.trips.append({"motor": i + 1, "cause": str(self.lib.dll.tbm_trip_cause_str(c).decode()),
                                   "at_s": float(t_s)})

    def drive_fault(self, motor: int, t_s: float) -> bool:
        """Motor `motor` (0-based)'s drive reports a fault (the CiA 402 statusword's fault bit) at t_s:
        latched as the trip cause "drive fault" (tbm_superv_drive_fault); True if it tripped now."""
        r = int(self.lib.dll.tbm_superv_drive_fault(C.byref(self.st), C.byref(self.cfg), int(motor), _us(t_s)))
        if r < 0:
            raise ValueError(f"tbm_superv_drive_fault: bad motor {motor}")
        if r:
            self.trips.append({"motor": motor + 1, "cause": str(self.lib.dll.tbm_trip_cause_str(
                int(self.st.cause[motor])).decode()), "at_s": float(t_s)})
        return bool(r)

    def check_setpoints(self, setpoint_Nm: ArrayLike) -> int:
        t = self.lib.real_array(setpoint_Nm, self.n)
        return int(self.lib.dll.tbm_superv_check_setpoints(C.byref(self.st), C.byref(self.cfg), self.lib.ptr(t)))

    @property
    def violations(self) -> int:
        return int(self.st.violations)

    @property
    def ref_clamped(self) -> int:
        return int(self.st.ref_clamped)


def limits(lib: Lib | None = None) -> dict[str, int]:
    """Compile-time maxima of the loaded build."""
    return dict((lib or load()).limits)


def as_list(values: Sequence[float] | FloatArray) -> list[float]:
    return [float(v) for v in values]


# =================================================================================================
# CAN protocol (tbm_proto.h): structs, prototypes and a thin wrapper around the caller-owned
# tx/rx state. hil/src/tbmhil/bus/protocol.py builds the harness's frames on top of this (the CRC-8 of the
# E2E protection is only ever computed here, by the C library).
# =================================================================================================

PROTO_MSG_TYPES = schema.MSG_TYPE_NAMES   # tbm_msg_type_t
RX_CLASSES = schema.RX_CLASS_NAMES        # tbm_rx_class_t
BUS_KINDS = schema.BUS_KIND_NAMES         # tbm_bus_kind_t
FAULT_CODES = schema.FAULT_NAMES          # tbm_fault_t
RESET_REASONS = schema.RESET_REASON_NAMES  # tbm_reset_reason_t
PROTO_STATUS_PAGES = schema.PROTO_STATUS_PAGES
PROTO_VALUES = {"classic": schema.PROTO_VALUES_CLASSIC, "fd": schema.PROTO_VALUES_FD}
SUPERVISOR = schema.PROTO_SUPERVISOR
CAN_MAX_LEN = schema.CAN_MAX_LEN


def _declare_proto(lib: Lib) -> None:
    """The prototypes of tbm_proto.h on lib (its structs lib.CanFrame, lib.ProtoMsg, ... are declared
    with the others)."""
    real, u8, u16, u32, i32 = lib.real, C.c_uint8, C.c_uint16, C.c_uint32, C.c_int
    P = C.POINTER
    fp, real_p = P(lib.CanFrame), P(real)
    protos: dict[str, tuple[Any, list[Any]]] = {
        "tbm_proto_tx_init": (None, [P(lib.ProtoTx)]),
        "tbm_proto_rx_init": (None, [P(lib.ProtoRx)]),
        "tbm_proto_crc8": (u8, [u32, P(u8), u8]),
        "tbm_proto_frames_needed": (i32, [i32, i32, i32]),
        "tbm_proto_pack_sync": (i32, [P(lib.ProtoTx), u16, u8, fp]),
        "tbm_proto_config_hash": (u32, [u32]),
        "tbm_proto_pack_config": (i32, [P(lib.ProtoTx), u16, u32, fp]),
        "tbm_proto_pack_meas": (i32, [P(lib.ProtoTx), i32, u16, P(lib.Meas), i32, fp, i32]),
        "tbm_proto_pack_seq": (i32, [P(lib.ProtoTx), i32, i32, u16, i32, u8, real_p, i32, fp, i32]),
        "tbm_proto_pack_setpoint": (i32, [P(lib.ProtoTx), i32, i32, u16, real_p, i32, fp, i32]),
        "tbm_proto_seq_values": (i32, [i32, i32, i32]),
        "tbm_proto_pack_status": (i32, [P(lib.ProtoTx), i32, u16, P(lib.ProtoStatus), fp, i32]),
        "tbm_proto_pack_status_page": (i32, [P(lib.ProtoTx), i32, u16, i32, P(lib.ProtoStatus), fp]),
        "tbm_proto_pack_fault": (i32, [P(lib.ProtoTx), i32, u16, i32, i32, u16, fp]),
        "tbm_proto_pack_reset": (i32, [P(lib.ProtoTx), u16, i32, u16, fp]),
        "tbm_proto_decode": (i32, [P(lib.ProtoRx), fp, u16, P(lib.ProtoMsg)]),
        "tbm_proto_meas_begin": (None, [P(lib.MeasAsm), u8, i32]),
        "tbm_proto_meas_add": (i32, [P(lib.MeasAsm), P(lib.ProtoMsg)]),
        "tbm_proto_id": (u32, [P(lib.ProtoTx), i32, i32, i32]),
        "tbm_proto_tx_set_plan": (None, [P(lib.ProtoTx), P(lib.IdPlan)]),
        "tbm_proto_rx_set_plan": (None, [P(lib.ProtoRx), P(lib.IdPlan)]),
        "tbm_proto_plan_default": (None, [P(lib.IdPlan), i32, i32]),
        "tbm_proto_plan_id": (u32, [P(lib.IdPlan), i32, i32, i32]),
        "tbm_proto_plan_find": (i32, [P(lib.IdPlan), u32, i32, P(i32), P(i32)]),
        "tbm_idplan_init": (i32, [P(lib.IdPlan), P(lib.Settings), i32, i32]),
        "tbm_idplan_check": (i32, [P(lib.IdPlan)]),
        "tbm_idplan_set_drives": (i32, [P(lib.IdPlan), P(lib.Settings), i32]),
        "tbm_idplan_drive_id": (u32, [P(lib.IdPlan), i32, i32]),
        "tbm_canopen_node_id": (i32, [P(lib.IdPlan), i32]),
        "tbm_canopen_pack_bootup": (i32, [i32, fp]),
        "tbm_canopen_pack_heartbeat": (i32, [i32, i32, fp]),
        "tbm_canopen_pack_emcy": (i32, [i32, i32, i32, u16, fp]),
        "tbm_canopen_pack_sync": (i32, [u8, fp]),
        "tbm_canopen_pack_nmt": (i32, [u8, i32, fp]),
        "tbm_canopen_sync_counter": (u8, [u16]),
        "tbm_canopen_classify": (i32, [u32, P(i32)]),
        "tbm_fault_emcy": (u16, [i32, P(u8)]),
        "tbm_bus_nmt_state": (i32, [P(lib.BusNode)]),
        "tbm_rx_class_str": (C.c_char_p, [i32]),
        "tbm_fault_str": (C.c_char_p, [i32]),
        "tbm_bus_settings_default": (None, [P(lib.BusSettings)]),
        "tbm_bus_init": (i32, [P(lib.BusNode), P(lib.Agent), P(lib.BusSettings)]),
        "tbm_bus_set_rated": (i32, [P(lib.BusNode), i32, lib.real]),
        "tbm_bus_on_frame": (i32, [P(lib.BusNode), fp, u32]),
        "tbm_bus_poll": (i32, [P(lib.BusNode), u32]),
        "tbm_bus_next_deadline": (u32, [P(lib.BusNode), u32]),
        "tbm_bus_pop": (i32, [P(lib.BusNode), fp]),
        "tbm_bus_report_compute": (None, [P(lib.BusNode), u32]),
        "tbm_bus_count_bus_error": (None, [P(lib.BusNode)]),
        "tbm_bus_rx_ids": (i32, [P(lib.BusNode), P(u32), i32]),
        # CiA 402 drives as the controller sees them (tbm_cia402.h)
        "tbm_cia402_rpdo_id": (u32, [i32]),
        "tbm_cia402_tpdo_id": (u32, [i32]),
        "tbm_cia402_drive_init": (i32, [P(lib.Cia402Drive), i32, real, real, real]),
        "tbm_cia402_decode": (i32, [u16]),
        "tbm_cia402_torque_to_pm": (C.c_int16, [real, real, C.c_int16, C.c_int16, P(i32)]),
        "tbm_cia402_pm_to_Nm": (real, [C.c_int16, real]),
        "tbm_cia402_next_controlword": (u16, [P(lib.Cia402Drive), i32]),
        "tbm_cia402_pack_rpdo": (i32, [P(lib.Cia402Drive), real, i32, fp]),
        "tbm_cia402_on_tpdo": (i32, [P(lib.Cia402Drive), fp]),
        "tbm_cia402_tick": (None, [P(lib.Cia402Drive)]),
        "tbm_cia402_take_fault": (i32, [P(lib.Cia402Drive), P(i32)]),
        "tbm_cia402_clear_faults": (None, [P(lib.Cia402Drive)]),
        "tbm_cia402_torque_Nm": (real, [P(lib.Cia402Drive)]),
        "tbm_cia402_velocity_rad_s": (real, [P(lib.Cia402Drive)]),
        "tbm_cia402_state_str": (C.c_char_p, [i32]),
        "tbm_cia402_fault_str": (C.c_char_p, [i32]),
        "tbm_drives_str": (C.c_char_p, [i32]),
    }
    for fname, (res, args) in protos.items():
        fn = getattr(lib.dll, fname)
        fn.restype = res
        fn.argtypes = args


class RawFrame(NamedTuple):
    """A CAN frame as the C library sees it (tbm_can_frame_t): identifier, payload, FD flag."""

    id: int
    data: bytes
    fd: bool


# tbm_status_t members but the rejection counters (an array by tbm_rx_class_t)
STATUS_FIELDS = tuple(f.name for f in schema.STRUCTS["proto_status"].fields if f.name != "rejects")


def _kind(kind: str) -> int:
    if kind not in BUS_KINDS:
        raise ValueError(f"unknown bus kind {kind!r}; choose from {', '.join(BUS_KINDS)}")
    return BUS_KINDS.index(kind)


def crc8(frame_id: int, data: bytes, lib: Lib | None = None) -> int:
    """tbm_proto_crc8: the E2E CRC over the identifier's two low bytes and data[1..]."""
    lib = lib or load()
    buf = (C.c_uint8 * max(1, len(data))).from_buffer_copy(bytes(data) or b"\0")
    return int(lib.dll.tbm_proto_crc8(int(frame_id), buf, len(data)))


CAN_PROFILES = schema.CAN_PROFILE_NAMES  # tbm_can_profile_t
NMT_STATES = schema.NMT_STATE_NAMES      # tbm_nmt_state_t
CO_FRAMES = schema.CO_FRAME_NAMES        # tbm_co_frame_t
# NMT command specifiers (CiA 301; TBM_CO_NMT_* of tbm_canopen.h)
NMT_START, NMT_STOP, NMT_PRE_OPERATIONAL, NMT_RESET_NODE, NMT_RESET_COMM = 0x01, 0x02, 0x80, 0x81, 0x82


def _plan_for(lib: Lib, plan: Any) -> Any:
    """The plan as this library's tbm_idplan_t (a plan of the other precision's library has the same
    integer-only layout: copied)."""
    if plan is None or isinstance(plan, lib.IdPlan):
        return plan
    p = lib.IdPlan()
    if C.sizeof(p) != C.sizeof(plan):
        raise TypeError("an identifier plan of another layout")
    C.memmove(C.byref(p), C.byref(plan), C.sizeof(p))
    return p


def default_plan(profile: str = "canopen", kind: str = "classic", lib: Lib | None = None) -> Any:
    """tbm_proto_plan_default: a profile's identifier plan with its default bases and node-IDs."""
    lib = lib or load()
    p = lib.IdPlan()
    lib.dll.tbm_proto_plan_default(C.byref(p), CAN_PROFILES.index(profile), _kind(kind))
    return p


def id_plan(settings: Any, kind: str, n_agents: int, n_motors: int | None = None, lib: Lib | None = None) -> Any:
    """tbm_idplan_init: the identifier plan of the settings (can_*) for n agents on a bus kind, with
    n_motors the CiA 402 drives of the settings too (drives, drive_node_id_base: tbm_idplan_set_drives);
    TbmError (TBM_ERR_SETTING) for a plan that is not usable (tbm_canopen.h)."""
    lib = lib or load()
    p = lib.IdPlan()
    lib.check(lib.dll.tbm_idplan_init(C.byref(p), C.byref(settings), _kind(kind), int(n_agents)), "tbm_idplan_init")
    if n_motors is not None:
        lib.check(lib.dll.tbm_idplan_set_drives(C.byref(p), C.byref(settings), int(n_motors)), "tbm_idplan_set_drives")
    return p


def plan_drive_id(plan: Any, motor: int, tpdo: bool, lib: Lib | None = None) -> int:
    """tbm_idplan_drive_id: the RPDO1 (tpdo False) or TPDO1 identifier of motor's CiA 402 drive (0: none)."""
    lib = lib or load()
    return int(lib.dll.tbm_idplan_drive_id(C.byref(_plan_for(lib, plan)), int(motor), 1 if tpdo else 0))


def plan_id(plan: Any, msg_type: str, kind: str, source: int, lib: Lib | None = None) -> int:
    """tbm_proto_plan_id: the identifier of a message type from a source (0: none)."""
    lib = lib or load()
    plan = _plan_for(lib, plan)
    return int(lib.dll.tbm_proto_plan_id(C.byref(plan) if plan is not None else None,
                                         PROTO_MSG_TYPES.index(msg_type), _kind(kind), int(source)))


def plan_find(plan: Any, frame_id: int, fd: bool, lib: Lib | None = None) -> tuple[str, int, bool] | None:
    """tbm_proto_plan_find: (message type, source, FD variant) of an identifier, None if not in the plan."""
    lib = lib or load()
    plan = _plan_for(lib, plan)
    src, vfd = C.c_int(0), C.c_int(0)
    t = int(lib.dll.tbm_proto_plan_find(C.byref(plan) if plan is not None else None, int(frame_id) & 0xFFFFFFFF,
                                        1 if fd else 0, C.byref(src), C.byref(vfd)))
    if t == 0:
        return None
    return PROTO_MSG_TYPES[t], int(src.value), bool(vfd.value)


def canopen_node_id(plan: Any, source: int, lib: Lib | None = None) -> int:
    """tbm_canopen_node_id: the CANopen node-ID of a source (0: none, or the legacy plan)."""
    lib = lib or load()
    return int(lib.dll.tbm_canopen_node_id(C.byref(_plan_for(lib, plan)), int(source)))


def co_classify(frame_id: int, lib: Lib | None = None) -> tuple[str, int]:
    """tbm_canopen_classify: the CiA 301 service frame kind (CO_FRAMES) and node-ID of an identifier."""
    lib = lib or load()
    node = C.c_int(0)
    k = int(lib.dll.tbm_canopen_classify(int(frame_id) & 0xFFFFFFFF, C.byref(node)))
    return CO_FRAMES[k], int(node.value)


def fault_emcy(code: int, lib: Lib | None = None) -> tuple[int, int]:
    """tbm_fault_emcy: (CiA 301 EMCY error code, error register) of a fault code."""
    lib = lib or load()
    reg = C.c_uint8(0)
    ec = int(lib.dll.tbm_fault_emcy(int(code), C.byref(reg)))
    return ec, int(reg.value)


def _co_frame(lib: Lib, n: int, f: Any, call: str) -> RawFrame:
    if n != 1:
        raise ValueError(f"{call}: bad arguments (returned {n})")
    return RawFrame(int(f.id), bytes(f.data[: f.len]), bool(f.fd))


def pack_nmt(command: int, node_id: int = 0, lib: Lib | None = None) -> RawFrame:
    """tbm_canopen_pack_nmt: an NMT command (NMT_*) to a node (0: all)."""
    lib = lib or load()
    f = lib.CanFrame()
    return _co_frame(lib, lib.dll.tbm_canopen_pack_nmt(int(command), int(node_id), C.byref(f)), f,
                     "tbm_canopen_pack_nmt")


def pack_co_sync(counter: int, lib: Lib | None = None) -> RawFrame:
    """tbm_canopen_pack_sync: the CiA 301 SYNC with its counter (0: without data)."""
    lib = lib or load()
    f = lib.CanFrame()
    return _co_frame(lib, lib.dll.tbm_canopen_pack_sync(int(counter), C.byref(f)), f, "tbm_canopen_pack_sync")


def co_sync_counter(sample: int, lib: Lib | None = None) -> int:
    """tbm_canopen_sync_counter: the SYNC counter (1..240) of a sample."""
    lib = lib or load()
    return int(lib.dll.tbm_canopen_sync_counter(int(sample) & 0xFFFF))


def pack_emcy(node_id: int, code: int, trip: bool = False, detail: int = 0, lib: Lib | None = None) -> RawFrame:
    """tbm_canopen_pack_emcy: the EMCY of a node for a fault code."""
    lib = lib or load()
    f = lib.CanFrame()
    return _co_frame(lib, lib.dll.tbm_canopen_pack_emcy(int(node_id), int(code), 1 if trip else 0,
                                                         int(detail) & 0xFFFF, C.byref(f)), f,
                     "tbm_canopen_pack_emcy")


def pack_heartbeat(node_id: int, state: str, lib: Lib | None = None) -> RawFrame:
    """tbm_canopen_pack_heartbeat: the heartbeat of a node in an NMT state (NMT_STATES; 'initialising':
    the boot-up message)."""
    lib = lib or load()
    f = lib.CanFrame()
    return _co_frame(lib, lib.dll.tbm_canopen_pack_heartbeat(int(node_id), NMT_STATES.index(state), C.byref(f)), f,
                     "tbm_canopen_pack_heartbeat")


class Proto:
    """One node's protocol state (tbm_proto_tx_t, tbm_proto_rx_t) and the library's pack/decode calls,
    under an identifier plan (default: the CANopen default plan)."""

    def __init__(self, lib: Lib | None = None, plan: Any = None) -> None:
        self.lib = lib = lib or load()
        self.tx = lib.ProtoTx()
        self.rx = lib.ProtoRx()
        lib.dll.tbm_proto_tx_init(C.byref(self.tx))
        lib.dll.tbm_proto_rx_init(C.byref(self.rx))
        plan = _plan_for(lib, plan)
        if plan is not None:
            lib.dll.tbm_proto_tx_set_plan(C.byref(self.tx), C.byref(plan))
            lib.dll.tbm_proto_rx_set_plan(C.byref(self.rx), C.byref(plan))
        self.plan = self.tx.plan
        self._buf = (lib.CanFrame * 64)()
        self._msg = lib.ProtoMsg()

    def _frames(self, n: int, call: str) -> list[RawFrame]:
        if n < 0:
            raise ValueError(f"{call}: bad arguments (returned {n})")
        return [RawFrame(int(f.id), bytes(f.data[: f.len]), bool(f.fd)) for f in self._buf[:n]]

    def frames_needed(self, kind: str, msg_type: str, values: int) -> int:
        return int(self.lib.dll.tbm_proto_frames_needed(_kind(kind), PROTO_MSG_TYPES.index(msg_type), int(values)))

    def seq_values(self, n_own: int, n_blocks: int, aggregate: bool) -> int:
        """tbm_proto_seq_values: values of an agent's SEQ (aggregate: first block + block means)."""
        return int(self.lib.dll.tbm_proto_seq_values(int(n_own), int(n_blocks), 1 if aggregate else 0))

    def frame_id(self, msg_type: str, kind: str, source: int) -> int:
        return int(self.lib.dll.tbm_proto_id(C.byref(self.tx), PROTO_MSG_TYPES.index(msg_type), _kind(kind),
                                             int(source)))

    def pack_sync(self, sample: int, reset: bool = False) -> list[RawFrame]:
        n = self.lib.dll.tbm_proto_pack_sync(C.byref(self.tx), sample & 0xFFFF, 1 if reset else 0, self._buf)
        return self._frames(n, "tbm_proto_pack_sync")

    def pack_config(self, sample: int, agent_config_hash: int) -> list[RawFrame]:
        """CONFIG before SYNC(sample): the protocol version and the bus hash of the agents' configuration."""
        h = int(self.lib.dll.tbm_proto_config_hash(int(agent_config_hash) & 0xFFFFFFFF))
        n = self.lib.dll.tbm_proto_pack_config(C.byref(self.tx), sample & 0xFFFF, h, self._buf)
        return self._frames(n, "tbm_proto_pack_config")

    def pack_meas(self, kind: str, sample: int, omega_m: float, ref: float, load_Nm: float,
                  omega_p: Sequence[float], drive_torque_Nm: Sequence[float] | None = None) -> list[RawFrame]:
        """MEAS of n = len(omega_p) motors; drive_torque_Nm (n values, N m; NaN for one not measured)
        the drives' measured torques, None: none measured."""
        m = self.lib.Meas()
        wp = [float(v) for v in omega_p]
        if len(wp) > len(m.omega_p_rad_s):
            raise ValueError(f"{len(wp)} pinion speeds: this build holds {len(m.omega_p_rad_s)}")
        td = [math.nan] * len(wp) if drive_torque_Nm is None else [float(v) for v in drive_torque_Nm]
        if len(td) != len(wp):
            raise ValueError(f"{len(td)} drive torques for {len(wp)} motors")
        for i, v in enumerate(wp):
            m.omega_p_rad_s[i] = v
            m.drive_torque_Nm[i] = td[i]
        m.omega_m_rad_s, m.omega_ref_rad_s, m.load_Nm = omega_m, ref, load_Nm
        n = self.lib.dll.tbm_proto_pack_meas(C.byref(self.tx), _kind(kind), sample & 0xFFFF, C.byref(m), len(wp),
                                             self._buf, len(self._buf))
        return self._frames(n, "tbm_proto_pack_meas")

    def pack_seq(self, kind: str, agent: int, sample: int, iteration: int, flags: int,
                 z: Sequence[float]) -> list[RawFrame]:
        zz = self.lib.real_array(np.asarray(z, dtype=np.float64))
        n = self.lib.dll.tbm_proto_pack_seq(C.byref(self.tx), _kind(kind), int(agent), sample & 0xFFFF, int(iteration),
                                            int(flags), self.lib.ptr(zz), int(zz.size), self._buf, len(self._buf))
        return self._frames(n, "tbm_proto_pack_seq")

    def pack_setpoint(self, kind: str, agent: int, sample: int, torque_Nm: Sequence[float]) -> list[RawFrame]:
        t = self.lib.real_array(np.asarray(torque_Nm, dtype=np.float64))
        n = self.lib.dll.tbm_proto_pack_setpoint(C.byref(self.tx), _kind(kind), int(agent), sample & 0xFFFF,
                                                 self.lib.ptr(t), int(t.size), self._buf, len(self._buf))
        return self._frames(n, "tbm_proto_pack_setpoint")

    def _status(self, status: dict[str, Any]) -> Any:
        st = self.lib.ProtoStatus()
        for k, v in status.items():
            if k == "rejects":
                for i, r in enumerate(v):
                    st.rejects[i] = int(r)
            elif k in STATUS_FIELDS:
                setattr(st, k, v)
            else:
                raise ValueError(f"unknown status field {k!r}")
        return st

    def pack_status(self, agent: int, sample: int, status: dict[str, Any], page: int | None = None) -> list[RawFrame]:
        st = self._status(status)
        if page is None:
            n = self.lib.dll.tbm_proto_pack_status(C.byref(self.tx), int(agent), sample & 0xFFFF, C.byref(st),
                                                   self._buf, len(self._buf))
        else:
            n = self.lib.dll.tbm_proto_pack_status_page(C.byref(self.tx), int(agent), sample & 0xFFFF, int(page),
                                                        C.byref(st), self._buf)
        return self._frames(n, "tbm_proto_pack_status")

    def pack_fault(self, source: int, sample: int, trip: bool, code: int, detail: int = 0) -> list[RawFrame]:
        n = self.lib.dll.tbm_proto_pack_fault(C.byref(self.tx), int(source), sample & 0xFFFF, 1 if trip else 0,
                                              int(code), int(detail) & 0xFFFF, self._buf)
        return self._frames(n, "tbm_proto_pack_fault")

    def pack_reset(self, sample: int, reason: int, detail: int = 0) -> list[RawFrame]:
        """RESET of a latched trip (reason: RESET_REASONS index, 0 is refused)."""
        n = self.lib.dll.tbm_proto_pack_reset(C.byref(self.tx), sample & 0xFFFF, int(reason), int(detail) & 0xFFFF,
                                              self._buf)
        return self._frames(n, "tbm_proto_pack_reset")

    def decode(self, frame: RawFrame, current_sample: int) -> tuple[str, dict[str, Any] | None]:
        """tbm_proto_decode: the verdict (RX_CLASSES) and, if accepted, the message as a dict."""
        f = self.lib.CanFrame()
        f.id, f.len, f.fd = int(frame.id), len(frame.data), 1 if frame.fd else 0
        for i, b in enumerate(frame.data[:CAN_MAX_LEN]):
            f.data[i] = b
        v = int(self.lib.dll.tbm_proto_decode(C.byref(self.rx), C.byref(f), current_sample & 0xFFFF,
                                              C.byref(self._msg)))
        if v != 0:
            return RX_CLASSES[v], None
        return "ok", self.msg_dict(self._msg)

    def msg_dict(self, m: Any) -> dict[str, Any]:
        st = m.status
        status = {k: getattr(st, k) for k in STATUS_FIELDS}
        status["rejects"] = list(st.rejects)
        for k in ("conv_residual_Nm", "qp_residual"):
            status[k] = float(status[k])
        return {"type": PROTO_MSG_TYPES[m.type], "source": int(m.source), "fd": bool(m.fd), "sample": int(m.sample),
                "chunk": int(m.chunk), "iteration": int(m.iteration), "flags": int(m.flags),
                "values": [float(x) for x in m.values[: m.n_values]], "code": int(m.code), "detail": int(m.detail),
                "version": int(m.version), "hash": int(m.hash), "status": status}

    @property
    def saturated(self) -> int:
        """MEAS / SEQ / SETPOINT values packed outside their DBC range or NaN (tbm_proto_tx_t.saturated)."""
        return int(self.tx.saturated)

    @property
    def rejects(self) -> dict[str, int]:
        """Verdict counters of the receive state ("ok" counts accepted frames)."""
        return {name: int(self.rx.rejects[i]) for i, name in enumerate(RX_CLASSES)}

    def rx_class_str(self, verdict: str) -> str:
        return str(self.lib.dll.tbm_rx_class_str(RX_CLASSES.index(verdict)).decode())

    def fault_str(self, code: int) -> str:
        return str(self.lib.dll.tbm_fault_str(int(code)).decode())


class MeasAssembler:
    """tbm_meas_asm_t: the measurements of one sample from decoded MEAS frames."""

    def __init__(self, proto: Proto, sample_lo: int, n_motors: int) -> None:
        self.proto = proto
        self.lib = proto.lib
        self.n = int(n_motors)
        self.c = self.lib.MeasAsm()
        self.lib.dll.tbm_proto_meas_begin(C.byref(self.c), sample_lo & 0xFF, self.n)

    def add(self, frame: RawFrame, current_sample: int) -> bool:
        """Decode frame with the proto's rx state and add it; True when this frame completed the set."""
        verdict, _ = self.proto.decode(frame, current_sample)
        if verdict != "ok":
            return False
        return bool(self.lib.dll.tbm_proto_meas_add(C.byref(self.c), C.byref(self.proto._msg)))

    @property
    def meas(self) -> dict[str, Any]:
        m = self.c.meas
        return {"omega_m": float(m.omega_m_rad_s), "ref": float(m.omega_ref_rad_s), "load_Nm": float(m.load_Nm),
                "omega_p": [float(m.omega_p_rad_s[i]) for i in range(max(self.n, 0))],
                "drive_torque_Nm": [float(m.drive_torque_Nm[i]) for i in range(max(self.n, 0))]}


class BusNode:
    """One agent node (tbm_bus.h) in this process: the state machine that tbm-agent runs (there
    tbm_node.c feeds it from a CAN port), here fed with the caller's frames and the caller's clock
    (us, wrapping). Used by the loopback bus of `tbm-hil run --loopback` (tbmhil.bus.loopback)."""

    def __init__(self, params: DriveParams, settings: Any, agent_id: int, kind: str, meas_timeout_us: int,
                 step_timeout_us: int, lib: Lib | None = None, build: Any = None, sync_period_us: int = 0) -> None:
        self.lib = lib = lib or load()
        self.agent = Agent(params, settings, agent_id, lib, build)
        self.id = int(agent_id)
        bs = lib.BusSettings()
        lib.dll.tbm_bus_settings_default(C.byref(bs))
        bs.kind = _kind(kind)
        bs.meas_timeout_us = int(meas_timeout_us)
        bs.step_timeout_us = int(step_timeout_us)
        bs.sync_period_us = int(sync_period_us)   # 0: the agent's Ts; lockstep: the longest a sample may take
        self.c = lib.BusNode()
        lib.check(lib.dll.tbm_bus_init(C.byref(self.c), C.byref(self.agent.c), C.byref(bs)), "tbm_bus_init")
        if params.T_N_Nm is not None:
            # the trip rule's T_N of the node's own motors (tbm_bus_set_rated checks it against T_max)
            owners = list(settings.agent_of_motor)[: params.n]
            for m in (i for i in range(params.n) if owners[i] == self.id):
                lib.check(lib.dll.tbm_bus_set_rated(C.byref(self.c), m, float(params.T_N_Nm[m])),
                          f"tbm_bus_set_rated (motor {m + 1})")
        self._f = lib.CanFrame()

    def on_frame(self, frame: RawFrame, now_us: int) -> None:
        f = self._f
        f.id, f.len, f.fd = int(frame.id), len(frame.data), 1 if frame.fd else 0
        for i, b in enumerate(frame.data[:CAN_MAX_LEN]):
            f.data[i] = b
        self.lib.check(self.lib.dll.tbm_bus_on_frame(C.byref(self.c), C.byref(f), int(now_us) & 0xFFFFFFFF),
                       "tbm_bus_on_frame")

    def poll(self, now_us: int) -> None:
        self.lib.check(self.lib.dll.tbm_bus_poll(C.byref(self.c), int(now_us) & 0xFFFFFFFF), "tbm_bus_poll")

    def next_deadline_us(self, now_us: int) -> int:
        """Microseconds until the node needs poll(); 0xFFFFFFFF when it waits for SYNC only."""
        return int(self.lib.dll.tbm_bus_next_deadline(C.byref(self.c), int(now_us) & 0xFFFFFFFF))

    def pop(self) -> list[RawFrame]:
        """Every frame the node queued, oldest first."""
        out = []
        f = self._f
        while self.lib.dll.tbm_bus_pop(C.byref(self.c), C.byref(f)):
            out.append(RawFrame(int(f.id), bytes(f.data[: f.len]), bool(f.fd)))
        return out

    def report_compute(self, compute_us: int) -> None:
        self.lib.dll.tbm_bus_report_compute(C.byref(self.c), int(compute_us) & 0xFFFFFFFF)

    def count_bus_error(self) -> None:
        self.lib.dll.tbm_bus_count_bus_error(C.byref(self.c))

    @property
    def nmt_state(self) -> str:
        """The node's CANopen NMT state (tbm_bus_nmt_state; 'operational' under the legacy plan)."""
        return NMT_STATES[int(self.lib.dll.tbm_bus_nmt_state(C.byref(self.c)))]

    def rx_ids(self) -> list[int]:
        """The identifiers the node receives (what tbm_node_open sets as the port's filters)."""
        buf = (C.c_uint32 * 128)()
        n = int(self.lib.dll.tbm_bus_rx_ids(C.byref(self.c), buf, len(buf)))
        if n > len(buf):
            raise RuntimeError(f"tbm_bus_rx_ids: {n} identifiers, more than {len(buf)}")
        return [int(buf[i]) for i in range(n)]


def frame_classes(lib: Lib | None = None, plan: Any = None) -> dict[int, tuple[str, int]]:
    """The identifier plan of the C protocol: (message type, source) of every identifier that
    tbm_proto_plan_id gives for a type, a bus kind and a source (the supervisor or an agent) under
    a plan (None: the CANopen default plan)."""
    lib = lib or load()
    plan = _plan_for(lib, plan)
    pp = C.byref(plan) if plan is not None else None
    out: dict[int, tuple[str, int]] = {}
    sources = [SUPERVISOR, *range(lib.limits["bus_max_agents"])]
    for t in PROTO_MSG_TYPES:
        if t == "none":
            continue
        for kind in BUS_KINDS:
            for src in sources:
                if (t == "trip") != (src == SUPERVISOR) and t in ("trip", "fault"):
                    continue    # the supervisor's fault frame is TRIP, an agent's is FAULT
                i = int(lib.dll.tbm_proto_plan_id(pp, PROTO_MSG_TYPES.index(t), _kind(kind), int(src)))
                if 0 < i <= 0x7FF and i not in out:
                    out[i] = (t, src)
    return out
