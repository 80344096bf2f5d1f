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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gcs.types import FloatArray
from trajectories.rotations import euler_from_quat, quat_from_rotmat

_E3 = np.array([0.0, 0.0, 1.0])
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


def thrust_direction(acc_ned_m_s2: FloatArray, gravity_m_s2: float) -> tuple[FloatArray, float]:
    """Body down axis z_b (NED) and specific thrust |g e3 - a| for a wanted acceleration."""
    f = gravity_m_s2 * _E3 - np.asarray(acc_ned_m_s2, dtype=float)
    c = float(np.linalg.norm(f))
    if not math.isfinite(c) or c < _MIN_SPECIFIC_THRUST:
        # Free fall (or worse) asked for: keep the body upright, zero thrust.
        return _E3.copy(), 0.0
    return f / c, c


def attitude_from_thrust_axis(z_b: FloatArray, yaw_rad: float) -> FloatArray:
    """Rotation matrix R_ned_frd with body down axis z_b and ZYX yaw `yaw_rad`."""
    y_c = np.array([-math.sin(yaw_rad), math.cos(yaw_rad), 0.0])
    x_b = np.cross(y_c, z_b)
    n = float(np.linalg.norm(x_b))
    if n < 1e-9:
        # Body x would be vertical (pitch +-90 deg): choose the heading direction itself.
        x_b = np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])
        x_b = x_b - z_b * float(x_b @ z_b)
        n = float(np.linalg.norm(x_b))
    x_b = x_b / n
    y_b = np.cross(z_b, x_b)
    return np.column_stack((x_b, y_b, z_b))


def flat_state(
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
    z_b, c = thrust_direction(acc_ned_m_s2, gravity_m_s2)
    R = attitude_from_thrust_axis(z_b, yaw_rad)
    x_b, y_b = R[:, 0], R[:, 1]
    if c <= 0.0:
        zero = np.zeros(3)
        return FlatState(0.0, quat_from_rotmat(R), R, zero, zero, zero)
    f1 = -np.asarray(jerk_ned_m_s3, dtype=float)
    f2 = -np.asarray(snap_ned_m_s4, dtype=float)
    c1 = float(z_b @ f1)
    z1 = (f1 - z_b * c1) / c
    c2 = float(z1 @ f1 + z_b @ f2)
    z2 = (f2 - c2 * z_b - 2.0 * c1 * z1) / c

    q = quat_from_rotmat(R)
    roll, pitch, _ = euler_from_quat(q)
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    psi1, psi2 = yaw_rate_rad_s, yaw_acc_rad_s2

    wx = -float(y_b @ z1)
    wy = float(x_b @ z1)
    # ZYX kinematics: wx = phi' - psi' sp, wy = th' cr + psi' cp sr, wz = -th' sr + psi' cp cr.
    phi1 = wx + psi1 * sp
    th1 = (wy - psi1 * cp * sr) / cr
    wz = -th1 * sr + psi1 * cp * cr
    omega = np.array([wx, wy, wz])

    ax = -float(y_b @ z2) + wy * wz
    ay = float(x_b @ z2) - wx * wz
    th2 = (
        ay + th1 * phi1 * sr - psi2 * cp * sr + psi1 * th1 * sp * sr - psi1 * phi1 * cp * cr
    ) / cr
    az = -th2 * sr - th1 * phi1 * cr + psi2 * cp * cr - psi1 * th1 * sp * cr - psi1 * phi1 * cp * sr
    alpha = np.array([ax, ay, az])
    J = np.asarray(inertia_kg_m2, dtype=float)
    torque = J * alpha + np.cross(omega, J * omega)
    return FlatState(mass_kg * c, q, R, omega, alpha, torque)
