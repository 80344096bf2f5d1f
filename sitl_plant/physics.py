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
and the scheme is 4th order. Ground contact is a separate, non-smooth step applied after each
integration step (`sitl_plant.ground_contact`: rigid feet and arms, friction, tipping).

The `*_f` functions are the float-only cores (plain Python floats are several times faster
than small numpy arrays here); the array functions wrap them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from flightdefs.rotations import FloatArray
from sitl_plant.params import PlantParams

State13 = list[float]
"""[pn, pe, pd, vn, ve, vd, qw, qx, qy, qz, p, q, r] as plain floats."""


@dataclass(frozen=True, eq=False)
class RigidBodyState:
    """Truth state of the vehicle (NED world, FRD body, rotor thrusts in motor order 1..4)."""

    # batch.BatchState has these fields on purpose (duplicates: deliberate; N rows each).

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
    """Advance (state, rotor thrusts) by one step with rotor commands `cmd` held (N).

    Hand-unrolled classic RK4 on local floats (no per-stage calls, lists or attribute look-ups:
    this runs at physics rate). Each stage evaluates the same right-hand side as `_deriv`:
    v' = g e3 - (T/m) R e3 - k (v - wind), q' = q (0, omega) / 2,
    omega' = J^-1 (tau - omega x J omega - c_w omega). The position stages are not formed:
    nothing depends on position, so p_end = p + h/6 (v1 + 2 v2 + 2 v3 + v4).
    """
    im, g, ix, iy, iz, k, cw, tx_row, ty_row, tz_row, fm, _ = c  # torque x/y/z per rotor N
    (tx0, tx1, tx2, tx3), (ty0, ty1, ty2, ty3), (tz0, tz1, tz2, tz3) = tx_row, ty_row, tz_row
    c0, c1, c2, c3 = cmd
    c0 = fm if c0 > fm else (0.0 if c0 < 0.0 else c0)
    c1 = fm if c1 > fm else (0.0 if c1 < 0.0 else c1)
    c2 = fm if c2 > fm else (0.0 if c2 < 0.0 else c2)
    c3 = fm if c3 > fm else (0.0 if c3 < 0.0 else c3)
    # First-order rotor lag, exact for a held command: thrusts at t0 + h/2 (h_i) and t0 + h (e_i).
    m0, m1, m2, m3 = motors
    ef, eh = lag  # exp(-h/tau), exp(-h/(2 tau))
    h0, h1, h2, h3 = (
        c0 + (m0 - c0) * eh,
        c1 + (m1 - c1) * eh,
        c2 + (m2 - c2) * eh,
        c3 + (m3 - c3) * eh,
    )
    e0, e1, e2, e3 = (
        c0 + (m0 - c0) * ef,
        c1 + (m1 - c1) * ef,
        c2 + (m2 - c2) * ef,
        c3 + (m3 - c3) * ef,
    )
    # Thrust per unit mass and torque at t0, t0 + h/2, t0 + h.
    Ta = (m0 + m1 + m2 + m3) * im
    xa = tx0 * m0 + tx1 * m1 + tx2 * m2 + tx3 * m3
    ya = ty0 * m0 + ty1 * m1 + ty2 * m2 + ty3 * m3
    za = tz0 * m0 + tz1 * m1 + tz2 * m2 + tz3 * m3
    Tb = (h0 + h1 + h2 + h3) * im
    xb = tx0 * h0 + tx1 * h1 + tx2 * h2 + tx3 * h3
    yb = ty0 * h0 + ty1 * h1 + ty2 * h2 + ty3 * h3
    zb = tz0 * h0 + tz1 * h1 + tz2 * h2 + tz3 * h3
    Tc = (e0 + e1 + e2 + e3) * im
    xc = tx0 * e0 + tx1 * e1 + tx2 * e2 + tx3 * e3
    yc = ty0 * e0 + ty1 * e1 + ty2 * e2 + ty3 * e3
    zc = tz0 * e0 + tz1 * e1 + tz2 * e2 + tz3 * e3
    izy, ixz, iyx = iz - iy, ix - iz, iy - ix

    pn, pe, pd, vn, ve, vd, qw, qx, qy, qz, p, q, r = s
    h = dt_s
    hh = 0.5 * h
    hq = 0.5 * hh  # quaternion stages carry 2 q' (exact: scaling by 2)
    # The four stages repeat one shape on purpose (unrolled for speed; duplicates: deliberate),
    # pinned by test_fastpath_equivalence.py::test_unrolled_rk4_matches_the_numpy_reference.
    # k1 = f(y0) at t0 (rotor thrusts m).
    tt = -Ta * 2.0
    an1 = tt * (qx * qz + qw * qy) - k * (vn - wn)
    ae1 = tt * (qy * qz - qw * qx) - k * (ve - we)
    ad1 = g - Ta * (1.0 - 2.0 * (qx * qx + qy * qy)) - k * (vd - wd)
    dw1 = -qx * p - qy * q - qz * r
    dx1 = qw * p + qy * r - qz * q
    dy1 = qw * q + qz * p - qx * r
    dz1 = qw * r + qx * q - qy * p
    dp1 = (xa - izy * q * r - cw * p) / ix
    dq1 = (ya - ixz * r * p - cw * q) / iy
    dr1 = (za - iyx * p * q - cw * r) / iz
    # k2 = f(y0 + h/2 k1) at t0 + h/2 (rotor thrusts h).
    vn2, ve2, vd2 = vn + hh * an1, ve + hh * ae1, vd + hh * ad1
    qw2, qx2 = qw + hq * dw1, qx + hq * dx1
    qy2, qz2 = qy + hq * dy1, qz + hq * dz1
    p2, q2, r2 = p + hh * dp1, q + hh * dq1, r + hh * dr1
    tt = -Tb * 2.0
    an2 = tt * (qx2 * qz2 + qw2 * qy2) - k * (vn2 - wn)
    ae2 = tt * (qy2 * qz2 - qw2 * qx2) - k * (ve2 - we)
    ad2 = g - Tb * (1.0 - 2.0 * (qx2 * qx2 + qy2 * qy2)) - k * (vd2 - wd)
    dw2 = -qx2 * p2 - qy2 * q2 - qz2 * r2
    dx2 = qw2 * p2 + qy2 * r2 - qz2 * q2
    dy2 = qw2 * q2 + qz2 * p2 - qx2 * r2
    dz2 = qw2 * r2 + qx2 * q2 - qy2 * p2
    dp2 = (xb - izy * q2 * r2 - cw * p2) / ix
    dq2 = (yb - ixz * r2 * p2 - cw * q2) / iy
    dr2 = (zb - iyx * p2 * q2 - cw * r2) / iz
    # k3 = f(y0 + h/2 k2) at t0 + h/2 (rotor thrusts h: stage 2's tt).
    vn3, ve3, vd3 = vn + hh * an2, ve + hh * ae2, vd + hh * ad2
    qw3, qx3 = qw + hq * dw2, qx + hq * dx2
    qy3, qz3 = qy + hq * dy2, qz + hq * dz2
    p3, q3, r3 = p + hh * dp2, q + hh * dq2, r + hh * dr2
    an3 = tt * (qx3 * qz3 + qw3 * qy3) - k * (vn3 - wn)
    ae3 = tt * (qy3 * qz3 - qw3 * qx3) - k * (ve3 - we)
    ad3 = g - Tb * (1.0 - 2.0 * (qx3 * qx3 + qy3 * qy3)) - k * (vd3 - wd)
    dw3 = -qx3 * p3 - qy3 * q3 - qz3 * r3
    dx3 = qw3 * p3 + qy3 * r3 - qz3 * q3
    dy3 = qw3 * q3 + qz3 * p3 - qx3 * r3
    dz3 = qw3 * r3 + qx3 * q3 - qy3 * p3
    dp3 = (xb - izy * q3 * r3 - cw * p3) / ix
    dq3 = (yb - ixz * r3 * p3 - cw * q3) / iy
    dr3 = (zb - iyx * p3 * q3 - cw * r3) / iz
    # k4 = f(y0 + h k3) at t0 + h (rotor thrusts e).
    vn4, ve4, vd4 = vn + h * an3, ve + h * ae3, vd + h * ad3
    qw4, qx4 = qw + hh * dw3, qx + hh * dx3
    qy4, qz4 = qy + hh * dy3, qz + hh * dz3
    p4, q4, r4 = p + h * dp3, q + h * dq3, r + h * dr3
    tt = -Tc * 2.0
    an4 = tt * (qx4 * qz4 + qw4 * qy4) - k * (vn4 - wn)
    ae4 = tt * (qy4 * qz4 - qw4 * qx4) - k * (ve4 - we)
    ad4 = g - Tc * (1.0 - 2.0 * (qx4 * qx4 + qy4 * qy4)) - k * (vd4 - wd)
    dw4 = -qx4 * p4 - qy4 * q4 - qz4 * r4
    dx4 = qw4 * p4 + qy4 * r4 - qz4 * q4
    dy4 = qw4 * q4 + qz4 * p4 - qx4 * r4
    dz4 = qw4 * r4 + qx4 * q4 - qy4 * p4
    dp4 = (xc - izy * q4 * r4 - cw * p4) / ix
    dq4 = (yc - ixz * r4 * p4 - cw * q4) / iy
    dr4 = (zc - iyx * p4 * q4 - cw * r4) / iz
    h6 = h / 6.0
    h12 = 0.5 * h6
    qw = qw + h12 * (dw1 + 2.0 * (dw2 + dw3) + dw4)
    qx = qx + h12 * (dx1 + 2.0 * (dx2 + dx3) + dx4)
    qy = qy + h12 * (dy1 + 2.0 * (dy2 + dy3) + dy4)
    qz = qz + h12 * (dz1 + 2.0 * (dz2 + dz3) + dz4)
    inv = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if qw < 0.0:
        inv = -inv
    out = [
        pn + h6 * (vn + 2.0 * (vn2 + vn3) + vn4),
        pe + h6 * (ve + 2.0 * (ve2 + ve3) + ve4),
        pd + h6 * (vd + 2.0 * (vd2 + vd3) + vd4),
        vn + h6 * (an1 + 2.0 * (an2 + an3) + an4),
        ve + h6 * (ae1 + 2.0 * (ae2 + ae3) + ae4),
        vd + h6 * (ad1 + 2.0 * (ad2 + ad3) + ad4),
        qw * inv,
        qx * inv,
        qy * inv,
        qz * inv,
        p + h6 * (dp1 + 2.0 * (dp2 + dp3) + dp4),
        q + h6 * (dq1 + 2.0 * (dq2 + dq3) + dq4),
        r + h6 * (dr1 + 2.0 * (dr2 + dr3) + dr4),
    ]
    return out, [e0, e1, e2, e3]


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
