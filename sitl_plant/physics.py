"""Full nonlinear 6-DoF quadrotor truth model (pure: functions of explicit state).

State: position and velocity in NED, attitude q_ned_frd, body rates in FRD, and the four rotor
thrusts (PX4 quad-X motor order). Dynamics:

    p' = v
    v' = g e3 - (T/m) R e3 - (c_v/m) (v - wind)                    (NED, e3 = down)
    q' = q * (0, omega) / 2
    J omega' = tau - omega x J omega - c_w omega                    (FRD)
    F_i' = (clip(F_cmd_i, 0, F_max/4) - F_i) / tau_m                (first-order motor lag)

with T = sum F_i, tau = sum r_i x (0, 0, -F_i) + s_i k_m F_i e3 (s_i = +1 for a CCW rotor).

The rotor lag is integrated exactly over a step (the command is held), the rigid body with
classic RK4 using the exact rotor thrusts at the RK4 sample times, so any tau_m >= 0 is stable
and the scheme is 4th order. Ground contact (down = 0) is a separate, non-smooth projection
applied after each step (`ground_contact`).

The `*_f` functions are the float-only cores (plain Python floats are several times faster
than small numpy arrays here); the array functions wrap them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sitl_plant.params import PlantParams
from trajectories.rotations import FloatArray

State13 = list[float]
"""[pn, pe, pd, vn, ve, vd, qw, qx, qy, qz, p, q, r] as plain floats."""


@dataclass(frozen=True, eq=False)
class RigidBodyState:
    """Truth state of the vehicle (NED world, FRD body, rotor thrusts in motor order 1..4)."""

    pos_ned_m: FloatArray
    vel_ned_m_s: FloatArray
    q_ned_frd: FloatArray
    omega_frd_rad_s: FloatArray
    motor_thrust_n: FloatArray

    @staticmethod
    def at_rest(
        pos_ned_m: FloatArray | None = None,
        yaw_rad: float = 0.0,
        motor_thrust_n: FloatArray | None = None,
    ) -> RigidBodyState:
        """Level and still at `pos_ned_m` (default: on the ground at the origin), rotors at
        `motor_thrust_n` (default: stopped)."""
        pos = np.zeros(3) if pos_ned_m is None else np.asarray(pos_ned_m, dtype=float).copy()
        motors = np.zeros(4) if motor_thrust_n is None else np.asarray(motor_thrust_n, float)
        q = np.array([math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0)])
        return RigidBodyState(pos, np.zeros(3), q, np.zeros(3), motors.copy())

    @staticmethod
    def hovering(
        params: PlantParams, pos_ned_m: FloatArray, yaw_rad: float = 0.0
    ) -> RigidBodyState:
        """Level and still at `pos_ned_m` with every rotor already at hover thrust."""
        return RigidBodyState.at_rest(pos_ned_m, yaw_rad, np.full(4, params.hover_thrust_n / 4.0))


class PhysicsCoeffs(NamedTuple):
    """Floats the fast core needs, precomputed from `PlantParams`."""

    inv_mass: float
    gravity: float
    ix: float
    iy: float
    iz: float
    drag_per_mass: float
    ang_drag: float
    # Per-motor torque per newton of thrust about FRD x, y, z (motor order 1..4).
    tqx: tuple[float, float, float, float]
    tqy: tuple[float, float, float, float]
    tqz: tuple[float, float, float, float]
    max_motor_n: float
    motor_tau_s: float


def physics_coeffs(params: PlantParams) -> PhysicsCoeffs:
    """Precompute the fast core's coefficients (call once per parameter set)."""
    r = params.rotor_positions_frd_m
    s = params.rotor_yaw_signs
    km = params.yaw_moment_coefficient_m
    tqx = tuple(float(-r[i, 1]) for i in range(4))
    tqy = tuple(float(r[i, 0]) for i in range(4))
    tqz = tuple(float(s[i] * km) for i in range(4))
    J = params.inertia_kg_m2
    return PhysicsCoeffs(
        inv_mass=1.0 / params.mass_kg,
        gravity=params.gravity_m_s2,
        ix=float(J[0]),
        iy=float(J[1]),
        iz=float(J[2]),
        drag_per_mass=params.linear_drag_coefficient_n_s_m / params.mass_kg,
        ang_drag=params.angular_drag_coefficient_nm_s_rad,
        tqx=tqx,  # type: ignore[arg-type]
        tqy=tqy,  # type: ignore[arg-type]
        tqz=tqz,  # type: ignore[arg-type]
        max_motor_n=params.max_motor_thrust_n,
        motor_tau_s=params.motor_time_constant_s,
    )


# ----------------------------------------------------------------------------- float cores


