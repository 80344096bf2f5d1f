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
integration step (`ground_contact_f`: rigid feet and arms, friction, tipping).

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
    im, g, ix, iy, iz, k, cw, ax, ay, az, fm, _ = c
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
    xa = ax[0] * m0 + ax[1] * m1 + ax[2] * m2 + ax[3] * m3
    ya = ay[0] * m0 + ay[1] * m1 + ay[2] * m2 + ay[3] * m3
    za = az[0] * m0 + az[1] * m1 + az[2] * m2 + az[3] * m3
    Tb = (h0 + h1 + h2 + h3) * im
    xb = ax[0] * h0 + ax[1] * h1 + ax[2] * h2 + ax[3] * h3
    yb = ay[0] * h0 + ay[1] * h1 + ay[2] * h2 + ay[3] * h3
    zb = az[0] * h0 + az[1] * h1 + az[2] * h2 + az[3] * h3
    Tc = (e0 + e1 + e2 + e3) * im
    xc = ax[0] * e0 + ax[1] * e1 + ax[2] * e2 + ax[3] * e3
    yc = ay[0] * e0 + ay[1] * e1 + ay[2] * e2 + ay[3] * e3
    zc = az[0] * e0 + az[1] * e1 + az[2] * e2 + az[3] * e3
    izy, ixz, iyx = iz - iy, ix - iz, iy - ix

    pn, pe, pd, vn, ve, vd, qw, qx, qy, qz, p, q, r = s
    h = dt_s
    hh = 0.5 * h
    hq = 0.5 * hh  # quaternion stages carry 2 q' (exact: scaling by 2)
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
    # k3 = f(y0 + h/2 k2) at t0 + h/2.
    vn3, ve3, vd3 = vn + hh * an2, ve + hh * ae2, vd + hh * ad2
    qw3, qx3 = qw + hq * dw2, qx + hq * dx2
    qy3, qz3 = qy + hq * dy2, qz + hq * dz2
    p3, q3, r3 = p + hh * dp2, q + hh * dq2, r + hh * dr2
    tt = -Tb * 2.0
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


class ContactCoeffs(NamedTuple):
    """What the ground-contact solver needs, precomputed from `PlantParams`.

    The vehicle stands on four feet `contact_height_m` below the centre of mass under the rotor
    hubs; the tops of the four motors, half that height above the centre of mass (our choice),
    are contact points too, so a vehicle on its side rests on a foot and a motor on each of two
    arms (stable: the centre of mass lies between them) and one on its back rests on its motors.
    The world frame has its origin where the centre of mass rests when the vehicle stands
    level, so the ground plane is at down = contact_height_m.
    """

    points: tuple[tuple[float, float, float], ...]  # body FRD contact points (m)
    ground_down_m: float
    reach_m: float  # farthest contact point from the centre of mass (m)
    inv_mass: float
    inv_ix: float
    inv_iy: float
    inv_iz: float
    friction: float
    mass: float
    ix: float
    iy: float
    iz: float
    half_span_m: float  # feet at (+-half_span, +-half_span) in body x, y


def contact_coeffs(params: PlantParams) -> ContactCoeffs:
    """Contact geometry of a vehicle (call once per parameter set)."""
    h = params.contact_height_m
    xy = [(float(r[0]), float(r[1])) for r in params.rotor_positions_frd_m]
    feet = [(x, y, h) for x, y in xy]
    tops = [(x, y, -0.5 * h) for x, y in xy]
    J = params.inertia_kg_m2
    return ContactCoeffs(
        points=tuple(feet + tops),
        ground_down_m=h,
        reach_m=math.hypot(params.arm_length_m, h),
        inv_mass=1.0 / params.mass_kg,
        inv_ix=1.0 / float(J[0]),
        inv_iy=1.0 / float(J[1]),
        inv_iz=1.0 / float(J[2]),
        friction=params.ground_friction,
        mass=params.mass_kg,
        ix=float(J[0]),
        iy=float(J[1]),
        iz=float(J[2]),
        half_span_m=params.arm_length_m / math.sqrt(2.0),
    )


CONTACT_ITERATIONS = 8
"""Sequential-impulse sweeps over the contact points per physics step (they stop earlier once no
impulse changes by more than `_CONTACT_TOL` of the largest)."""
_CONTACT_TOL = 1e-6  # relative change of the largest impulse that ends the sweeps
_REST_SPEED = 1e-3  # m/s and rad/s: below this a vehicle on >= 3 points is at rest (snapped)
_SETTLE_TILT = 1e-4  # rad: at rest on four feet within this of level, it is level
_SEPARATING = 1e-9  # m/s: a touching point moving up faster than this is leaving the ground


