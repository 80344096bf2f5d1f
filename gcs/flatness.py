"""The quadrotor's differential-flatness map in NED/FRD, without small-angle approximation.

Flat output (acceleration, jerk, snap, yaw, yaw rate, yaw acceleration) -> collective thrust,
attitude q_ned_frd, body rates, body angular accelerations and (given the inertia) body torques.

Derivation (NED, thrust T along body -z): m a = m g e3 - T R e3, so with f = g e3 - a the body
down axis is z_b = f/|f| and T = m |f|. Yaw is the ZYX (aerospace) yaw: with
y_c = [-sin psi, cos psi, 0], x_b = y_c x z_b / |y_c x z_b|, y_b = z_b x x_b. This makes
`euler_from_quat(q)[2] == psi` exactly. Differentiating z_b with R' = R [omega]x gives the roll
and pitch rates (omega_y = x_b . z_b', omega_x = -y_b . z_b'); the yaw rate follows from the
ZYX kinematics with the given psi'. One more derivative gives the angular acceleration, and
the torque is J alpha + omega x J omega (Euler's equation).

The maths is written once, on plain floats (`*_f`), because the laws call it every control
step and numpy's per-call overhead on 3-vectors costs more than the arithmetic; the array
functions are thin wrappers for everyone else.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from flightdefs.rotations import Mat33, Quat, quat_from_rotmat_f
from gcs.types import FloatArray

Vec3 = tuple[float, float, float]
_MIN_SPECIFIC_THRUST = 1e-6


@dataclass(frozen=True, eq=False)
class FlatState:
    """The vehicle state and inputs that realise a flat output exactly."""

    thrust_n: float
    q_ned_frd: FloatArray
    rotmat_ned_frd: FloatArray
    omega_frd_rad_s: FloatArray
    alpha_frd_rad_s2: FloatArray
    torque_frd_nm: FloatArray


class FlatStateF(NamedTuple):
    """`FlatState` as plain floats (rotation matrix row by row)."""

    thrust_n: float
    q_ned_frd: Quat
    rotmat_ned_frd: Mat33
    omega_frd_rad_s: Vec3
    alpha_frd_rad_s2: Vec3
    torque_frd_nm: Vec3


# ----------------------------------------------------------------------------- float cores


def thrust_direction_f(ax: float, ay: float, az: float, gravity_m_s2: float) -> tuple[Vec3, float]:
    """Body down axis z_b = f/|f| and specific thrust c = |f|, f = g e3 - a."""
    fx, fy, fz = -ax, -ay, gravity_m_s2 - az
    c = math.sqrt(fx * fx + fy * fy + fz * fz)
    if not math.isfinite(c) or c < _MIN_SPECIFIC_THRUST:
        # Free fall (or worse) asked for: keep the body upright, zero thrust.
        return (0.0, 0.0, 1.0), 0.0
    return (fx / c, fy / c, fz / c), c


def attitude_from_thrust_axis_f(zx: float, zy: float, zz: float, yaw_rad: float) -> Mat33:
    """R_ned_frd (row by row) with body down axis z_b and ZYX yaw: x_b = y_c x z_b / |.|,
    y_b = z_b x x_b, y_c = (-sin psi, cos psi, 0)."""
    sy, cy = math.sin(yaw_rad), math.cos(yaw_rad)
    # x_b = y_c x z_b with y_c = (-sy, cy, 0).
    xx, xy, xz = cy * zz, sy * zz, -sy * zy - cy * zx
    n = math.sqrt(xx * xx + xy * xy + xz * xz)
    if n < 1e-9:
        # Body x would be vertical (pitch +-90 deg): choose the heading direction itself.
        d = cy * zx + sy * zy
        xx, xy, xz = cy - zx * d, sy - zy * d, -zz * d
        n = math.sqrt(xx * xx + xy * xy + xz * xz)
    xx, xy, xz = xx / n, xy / n, xz / n
    # y_b = z_b x x_b.
    yx, yy, yz = zy * xz - zz * xy, zz * xx - zx * xz, zx * xy - zy * xx
    return (xx, yx, zx, xy, yy, zy, xz, yz, zz)


def attitude_projected_heading_f(b3x: float, b3y: float, b3z: float, yaw_rad: float) -> Mat33:
    """R_ned_frd (row by row) with body down axis b3 and Lee et al.'s heading construction:
    b1d = (cos psi, sin psi, 0), b2 = b3 x b1d / |.|, b1 = b2 x b3 (b1 is b1d projected on the
    plane normal to b3; its ZYX yaw equals psi only for a tilt along or across the heading)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    b2x, b2y, b2z = -b3z * s, b3z * c, b3x * s - b3y * c
    nb = math.sqrt(b2x * b2x + b2y * b2y + b2z * b2z)
    nb = 1e-9 if nb < 1e-9 else nb  # max(nb, 1e-9) without the call (the same, NaN included)
    b2x, b2y, b2z = b2x / nb, b2y / nb, b2z / nb
    b1x, b1y, b1z = b2y * b3z - b2z * b3y, b2z * b3x - b2x * b3z, b2x * b3y - b2y * b3x
    return (b1x, b2x, b3x, b1y, b2y, b3y, b1z, b2z, b3z)


