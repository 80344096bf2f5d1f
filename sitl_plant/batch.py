"""Vectorised truth model for N vehicles of one type at once (numpy arrays, leading axis N).

The same maths as `physics.rk4_step_f` (exact rotor lag, RK4 rigid body, ground contact) and
`mixer.mix_f` (same saturation priority), written on (N, k) arrays for Monte-Carlo sweeps and
the benchmark. `BatchSimulator` holds torque-level commands (thrust + body torque per vehicle).

`BatchVehicles` (re-exported here, the import path `gcs sweep` uses) is the whole `Simulator`
for N vehicles at once: `sitl_plant/batch_vehicles.py`, with its inner loops in
`batch_control.py`, its integration steps in `batch_rigid_body.py`, its ground contact in
`batch_contact.py` and its wind and noise in `batch_environment.py`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flightdefs.rotations import FloatArray
from sitl_plant.batch_vehicles import BatchVehicles
from sitl_plant.ground_contact import ContactCoeffs, contact_coeffs, ground_contact_f
from sitl_plant.mixer import mixer_coeffs
from sitl_plant.params import PlantParams
from sitl_plant.physics import PhysicsCoeffs, RigidBodyState, motor_lag, physics_coeffs

__all__ = [
    "BatchSimulator",
    "BatchState",
    "BatchVehicles",
    "batch_ground_contact",
    "batch_mix",
    "batch_rk4_step",
]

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
    """`ground_contact.ground_contact_f` for every vehicle; (state, landed (N,)).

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
