"""ctypes binding of the C controller library (firmware/include/tbm/*.h).

The rig drives the very code that is cross-compiled to the drive controllers. Every public
struct of the headers is declared here field by field; the array sizes come from the loaded
build (``tbm_abi_limit``) and :func:`load` checks each declaration's size against the C
``sizeof`` (``tbm_abi_sizeof``), so a header change that is not mirrored here fails at once.

The library file is ``$TBM_LIB`` (float build) or ``$TBM_LIB_DOUBLE`` (double build), default
``build/host/libtbm.so`` and ``build/host-double/libtbm.so`` under the repository root.
"""

from __future__ import annotations

import ctypes as C
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, NamedTuple, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .params import PlantParams

FloatArray = NDArray[np.float64]

REPO_ROOT = Path(__file__).resolve().parents[2]

MODES = ("sequential", "parallel", "decentralized", "centralized")
QP_STATUS = ("certified", "uncertified", "nonfinite")

# enum tbm_abi_struct_t / tbm_abi_limit_t (tbm_abi.h), in header order
_ABI_STRUCTS = (
    "params", "model", "model_work", "qp_cache", "qp_work", "qp_setup_work", "qp_solution",
    "agent_settings", "meas", "agent", "agent_build", "agent_info", "coord", "coord_info",
    # tbm_proto.h (declared in the CAN protocol section at the end of this file)
    "can_frame", "proto_msg", "proto_status", "proto_tx", "proto_rx", "meas_asm",
)
_ABI_LIMITS = (
    "real_size", "max_motors", "max_agents", "max_blocks", "max_nz", "max_horizon", "max_nx",
    "max_ny", "max_nu", "max_np", "version",
    "proto_values_classic", "proto_values_fd", "proto_status_pages", "msg_type_count", "rx_class_count",
    "fault_code_count",
)

# tbm_motor_params_t, in header order (all double)
MOTOR_FIELDS = ("q", "J_d", "b_d", "J_c", "b_c", "r_i", "k_t", "c_t", "T_min_Nm", "T_max_Nm")
# tbm_agent_settings_t scalar fields a caller may override by name
SETTINGS_FIELDS = (
    "Ts_s", "horizon", "q_track", "r_du", "w_share", "w_sync", "terminal_cost", "correction_gain",
    "correction_motor_side", "qp_accuracy", "qp_iterations", "qp_max_iterations", "qp_online", "max_iterations",
    "conv_tol_Nm",
)


class TbmError(RuntimeError):
    """A library call returned an error code (tbm_err_t)."""

    def __init__(self, code: int, message: str, call: str) -> None:
        super().__init__(f"{call}: {message} (tbm_err_t {code})")
        self.code = code
        self.call = call


def _default_path(double: bool) -> Path:
    env = os.environ.get("TBM_LIB_DOUBLE" if double else "TBM_LIB")
    if env:
        return Path(env)
    return REPO_ROOT / "build" / ("host-double" if double else "host") / "libtbm.so"