def ground_contact_f(s: State13, cc: ContactCoeffs, prev: State13 | None = None) -> bool:
    """Resolve ground contact after a free step, in place; True when the ground carries it.

    Rigid, inelastic contact at the points of `cc` with Coulomb friction, solved by sequential
    impulses (velocity level) and a positional projection out of the ground: the vehicle can
    rest level, pivot on two feet when the rotors push it over, tip and lie on its side. At
    rest on three or more points with speeds below `_REST_SPEED` the velocities are snapped to
    zero, so a parked vehicle does not creep. `prev` (the state before the step) allows the
    exact static test for a vehicle parked level on its four feet (`_stays_parked`): if the
    ground can hold it (pressure centre inside the feet, friction enough) it keeps its pose.
    """
    if s[2] + cc.reach_m < cc.ground_down_m:
        return False  # no point can touch: the in-flight fast path
    if prev is not None and _parked(prev) and _stays_parked(s, prev, cc):
        s[0:3] = prev[0:3]
        s[3] = s[4] = s[5] = 0.0
        s[6:10] = prev[6:10]
        s[10] = s[11] = s[12] = 0.0
        return True
    qw, qx, qy, qz = s[6], s[7], s[8], s[9]
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    contacts: list[tuple[float, float, float]] = []  # world lever arms of touching points
    depth = 0.0
    for bx, by, bz in cc.points:
        rz = r20 * bx + r21 * by + r22 * bz
        d = s[2] + rz - cc.ground_down_m
        if d >= 0.0:
            contacts.append((r00 * bx + r01 * by + r02 * bz, r10 * bx + r11 * by + r12 * bz, rz))
            depth = max(depth, d)
    if not contacts:
        return False
    # World-frame inverse inertia R diag(1/J) R^T (symmetric).
    a, b, c = cc.inv_ix, cc.inv_iy, cc.inv_iz
    i00 = a * r00 * r00 + b * r01 * r01 + c * r02 * r02
    i01 = a * r00 * r10 + b * r01 * r11 + c * r02 * r12
    i02 = a * r00 * r20 + b * r01 * r21 + c * r02 * r22
    i11 = a * r10 * r10 + b * r11 * r11 + c * r12 * r12
    i12 = a * r10 * r20 + b * r11 * r21 + c * r12 * r22
    i22 = a * r20 * r20 + b * r21 * r21 + c * r22 * r22
    inv = (i00, i01, i02, i11, i12, i22)
    p, q, r = s[10], s[11], s[12]
    state = [s[3], s[4], s[5], r00 * p + r01 * q + r02 * r, r10 * p + r11 * q + r12 * r,
             r20 * p + r21 * q + r22 * r]  # fmt: skip
    _solve_contacts(state, contacts, inv, cc)
    vn, ve, vd, wn, we, wd = state
    # On the ground: some touching point is not moving away from it.
    supported = any(vd + wn * ry - we * rx >= -_SEPARATING for rx, ry, _ in contacts)
    s[3], s[4], s[5] = vn, ve, vd
    s[10] = r00 * wn + r10 * we + r20 * wd
    s[11] = r01 * wn + r11 * we + r21 * wd
    s[12] = r02 * wn + r12 * we + r22 * wd
    s[2] -= depth
    if len(contacts) >= 3 and max(abs(x) for x in state) < _REST_SPEED:
        s[3] = s[4] = s[5] = 0.0
        s[10] = s[11] = s[12] = 0.0
        upright = r22 > 0.0 and abs(r20) < _SETTLE_TILT and abs(r21) < _SETTLE_TILT
        if len(contacts) == 4 and upright:
            # Settled on its four feet: exactly level at its rest height (then `_stays_parked`).
            n = math.hypot(qw, qz)
            s[2] = 0.0
            s[6], s[7], s[8], s[9] = qw / n, 0.0, 0.0, qz / n
    return supported


def _parked(p: State13) -> bool:
    """Standing level on its four feet (centre of mass at its rest height 0), not moving."""
    return (
        p[2] == 0.0
        and p[3] == 0.0 and p[4] == 0.0 and p[5] == 0.0
        and p[10] == 0.0 and p[11] == 0.0 and p[12] == 0.0
        and p[7] == 0.0 and p[8] == 0.0
    )  # fmt: skip


