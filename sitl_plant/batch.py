"""Vectorised truth model for N vehicles of one type at once (numpy arrays, leading axis N).

The same maths as `physics.rk4_step_f` (exact rotor lag, RK4 rigid body, ground contact) and
`mixer.mix_f` (same saturation priority), written on (N, k) arrays for Monte-Carlo sweeps and
the benchmark. `BatchSimulator` holds torque-level commands (thrust + body torque per vehicle).

`BatchVehicles` is the whole `Simulator` for N vehicles at once (inner loops, rigid ground
contact, per-vehicle truth parameters, wind and sensor noise with each vehicle's own seeded
streams, or the paper's model): the batched truth model of `gcs sweep`, written operation for
operation like the scalar float cores so that each vehicle flies the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from flightdefs.rotations import FloatArray
from sitl_plant.attitude_control import d_filter_alpha
from sitl_plant.batch_contact import BatchContactCoeffs, ground_contact_many
from sitl_plant.environment import NoiseConfig, WindConfig
from sitl_plant.mixer import mixer_coeffs
from sitl_plant.paper_model import paper_coeffs, paper_from_ned_f
from sitl_plant.params import PlantParams
from sitl_plant.physics import (
    ContactCoeffs,
    PhysicsCoeffs,
    RigidBodyState,
    contact_coeffs,
    ground_contact_f,
    motor_lag,
    physics_coeffs,
    state_to_floats,
)

_SZ = np.array([1.0, 1.0, -1.0, -1.0])


@dataclass(frozen=True, eq=False)
class BatchState:
    """N rigid-body states: pos/vel (N, 3) NED, q (N, 4) q_ned_frd, omega (N, 3) FRD,
    rotor thrusts (N, 4)."""

    pos_ned_m: FloatArray
    vel_ned_m_s: FloatArray
    q_ned_frd: FloatArray
    omega_frd_rad_s: FloatArray
    motor_thrust_n: FloatArray

    @staticmethod
    def from_states(states: list[RigidBodyState]) -> BatchState:
        return BatchState(
            np.array([s.pos_ned_m for s in states], dtype=float),
            np.array([s.vel_ned_m_s for s in states], dtype=float),
            np.array([s.q_ned_frd for s in states], dtype=float),
            np.array([s.omega_frd_rad_s for s in states], dtype=float),
            np.array([s.motor_thrust_n for s in states], dtype=float),
        )

    def vehicle(self, i: int) -> RigidBodyState:
        """Vehicle i as a single `RigidBodyState` (copies)."""
        return RigidBodyState(
            self.pos_ned_m[i].copy(),
            self.vel_ned_m_s[i].copy(),
            self.q_ned_frd[i].copy(),
            self.omega_frd_rad_s[i].copy(),
            self.motor_thrust_n[i].copy(),
        )


def _rates(
    v: FloatArray,
    q: FloatArray,
    w: FloatArray,
    Tm: FloatArray,
    tau: FloatArray,
    c: PhysicsCoeffs,
    wind: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    qw, qx, qy, qz = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    p, qq, r = w[:, 0], w[:, 1], w[:, 2]
    k = c.drag_per_mass
    acc = np.empty_like(v)
    acc[:, 0] = -Tm * 2.0 * (qx * qz + qw * qy)
    acc[:, 1] = -Tm * 2.0 * (qy * qz - qw * qx)
    acc[:, 2] = c.gravity - Tm * (1.0 - 2.0 * (qx * qx + qy * qy))
    acc -= k * (v - wind)
    dq = np.empty_like(q)
    dq[:, 0] = -qx * p - qy * qq - qz * r
    dq[:, 1] = qw * p + qy * r - qz * qq
    dq[:, 2] = qw * qq + qz * p - qx * r
    dq[:, 3] = qw * r + qx * qq - qy * p
    dq *= 0.5
    dw = np.empty_like(w)
    dw[:, 0] = (tau[:, 0] - (c.iz - c.iy) * qq * r - c.ang_drag * p) / c.ix
    dw[:, 1] = (tau[:, 1] - (c.ix - c.iz) * r * p - c.ang_drag * qq) / c.iy
    dw[:, 2] = (tau[:, 2] - (c.iy - c.ix) * p * qq - c.ang_drag * r) / c.iz
    return acc, dq, dw


def batch_rk4_step(
    state: BatchState,
    motor_cmd_n: FloatArray,
    params: PlantParams,
    dt_s: float,
    wind_ned_m_s: FloatArray,
    coeffs: PhysicsCoeffs | None = None,
) -> BatchState:
    """One RK4 step for every vehicle (no ground contact), rotor commands (N, 4) held."""
    c = physics_coeffs(params) if coeffs is None else coeffs
    lag = motor_lag(c, dt_s)
    cmd = np.clip(motor_cmd_n, 0.0, c.max_motor_n)
    f0 = state.motor_thrust_n
    f_mid = cmd + (f0 - cmd) * lag.decay_half
    f_end = cmd + (f0 - cmd) * lag.decay_full
    A = np.array([c.tqx, c.tqy, c.tqz])  # (3, 4)
    wind = np.broadcast_to(wind_ned_m_s, state.vel_ned_m_s.shape)
    T = [f.sum(axis=1) * c.inv_mass for f in (f0, f_mid, f_end)]
    tau = [f @ A.T for f in (f0, f_mid, f_end)]
    v, q, w = state.vel_ned_m_s, state.q_ned_frd, state.omega_frd_rad_s
    h, hh = dt_s, 0.5 * dt_s
    a1, dq1, dw1 = _rates(v, q, w, T[0], tau[0], c, wind)
    v2, q2, w2 = v + hh * a1, q + hh * dq1, w + hh * dw1
    a2, dq2, dw2 = _rates(v2, q2, w2, T[1], tau[1], c, wind)
    v3, q3, w3 = v + hh * a2, q + hh * dq2, w + hh * dw2
    a3, dq3, dw3 = _rates(v3, q3, w3, T[1], tau[1], c, wind)
    v4, q4, w4 = v + h * a3, q + h * dq3, w + h * dw3
    a4, dq4, dw4 = _rates(v4, q4, w4, T[2], tau[2], c, wind)
    h6 = h / 6.0
    pos = state.pos_ned_m + h6 * (v + 2.0 * (v2 + v3) + v4)
    vel = v + h6 * (a1 + 2.0 * (a2 + a3) + a4)
    qn = q + h6 * (dq1 + 2.0 * (dq2 + dq3) + dq4)
    qn /= np.linalg.norm(qn, axis=1, keepdims=True)
    qn *= np.where(qn[:, :1] < 0.0, -1.0, 1.0)
    om = w + h6 * (dw1 + 2.0 * (dw2 + dw3) + dw4)
    return BatchState(pos, vel, qn, om, f_end)


def batch_ground_contact(
    state: BatchState, prev: BatchState, cc: ContactCoeffs
) -> tuple[BatchState, FloatArray]:
    """`physics.ground_contact_f` for every vehicle; (state, landed (N,)).

    Vectorised only for the in-flight test (no contact point can reach the ground); the few
    vehicles near the ground go through the scalar solver, so the maths is exactly the same.
    """
    near = state.pos_ned_m[:, 2] + cc.reach_m >= cc.ground_down_m
    landed = np.zeros(state.pos_ned_m.shape[0], dtype=bool)
    if not np.any(near):
        return state, landed
    pos, vel = state.pos_ned_m.copy(), state.vel_ned_m_s.copy()
    q, om = state.q_ned_frd.copy(), state.omega_frd_rad_s.copy()
    for i in np.flatnonzero(near):
        s = [*pos[i].tolist(), *vel[i].tolist(), *q[i].tolist(), *om[i].tolist()]
        p = [*prev.pos_ned_m[i].tolist(), *prev.vel_ned_m_s[i].tolist(),
             *prev.q_ned_frd[i].tolist(), *prev.omega_frd_rad_s[i].tolist()]  # fmt: skip
        landed[i] = ground_contact_f(s, cc, p)
        pos[i], vel[i], q[i], om[i] = s[0:3], s[3:6], s[6:10], s[10:13]
    return BatchState(pos, vel, q, om, state.motor_thrust_n), landed


def batch_mix(params: PlantParams, thrust_n: FloatArray, torque_frd_nm: FloatArray) -> FloatArray:
    """`mixer.mix_f` for N demands: thrust (N,), torque (N, 3) -> rotor commands (N, 4)."""
    m = mixer_coeffs(params)
    fm = m.max_motor_n
    base = np.clip(0.25 * np.asarray(thrust_n, dtype=float), 0.0, fm)
    ax = torque_frd_nm[:, 0] * m.inv_4d
    ay = torque_frd_nm[:, 1] * m.inv_4d
    d = np.stack([ay - ax, ax - ay, ax + ay, -(ax + ay)], axis=1)
    half = np.maximum(np.abs(ay - ax), np.abs(ax + ay))
    k = np.where(2.0 * half > fm, fm / np.maximum(2.0 * half, 1e-300), 1.0)
    d *= k[:, None]
    half = half * k
    base = np.where(base + half > fm, fm - half, base)
    k = np.where(base < half, base / np.maximum(half, 1e-300), 1.0)
    d *= k[:, None]
    u = base[:, None] + d
    az = torque_frd_nm[:, 2] * m.inv_4km
    up = np.minimum.reduce([fm - u[:, 0], fm - u[:, 1], u[:, 2], u[:, 3]])
    down = np.minimum.reduce([u[:, 0], u[:, 1], fm - u[:, 2], fm - u[:, 3]])
    room = np.where(az > 0.0, up, down) / np.maximum(np.abs(az), 1e-300)
    ky = np.where(az == 0.0, 0.0, np.clip(room, 0.0, 1.0))
    out: FloatArray = u + (ky * az)[:, None] * _SZ[None, :]
    return out


class BatchSimulator:
    """N vehicles of one type stepped together at a fixed rate with held torque commands."""

    def __init__(
        self,
        params: PlantParams,
        n: int,
        *,
        physics_rate_hz: float = 1000.0,
        initial_state: BatchState | None = None,
    ) -> None:
        if n < 1:
            raise ValueError(f"n = {n}: need at least one vehicle")
        if not (math.isfinite(physics_rate_hz) and physics_rate_hz > 0.0):
            raise ValueError(f"physics_rate_hz = {physics_rate_hz!r}: must be > 0")
        self._params = params
        self._c = physics_coeffs(params)
        self._cc = contact_coeffs(params)
        self._dt_ns = max(1, round(1e9 / physics_rate_hz))
        self._dt_s = self._dt_ns * 1e-9
        self._steps = 0
        self._pending_ns = 0
        if initial_state is None:
            initial_state = BatchState.from_states([RigidBodyState.at_rest()] * n)
        if initial_state.pos_ned_m.shape != (n, 3):
            raise ValueError(f"initial_state: expected {n} vehicles")
        self._state = initial_state
        self._landed = np.zeros(n, dtype=bool)
        self._state, self._landed = batch_ground_contact(initial_state, initial_state, self._cc)
        self._cmd = np.zeros((n, 4))
        self._wind = np.zeros((n, 3))

    @property
    def n(self) -> int:
        return int(self._state.pos_ned_m.shape[0])

    @property
    def dt_ns(self) -> int:
        return self._dt_ns

    @property
    def t_ns(self) -> int:
        return self._steps * self._dt_ns

    @property
    def state(self) -> BatchState:
        return self._state

    @property
    def landed(self) -> FloatArray:
        return self._landed.copy()

    def command_torque(self, thrust_n: FloatArray, torque_frd_nm: FloatArray) -> None:
        """Hold thrust (N,) and body torques (N, 3) for every vehicle."""
        t = np.broadcast_to(np.asarray(thrust_n, dtype=float), (self.n,))
        tau = np.broadcast_to(np.asarray(torque_frd_nm, dtype=float), (self.n, 3))
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(tau))):
            raise ValueError("command_torque: thrust/torque not finite")
        self._cmd = batch_mix(self._params, t, np.ascontiguousarray(tau))

    def command_motors_off(self) -> None:
        self._cmd = np.zeros((self.n, 4))

    def set_wind(self, wind_ned_m_s: FloatArray) -> None:
        """Constant wind (3,) or per vehicle (N, 3)."""
        self._wind = np.broadcast_to(np.asarray(wind_ned_m_s, dtype=float), (self.n, 3)).copy()

    def advance(self, duration_ns: int) -> None:
        """Whole physics steps covering `duration_ns`; the remainder is carried over."""
        if duration_ns < 0:
            raise ValueError(f"duration_ns = {duration_ns}: must be >= 0")
        steps, self._pending_ns = divmod(self._pending_ns + int(duration_ns), self._dt_ns)
        for _ in range(steps):
            nxt = batch_rk4_step(
                self._state, self._cmd, self._params, self._dt_s, self._wind, self._c
            )
            self._state, self._landed = batch_ground_contact(nxt, self._state, self._cc)
        self._steps += steps


# ----------------------------------------------------------------------------- full emulation

Arr = np.ndarray[Any, np.dtype[np.float64]]
_TORQUE, _ATTITUDE = 1, 3


def _coeff_arrays(params: list[PlantParams], dt_s: float) -> dict[str, Any]:
    """Per-vehicle (N,) arrays of everything the float cores read from their coefficients."""
    cs = [physics_coeffs(p) for p in params]
    lags = [motor_lag(c, dt_s) for c in cs]
    mixs = [mixer_coeffs(p) for p in params]

    def col(vals: list[float]) -> Arr:
        return np.array(vals, dtype=float)

    out: dict[str, Any] = {
        name: col([getattr(c, name) for c in cs])
        for name in ("inv_mass", "ix", "iy", "iz", "drag_per_mass", "ang_drag", "max_motor_n")
    }
    out["gravity"] = cs[0].gravity
    for name in ("tqx", "tqy", "tqz"):
        out[name] = tuple(col([getattr(c, name)[i] for c in cs]) for i in range(4))
    out["tq"] = np.array([out["tqx"], out["tqy"], out["tqz"]])  # (axis, motor, N)
    out["inertia"] = np.array([out["ix"], out["iy"], out["iz"]])
    out["gyro"] = np.array([out["iz"] - out["iy"], out["ix"] - out["iz"], out["iy"] - out["ix"]])
    out["ef"] = col([lag.decay_full for lag in lags])
    out["eh"] = col([lag.decay_half for lag in lags])
    out["inv_4d"] = col([m.inv_4d for m in mixs])
    out["inv_4km"] = col([m.inv_4km for m in mixs])
    out["mix_fm"] = col([m.max_motor_n for m in mixs])
    out["arm"] = col([p.arm_length_m for p in params])
    pcs = [paper_coeffs(p) for p in params]
    for name in ("mass", "ix", "iy", "iz"):
        out[f"paper_{name}"] = col([getattr(c, name) for c in pcs])
    return out


class BatchVehicles:
    """N emulated vehicles stepped together, each with its own truth parameters, wind, noise and
    seed, with the `Simulator`'s inner loops: the same maths as `sitl_plant.simulator.Simulator`
    (attitude P + rate PID at physics rate with the rate integrators frozen while the ground
    carries the vehicle, mixer, exact motor lag, RK4, rigid ground contact on feet and motor
    tops (`sitl_plant.batch_contact`); or the paper's eqs. 1-6), the same seeded wind and noise
    streams, written on (N,) arrays in the same operation order (see `batch_rk4_f` and friends).
    The attitude setpoint is tracked as given on the ground too (no levelling), as `Simulator`.

    One command kind for all vehicles (torque or attitude, the first command decides). Commands
    are not checked for finiteness (the campaign's laws validate their outputs).
    """

    def __init__(
        self,
        params: list[PlantParams],
        initial_states: list[RigidBodyState],
        *,
        model: str = "full",
        physics_rate_hz: float = 1000.0,
        winds: list[WindConfig | None] | None = None,
        noises: list[NoiseConfig | None] | None = None,
        seeds: list[int] | None = None,
    ) -> None:
        n = len(params)
        if n < 1 or len(initial_states) != n:
            raise ValueError("BatchVehicles: one initial state per vehicle, at least one")
        self.n = n
        self.model = model
        self.dt_ns = round(1e9 / physics_rate_hz)
        self.dt_s = self.dt_ns * 1e-9
        self.steps = 0
        self._pending_ns = 0
        self.c = _coeff_arrays(params, self.dt_s)
        g = [p.attitude_control for p in params]
        self.att_p = (
            np.array([x.attitude_p_1_s[0] for x in g]),
            np.array([x.attitude_p_1_s[1] for x in g]),
        )
        self.yaw_w = np.array([x.yaw_weight for x in g])
        self.max_rate = np.array([x.max_body_rate_rad_s for x in g])
        self.kp = tuple(np.array([x.rate_p_nm_s_rad[i] for x in g]) for i in range(3))
        self.ki = tuple(np.array([x.rate_i_nm_rad[i] for x in g]) for i in range(3))
        self.kd = tuple(np.array([x.rate_d_nm_s2_rad[i] for x in g]) for i in range(3))
        self.ilim = tuple(np.array([x.rate_integrator_limit_nm[i] for x in g]) for i in range(3))
        self.d_alpha = np.array([d_filter_alpha(x.rate_d_cutoff_hz, self.dt_s) for x in g])
        st = [state_to_floats(s) for s in initial_states]
        self.s = np.array([[x[0][i] for x in st] for i in range(13)])  # (13, N)
        self.f = np.array([[x[1][i] for x in st] for i in range(4)])  # (4, N)
        if model == "paper":
            pss = [paper_from_ned_f(x[0]) for x in st]
            self.ps = [np.array([x[i] for x in pss]) for i in range(12)]
        self.mode = 0
        z = np.zeros(n)
        self.thrust = z.copy()
        self.torque = (z.copy(), z.copy(), z.copy())
        self.q_sp = (z + 1.0, z.copy(), z.copy(), z.copy())
        self.omega_ff = (z.copy(), z.copy(), z.copy())
        self.pid = [z.copy() for _ in range(10)]
        self.cc = BatchContactCoeffs([contact_coeffs(p) for p in params])
        # As `Simulator`: the initial state's contact resolved in place (no previous state).
        if model == "paper":
            self.landed = batch_paper_ground_contact(self.ps, None)
        else:
            self.landed = ground_contact_many(self.s, self.cc)
        self._env = BatchEnvironment(
            winds or [None] * n, noises or [None] * n, seeds or [0] * n, self.dt_s
        )

    # -------------------------------------------------------------- state access
    @property
    def t_ns(self) -> int:
        return self.steps * self.dt_ns

    def rigid_body(self) -> Any:
        """The 13 truth floats per vehicle (NED/FRD), as 13 rows of N."""
        return batch_ned_from_paper(self.ps) if self.model == "paper" else self.s

    def truth(self) -> tuple[Arr, Arr]:
        """True position (N, 3) and attitude q_ned_frd (N, 4)."""
        s = self.rigid_body()
        return np.stack(s[0:3], axis=1), np.stack(s[6:10], axis=1)

    def measure(self) -> list[Arr]:
        """pos, vel (3 each), q (4), omega (3) as measured: 13 (N,) arrays (`Simulator.measure`)."""
        return self._env.measure(self.rigid_body())

    # -------------------------------------------------------------- commands
    def command_torque(self, thrust_n: Arr, torque: tuple[Arr, Arr, Arr]) -> None:
        self.thrust = thrust_n
        self.torque = torque
        self.mode = _TORQUE

    def command_attitude(
        self, q: tuple[Arr, Arr, Arr, Arr], thrust_n: Arr, omega_ff: tuple[Arr, Arr, Arr]
    ) -> None:
        w, x, y, z = q
        nq = np.sqrt(w * w + x * x + y * y + z * z)
        self.thrust = thrust_n
        self.q_sp = (w / nq, x / nq, y / nq, z / nq)
        self.omega_ff = omega_ff
        self.mode = _ATTITUDE

    # -------------------------------------------------------------- time
    def advance(self, duration_ns: int) -> None:
        total = self._pending_ns + int(duration_ns)
        steps, self._pending_ns = divmod(total, self.dt_ns)
        for _ in range(steps):
            if self.model == "paper":
                self._step_paper()
            else:
                self._step_full()
        self.steps += steps

    def _loop_torque(self, s: Any) -> tuple[Arr, Arr, Arr]:
        landed = self.landed
        if self.mode == _ATTITUDE:
            rate_sp = batch_attitude_rate_setpoint(
                (s[6], s[7], s[8], s[9]),
                self.q_sp,
                self.omega_ff,
                self.att_p[0],
                self.att_p[1],
                self.yaw_w,
                self.max_rate,
            )
        else:  # pragma: no cover - rates mode is not used by the campaign
            raise RuntimeError("BatchVehicles: only torque and attitude commands")
        pid = self.pid
        frozen = (pid[0], pid[1], pid[2])
        torque = batch_rate_pid(
            pid,
            rate_sp,
            (s[10], s[11], s[12]),
            self.kp,
            self.ki,
            self.kd,
            self.ilim,
            self.d_alpha,
            self.dt_s,
        )
        if np.any(landed):
            for i in range(3):
                pid[i] = np.where(landed, frozen[i], pid[i])
        return torque

    def _command_torque_now(self, s: Any) -> tuple[Arr, Arr, Arr]:
        if self.mode == _TORQUE:
            return self.torque
        return self._loop_torque(s)

    def _step_full(self) -> None:
        s = self.s
        c = self.c
        if self.mode == 0:
            cmd = np.zeros((4, self.n))
        else:
            tx, ty, tz = self._command_torque_now(s)
            cmd = batch_mix_f(self.thrust, tx, ty, tz, c["inv_4d"], c["inv_4km"], c["mix_fm"])
        new, self.f = batch_rk4_f(s, self.f, cmd, c, self.dt_s, self._env.wind_step())
        self.landed = ground_contact_many(new, self.cc, s)
        self.s = new

    def _step_paper(self) -> None:
        c = self.c
        if self.mode == 0:
            z = np.zeros(self.n)
            u = (z, z, z, z)
        else:
            if self.mode == _TORQUE:
                tx, ty, tz = self.torque
            else:
                tx, ty, tz = self._loop_torque(batch_ned_from_paper(self.ps))
            arm = c["arm"]
            u = (self.thrust, -ty / arm, tx / arm, -tz / arm)
        ps = batch_rk4_paper(self.ps, u, c, self.dt_s)
        self.landed = batch_paper_ground_contact(ps, self.ps)
        self.ps = ps


def batch_attitude_rate_setpoint(
    q: tuple[Arr, Arr, Arr, Arr],
    qd: tuple[Arr, Arr, Arr, Arr],
    omega_ff: tuple[Arr, Arr, Arr],
    roll_p: Arr,
    pitch_p: Arr,
    yaw_weight: Arr,
    max_rate: Arr,
) -> tuple[Arr, Arr, Arr]:
    """`attitude_control.attitude_rate_setpoint_f` on arrays (same operations, same order)."""
    w, x, y, z = q
    dw, dx, dy, dz = qd
    ezx = 2.0 * (x * z + w * y)
    ezy = 2.0 * (y * z - w * x)
    ezz = 1.0 - 2.0 * (x * x + y * y)
    edx = 2.0 * (dx * dz + dw * dy)
    edy = 2.0 * (dy * dz - dw * dx)
    edz = 1.0 - 2.0 * (dx * dx + dy * dy)
    cw = 1.0 + ezx * edx + ezy * edy + ezz * edz
    cx = ezy * edz - ezz * edy
    cy = ezz * edx - ezx * edz
    cz = ezx * edy - ezy * edx
    n2 = cw * cw + cx * cx + cy * cy + cz * cz
    flip = (cw < 1e-6) | (n2 < 1e-12)
    if np.any(flip):
        fx = 1.0 - 2.0 * (y * y + z * z)
        fy = 2.0 * (x * y + w * z)
        fz = 2.0 * (x * z - w * y)
        cw = np.where(flip, 0.0, cw)
        cx, cy, cz = np.where(flip, fx, cx), np.where(flip, fy, cy), np.where(flip, fz, cz)
        n2 = np.where(flip, cx * cx + cy * cy + cz * cz, n2)
    inv = 1.0 / np.sqrt(n2)
    cw = cw * inv
    cx = cx * inv
    cy = cy * inv
    cz = cz * inv
    rw = cw * w - cx * x - cy * y - cz * z
    rx = cw * x + cx * w + cy * z - cz * y
    ry = cw * y - cx * z + cy * w + cz * x
    rz = cw * z + cx * y - cy * x + cz * w
    mw = rw * dw + rx * dx + ry * dy + rz * dz
    mz = rw * dz - rx * dy + ry * dx - rz * dw
    neg = mw < 0.0
    mw, mz = np.where(neg, -mw, mw), np.where(neg, -mz, mz)
    mw = np.minimum(1.0, np.maximum(-1.0, mw))
    mz = np.minimum(1.0, np.maximum(-1.0, mz))
    half_w = yaw_weight * np.arccos(mw)
    half_z = yaw_weight * np.arcsin(mz)
    yw, yz = np.cos(half_w), np.sin(half_z)
    tw = rw * yw - rz * yz
    tx = rx * yw + ry * yz
    ty = ry * yw - rx * yz
    tz = rz * yw + rw * yz
    ew = w * tw + x * tx + y * ty + z * tz
    ex = w * tx - x * tw - y * tz + z * ty
    ey = w * ty + x * tz - y * tw - z * tx
    ez = w * tz - x * ty + y * tx - z * tw
    sgn = np.where(ew >= 0.0, 2.0, -2.0)
    p = sgn * ex * roll_p + omega_ff[0]
    qr = sgn * ey * pitch_p + omega_ff[1]
    r = sgn * ez * roll_p + omega_ff[2]
    lo = -max_rate
    return (
        np.minimum(max_rate, np.maximum(lo, p)),
        np.minimum(max_rate, np.maximum(lo, qr)),
        np.minimum(max_rate, np.maximum(lo, r)),
    )


def batch_rate_pid(
    mem: list[Arr],
    sp: tuple[Arr, Arr, Arr],
    omega: tuple[Arr, Arr, Arr],
    kp: tuple[Arr, ...],
    ki: tuple[Arr, ...],
    kd: tuple[Arr, ...],
    ilim: tuple[Arr, ...],
    d_alpha: Arr,
    dt_s: float,
) -> tuple[Arr, Arr, Arr]:
    """`attitude_control.rate_pid_f` on arrays; `mem` (10 arrays) is updated in place."""
    first = mem[9] == 0.0
    if np.any(first):
        for i in range(3):
            mem[3 + i] = np.where(first, omega[i], mem[3 + i])
        mem[9] = np.where(first, 1.0, mem[9])
    inv_dt = 1.0 / dt_s
    out = []
    for i in range(3):
        e = sp[i] - omega[i]
        f = mem[6 + i] + d_alpha * ((omega[i] - mem[3 + i]) * inv_dt - mem[6 + i])
        out.append(kp[i] * e + mem[i] - kd[i] * f)
        ii = mem[i] + ki[i] * e * dt_s
        lim = ilim[i]
        mem[i] = np.minimum(np.maximum(ii, -lim), lim)
        mem[3 + i] = omega[i]
        mem[6 + i] = f
    return out[0], out[1], out[2]


def batch_mix_f(T: Arr, tx: Arr, ty: Arr, tz: Arr, inv_4d: Arr, inv_4km: Arr, fm: Arr) -> Arr:
    """`mixer.mix_f` on arrays: rotor commands (4, N), same saturation priority and operations."""
    base = np.minimum(np.maximum(0.25 * T, 0.0), fm)
    ax = tx * inv_4d
    ay = ty * inv_4d
    d0 = ay - ax
    d1 = ax - ay
    d2 = ax + ay
    half = np.maximum(np.abs(d0), np.abs(d2))
    big = 2.0 * half > fm
    if np.any(big):
        k = np.where(big, fm / (2.0 * half), 1.0)
        d0, d1, d2 = np.where(big, d0 * k, d0), np.where(big, d1 * k, d1), np.where(big, d2 * k, d2)
        half = np.where(big, half * k, half)
    d3 = -d2
    base = np.where(base + half > fm, fm - half, base)
    low = base < half
    if np.any(low):
        k = np.where(low, base / half, 1.0)
        d0, d1 = np.where(low, d0 * k, d0), np.where(low, d1 * k, d1)
        d2, d3 = np.where(low, d2 * k, d2), np.where(low, d3 * k, d3)
    u0, u1, u2, u3 = base + d0, base + d1, base + d2, base + d3
    az = tz * inv_4km
    pos = az > 0.0
    up = np.minimum(np.minimum(fm - u0, fm - u1), np.minimum(u2, u3))
    down = np.minimum(np.minimum(u0, u1), np.minimum(fm - u2, fm - u3))
    room = np.where(pos, up / az, down / -az)
    k = np.where(room > 1.0, 1.0, np.where(room > 0.0, room, 0.0))
    y = np.where(az == 0.0, 0.0, k * az)
    nz = az != 0.0
    return np.stack(
        (
            np.where(nz, u0 + y, u0),
            np.where(nz, u1 + y, u1),
            np.where(nz, u2 - y, u2),
            np.where(nz, u3 - y, u3),
        )
    )


_QA, _WA = [1, 0, 0, 0], [0, 0, 1, 2]  # q' = (L1 + S L2 - L3) / 2, the terms of rk4_step_f
_QB, _WB = [2, 2, 3, 1], [1, 2, 0, 1]
_QC, _WC = [3, 3, 1, 2], [2, 1, 2, 0]
_S1 = np.array([-1.0, 1.0, 1.0, 1.0])[:, None]
_WX, _WY = [1, 2, 0], [2, 0, 1]  # gyroscopic term (I_j - I_k) w_j w_k per axis


def _stage(
    Q: Arr, W: Arr, V: Arr, T: Arr, TQ: Arr, c: dict[str, Any], wind: Any
) -> tuple[Arr, Arr, Arr]:
    """One RK4 stage of `physics.rk4_step_f` on stacked rows: (v' (3,N), 2q' (4,N), w' (3,N)).

    Every element is computed with the scalar core's operations in its order (rows of the
    same shape are just done in one numpy call)."""
    qw, qx, qy, qz = Q[0], Q[1], Q[2], Q[3]
    D = c["drag_per_mass"] * (V - wind)
    tt = -T * 2.0
    acc = np.empty_like(V)
    acc[0] = tt * (qx * qz + qw * qy) - D[0]
    acc[1] = tt * (qy * qz - qw * qx) - D[1]
    acc[2] = c["gravity"] - T * (1.0 - 2.0 * (qx * qx + qy * qy)) - D[2]
    dq = ((Q[_QA] * _S1) * W[_WA] + _S1 * (Q[_QB] * W[_WB])) - Q[_QC] * W[_WC]
    dw = (TQ - (c["gyro"] * W[_WX]) * W[_WY] - c["ang_drag"] * W) / c["inertia"]
    return acc, dq, dw


def _wrench3(M: Arr, c: dict[str, Any]) -> tuple[Arr, Arr]:
    """Thrust per unit mass (3, N) and torques (3, 3, N) of the rotor thrusts M (3 stages, 4, N)."""
    T = (M[:, 0] + M[:, 1] + M[:, 2] + M[:, 3]) * c["inv_mass"]
    P = c["tq"][None] * M[:, None]  # (stage, axis, motor, N)
    return T, P[:, :, 0] + P[:, :, 1] + P[:, :, 2] + P[:, :, 3]


def batch_rk4_f(
    s: Arr, motors: Arr, cmd: Arr, c: dict[str, Any], dt_s: float, wind: Any
) -> tuple[Arr, Arr]:
    """`physics.rk4_step_f` for N vehicles: state (13, N), rotors (4, N), commands (4, N);
    exact rotor lag, RK4 rigid body, the same operations element by element."""
    cm = np.minimum(np.maximum(cmd, 0.0), c["max_motor_n"])
    d = motors - cm
    M = np.stack((motors, cm + d * c["eh"], cm + d * c["ef"]))
    T, TQ = _wrench3(M, c)
    P, V, Q, W = s[0:3], s[3:6], s[6:10], s[10:13]
    h = dt_s
    hh = 0.5 * h
    hq = 0.5 * hh
    a1, q1, w1 = _stage(Q, W, V, T[0], TQ[0], c, wind)
    V2, Q2, W2 = V + hh * a1, Q + hq * q1, W + hh * w1
    a2, q2, w2 = _stage(Q2, W2, V2, T[1], TQ[1], c, wind)
    V3, Q3, W3 = V + hh * a2, Q + hq * q2, W + hh * w2
    a3, q3, w3 = _stage(Q3, W3, V3, T[1], TQ[1], c, wind)
    V4, Q4, W4 = V + h * a3, Q + hh * q3, W + h * w3
    a4, q4, w4 = _stage(Q4, W4, V4, T[2], TQ[2], c, wind)
    h6 = h / 6.0
    h12 = 0.5 * h6
    out = np.empty_like(s)
    out[0:3] = P + h6 * (V + 2.0 * (V2 + V3) + V4)
    out[3:6] = V + h6 * (a1 + 2.0 * (a2 + a3) + a4)
    qn = Q + h12 * (q1 + 2.0 * (q2 + q3) + q4)
    inv = 1.0 / np.sqrt(qn[0] * qn[0] + qn[1] * qn[1] + qn[2] * qn[2] + qn[3] * qn[3])
    inv = np.where(qn[0] < 0.0, -inv, inv)
    out[6:10] = qn * inv
    out[10:13] = W + h6 * (w1 + 2.0 * (w2 + w3) + w4)
    return out, M[2]


def _paper_deriv(s: list[Arr], u: tuple[Arr, Arr, Arr, Arr], c: dict[str, Any]) -> list[Arr]:
    """`paper_model._deriv` on arrays."""
    _, _, _, xd, yd, zd, phi, th, psi, phid, thd, psid = s
    u1, u2, u3, u4 = u
    sph, cph = np.sin(phi), np.cos(phi)
    sth, cth = np.sin(th), np.cos(th)
    sps, cps = np.sin(psi), np.cos(psi)
    a = u1 / c["paper_mass"]
    ix, iy, iz, arm = c["paper_ix"], c["paper_iy"], c["paper_iz"], c["arm"]
    return [
        xd,
        yd,
        zd,
        a * (cps * sth * cph + sps * sph),
        a * (sps * sth * cph - cps * sph),
        a * cth * cph - c["gravity"],
        phid,
        thd,
        psid,
        thd * psid * (iz - iy) / ix + arm / ix * u3,
        phid * psid * (iz - ix) / iy + arm / iy * u2,
        phid * thd * (iy - ix) / iz + arm / iz * u4,
    ]


def batch_rk4_paper(
    s: list[Arr], u: tuple[Arr, Arr, Arr, Arr], c: dict[str, Any], dt_s: float
) -> list[Arr]:
    """`paper_model.rk4_step_paper_f` on arrays."""
    h, h2 = dt_s, 0.5 * dt_s
    k1 = _paper_deriv(s, u, c)
    k2 = _paper_deriv([s[i] + h2 * k1[i] for i in range(12)], u, c)
    k3 = _paper_deriv([s[i] + h2 * k2[i] for i in range(12)], u, c)
    k4 = _paper_deriv([s[i] + h * k3[i] for i in range(12)], u, c)
    h6 = h / 6.0
    return [s[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) for i in range(12)]


def batch_paper_ground_contact(s: list[Arr], prev: list[Arr] | None) -> Any:
    """`paper_model.paper_ground_contact_f(s, prev)` on arrays, in place; landed (N,)."""
    z, zd = s[2], s[5]
    hit = ~((z > 0.0) | ((z == 0.0) & (zd > 0.0)))
    if not np.any(hit):
        return hit
    if prev is not None:
        resting = hit & (prev[2] <= 0.0)
        for i in (0, 1, 8):
            s[i] = np.where(resting, prev[i], s[i])
    for i in (2, 3, 4, 5, 6, 7, 9, 10, 11):
        s[i] = np.where(hit, 0.0, s[i])
    return hit


def batch_ned_from_paper(s: list[Arr]) -> list[Arr]:
    """`paper_model.ned_from_paper_f` on arrays: the 13 NED/FRD floats of the paper state."""
    x, y, z, xd, yd, zd, phi, th, psi, phid, thd, psid = s
    roll, pitch, yaw = phi, -th, -psi
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    w = cr * cp * cy + sr * sp * sy
    qx = sr * cp * cy - cr * sp * sy
    qy = cr * sp * cy + sr * cp * sy
    qz = cr * cp * sy - sr * sp * cy
    neg = w < 0.0
    w, qx, qy, qz = (
        np.where(neg, -w, w),
        np.where(neg, -qx, qx),
        np.where(neg, -qy, qy),
        np.where(neg, -qz, qz),
    )
    droll, dpitch, dyaw = phid, -thd, -psid
    s_r, c_r = np.sin(roll), np.cos(roll)
    s_p, c_p = np.sin(pitch), np.cos(pitch)
    p = droll - dyaw * s_p
    q = dpitch * c_r + dyaw * s_r * c_p
    r = -dpitch * s_r + dyaw * c_r * c_p
    return [x, -y, -z, xd, -yd, -zd, w, qx, qy, qz, p, q, r]


class BatchEnvironment:
    """Wind and sensor noise of N vehicles: each vehicle's own seeded streams, drawn in the
    same order as `environment.WindField` and `Simulator.measure` draw them (numpy's generators
    produce the same numbers whether drawn one by one or in blocks)."""

    BLOCK = 1024

    def __init__(
        self,
        winds: list[WindConfig | None],
        noises: list[NoiseConfig | None],
        seeds: list[int],
        dt_s: float,
    ) -> None:
        n = len(winds)
        self.n = n
        seqs = [np.random.SeedSequence(s).spawn(2) for s in seeds]
        self.wind_on = np.array([w is not None for w in winds])
        self.mean = np.zeros((n, 3))
        self.std = np.zeros((n, 3))
        self.a = np.zeros(n)
        self.b = np.zeros(n)
        self.gust = np.zeros((n, 3))
        self.wind_rng: dict[int, np.random.Generator] = {}
        for i, w in enumerate(winds):
            if w is None:
                continue
            rng = np.random.default_rng(seqs[i][0])
            self.mean[i] = w.mean_ned_m_s
            self.std[i] = w.turbulence_std_m_s
            self.a[i] = math.exp(-dt_s / w.correlation_time_s)
            self.b[i] = math.sqrt(1.0 - self.a[i] * self.a[i])
            self.gust[i] = [float(s) * float(rng.standard_normal()) for s in self.std[i]]
            if np.any(self.std[i] > 0.0):
                self.wind_rng[i] = rng
        self.turb = np.array(sorted(self.wind_rng), dtype=int)
        self.any_wind = bool(np.any(self.wind_on))
        self.all_turb = self.turb.size == n
        self._wblock = np.zeros((self.BLOCK, len(self.turb), 3))
        self._wi = self.BLOCK
        self.noise_on = np.array([z is not None for z in noises])
        self.noise_idx = np.nonzero(self.noise_on)[0]
        self.noise_rng = [np.random.default_rng(seqs[i][1]) for i in self.noise_idx]
        cols = ("pos_std_m", "vel_std_m_s", "gyro_std_rad_s", "att_std_rad")
        self.nstd = {c: np.array([getattr(noises[i], c) for i in self.noise_idx]) for c in cols}
        self.att_draws = np.array([noises[i].att_std_rad > 0.0 for i in self.noise_idx])  # type: ignore[union-attr]
        self._nblock: Arr = np.zeros((0, 0, 15))
        self._ni = self.BLOCK

    def wind_step(self) -> Any:
        """The wind of every vehicle for this step (3, N) (0.0 without wind anywhere), then
        the turbulence advanced."""
        if not self.any_wind:
            return 0.0
        m, g = self.mean, self.gust
        cur = (m + g).T
        if self.turb.size:
            if self._wi >= self.BLOCK:
                blk = [self.wind_rng[int(i)].standard_normal((self.BLOCK, 3)) for i in self.turb]
                self._wblock = np.stack(blk, axis=1)
                self._wi = 0
            nz = self._wblock[self._wi]
            self._wi += 1
            if self.all_turb:
                self.gust = self.a[:, None] * g + self.b[:, None] * self.std * nz
            else:
                t = self.turb
                a, b, s = self.a[t, None], self.b[t, None], self.std[t]
                g[t] = a * g[t] + b * s * nz
        return cur

    def _noise_draws(self) -> Arr:
        """This measurement's draws (vehicles with noise, 15 columns; 12 without attitude
        noise, the rest zero), from blocks of each vehicle's stream."""
        if self._ni >= self.BLOCK:
            blk = np.zeros((len(self.noise_rng), self.BLOCK, 15))
            for j, (rng, att) in enumerate(zip(self.noise_rng, self.att_draws, strict=True)):
                k = 15 if att else 12
                blk[j, :, :k] = rng.standard_normal((self.BLOCK, k))
            self._nblock = blk
            self._ni = 0
        out: Arr = self._nblock[:, self._ni, :]
        self._ni += 1
        return out

    def measure(self, s: list[Arr]) -> list[Arr]:
        """pos, vel, q, omega (13 arrays) with each vehicle's noise (`Simulator.measure`)."""
        if self.noise_idx.size == 0:
            return [x.copy() for x in s]
        out = [x.copy() for x in s]
        idx = self.noise_idx
        d = self._noise_draws()
        st = self.nstd
        for k in range(3):
            out[k][idx] = s[k][idx] + st["pos_std_m"] * d[:, k]
            out[3 + k][idx] = s[3 + k][idx] + st["vel_std_m_s"] * d[:, 3 + k]
            out[10 + k][idx] = s[10 + k][idx] + st["gyro_std_rad_s"] * d[:, 6 + k]
        att = idx[self.att_draws]
        if att.size:
            j = np.nonzero(self.att_draws)[0]
            rot = st["att_std_rad"][j, None] * d[j, 12:15]
            nrm = np.sqrt(rot[:, 0] * rot[:, 0] + rot[:, 1] * rot[:, 1] + rot[:, 2] * rot[:, 2])
            half = 0.5 * nrm
            small = nrm < 1e-12
            bw = np.where(small, 1.0, np.cos(half))
            sv = np.sin(half)[:, None] * rot / np.where(small, 1.0, nrm)[:, None]
            bx, by, bz = (np.where(small, 0.0, sv[:, i]) for i in range(3))
            aw, ax, ay, az = (s[6 + i][att] for i in range(4))
            qw = aw * bw - ax * bx - ay * by - az * bz
            qx = aw * bx + ax * bw + ay * bz - az * by
            qy = aw * by - ax * bz + ay * bw + az * bx
            qz = aw * bz + ax * by - ay * bx + az * bw
            nq = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            sgn = np.where(qw / nq < 0.0, -1.0, 1.0)
            for i, comp in enumerate((qw, qx, qy, qz)):
                out[6 + i][att] = comp / nq * sgn
        return out
