# SPDX-License-Identifier: Apache-2.0
"""Cutterhead-drive plant simulator (linear model of docs/controller.md, optional nonlinear mesh).

Model (pinion-shaft coordinates, motor i = 1..n):
  delta_i = theta_p,i - i_m,i theta_m                          twist (rad)
  T_s,i   = k_t,i delta_i + c_t,i d(delta_i)/dt                 linear mesh torque (N m)
            (nonlinear: MeshNonlinearity, design eqs (8)-(10), (13)-(14))
  J_i d(omega_p,i)/dt = q_i T_d,i - b_i omega_p,i - T_s,i
  J_m d(omega_m)/dt   = sum_i i_m,i T_s,i - b_m omega_m - T_L
  dT_d,i/dt = (T_cmd,i - T_d,i) / tau_d                         drive torque loop (Remark 5)

Drive model: T_cmd,i is the drive's last received setpoint T_set,i while it is fresh. A drive whose
setpoint is not refreshed for longer than `drive_stale_timeout_s` (default 0.05 s, five samples of
the default Ts = 10 ms; inf: never) commands 0 N m (the first-order lag above is the ramp) until a
new setpoint arrives. Drive faults (set_drive_fault): "fail" (torque capability lost: T_d = 0),
"stuck" (T_d held at a value), "overshoot" (T_cmd = factor x setpoint).

Integration: classical RK4 with `substeps` equal substeps per sample, setpoint and load held
over the sample. The linear plant is linear time-invariant with inputs constant over the sample,
so its RK4 propagator is a constant matrix R(A h)^substeps (R the RK4 stability polynomial),
precomputed once: one matrix-vector product per sample, the same numbers as the explicit loop.
The nonlinear plant runs the explicit RK4 loop with a right-hand side of ~20 small numpy ops.

Angles: the integrator state holds the twists delta_i (not theta_p,i) and the cutterhead angle
theta_m reduced modulo one revolution, with an integer revolution counter. The twists therefore
keep full double precision however long the run, and the mesh phase h z theta_m stays continuous
(z is an integer, so cos(h z (theta_m + 2 pi)) = cos(h z theta_m)). The `theta_m`/`theta_p`
accessors rebuild the absolute (unwrapped) angles.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..params import MeshNonlinearity, PlantParams

FloatArray = NDArray[np.float64]

TWO_PI = 2.0 * math.pi
RK4_MAX_LAMBDA_H = 2.5  # RK4 is stable for |lambda h| <= 2.78 on the negative real axis; keep a margin
CROSSING_REFINE = 16  # RK4 substeps that cross a backlash edge are redone as 16 finer steps
DRIVE_STALE_TIMEOUT_S = 0.05  # a drive without a new setpoint for longer than this commands 0 N m
DRIVE_FAULTS = ("ok", "fail", "stuck", "overshoot")


def steady_state_omega_m(params: PlantParams, torque_Nm: ArrayLike, load_Nm: float) -> float:
    """Cutterhead speed (rad/s) of the linear steady state for motor torques T_e,i and load T_L:
    omega_m = (sum_i i_m,i q_i T_e,i - T_L) / (b_m + sum_i b_i i_m,i^2).
    `torque_Nm` is one value for all motors or n values."""
    t = np.broadcast_to(np.asarray(torque_Nm, dtype=np.float64), (params.n,))
    i_m = params.i_m
    num = float(np.sum(i_m * params.q * t)) - float(load_Nm)
    den = params.b_m + float(np.sum(params.b_i * i_m**2))
    return num / den


def equilibrium_torque(params: PlantParams, omega_m_rad_s: float, load_Nm: float) -> float:
    """Equal per-motor torque T (N m) holding the linear plant at omega_m with load T_L:
    T = (T_L + omega_m (b_m + sum_i b_i i_m,i^2)) / sum_i i_m,i q_i."""
    i_m = params.i_m
    den = float(np.sum(i_m * params.q))
    return (float(load_Nm) + float(omega_m_rad_s) * (params.b_m + float(np.sum(params.b_i * i_m**2)))) / den


class Plant:
    """Cutterhead drive: n motors -> reducers -> pinions -> big gear -> cutterhead."""

    equilibrium_torque = staticmethod(equilibrium_torque)

    def __init__(
        self,
        params: PlantParams,
        Ts_s: float = 0.01,
        *,
        nonlinear: MeshNonlinearity | None = None,
        drive_tau_s: float = 0.002,
        substeps: int = 20,
        drive_stale_timeout_s: float = DRIVE_STALE_TIMEOUT_S,
    ) -> None:
        if not (drive_stale_timeout_s > 0.0):   # NaN fails too; inf: the drives never time out
            raise ValueError(f"Plant: drive_stale_timeout_s must be > 0, got {drive_stale_timeout_s}")
        if not (math.isfinite(Ts_s) and Ts_s > 0.0):
            raise ValueError(f"Plant: Ts_s must be > 0, got {Ts_s}")
        if not (math.isfinite(drive_tau_s) and drive_tau_s >= 0.0):
            raise ValueError(f"Plant: drive_tau_s must be >= 0, got {drive_tau_s}")
        if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
            raise ValueError(f"Plant: substeps must be a positive integer, got {substeps!r}")
        self.params = params.copy()
        self.Ts_s = float(Ts_s)
        self.nonlinear = nonlinear
        self.drive_tau_s = float(drive_tau_s)
        self.substeps = int(substeps)
        n = self.params.n
        self.n = n
        # state layout: [delta(n), theta_m_frac, omega_p(n), omega_m, T_d(n), T_set(n), T_L]
        self._sd = slice(0, n)
        self._ith = n
        self._swp = slice(n + 1, 2 * n + 1)
        self._iwm = 2 * n + 1
        self._std = slice(2 * n + 2, 3 * n + 2)
        self._sts = slice(3 * n + 2, 4 * n + 2)
        self._itl = 4 * n + 2
        self._dim = 4 * n + 3
        self._build_matrices()
        self._z = np.zeros(self._dim)
        self.refined_substeps = 0  # count of substeps refined at backlash crossings (diagnostic)
        self._revs = 0
        self._k = 0
        self._t0 = 0.0
        self.drive_stale_timeout_s = float(drive_stale_timeout_s)
        self._last_set = np.zeros(n)          # each drive's last received setpoint, N m
        self._age_s = np.zeros(n)             # time since it arrived, s
        self.stale = np.zeros(n, dtype=bool)  # drives that commanded 0 in the last step (stale setpoint)
        self._fault_mode = ["ok"] * n
        self._fault_value = np.zeros(n)

    # ------------------------------------------------------------------ model matrices
    def _build_matrices(self) -> None:
        p, n = self.params, self.n
        i_m, J, b, q, k, c = p.i_m, p.J_i, p.b_i, p.q, p.k_t, p.c_t
        ith, iwm, itl = self._ith, self._iwm, self._itl
        idx = np.arange(n)
        d_ = idx
        wp = idx + n + 1
        td = idx + 2 * n + 2
        ts = idx + 3 * n + 2
        A0 = np.zeros((self._dim, self._dim))
        A0[d_, wp] = 1.0  # d delta / dt = omega_p - i_m omega_m
        A0[d_, iwm] = -i_m
        A0[ith, iwm] = 1.0
        A0[wp, td] = q / J
        A0[wp, wp] = -b / J
        A0[iwm, iwm] = -p.b_m / p.J_m
        A0[iwm, itl] = -1.0 / p.J_m
        if self.drive_tau_s > 0.0:
            A0[td, td] = -1.0 / self.drive_tau_s
            A0[td, ts] = 1.0 / self.drive_tau_s
        # G maps the mesh torques T_s (n) into the state derivative
        G = np.zeros((self._dim, n))
        G[wp, idx] = -1.0 / J
        G[iwm, :] = i_m / p.J_m
        # linear mesh: T_s = k delta + c (omega_p - i_m omega_m) = L z
        L = np.zeros((n, self._dim))
        L[idx, d_] = k
        L[idx, wp] = c
        L[idx, iwm] = -c * i_m
        self._A0 = A0
        self._G = G
        self._A = A0 + G @ L
        self._A0G = np.hstack((A0, G))
        self._work = np.zeros(self._dim + n)
        self._L = L
        self._im_vec = i_m.copy()
        h = self.Ts_s / self.substeps
        self._h = h
        lam = float(np.max(np.abs(np.linalg.eigvals(self._A))))
        if lam * h > RK4_MAX_LAMBDA_H:
            need = math.ceil(lam * self.Ts_s / RK4_MAX_LAMBDA_H)
            raise ValueError(
                f"Plant: substep {h * 1e3:g} ms too long for the fastest mode (|lambda| = {lam:.0f} 1/s, "
                f"RK4 needs |lambda| h <= {RK4_MAX_LAMBDA_H}); use substeps >= {need} or a longer drive_tau_s"
            )
        if self.nonlinear is None:
            Ah = self._A * h
            eye = np.eye(self._dim)
            Ah2 = Ah @ Ah
            R = eye + Ah + Ah2 / 2.0 + Ah2 @ Ah / 6.0 + Ah2 @ Ah2 / 24.0
            self._Phi = np.linalg.matrix_power(R, self.substeps)
        else:
            nl = self.nonlinear
            a, d, e = nl.coefficients()
            psi = nl.phases(n)  # (n, H)
            H = nl.harmonics
            hz = nl.z_teeth * np.arange(1, H + 1)
            cp, sp = np.cos(psi), np.sin(psi)
            # cos(h z th + psi) = cos(psi) C_h - sin(psi) S_h ; sin(h z th + psi) = sin(psi) C_h + cos(psi) S_h
            # W @ [C_1..C_H, S_1..S_H] = [k_i(th), c_i(th), e_i(th), de_i/dth]
            # column 0 multiplies 1 (constant terms), then C_1..C_H, then S_1..S_H
            W = np.zeros((4 * n, 2 * H + 1))
            W[0:n, 0] = k
            W[0:n, 1 : H + 1] = (k[:, None] * a[None, :]) * cp
            W[0:n, H + 1 :] = -(k[:, None] * a[None, :]) * sp
            W[n : 2 * n, 0] = c
            W[n : 2 * n, 1 : H + 1] = (c[:, None] * d[None, :]) * cp
            W[n : 2 * n, H + 1 :] = -(c[:, None] * d[None, :]) * sp
            W[2 * n : 3 * n, 1 : H + 1] = e[None, :] * cp
            W[2 * n : 3 * n, H + 1 :] = -e[None, :] * sp
            W[3 * n :, 0] = i_m
            W[3 * n :, 1 : H + 1] = -(e * hz)[None, :] * sp
            W[3 * n :, H + 1 :] = -(e * hz)[None, :] * cp
            self._W = W
            self._H = H
            self._z_teeth = float(nl.z_teeth)
            self._phi = nl.phi_rad

    # ------------------------------------------------------------------ nonlinear RHS
    def _mesh_terms(self, th: float) -> FloatArray:
        """[k_i(th) (n), c_i(th) (n), e_i(th) (n), i_m,i + de_i/dth (n)] at cutterhead angle th."""
        H = self._H
        p = self._z_teeth * th
        c1, s1 = math.cos(p), math.sin(p)
        cs = [1.0] * (2 * H + 1)
        ch, sh = c1, s1
        for j in range(1, H + 1):
            cs[j] = ch
            cs[H + j] = sh
            ch, sh = ch * c1 - sh * s1, sh * c1 + ch * s1
        g: FloatArray = self._W @ np.array(cs)
        return g

    def _mesh_torque_sig(self, z: FloatArray) -> tuple[FloatArray, bytes]:
        """Nonlinear mesh torques T_s (n) and the contact signature sign(f(x_i)) as bytes."""
        n = self.n
        g = self._mesh_terms(z.item(self._ith))
        x = z[:n] - g[2 * n : 3 * n]  # relative mesh displacement delta - e
        dx = z[n + 1 : 2 * n + 1] - g[3 * n :] * z.item(self._iwm)  # omega_p - (i_m + de/dth) omega_m
        f = np.copysign(np.maximum(np.abs(x) - self._phi, 0.0), x)  # dead zone, eq (9)
        sig = np.sign(f)
        ts: FloatArray = g[:n] * f + g[n : 2 * n] * (np.abs(sig) * dx)  # beta = |sign f|, eq (10)
        return ts, sig.tobytes()

    def _mesh_torque_nl(self, z: FloatArray) -> FloatArray:
        return self._mesh_torque_sig(z)[0]

    def _rhs_sig(self, z: FloatArray) -> tuple[FloatArray, bytes]:
        """State derivative [A0 | G] @ [z; T_s] and the contact signature."""
        ts, sig = self._mesh_torque_sig(z)
        w = self._work
        w[: self._dim] = z
        w[self._dim :] = ts
        out: FloatArray = self._A0G @ w
        return out, sig

    def _rk4_nl(self, z: FloatArray, h: float, count: int, refine: bool) -> FloatArray:
        """`count` RK4 steps of length h. With `refine`, a step whose four stages do not all see the
        same contact pattern (a backlash edge is crossed inside it) is redone as CROSSING_REFINE
        steps of h / CROSSING_REFINE (the dead zone's kink and the contact indicator's jump otherwise
        cost RK4 its order there)."""
        hh = 0.5 * h
        h6 = h / 6.0
        f = self._rhs_sig
        for _ in range(count):
            k1, s1 = f(z)
            k2, s2 = f(z + hh * k1)
            k3, s3 = f(z + hh * k2)
            k4, s4 = f(z + h * k3)
            if refine and not (s1 == s2 == s3 == s4):
                z = self._rk4_nl(z, h / CROSSING_REFINE, CROSSING_REFINE, False)
                self.refined_substeps += 1
            else:
                z = z + h6 * (k1 + 2.0 * (k2 + k3) + k4)
        return z

    # ------------------------------------------------------------------ stepping
    def set_drive_fault(self, motor: int, mode: str, value: float = 0.0) -> None:
        """Drive `motor` (0-based) from the next step: "ok", "fail" (no torque), "stuck" (torque held at
        `value` N m) or "overshoot" (`value` x the setpoint)."""
        if mode not in DRIVE_FAULTS:
            raise ValueError(f"Plant: unknown drive fault {mode!r}; choose from {', '.join(DRIVE_FAULTS)}")
        if not math.isfinite(value):
            raise ValueError("Plant: the drive fault's value must be finite")
        self._fault_mode[motor] = mode
        self._fault_value[motor] = float(value)

    def step(self, torque_set_Nm: ArrayLike, load_Nm: float, fresh: ArrayLike | None = None) -> None:
        """Advance one sample Ts with the torque setpoints (N m, n values or one for all) and the
        load torque T_L (N m) held constant over the sample. `fresh` (n bools, default all): which
        drives received a setpoint for this sample; the others keep their last one until it is
        older than drive_stale_timeout_s, then command 0."""
        u = np.broadcast_to(np.asarray(torque_set_Nm, dtype=np.float64), (self.n,))
        tl = float(load_Nm)
        if not (np.all(np.isfinite(u)) and math.isfinite(tl)):
            raise ValueError("Plant.step: torque setpoints and load must be finite")
        if fresh is None:
            self._last_set[:] = u
            self._age_s[:] = 0.0
        else:
            fr = np.broadcast_to(np.asarray(fresh, dtype=bool), (self.n,))
            self._last_set[fr] = u[fr]
            self._age_s[fr] = 0.0
            self._age_s[~fr] += self.Ts_s
        # the age of the setpoint at the end of this sample (a setpoint refreshed every sample is 0 old)
        self.stale = self._age_s > self.drive_stale_timeout_s * (1.0 + 1e-9)
        cmd = np.where(self.stale, 0.0, self._last_set)
        z = self._z
        for i, mode in enumerate(self._fault_mode):
            if mode == "overshoot":
                cmd[i] *= self._fault_value[i]
            elif mode in ("fail", "stuck"):
                cmd[i] = 0.0 if mode == "fail" else self._fault_value[i]
                z[self._std.start + i] = cmd[i]   # the drive's torque itself, at once
        z[self._sts] = cmd
        z[self._itl] = tl
        if self.drive_tau_s == 0.0:
            z[self._std] = cmd
        if self.nonlinear is None:
            z = self._Phi @ z
        else:
            z = self._rk4_nl(z, self._h, self.substeps, True)
        th = z.item(self._ith)
        if th >= TWO_PI or th < 0.0:
            r = math.floor(th / TWO_PI)
            z[self._ith] = th - r * TWO_PI
            self._revs += r
        self._z = z
        self._k += 1

    def run(self, torque_set_Nm: ArrayLike, load_Nm: ArrayLike) -> dict[str, FloatArray]:
        """Convenience: step through K samples (torque (K, n) or (K,), load (K,)) and return the
        sampled trajectories at the END of each sample: keys t_s (K,), omega_m (K,), omega_p (K, n),
        torque_drive (K, n), twist (K, n)."""
        tl = np.asarray(load_Nm, dtype=np.float64)
        K = tl.shape[0]
        u = np.asarray(torque_set_Nm, dtype=np.float64)
        if u.ndim == 1:
            u = np.repeat(u[:, None], self.n, axis=1) if u.shape[0] == K else np.broadcast_to(u, (K, self.n))
        out = {
            "t_s": np.empty(K),
            "omega_m": np.empty(K),
            "omega_p": np.empty((K, self.n)),
            "torque_drive": np.empty((K, self.n)),
            "twist": np.empty((K, self.n)),
        }
        for j in range(K):
            self.step(u[j], float(tl[j]))
            z = self._z
            out["t_s"][j] = self.t_s
            out["omega_m"][j] = z[self._iwm]
            out["omega_p"][j] = z[self._swp]
            out["torque_drive"][j] = z[self._std]
            out["twist"][j] = z[self._sd]
        return out

    # ------------------------------------------------------------------ resets
    def reset(
        self,
        *,
        theta_p: ArrayLike | None = None,
        theta_m: float = 0.0,
        omega_p: ArrayLike | None = None,
        omega_m: float = 0.0,
        torque_drive: ArrayLike | None = None,
        t_s: float = 0.0,
    ) -> None:
        """Set an explicit state (defaults: rest, zero twists, zero drive torque, t = 0)."""
        n = self.n

        def vec(v: ArrayLike | None, name: str) -> FloatArray:
            if v is None:
                return np.zeros(n)
            arr = np.broadcast_to(np.asarray(v, dtype=np.float64), (n,)).copy()
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"Plant.reset: {name} must be finite")
            return arr

        thp = vec(theta_p, "theta_p")
        wp = vec(omega_p, "omega_p")
        td = vec(torque_drive, "torque_drive")
        th = float(theta_m)
        if not (math.isfinite(th) and math.isfinite(float(omega_m)) and math.isfinite(float(t_s))):
            raise ValueError("Plant.reset: theta_m, omega_m and t_s must be finite")
        r = math.floor(th / TWO_PI)
        z = np.zeros(self._dim)
        z[self._sd] = thp - self.params.i_m * th
        z[self._ith] = th - r * TWO_PI
        z[self._swp] = wp
        z[self._iwm] = float(omega_m)
        z[self._std] = td
        z[self._sts] = td
        self._z = z
        self._last_set[:] = td
        self._age_s[:] = 0.0
        self.stale[:] = False
        self._revs = r
        self._k = 0
        self._t0 = float(t_s)

    def reset_equilibrium(self, omega_m_rad_s: float, load_Nm: float) -> None:
        """Set the steady state of the LINEAR model at cutterhead speed omega_m and load T_L with
        equal torque T per motor: omega_p,i = i_m,i omega_m, T_d,i = T (equilibrium_torque),
        T_s,i = q_i T - b_i omega_p,i, delta_i = T_s,i / k_t,i, theta_m = 0, t = 0.

        Nonlinear plant: speeds and drive torques are the same; each twist is shifted by the
        backlash half-width phi (sign of T_s,i) and by the transmission error e_i(theta_m = 0), and
        divided by the stiffness at theta_m = 0, so that the mesh torque at t = 0 equals the linear
        one (no start-up kick); the mesh ripple then oscillates around it."""
        p = self.params
        wm = float(omega_m_rad_s)
        T = equilibrium_torque(p, wm, load_Nm)
        wp = p.i_m * wm
        ts = p.q * T - p.b_i * wp
        if self.nonlinear is None:
            delta = ts / p.k_t
        else:
            g = self._mesh_terms(0.0)
            n = self.n
            delta = ts / g[:n] + np.sign(ts) * self._phi + g[2 * n : 3 * n]
        self.reset(theta_p=delta, theta_m=0.0, omega_p=wp, omega_m=wm, torque_drive=np.full(self.n, T))

    # ------------------------------------------------------------------ accessors
    @property
    def t_s(self) -> float:
        """Simulated time (s), k Ts after the last reset."""
        return self._t0 + self._k * self.Ts_s

    @property
    def omega_p(self) -> FloatArray:
        """Pinion speeds (rad/s, n)."""
        return self._z[self._swp].copy()

    @property
    def omega_m(self) -> float:
        """Cutterhead speed (rad/s)."""
        return float(self._z[self._iwm])

    @property
    def theta_m(self) -> float:
        """Cutterhead angle (rad, unwrapped)."""
        return self._revs * TWO_PI + float(self._z[self._ith])

    @property
    def theta_p(self) -> FloatArray:
        """Pinion angles (rad, unwrapped, n) = twist + i_m theta_m."""
        return self._z[self._sd] + self.params.i_m * self.theta_m

    @property
    def twist(self) -> FloatArray:
        """Twists delta_i = theta_p,i - i_m,i theta_m (rad, n), at full precision."""
        return self._z[self._sd].copy()

    @property
    def torque_drive(self) -> FloatArray:
        """Drive torques T_d felt by the mechanics (N m, n)."""
        return self._z[self._std].copy()

    @property
    def mesh_torque(self) -> FloatArray:
        """Mesh torques T_s,i on the pinions (N m, n) at the current state (with the last held inputs)."""
        if self.nonlinear is None:
            out: FloatArray = self._L @ self._z
            return out
        return self._mesh_torque_nl(self._z)

    def state_vector(self) -> FloatArray:
        """State x = [theta_p (n), theta_m, omega_p (n), omega_m] of docs/controller.md (Model) (copy)."""
        return np.concatenate((self.theta_p, [self.theta_m], self.omega_p, [self.omega_m]))