def _stays_parked(s: State13, prev: State13, cc: ContactCoeffs) -> bool:
    """Can the ground stop, within this step, what the step did to a vehicle parked level?

    The impulse that undoes the step's motion is P = -m v and, about the centre of mass,
    L = -J omega (body axes = heading axes: the vehicle is level). The feet supply it with
    normal impulses (sum = m v_down >= 0, i.e. the rotors do not lift it) whose pressure centre
    must lie inside the square of feet, and friction for the horizontal part and the yaw part.
    """
    qw, qz = prev[6], prev[9]
    c = 1.0 - 2.0 * qz * qz
    sn = 2.0 * qw * qz
    vn, ve, vd = s[3], s[4], s[5]
    load = cc.mass * vd  # total normal impulse (N s)
    if load <= 0.0:
        return False
    # Horizontal impulse in heading axes, and the angular impulse about the centre of mass.
    fx = -cc.mass * (c * vn + sn * ve)
    fy = -cc.mass * (-sn * vn + c * ve)
    lx, ly, lz = -cc.ix * s[10], -cc.iy * s[11], -cc.iz * s[12]
    h, d, mu = cc.ground_down_m, cc.half_span_m, cc.friction
    # Normal impulses up at (x, y, h): moments (-lambda y, lambda x); friction (fx, fy) at depth
    # h below the centre adds (-h fy, h fx). Pressure centre = required normal moments / load.
    px = (ly - h * fx) / load
    py = -(lx + h * fy) / load
    if abs(px) > d or abs(py) > d:
        return False
    return math.hypot(fx, fy) <= mu * load and abs(lz) <= mu * load * d


def _solve_contacts(
    st: list[float],
    contacts: list[tuple[float, float, float]],
    inv: tuple[float, float, float, float, float, float],
    cc: ContactCoeffs,
) -> None:
    """Sequential impulses on st = [v_ned, omega_ned] (in place).

    Per point: a normal impulse (up, accumulated >= 0) that stops the point moving into the
    ground, then friction impulses along north and east, each clamped to +-mu times the
    accumulated normal impulse (a box approximation of the friction cone).
    """
    i00, i01, i02, i11, i12, i22 = inv
    im, mu = cc.inv_mass, cc.friction
    acc = [[0.0, 0.0, 0.0] for _ in contacts]
    # Inverse effective masses per point, direction d = down, north, east: 1 / k with
    # k = 1/m + (r x d) . I^-1 (r x d).
    eff = []
    for rx, ry, rz in contacts:
        # r x (0,0,1) = (ry, -rx, 0); r x (1,0,0) = (0, rz, -ry); r x (0,1,0) = (-rz, 0, rx)
        kd = im + i00 * ry * ry - 2.0 * i01 * ry * rx + i11 * rx * rx
        kn = im + i11 * rz * rz - 2.0 * i12 * rz * ry + i22 * ry * ry
        ke = im + i00 * rz * rz - 2.0 * i02 * rz * rx + i22 * rx * rx
        eff.append((1.0 / kd, 1.0 / kn, 1.0 / ke))
    for _ in range(CONTACT_ITERATIONS):
        change = 0.0
        for k, (rx, ry, rz) in enumerate(contacts):
            jacc = acc[k]
            md, mn, me = eff[k]
            for axis in (2, 0, 1):  # normal first, then friction (needs the normal impulse)
                vn, ve, vd, wn, we, wd = st
                # Point velocity v + w x r, component along the axis.
                if axis == 2:
                    u = vd + wn * ry - we * rx
                    new = max(0.0, jacc[2] + u * md)  # push up (-down) until it stops sinking
                elif axis == 0:
                    u = vn + we * rz - wd * ry
                    lim = mu * jacc[2]
                    new = min(lim, max(-lim, jacc[0] + u * mn))
                else:
                    u = ve + wd * rx - wn * rz
                    lim = mu * jacc[2]
                    new = min(lim, max(-lim, jacc[1] + u * me))
                dj = new - jacc[axis]
                if dj == 0.0:
                    continue
                jacc[axis] = new
                change = max(change, abs(dj))
                # Impulse P = -dj along the axis (it opposes the point's motion).
                px = -dj if axis == 0 else 0.0
                py = -dj if axis == 1 else 0.0
                pz = -dj if axis == 2 else 0.0
                tx = ry * pz - rz * py
                ty = rz * px - rx * pz
                tz = rx * py - ry * px
                st[0] = vn + im * px
                st[1] = ve + im * py
                st[2] = vd + im * pz
                st[3] = wn + i00 * tx + i01 * ty + i02 * tz
                st[4] = we + i01 * tx + i11 * ty + i12 * tz
                st[5] = wd + i02 * tx + i12 * ty + i22 * tz
        if change <= _CONTACT_TOL * max(j[2] for j in acc):
            break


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
    state: RigidBodyState, params: PlantParams, prev: RigidBodyState | None = None
) -> tuple[RigidBodyState, bool]:
    """(state with ground contact resolved, whether the ground carries it): `ground_contact_f`
    on arrays, for one step's end `state` of the free rigid body (`prev`: before the step)."""
    s, f = state_to_floats(state)
    p = None if prev is None else state_to_floats(prev)[0]
    landed = ground_contact_f(s, contact_coeffs(params), p)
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