class Lib:
    """One loaded build of the library with its struct declarations."""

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
        self.limits = {name: int(d.tbm_abi_limit(i)) for i, name in enumerate(_ABI_LIMITS)}
        lim = self.limits
        self.double = lim["real_size"] == 8
        real = C.c_double if self.double else C.c_float
        self.real = real
        self.np_real = np.float64 if self.double else np.float32
        MM, MA, MB, NZ = lim["max_motors"], lim["max_agents"], lim["max_blocks"], lim["max_nz"]
        NX, NY, NU, NP = lim["max_nx"], lim["max_ny"], lim["max_nu"], lim["max_np"]
        AUG = NX + MM + 1
        dbl, i32 = C.c_double, C.c_int

        def struct(name: str, fields: list[tuple[str, Any]]) -> type[C.Structure]:
            return type(name, (C.Structure,), {"_fields_": fields})

        self.MotorParams = struct("MotorParams", [(f, dbl) for f in MOTOR_FIELDS])
        self.Params = struct("Params", [("n_motors", i32), ("J_m", dbl), ("b_m", dbl), ("r_m", dbl),
                                        ("motor", self.MotorParams * MM)])
        self.Model = struct("Model", [
            ("n_motors", i32), ("n_x", i32), ("Ts_s", dbl), ("i_m", dbl * MM),
            ("Ac", dbl * (NX * NX)), ("Bc", dbl * (NX * MM)), ("Ec", dbl * NX),
            ("A", dbl * (NX * NX)), ("B", dbl * (NX * MM)), ("E", dbl * NX)])
        self.ModelWork = struct("ModelWork", [("aug", dbl * (AUG * AUG)), ("ex", dbl * (AUG * AUG)),
                                              ("m", (dbl * (AUG * AUG)) * 3)])
        self.QPCache = struct("QPCache", [
            ("n", i32), ("H", real * (NZ * NZ)), ("lb", real * NZ), ("ub", real * NZ),
            ("step", real * NZ), ("metric", real * NZ), ("beta", real), ("scaled", i32), ("L", dbl),
            ("mu", dbl), ("lambda_min", dbl),
            ("lambda_max", dbl), ("diam2", dbl), ("accuracy", dbl), ("bound_iterations", i32),
            ("online_t0", real), ("online_growth", real)])
        self.QPWork = struct("QPWork", [("y", real * NZ), ("z_prev", real * NZ), ("g", real * NZ)])
        self.QPSetupWork = struct("QPSetupWork", [("a", dbl * (NZ * NZ))])
        self.QPSolution = struct("QPSolution", [("z", real * NZ), ("residual", real), ("iterations", i32),
                                                ("status", i32)])
        self.Settings = struct("Settings", [
            ("mode", i32), ("n_agents", i32), ("agent_of_motor", i32 * MM), ("Ts_s", dbl),
            ("horizon", i32), ("n_blocks", i32), ("block_len", i32 * MB), ("q_track", dbl),
            ("r_du", dbl), ("w_share", dbl), ("w_sync", dbl), ("terminal_cost", i32),
            ("correction_gain", dbl), ("correction_motor_side", dbl), ("qp_accuracy", dbl),
            ("qp_iterations", i32), ("qp_max_iterations", i32), ("qp_online", i32), ("max_iterations", i32),
            ("conv_tol_Nm", dbl)])
        self.Meas = struct("Meas", [("omega_p_rad_s", real * MM), ("omega_m_rad_s", real),
                                    ("load_Nm", real), ("omega_ref_rad_s", real)])
        self.AgentCache = struct("AgentCache", [
            ("id", i32), ("n_motors", i32), ("n_x", i32), ("n_own", i32), ("n_z", i32), ("n_u", i32),
            ("n_p", i32), ("offset", i32), ("own_motor", i32 * MM), ("u_motor", i32 * NU),
            ("u_block", i32 * NU), ("agent_offset", i32 * (MA + 1)), ("shift_src", i32 * MB),
            ("visible", C.c_ubyte * MM), ("A", real * (NX * NX)), ("B", real * (NX * MM)),
            ("E", real * NX), ("gauge", real * NX), ("Ly", real * (NY * NY)), ("F", real * (NZ * NP)),
            ("Hc", real * (NZ * NU)), ("T_max_Nm", real * MM), ("T_min_Nm", real * MM),
            ("i_m", dbl * MM), ("ss_num", dbl * MM), ("ss_den", dbl), ("ss_twist_u", dbl * MM),
            ("ss_twist_w", dbl * MM), ("qp", self.QPCache), ("qp_iterations", i32)])
        self.AgentWork = struct("AgentWork", [
            ("x_pred", real * NX), ("p", real * NP), ("f0", real * NZ), ("f", real * NZ),
            ("u_prev_Nm", real * MM), ("load_Nm", real), ("qp", self.QPWork), ("qp_sol", self.QPSolution)])
        self.AgentSolution = struct("AgentSolution", [
            ("z", real * NZ), ("delta_Nm", real), ("qp_residual", real), ("qp_status", i32),
            ("y_err", real * NY)])
        self.Agent = struct("Agent", [("settings", self.Settings), ("cache", self.AgentCache),
                                      ("work", self.AgentWork), ("sol", self.AgentSolution), ("phase", i32)])
        self.AgentBuild = struct("AgentBuild", [
            ("model", self.Model), ("model_work", self.ModelWork), ("qp_work", self.QPSetupWork),
            ("Z", dbl * (NX * (NX + NU + 1))), ("rows", dbl * (NZ * (NU + NP))), ("v", dbl * (NU + NP)),
            ("P", dbl * (NX * NX)), ("R1", dbl * (NX * NX)), ("R2", dbl * (NX * NX)), ("R3", dbl * (NX * NX)),
            ("R4", dbl * (NX * NX)), ("R5", dbl * (NX * NX)), ("RB", (dbl * (NX * MM)) * 2), ("RK", dbl * (MM * NX)),
            ("RG", dbl * (MM * MM)),
            ("T", dbl * (NX * (NU + NP))), ("lb", dbl * NZ), ("ub", dbl * NZ)])
        self.AgentInfo = struct("AgentInfo", [
            ("n_z", i32), ("L", dbl), ("mu", dbl), ("condition", dbl), ("bound_iterations", C.c_long),
            ("qp_iterations", i32), ("certified", i32)])
        self.CoordInfo = struct("CoordInfo", [("iterations_used", i32), ("converged", i32),
                                              ("conv_residual_Nm", real), ("qp_residual", real),
                                              ("qp_status", i32)])
        self.Coord = struct("Coord", [
            ("n_agents", i32), ("n_motors", i32), ("n_u", i32), ("mode", i32), ("max_iterations", i32),
            ("conv_tol_Nm", real), ("agent", C.POINTER(self.Agent) * MA), ("U", real * NU),
            ("U_next", real * NU), ("torque_Nm", real * MM)])

        declared = {
            "params": self.Params, "model": self.Model, "model_work": self.ModelWork,
            "qp_cache": self.QPCache, "qp_work": self.QPWork, "qp_setup_work": self.QPSetupWork,
            "qp_solution": self.QPSolution, "agent_settings": self.Settings, "meas": self.Meas,
            "agent": self.Agent, "agent_build": self.AgentBuild, "agent_info": self.AgentInfo,
            "coord": self.Coord, "coord_info": self.CoordInfo,
        }
        declared.update(_declare_proto(self))   # CAN protocol section at the end of this file
        self.sizes = {}
        for i, name in enumerate(_ABI_STRUCTS):
            c_size = int(d.tbm_abi_sizeof(i))
            py_size = C.sizeof(declared[name])
            self.sizes[name] = (py_size, c_size)
            if c_size != py_size:
                raise RuntimeError(f"binding out of date: struct {name} is {py_size} bytes here, "
                                   f"{c_size} in {path}")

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
            "tbm_agent_init": (i32, [P(self.Agent), i32, P(self.Params), P(self.Settings), P(self.AgentBuild)]),
            "tbm_agent_reset": (i32, [P(self.Agent), P(self.Meas)]),
            "tbm_agent_begin": (i32, [P(self.Agent), P(self.Meas)]),
            "tbm_agent_iterate": (i32, [P(self.Agent), real_p, real_p]),
            "tbm_agent_commit": (i32, [P(self.Agent), real_p]),
            "tbm_agent_skip": (i32, [P(self.Agent), real_p]),
            "tbm_agent_first_torques": (i32, [P(self.Agent), real_p]),
            "tbm_agent_info": (i32, [P(self.Agent), P(self.AgentInfo)]),
            "tbm_coord_init": (i32, [P(self.Coord), P(P(self.Agent)), i32]),
            "tbm_coord_reset": (i32, [P(self.Coord), P(self.Meas)]),
            "tbm_coord_step": (i32, [P(self.Coord), P(self.Meas), real_p, P(self.CoordInfo)]),
        }
        for fname, (res, args) in protos.items():
            fn = getattr(d, fname)
            fn.restype = res
            fn.argtypes = args
        names = tuple(d.tbm_mode_str(i).decode() for i in range(len(MODES)))
        if names != MODES:   # the mode names here must be the library's (tbm_mode_t order)
            raise RuntimeError(f"binding out of date: modes {MODES} here, {names} in {path}")
        _check_proto_constants(self.limits, path)

    # -- helpers -----------------------------------------------------------------------------

    def err_str(self, code: int) -> str:
        return self.dll.tbm_err_str(code).decode()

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


