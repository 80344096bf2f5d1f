"""Setpoint validation at every law's output: clamp what is out of range and say why.

Guarantees for what leaves a law: no NaN/inf, a unit quaternion (w >= 0), thrust within
[min_thrust_n, max_collective_thrust_n], tilt within the limit, body-rate feed-forward within
max_body_rate_rad_s, torques within +-max_torque_frd_nm. A non-finite raw setpoint is replaced
by a level, hover-thrust setpoint holding the measured yaw (the safest thing that still flies).

The checks run on plain floats (`*_f`, what the laws call every step); the array functions wrap
them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gcs.flatness import Vec3, attitude_from_thrust_axis_f
from gcs.types import AttitudeThrustSetpoint, FloatArray, TorqueThrustSetpoint
from gcs.vehicle_model import ControllerModel
from trajectories.rotations import (
    Quat,
    QuatLike,
    euler_from_quat,
    quat_from_rotmat_f,
    tilt_angle_rad,
)


@dataclass(frozen=True)
class Limits:
    """What a setpoint may ask for."""

    min_thrust_n: float
    max_thrust_n: float
    hover_thrust_n: float
    max_tilt_rad: float
    max_body_rate_rad_s: float
    max_torque_frd_nm: FloatArray

    @staticmethod
    def from_model(
        model: ControllerModel, min_thrust_fraction: float, max_tilt_deg: float | None
    ) -> Limits:
        tilt = model.max_tilt_deg if max_tilt_deg is None else max_tilt_deg
        return Limits(
            min_thrust_n=min_thrust_fraction * model.max_collective_thrust_n,
            max_thrust_n=model.max_collective_thrust_n,
            hover_thrust_n=model.hover_thrust_n,
            max_tilt_rad=math.radians(tilt),
            max_body_rate_rad_s=model.max_body_rate_rad_s,
            max_torque_frd_nm=np.asarray(model.max_torque_frd_nm, dtype=float),
        )


def _clamp_thrust(thrust_n: float, limits: Limits, reasons: list[str]) -> float:
    if thrust_n > limits.max_thrust_n:
        reasons.append(f"thrust {thrust_n:.3g} N > max {limits.max_thrust_n:.3g} N")
        return limits.max_thrust_n
    if thrust_n < limits.min_thrust_n:
        reasons.append(f"thrust {thrust_n:.3g} N < min {limits.min_thrust_n:.3g} N")
        return limits.min_thrust_n
    return thrust_n


def limit_tilt_f(w: float, x: float, y: float, z: float, max_tilt_rad: float) -> Quat:
    """`limit_tilt` on plain floats."""
    # Body down axis z_b: the third column of R(q).
    zx, zy, zz = 2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)
    tilt = math.acos(max(-1.0, min(1.0, zz)))
    if tilt <= max_tilt_rad:
        return (w, x, y, z)
    n = math.sqrt(zx * zx + zy * zy)
    dx, dy = (zx / n, zy / n) if n > 1e-9 else (1.0, 0.0)
    st, ct = math.sin(max_tilt_rad), math.cos(max_tilt_rad)
    yaw = euler_from_quat((w, x, y, z))[2]
    return quat_from_rotmat_f(*attitude_from_thrust_axis_f(st * dx, st * dy, ct, yaw))


def limit_tilt(q_ned_frd: FloatArray, max_tilt_rad: float) -> FloatArray:
    """The attitude with the same yaw whose thrust axis is tilted at most `max_tilt_rad`."""
    w, x, y, z = np.asarray(q_ned_frd, dtype=float).tolist()
    out = limit_tilt_f(w, x, y, z, max_tilt_rad)
    return q_ned_frd if out == (w, x, y, z) else np.array(out)


def validate_attitude_f(
    q: Sequence[float],
    omega: Sequence[float],
    thrust_n: float,
    limits: Limits,
    measured_q_ned_frd: QuatLike,
) -> tuple[Quat, Vec3, float, list[str]]:
    """`validate_attitude` on plain floats: (q, omega_ff, thrust, reasons)."""
    reasons: list[str] = []
    w, x, y, z = q[0], q[1], q[2], q[3]
    p, r, yr = omega[0], omega[1], omega[2]
    fin = math.isfinite
    finite = (
        fin(w) and fin(x) and fin(y) and fin(z) and fin(p) and fin(r) and fin(yr) and fin(thrust_n)
    )
    norm = math.sqrt(w * w + x * x + y * y + z * z) if finite else 0.0
    if norm < 1e-9:
        yaw = euler_from_quat(measured_q_ned_frd)[2]
        level = quat_from_rotmat_f(*attitude_from_thrust_axis_f(0.0, 0.0, 1.0, yaw))
        what = "zero quaternion" if finite else "non-finite setpoint"
        reasons.append(f"{what} replaced by level hover")
        return level, (0.0, 0.0, 0.0), limits.hover_thrust_n, reasons
    if abs(norm - 1.0) > 1e-6:
        reasons.append(f"quaternion norm {norm:.6g} renormalised")
    if w < 0.0:
        norm = -norm
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    # tilt_angle_rad((w, x, y, z)) written out (this runs every control step)
    tilt = math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y))))
    if tilt > limits.max_tilt_rad + 1e-9:
        reasons.append(
            f"tilt {math.degrees(tilt):.1f} deg > limit {math.degrees(limits.max_tilt_rad):.1f} deg"
        )
        w, x, y, z = limit_tilt_f(w, x, y, z, limits.max_tilt_rad)
    rate = math.sqrt(p * p + r * r + yr * yr)
    if rate > limits.max_body_rate_rad_s:
        reasons.append(f"rate feed-forward {rate:.3g} rad/s > {limits.max_body_rate_rad_s:.3g}")
        k = limits.max_body_rate_rad_s / rate
        p, r, yr = p * k, r * k, yr * k
    if thrust_n > limits.max_thrust_n or thrust_n < limits.min_thrust_n:
        thrust_n = _clamp_thrust(thrust_n, limits, reasons)
    return (w, x, y, z), (p, r, yr), thrust_n, reasons


def validate_attitude(
    raw: AttitudeThrustSetpoint, limits: Limits, measured_q_ned_frd: FloatArray
) -> tuple[AttitudeThrustSetpoint, list[str]]:
    """The setpoint made safe, and the reasons for every change (empty = unchanged)."""
    q, omega, thrust, reasons = validate_attitude_f(
        np.asarray(raw.q_ned_frd, dtype=float).tolist(),
        np.asarray(raw.omega_ff_frd_rad_s, dtype=float).tolist(),
        float(raw.thrust_n),
        limits,
        measured_q_ned_frd,
    )
    return AttitudeThrustSetpoint(np.array(q), np.array(omega), thrust), reasons


def validate_torque_f(
    thrust_n: float,
    torque: Sequence[float],
    limits: Limits,
    measured_q_ned_frd: QuatLike,
) -> tuple[float, Vec3, list[str]]:
    """`validate_torque` on plain floats: (thrust, torque, reasons)."""
    reasons: list[str] = []
    tx, ty, tz = torque[0], torque[1], torque[2]
    fin = math.isfinite
    if not (fin(tx) and fin(ty) and fin(tz) and fin(thrust_n)):
        reasons.append("non-finite setpoint replaced by zero torque, hover thrust")
        return limits.hover_thrust_n, (0.0, 0.0, 0.0), reasons
    lx, ly, lz = limits.max_torque_frd_nm.tolist()
    clipped = (min(max(tx, -lx), lx), min(max(ty, -ly), ly), min(max(tz, -lz), lz))
    if clipped != (tx, ty, tz):
        text = np.array2string(np.array([tx, ty, tz]), precision=3)
        reasons.append(f"torque {text} N m clipped")
    thrust_n = _clamp_thrust(thrust_n, limits, reasons)
    tilt = tilt_angle_rad(measured_q_ned_frd)
    if tilt > limits.max_tilt_rad:
        reasons.append(f"measured tilt {math.degrees(tilt):.1f} deg beyond limit")
    return thrust_n, clipped, reasons


def validate_torque(
    raw: TorqueThrustSetpoint, limits: Limits, measured_q_ned_frd: FloatArray
) -> tuple[TorqueThrustSetpoint, list[str]]:
    """The torque setpoint made safe, and the reasons for every change.

    A torque command cannot clamp the attitude itself; when the measured tilt is beyond the
    limit the torques are kept (the law is what brings it back) but the event is reported.
    """
    thrust, torque, reasons = validate_torque_f(
        float(raw.thrust_n),
        np.asarray(raw.torque_frd_nm, dtype=float).tolist(),
        limits,
        measured_q_ned_frd,
    )
    return TorqueThrustSetpoint(thrust, np.array(torque)), reasons