def _deriv(
    s: State13,
    T: float,
    tx: float,
    ty: float,
    tz: float,
    c: PhysicsCoeffs,
    wn: float,
    we: float,
    wd: float,
) -> State13:
    """Time derivative of the 13 rigid-body states for thrust T and body torque (tx, ty, tz)."""
    _, _, _, vn, ve, vd, qw, qx, qy, qz, p, q, r = s
    Tm = T * c.inv_mass
    k = c.drag_per_mass
    an = -Tm * 2.0 * (qx * qz + qw * qy) - k * (vn - wn)
    ae = -Tm * 2.0 * (qy * qz - qw * qx) - k * (ve - we)
    ad = c.gravity - Tm * (1.0 - 2.0 * (qx * qx + qy * qy)) - k * (vd - wd)
    hx = c.ix * p
    hy = c.iy * q
    hz = c.iz * r
    cw = c.ang_drag
    return [
        vn,
        ve,
        vd,
        an,
        ae,
        ad,
        0.5 * (-qx * p - qy * q - qz * r),
        0.5 * (qw * p + qy * r - qz * q),
        0.5 * (qw * q + qz * p - qx * r),
        0.5 * (qw * r + qx * q - qy * p),
        (tx - (q * hz - r * hy) - cw * p) / c.ix,
        (ty - (r * hx - p * hz) - cw * q) / c.iy,
        (tz - (p * hy - q * hx) - cw * r) / c.iz,
    ]


def _wrench(f: list[float], c: PhysicsCoeffs) -> tuple[float, float, float, float]:
    """Collective thrust and body torque from the four rotor thrusts."""
    f0, f1, f2, f3 = f
    a, b, d = c.tqx, c.tqy, c.tqz
    return (
        f0 + f1 + f2 + f3,
        a[0] * f0 + a[1] * f1 + a[2] * f2 + a[3] * f3,
        b[0] * f0 + b[1] * f1 + b[2] * f2 + b[3] * f3,
        d[0] * f0 + d[1] * f1 + d[2] * f2 + d[3] * f3,
    )


class MotorLag(NamedTuple):
    """exp(-dt/tau) and exp(-dt/(2 tau)) for a fixed step (both 0 when tau = 0)."""

    decay_full: float
    decay_half: float


def motor_lag(c: PhysicsCoeffs, dt_s: float) -> MotorLag:
    if c.motor_tau_s <= 0.0:
        return MotorLag(0.0, 0.0)
    return MotorLag(math.exp(-dt_s / c.motor_tau_s), math.exp(-0.5 * dt_s / c.motor_tau_s))


def rk4_step_f(
    s: State13,
    motors: list[float],
    cmd: list[float],
    c: PhysicsCoeffs,
    lag: MotorLag,
    dt_s: float,
    wn: float,
    we: float,
    wd: float,
) -> tuple[State13, list[float]]:
    """Advance (state, rotor thrusts) by one step with rotor commands `cmd` held (N)."""
    fm = c.max_motor_n
    cc = [fm if x > fm else (0.0 if x < 0.0 else x) for x in cmd]
    eh, ef = lag.decay_half, lag.decay_full
    f_mid = [cc[i] + (motors[i] - cc[i]) * eh for i in range(4)]
    f_end = [cc[i] + (motors[i] - cc[i]) * ef for i in range(4)]
    T0, x0, y0, z0 = _wrench(motors, c)
    T1, x1, y1, z1 = _wrench(f_mid, c)
    T2, x2, y2, z2 = _wrench(f_end, c)
    h = dt_s
    h2 = 0.5 * h
    k1 = _deriv(s, T0, x0, y0, z0, c, wn, we, wd)
    k2 = _deriv([s[i] + h2 * k1[i] for i in range(13)], T1, x1, y1, z1, c, wn, we, wd)
    k3 = _deriv([s[i] + h2 * k2[i] for i in range(13)], T1, x1, y1, z1, c, wn, we, wd)
    k4 = _deriv([s[i] + h * k3[i] for i in range(13)], T2, x2, y2, z2, c, wn, we, wd)
    h6 = h / 6.0
    out = [s[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) for i in range(13)]
    qw, qx, qy, qz = out[6], out[7], out[8], out[9]
    inv = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if qw < 0.0:
        inv = -inv
    out[6] = qw * inv
    out[7] = qx * inv
    out[8] = qy * inv
    out[9] = qz * inv
    return out, f_end


def ground_contact_f(s: State13, prev: State13 | None = None) -> bool:
    """Project onto the ground (down = 0) in place; True when the vehicle is on the ground.

    Touching or below the ground and not climbing: position on the ground, velocity and body
    rates zero (an inelastic, non-sliding contact), attitude levelled keeping the heading. When
    the pre-step state `prev` was already resting on the ground, its horizontal position and
    attitude are kept exactly (the ground holds the vehicle; no creep from in-step motion).
    """
    if s[2] < 0.0 or (s[2] == 0.0 and s[5] < 0.0):
        return False
    if prev is not None and prev[2] >= 0.0:
        s[0], s[1] = prev[0], prev[1]
        s[6], s[7], s[8], s[9] = prev[6], prev[7], prev[8], prev[9]
    else:
        qw, qx, qy, qz = s[6], s[7], s[8], s[9]
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        s[6] = math.cos(0.5 * yaw)
        s[7] = s[8] = 0.0
        s[9] = math.sin(0.5 * yaw)
    s[2] = 0.0
    s[3] = s[4] = s[5] = 0.0
    s[10] = s[11] = s[12] = 0.0
    return True