def default_settings(n: int, agents: int, mode: str, lib: Lib | None = None, **overrides: Any) -> Any:
    """tbm_agent_settings_default, then overrides by field name (see SETTINGS_FIELDS; also
    `blocks` = list of block lengths and `agent_of_motor` = list of 0-based agent indices)."""
    lib = lib or load()
    if mode not in MODES:
        raise ValueError(f"unknown coordination {mode!r}; choose from {', '.join(MODES)}")
    s = lib.Settings()
    lib.check(lib.dll.tbm_agent_settings_default(C.byref(s), int(n), int(agents), MODES.index(mode)),
              "tbm_agent_settings_default")
    for key, value in overrides.items():
        if key == "blocks":
            blocks = [int(b) for b in value]
            if not 1 <= len(blocks) <= lib.limits["max_blocks"]:
                raise ValueError(f"1..{lib.limits['max_blocks']} blocks allowed, got {len(blocks)}")
            s.n_blocks = len(blocks)
            for i, b in enumerate(blocks):
                s.block_len[i] = b
        elif key == "agent_of_motor":
            owners = [int(a) for a in value]
            if len(owners) != n:
                raise ValueError(f"agent_of_motor needs {n} entries, got {len(owners)}")
            for i, a in enumerate(owners):
                s.agent_of_motor[i] = a
        elif key in SETTINGS_FIELDS:
            setattr(s, key, value)
        else:
            raise ValueError(f"unknown controller setting {key!r}")
    lib.check(lib.dll.tbm_agent_settings_check(C.byref(s), int(n)), "tbm_agent_settings_check")
    return s