_FirstOrder = tuple[
    float,
    Vec3,
    Mat33,
    Quat,
    float,
    Vec3,
    tuple[float, float, float, float],
    tuple[float, float],
    Vec3,
]
"""What the first derivative of the map leaves for the second (see `flat_state_f`): specific
thrust c = |f|, z_b, R, q, c1 = z_b . f', z1 = z_b', the sin/cos of roll then of pitch,
(phi', theta') and omega. A plain tuple: built every control step."""


def _first_order(
    acc: Sequence[float], jerk: Sequence[float], yaw_rad: float, yaw_rate: float, g: float
) -> _FirstOrder:
    """Attitude and body rates of the flat output (c = 0 and no rates if free fall is asked)."""
    (zx, zy, zz), c = thrust_direction_f(acc[0], acc[1], acc[2], g)
    R = attitude_from_thrust_axis_f(zx, zy, zz, yaw_rad)
    q = quat_from_rotmat_f(*R)
    if c <= 0.0:
        zero = (0.0, 0.0, 0.0)
        return (0.0, (zx, zy, zz), R, q, 0.0, zero, (0.0, 1.0, 0.0, 1.0), (0.0, 0.0), zero)
    xbx, ybx, _, xby, yby, _, xbz, ybz, _ = R
    # z_b' = z1 from f' = -jerk (differentiating f/|f|).
    f1x, f1y, f1z = -jerk[0], -jerk[1], -jerk[2]
    c1 = zx * f1x + zy * f1y + zz * f1z
    z1x, z1y, z1z = (f1x - zx * c1) / c, (f1y - zy * c1) / c, (f1z - zz * c1) / c
    # Roll and pitch of q, as euler_from_quat computes them (its yaw is not needed here).
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    # max(-1.0, min(1.0, sin_p)) without the two calls (min keeps 1.0 unless sin_p is
    # smaller, so NaN gives 1.0, as there; max then keeps -1.0 unless its second is greater)
    sin_p = 2 * (w * y - z * x)
    sin_p = sin_p if sin_p < 1.0 else 1.0
    pitch = math.asin(sin_p if sin_p > -1.0 else -1.0)
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    # omega_x = -y_b . z_b', omega_y = x_b . z_b'.
    wx = -(ybx * z1x + yby * z1y + ybz * z1z)
    wy = xbx * z1x + xby * z1y + xbz * z1z
    # ZYX kinematics: wx = phi' - psi' sp, wy = th' cr + psi' cp sr, wz = -th' sr + psi' cp cr.
    phi1 = wx + yaw_rate * sp
    th1 = (wy - yaw_rate * cp * sr) / cr
    wz = -th1 * sr + yaw_rate * cp * cr
    return (c, (zx, zy, zz), R, q, c1, (z1x, z1y, z1z), (sr, cr, sp, cp), (phi1, th1), (wx, wy, wz))


def flat_attitude_f(
    acc: Sequence[float],
    jerk: Sequence[float],
    yaw_rad: float,
    yaw_rate_rad_s: float,
    mass_kg: float,
    gravity_m_s2: float,
) -> tuple[float, Quat, Vec3]:
    """(thrust, q_ned_frd, omega_frd) of the flatness map: what an attitude setpoint needs
    (the laws' per-step call; no snap, no torque)."""
    fo = _first_order(acc, jerk, yaw_rad, yaw_rate_rad_s, gravity_m_s2)
    return mass_kg * fo[0], fo[3], fo[8]


