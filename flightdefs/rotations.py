"""Rotation maths shared by the controller and the emulator (numpy only, pure).

Quaternions are scalar-first `[w, x, y, z]`, unit length, and named for the rotation they
describe: `q_ned_frd` rotates a vector from FRD body axes into NED world axes, so
`v_ned = R(q_ned_frd) @ v_frd`. Euler angles are the aerospace ZYX sequence (yaw, pitch, roll).

The `*_f` variants take and return plain floats/tuples: the controller and the emulator call
them every step, where numpy's per-call overhead on 3- and 4-vectors would dominate.
`euler_from_quat` and `tilt_angle_rad` already accept any sequence of four floats.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
Quat = tuple[float, float, float, float]
"""A quaternion (w, x, y, z) as plain floats (the `_f` fast variants)."""
Mat33 = tuple[float, float, float, float, float, float, float, float, float]
"""A 3x3 matrix as plain floats, row by row."""
QuatLike = FloatArray | Sequence[float]
"""Either form, for functions that only index the four components."""


def quat_multiply(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product a * b (apply b first, then a)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_conjugate(q: FloatArray) -> FloatArray:
    """Inverse of a unit quaternion."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_normalize(q: FloatArray) -> FloatArray:
    """Unit quaternion with non-negative scalar part (one representative of +-q)."""
    n = float(np.linalg.norm(q))
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"cannot normalise quaternion {q!r}")
    out = np.asarray(q, dtype=float) / n
    return out if out[0] >= 0.0 else -out


def quat_normalize_f(w: float, x: float, y: float, z: float) -> Quat:
    """`quat_normalize` on plain floats."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"cannot normalise quaternion {[w, x, y, z]!r}")
    if w < 0.0:
        n = -n
    return (w / n, x / n, y / n, z / n)


def rotmat_from_quat(q: FloatArray) -> FloatArray:
    """3x3 rotation matrix R with v_ned = R @ v_frd for q = q_ned_frd."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotmat_from_quat_f(w: float, x: float, y: float, z: float) -> Mat33:
    """`rotmat_from_quat` on plain floats: the nine entries row by row."""
    return (
        1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
        2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
        2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y),
    )  # fmt: skip


def quat_from_rotmat(R: FloatArray) -> FloatArray:
    """Unit quaternion (w >= 0) of a rotation matrix (Shepperd's method, numerically safe)."""
    m = np.asarray(R, dtype=float).ravel().tolist()
    return np.array(quat_from_rotmat_f(*m))


def quat_from_rotmat_f(
    m00: float,
    m01: float,
    m02: float,
    m10: float,
    m11: float,
    m12: float,
    m20: float,
    m21: float,
    m22: float,
) -> Quat:
    """`quat_from_rotmat` on plain floats (matrix row by row): the per-step fast path."""
    trace = m00 + m11 + m22
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        w, x, y, z = 0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        w, x, y, z = (m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        w, x, y, z = (m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        w, x, y, z = (m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s
    return quat_normalize_f(w, x, y, z)


def quat_rotate(q: FloatArray, v: FloatArray) -> FloatArray:
    """Rotate vector v by q (v_ned = quat_rotate(q_ned_frd, v_frd))."""
    out: FloatArray = rotmat_from_quat(q) @ np.asarray(v, dtype=float)
    return out


def quat_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> FloatArray:
    """q_ned_frd from aerospace ZYX Euler angles."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return quat_normalize(
        np.array(
            [
                cr * cp * cy + sr * sp * sy,
                sr * cp * cy - cr * sp * sy,
                cr * sp * cy + sr * cp * sy,
                cr * cp * sy - sr * sp * cy,
            ]
        )
    )


def euler_from_quat(q: QuatLike) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in rad, aerospace ZYX, from q_ned_frd. Pitch is clipped at +-90 deg."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def quat_from_axis_angle(axis: FloatArray, angle_rad: float) -> FloatArray:
    """Rotation by `angle_rad` about unit `axis`."""
    a = np.asarray(axis, dtype=float)
    n = float(np.linalg.norm(a))
    if n < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    half = 0.5 * angle_rad
    return np.concatenate(([math.cos(half)], math.sin(half) * a / n))


def quat_integrate(q: FloatArray, omega_body_rad_s: FloatArray, dt_s: float) -> FloatArray:
    """Advance q by a constant body rate over dt (exact for constant rate)."""
    w = np.asarray(omega_body_rad_s, dtype=float)
    angle = float(np.linalg.norm(w)) * dt_s
    return quat_normalize(quat_multiply(q, quat_from_axis_angle(w, angle)))


def tilt_angle_rad(q: QuatLike) -> float:
    """Angle between body down (FRD z) and world down (NED z)."""
    x, y = q[1], q[2]
    cos_tilt = 1.0 - 2.0 * (x * x + y * y)
    return math.acos(max(-1.0, min(1.0, cos_tilt)))


# ----------------------------------------------------------------- ZYX Euler kinematics
def euler_rates_to_omega_frd(
    roll: float, pitch: float, droll: float, dpitch: float, dyaw: float
) -> tuple[float, float, float]:
    """FRD body rates from aerospace ZYX Euler angles and their rates."""
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    return (
        droll - dyaw * sp,
        dpitch * cr + dyaw * sr * cp,
        -dpitch * sr + dyaw * cr * cp,
    )


def omega_frd_to_euler_rates(
    roll: float, pitch: float, p: float, q: float, r: float
) -> tuple[float, float, float]:
    """ZYX Euler-angle rates from FRD body rates (singular at pitch = +-90 deg)."""
    sr, cr = math.sin(roll), math.cos(roll)
    cp = math.cos(pitch)
    tp = math.tan(pitch)
    return (
        p + (q * sr + r * cr) * tp,
        q * cr - r * sr,
        (q * sr + r * cr) / cp,
    )


def quat_from_euler_f(roll: float, pitch: float, yaw: float) -> Quat:
    """`quat_from_euler` on plain floats (scalar part kept >= 0)."""
    # sitl_plant/batch.py's batch_ned_from_paper writes these lines on arrays, on purpose (the
    # batched plant; test_physics.py::test_batch_matches_single_vehicle_steps checks it)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    return (w, x, y, z) if w >= 0.0 else (-w, -x, -y, -z)


def euler_rates_from_body_rates(
    roll_rad: float, pitch_rad: float, omega_body_rad_s: FloatArray
) -> FloatArray:
    """`omega_frd_to_euler_rates` on a body-rate vector (exact, pitch != +-90 deg)."""
    p, q, r = (float(c) for c in omega_body_rad_s)
    return np.array(omega_frd_to_euler_rates(roll_rad, pitch_rad, p, q, r))