def settings_dict(s: Any) -> dict[str, Any]:
    """The settings as plain Python values (for summaries and logs)."""
    out: dict[str, Any] = {k: getattr(s, k) for k in SETTINGS_FIELDS}
    out["mode"] = MODES[s.mode]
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


class StepInfo(NamedTuple):
    iterations_used: int
    converged: bool
    conv_residual_Nm: float
    qp_residual: float
    qp_status: str


class Agent:
    """One MPC agent (tbm_agent_t) with the library's step functions."""

    def __init__(self, params: DriveParams, settings: Any, agent_id: int, lib: Lib | None = None,
                 build: Any = None) -> None:
        self.lib = lib = lib or load()
        self.n = params.n
        self._cparams = to_c_params(params, lib)
        self.c = lib.Agent()
        build = build if build is not None else lib.AgentBuild()
        lib.check(lib.dll.tbm_agent_init(C.byref(self.c), int(agent_id), C.byref(self._cparams), C.byref(settings),
                                         C.byref(build)), "tbm_agent_init")
        cache = self.c.cache
        self.id = int(agent_id)
        self.n_z = int(cache.n_z)
        self.n_u = int(cache.n_u)
        self.offset = int(cache.offset)
        self.own_motors = [int(cache.own_motor[i]) for i in range(cache.n_own)]
        self._meas = lib.Meas()
        self._out = np.zeros(self.n_z, dtype=lib.np_real)
        self._torque = np.zeros(lib.limits["max_motors"], dtype=lib.np_real)

    def facts(self) -> AgentFacts:
        info = self.lib.AgentInfo()
        self.lib.check(self.lib.dll.tbm_agent_info(C.byref(self.c), C.byref(info)), "tbm_agent_info")
        return AgentFacts(n_z=info.n_z, L=info.L, mu=info.mu, condition=info.condition,
                          bound_iterations=int(info.bound_iterations), qp_iterations=info.qp_iterations,
                          certified=bool(info.certified))

    def _fill(self, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float) -> Any:
        m = self._meas
        wp = np.asarray(omega_p, dtype=np.float64).ravel()
        if wp.shape != (self.n,):
            raise ValueError(f"omega_p needs {self.n} values, got shape {wp.shape}")
        for i in range(self.n):
            m.omega_p_rad_s[i] = wp[i]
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
        return QP_STATUS[self.c.sol.qp_status]

    def current_qp(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The QP of the last iteration as the solver saw it: H, f, lb, ub (float64 copies)."""
        qp = self.c.cache.qp
        n = self.n_z
        H = np.array(qp.H[: n * n], dtype=np.float64).reshape(n, n)
        return (H, np.array(self.c.work.f[:n], dtype=np.float64), np.array(qp.lb[:n], dtype=np.float64),
                np.array(qp.ub[:n], dtype=np.float64))


class Controller:
    """M agents and the in-process coordinator (tbm_coord_t): the whole controller in one process."""

    def __init__(self, params: DriveParams, *, agents: int = 2, mode: str = "sequential",
                 lib: Lib | None = None, **settings: Any) -> None:
        self.lib = lib = lib or load()
        self.n = params.n
        self.mode = mode
        if mode == "centralized":
            agents = 1
        self.settings = default_settings(self.n, agents, mode, lib, **settings)
        build = lib.AgentBuild()
        self.agents = [Agent(params, self.settings, i, lib, build) for i in range(self.settings.n_agents)]
        ptrs = (C.POINTER(lib.Agent) * len(self.agents))(*[C.pointer(a.c) for a in self.agents])
        self._ptrs = ptrs
        self.c = lib.Coord()
        lib.check(lib.dll.tbm_coord_init(C.byref(self.c), ptrs, len(self.agents)), "tbm_coord_init")
        self._meas = lib.Meas()
        self._torque = np.zeros(lib.limits["max_motors"], dtype=lib.np_real)
        self._info = lib.CoordInfo()

    def _fill(self, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float) -> Any:
        return self.agents[0]._fill(omega_p, omega_m, load_Nm, ref)

    def reset(self, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float) -> None:
        m = self._fill(omega_p, omega_m, load_Nm, ref)
        self.lib.check(self.lib.dll.tbm_coord_reset(C.byref(self.c), C.byref(m)), "tbm_coord_reset")

    def step(self, omega_p: ArrayLike, omega_m: float, load_Nm: float, ref: float) -> tuple[FloatArray, StepInfo]:
        """One sample: the n applied torque setpoints (N m) and what the coordination did."""
        m = self._fill(omega_p, omega_m, load_Nm, ref)
        self.lib.check(self.lib.dll.tbm_coord_step(C.byref(self.c), C.byref(m), self.lib.ptr(self._torque),
                                                   C.byref(self._info)), "tbm_coord_step")
        i = self._info
        return (self._torque[: self.n].astype(np.float64),
                StepInfo(int(i.iterations_used), bool(i.converged), float(i.conv_residual_Nm),
                         float(i.qp_residual), QP_STATUS[i.qp_status]))

    def facts(self) -> list[AgentFacts]:
        return [a.facts() for a in self.agents]


def limits(lib: Lib | None = None) -> dict[str, int]:
    """Compile-time maxima of the loaded build."""
    return dict((lib or load()).limits)


def as_list(values: Sequence[float] | FloatArray) -> list[float]:
    return [float(v) for v in values]


# =================================================================================================
# CAN protocol (tbm_proto.h): structs, prototypes and a thin wrapper around the caller-owned
# tx/rx state. hil/tbmhil/protocol.py builds the harness's frames on top of this (the CRC-8 of the
# E2E protection is only ever computed here, by the C library).
# =================================================================================================

PROTO_MSG_TYPES = ("none", "trip", "fault", "sync", "meas", "seq", "setpoint", "status")   # tbm_msg_type_t
RX_CLASSES = ("ok", "bad_crc", "bad_counter", "unknown_id", "bad_length", "past_sample", "stale_counter",
              "bad_fd")   # tbm_rx_class_t
BUS_KINDS = ("classic", "fd")   # tbm_bus_kind_t
FAULT_CODES = ("none", "meas_timeout", "upstream_timeout", "qp_nonfinite", "bus_error", "rejects", "config",
               "supervisor")   # tbm_fault_t
PROTO_STATUS_PAGES = 5
PROTO_VALUES = {"classic": 2, "fd": 30}
SUPERVISOR = 0xFF
CAN_MAX_LEN = 64


def _check_proto_constants(limits: dict[str, int], path: Path) -> None:
    """The protocol's constants and enum names here must be the library's (tbm_proto.h)."""
    here = {"proto_values_classic": PROTO_VALUES["classic"], "proto_values_fd": PROTO_VALUES["fd"],
            "proto_status_pages": PROTO_STATUS_PAGES, "msg_type_count": len(PROTO_MSG_TYPES),
            "rx_class_count": len(RX_CLASSES), "fault_code_count": len(FAULT_CODES)}
    for name, value in here.items():
        if limits[name] != value:
            raise RuntimeError(f"binding out of date: {name} is {value} here, {limits[name]} in {path}")


def _declare_proto(lib: Lib) -> dict[str, type[C.Structure]]:
    """Declare the tbm_proto.h structs on lib (lib.CanFrame, lib.ProtoMsg, ...) and the prototypes."""
    real, u8, u16, u32, i32 = lib.real, C.c_uint8, C.c_uint16, C.c_uint32, C.c_int
    n_classes = len(RX_CLASSES)

    def struct(name: str, fields: list[tuple[str, Any]]) -> type[C.Structure]:
        return type(name, (C.Structure,), {"_fields_": fields})

    lib.CanFrame = struct("CanFrame", [("id", u32), ("len", u8), ("fd", u8), ("data", u8 * CAN_MAX_LEN)])
    lib.ProtoStatus = struct("ProtoStatus", [
        ("mode", u8), ("iterations_used", u8), ("converged", u8), ("conv_residual_Nm", real),
        ("qp_residual", real), ("compute_us", u32), ("rejects", u8 * n_classes), ("timeouts", u8),
        ("substituted", u8), ("bus_errors", u8), ("faults", u8), ("saturated", u8)])
    lib.ProtoMsg = struct("ProtoMsg", [
        ("type", i32), ("source", u8), ("fd", u8), ("sample", u16), ("chunk", u8), ("iteration", u8),
        ("flags", u8), ("n_values", u8), ("values", real * PROTO_VALUES["fd"]), ("code", u16),
        ("detail", u16), ("status", lib.ProtoStatus)])
    lib.ProtoTx = struct("ProtoTx", [("counter", u8 * 0x800), ("saturated", u32)])
    lib.ProtoRx = struct("ProtoRx", [("last_counter", u8 * 0x800), ("rejects", u32 * n_classes)])
    lib.MeasAsm = struct("MeasAsm", [("sample_lo", u8), ("fd", u8), ("n_motors", i32), ("have", u32),
                                     ("need", u32), ("meas", lib.Meas)])
    P = C.POINTER
    fp, real_p = P(lib.CanFrame), P(real)
    protos: dict[str, tuple[Any, list[Any]]] = {
        "tbm_proto_tx_init": (None, [P(lib.ProtoTx)]),
        "tbm_proto_rx_init": (None, [P(lib.ProtoRx)]),
        "tbm_proto_crc8": (u8, [u32, P(u8), u8]),
        "tbm_proto_frames_needed": (i32, [i32, i32, i32]),
        "tbm_proto_pack_sync": (i32, [P(lib.ProtoTx), u16, u8, fp]),
        "tbm_proto_pack_meas": (i32, [P(lib.ProtoTx), i32, u16, P(lib.Meas), i32, fp, i32]),
        "tbm_proto_pack_seq": (i32, [P(lib.ProtoTx), i32, i32, u16, i32, u8, real_p, i32, fp, i32]),
        "tbm_proto_pack_setpoint": (i32, [P(lib.ProtoTx), i32, i32, u16, real_p, i32, fp, i32]),
        "tbm_proto_pack_status": (i32, [P(lib.ProtoTx), i32, u16, P(lib.ProtoStatus), fp, i32]),
        "tbm_proto_pack_status_page": (i32, [P(lib.ProtoTx), i32, u16, i32, P(lib.ProtoStatus), fp]),
        "tbm_proto_pack_fault": (i32, [P(lib.ProtoTx), i32, u16, i32, i32, u16, fp]),
        "tbm_proto_decode": (i32, [P(lib.ProtoRx), fp, u16, P(lib.ProtoMsg)]),
        "tbm_proto_meas_begin": (None, [P(lib.MeasAsm), u8, i32]),
        "tbm_proto_meas_add": (i32, [P(lib.MeasAsm), P(lib.ProtoMsg)]),
        "tbm_proto_id": (u32, [i32, i32, i32]),
        "tbm_rx_class_str": (C.c_char_p, [i32]),
        "tbm_fault_str": (C.c_char_p, [i32]),
    }
    for fname, (res, args) in protos.items():
        fn = getattr(lib.dll, fname)
        fn.restype = res
        fn.argtypes = args
    return {"can_frame": lib.CanFrame, "proto_msg": lib.ProtoMsg, "proto_status": lib.ProtoStatus,
            "proto_tx": lib.ProtoTx, "proto_rx": lib.ProtoRx, "meas_asm": lib.MeasAsm}


class RawFrame(NamedTuple):
    """A CAN frame as the C library sees it (tbm_can_frame_t): identifier, payload, FD flag."""

    id: int
    data: bytes
    fd: bool


STATUS_FIELDS = ("mode", "iterations_used", "converged", "conv_residual_Nm", "qp_residual", "compute_us",
                 "timeouts", "substituted", "bus_errors", "faults", "saturated")


def _kind(kind: str) -> int:
    if kind not in BUS_KINDS:
        raise ValueError(f"unknown bus kind {kind!r}; choose from {', '.join(BUS_KINDS)}")
    return BUS_KINDS.index(kind)


def crc8(frame_id: int, data: bytes, lib: Lib | None = None) -> int:
    """tbm_proto_crc8: the E2E CRC over the identifier's two low bytes and data[1..]."""
    lib = lib or load()
    buf = (C.c_uint8 * max(1, len(data))).from_buffer_copy(bytes(data) or b"\0")
    return int(lib.dll.tbm_proto_crc8(int(frame_id), buf, len(data)))


class Proto:
    """One node's protocol state (tbm_proto_tx_t, tbm_proto_rx_t) and the library's pack/decode calls."""

    def __init__(self, lib: Lib | None = None) -> None:
        self.lib = lib = lib or load()
        self.tx = lib.ProtoTx()
        self.rx = lib.ProtoRx()
        lib.dll.tbm_proto_tx_init(C.byref(self.tx))
        lib.dll.tbm_proto_rx_init(C.byref(self.rx))
        self._buf = (lib.CanFrame * 64)()
        self._msg = lib.ProtoMsg()

    def _frames(self, n: int, call: str) -> list[RawFrame]:
        if n < 0:
            raise ValueError(f"{call}: bad arguments (returned {n})")
        return [RawFrame(int(f.id), bytes(f.data[: f.len]), bool(f.fd)) for f in self._buf[:n]]

    def frames_needed(self, kind: str, msg_type: str, values: int) -> int:
        return int(self.lib.dll.tbm_proto_frames_needed(_kind(kind), PROTO_MSG_TYPES.index(msg_type), int(values)))

    def frame_id(self, msg_type: str, kind: str, source: int) -> int:
        return int(self.lib.dll.tbm_proto_id(PROTO_MSG_TYPES.index(msg_type), _kind(kind), int(source)))

    def pack_sync(self, sample: int, reset: bool = False) -> list[RawFrame]:
        n = self.lib.dll.tbm_proto_pack_sync(C.byref(self.tx), sample & 0xFFFF, 1 if reset else 0, self._buf)
        return self._frames(n, "tbm_proto_pack_sync")

    def pack_meas(self, kind: str, sample: int, omega_m: float, ref: float, load_Nm: float,
                  omega_p: Sequence[float]) -> list[RawFrame]:
        m = self.lib.Meas()
        wp = [float(v) for v in omega_p]
        if len(wp) > len(m.omega_p_rad_s):
            raise ValueError(f"{len(wp)} pinion speeds: this build holds {len(m.omega_p_rad_s)}")
        for i, v in enumerate(wp):
            m.omega_p_rad_s[i] = v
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
                "status": status}

    @property
    def saturated(self) -> int:
        """MEAS / SEQ / SETPOINT values packed outside their DBC range or NaN (tbm_proto_tx_t.saturated)."""
        return int(self.tx.saturated)

    @property
    def rejects(self) -> dict[str, int]:
        """Verdict counters of the receive state ("ok" counts accepted frames)."""
        return {name: int(self.rx.rejects[i]) for i, name in enumerate(RX_CLASSES)}

    def rx_class_str(self, verdict: str) -> str:
        return self.lib.dll.tbm_rx_class_str(RX_CLASSES.index(verdict)).decode()

    def fault_str(self, code: int) -> str:
        return self.lib.dll.tbm_fault_str(int(code)).decode()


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
                "omega_p": [float(m.omega_p_rad_s[i]) for i in range(max(self.n, 0))]}