def specific_force_f(
    s: State13,
    motors: list[float],
    c: PhysicsCoeffs,
    landed: bool,
    wind: tuple[float, float, float],
) -> tuple[float, float, float]:
    """What an accelerometer reads (FRD, m/s^2): non-gravitational force per unit mass."""
    qw, qx, qy, qz = s[6], s[7], s[8], s[9]
    # Rows of R^T (NED -> FRD) are the columns of R.
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r10 = 2.0 * (qx * qy + qw * qz)
    r20 = 2.0 * (qx * qz - qw * qy)
    r01 = 2.0 * (qx * qy - qw * qz)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r21 = 2.0 * (qy * qz + qw * qx)
    r02 = 2.0 * (qx * qz + qw * qy)
    r12 = 2.0 * (qy * qz - qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    if landed:
        # At rest on the ground: the ground carries the weight, the IMU reads -g along up.
        g = c.gravity
        return (-g * r20, -g * r21, -g * r22)
    k = c.drag_per_mass
    dn = -k * (s[3] - wind[0])
    de = -k * (s[4] - wind[1])
    dd = -k * (s[5] - wind[2])
    Tm = (motors[0] + motors[1] + motors[2] + motors[3]) * c.inv_mass
    return (
        r00 * dn + r10 * de + r20 * dd,
        r01 * dn + r11 * de + r21 * dd,
        r02 * dn + r12 * de + r22 * dd - Tm,
    )


def state_to_floats(state: RigidBodyState) -> tuple[State13, list[float]]:
    """Split a `RigidBodyState` into the fast core's float lists (rigid body, rotors)."""
    s = [
        *map(float, state.pos_ned_m),
        *map(float, state.vel_ned_m_s),
        *map(float, state.q_ned_frd),
        *map(float, state.omega_frd_rad_s),
    ]
    if len(s) != 13 or np.shape(state.motor_thrust_n) != (4,):
        raise ValueError("RigidBodyState: expected 3+3+4+3 rigid-body values and 4 rotor thrusts")
    return s, [float(x) for x in state.motor_thrust_n]


def state_from_floats(s: State13, motors: list[float]) -> RigidBodyState:
    return RigidBodyState(
        np.array(s[0:3]), np.array(s[3:6]), np.array(s[6:10]), np.array(s[10:13]), np.array(motors)
    )


# ----------------------------------------------------------------------------- array API


def rk4_step(
    state: RigidBodyState,
    motor_cmd_n: FloatArray,
    params: PlantParams,
    dt_s: float,
    wind_ned_m_s: FloatArray,
) -> RigidBodyState:
    """One fixed RK4 step of the free rigid body with rotor commands held (no ground contact;
    apply `ground_contact` afterwards as the simulator does)."""
    c = physics_coeffs(params)
    s, f = state_to_floats(state)
    w = np.asarray(wind_ned_m_s, dtype=float)
    cmd = [float(x) for x in np.asarray(motor_cmd_n, dtype=float)]
    s2, f2 = rk4_step_f(
        s, f, cmd, c, motor_lag(c, dt_s), dt_s, float(w[0]), float(w[1]), float(w[2])
    )
    return state_from_floats(s2, f2)


def ground_contact(
    state: RigidBodyState, prev: RigidBodyState | None = None
) -> tuple[RigidBodyState, bool]:
    """(state projected onto the ground if it touched it, whether it is on the ground).

    `prev` is the state before the step; if it was resting on the ground, its horizontal
    position and attitude are kept."""
    s, f = state_to_floats(state)
    landed = ground_contact_f(s, None if prev is None else state_to_floats(prev)[0])
    return state_from_floats(s, f), landed


def state_derivative(
    state: RigidBodyState, params: PlantParams, wind_ned_m_s: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(linear acceleration NED, angular acceleration FRD) at the current rotor thrusts."""
    c = physics_coeffs(params)
    s, f = state_to_floats(state)
    w = np.asarray(wind_ned_m_s, dtype=float)
    T, tx, ty, tz = _wrench(f, c)
    d = _deriv(s, T, tx, ty, tz, c, float(w[0]), float(w[1]), float(w[2]))
    return np.array(d[3:6]), np.array(d[10:13])


def body_wrench(params: PlantParams, motor_thrust_n: FloatArray) -> tuple[float, FloatArray]:
    """(collective thrust N, body torque N m FRD) that the four rotor thrusts produce."""
    T, tx, ty, tz = _wrench([float(x) for x in motor_thrust_n], physics_coeffs(params))
    return T, np.array([tx, ty, tz])