def flat_state_f(
    acc: Sequence[float],
    jerk: Sequence[float],
    snap: Sequence[float],
    yaw_rad: float,
    yaw_rate_rad_s: float,
    yaw_acc_rad_s2: float,
    mass_kg: float,
    gravity_m_s2: float,
    inertia: Sequence[float],
) -> FlatStateF:
    """The exact flatness map on plain floats (3-sequences in, tuples out); see the module."""
    c, (zx, zy, zz), R, q, c1, z1, sines, euler_rates, omega = _first_order(
        acc, jerk, yaw_rad, yaw_rate_rad_s, gravity_m_s2
    )
    if c <= 0.0:
        zero = (0.0, 0.0, 0.0)
        return FlatStateF(0.0, q, R, zero, zero, zero)
    (z1x, z1y, z1z), (sr, cr, sp, cp), (phi1, th1) = z1, sines, euler_rates
    wx, wy, wz = omega
    xbx, ybx, _, xby, yby, _, xbz, ybz, _ = R
    psi1, psi2 = yaw_rate_rad_s, yaw_acc_rad_s2
    # z_b'' = z2 from f' = -jerk and f'' = -snap.
    f1x, f1y, f1z = -jerk[0], -jerk[1], -jerk[2]
    f2x, f2y, f2z = -snap[0], -snap[1], -snap[2]
    c2 = (z1x * f1x + z1y * f1y + z1z * f1z) + (zx * f2x + zy * f2y + zz * f2z)
    z2x = (f2x - c2 * zx - 2.0 * c1 * z1x) / c
    z2y = (f2y - c2 * zy - 2.0 * c1 * z1y) / c
    z2z = (f2z - c2 * zz - 2.0 * c1 * z1z) / c
    # alpha from z_b'' as omega from z_b', then the second derivative of the ZYX kinematics.
    ax = -(ybx * z2x + yby * z2y + ybz * z2z) + wy * wz
    ay = (xbx * z2x + xby * z2y + xbz * z2z) - wx * wz
    th2 = (
        ay + th1 * phi1 * sr - psi2 * cp * sr + psi1 * th1 * sp * sr - psi1 * phi1 * cp * cr
    ) / cr
    az = -th2 * sr - th1 * phi1 * cr + psi2 * cp * cr - psi1 * th1 * sp * cr - psi1 * phi1 * cp * sr
    # Euler's equation: torque = J alpha + omega x (J omega).
    Jx, Jy, Jz = inertia[0], inertia[1], inertia[2]
    hx, hy, hz = Jx * wx, Jy * wy, Jz * wz
    torque = (
        Jx * ax + (wy * hz - wz * hy),
        Jy * ay + (wz * hx - wx * hz),
        Jz * az + (wx * hy - wy * hx),
    )
    return FlatStateF(mass_kg * c, q, R, (wx, wy, wz), (ax, ay, az), torque)


# ----------------------------------------------------------------------------- array API


def thrust_direction(acc_ned_m_s2: FloatArray, gravity_m_s2: float) -> tuple[FloatArray, float]:
    """Body down axis z_b (NED) and specific thrust |g e3 - a| for a wanted acceleration."""
    a = np.asarray(acc_ned_m_s2, dtype=float).tolist()
    z_b, c = thrust_direction_f(a[0], a[1], a[2], gravity_m_s2)
    return np.array(z_b), c


def attitude_from_thrust_axis(z_b: FloatArray, yaw_rad: float) -> FloatArray:
    """Rotation matrix R_ned_frd with body down axis z_b and ZYX yaw `yaw_rad`."""
    zx, zy, zz = np.asarray(z_b, dtype=float).tolist()
    return np.array(attitude_from_thrust_axis_f(zx, zy, zz, float(yaw_rad))).reshape(3, 3)


def flat_state(
    # a flat output's fields by FlatOutput's names, like FlatOutput.of's (deliberately alike)
    acc_ned_m_s2: FloatArray,
    jerk_ned_m_s3: FloatArray,
    snap_ned_m_s4: FloatArray,
    yaw_rad: float,
    yaw_rate_rad_s: float,
    yaw_acc_rad_s2: float,
    *,
    mass_kg: float,
    gravity_m_s2: float,
    inertia_kg_m2: FloatArray,
) -> FlatState:
    """The exact (nonlinear) flatness map; valid while tilt < 90 deg and thrust > 0."""
    f = flat_state_f(
        np.asarray(acc_ned_m_s2, dtype=float).tolist(),
        np.asarray(jerk_ned_m_s3, dtype=float).tolist(),
        np.asarray(snap_ned_m_s4, dtype=float).tolist(),
        float(yaw_rad),
        float(yaw_rate_rad_s),
        float(yaw_acc_rad_s2),
        float(mass_kg),
        float(gravity_m_s2),
        np.asarray(inertia_kg_m2, dtype=float).tolist(),
    )
    return FlatState(
        f.thrust_n,
        np.array(f.q_ned_frd),
        np.array(f.rotmat_ned_frd).reshape(3, 3),
        np.array(f.omega_frd_rad_s),
        np.array(f.alpha_frd_rad_s2),
        np.array(f.torque_frd_nm),
    )
