"""Setpoint validation at every law's output: clamp what is out of range and say why.

Guarantees for what leaves a law: no NaN/inf, a unit quaternion (w >= 0), thrust within
[min_thrust_n, max_collective_thrust_n], tilt within the limit, body-rate feed-forward within
max_body_rate_rad_s, torques within +-max_torque_frd_nm. A non-finite raw setpoint is replaced
by a level, hover-thrust setpoint holding the measured yaw (the safest thing that still flies).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gcs.flatness import attitude_from_thrust_axis
from gcs.types import AttitudeThrustSetpoint, FloatArray, TorqueThrustSetpoint
from gcs.vehicle_model import ControllerModel
from trajectories.rotations import (
    euler_from_quat,
    quat_from_rotmat,
    rotmat_from_quat,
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


def _finite(*arrays: FloatArray | float) -> bool:
    return all(bool(np.all(np.isfinite(a))) for a in arrays)


def _clamp_thrust(thrust_n: float, limits: Limits, reasons: list[str]) -> float:
    if thrust_n > limits.max_thrust_n:
        reasons.append(f"thrust {thrust_n:.3g} N > max {limits.max_thrust_n:.3g} N")
        return limits.max_thrust_n
    if thrust_n < limits.min_thrust_n:
        reasons.append(f"thrust {thrust_n:.3g} N < min {limits.min_thrust_n:.3g} N")
        return limits.min_thrust_n
    return thrust_n


def limit_tilt(q_ned_frd: FloatArray, max_tilt_rad: float) -> FloatArray:
    """The attitude with the same yaw whose thrust axis is tilted at most `max_tilt_rad`."""
    R = rotmat_from_quat(q_ned_frd)
    z_b = R[:, 2]
    tilt = math.acos(max(-1.0, min(1.0, float(z_b[2]))))
    if tilt <= max_tilt_rad:
        return q_ned_frd
    horiz = np.array([z_b[0], z_b[1], 0.0])
    n = float(np.linalg.norm(horiz))
    direction = horiz / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])
    z_new = math.sin(max_tilt_rad) * direction + np.array([0.0, 0.0, math.cos(max_tilt_rad)])
    yaw = euler_from_quat(q_ned_frd)[2]
    return quat_from_rotmat(attitude_from_thrust_axis(z_new, yaw))


def validate_attitude(
    raw: AttitudeThrustSetpoint, limits: Limits, measured_q_ned_frd: FloatArray
) -> tuple[AttitudeThrustSetpoint, list[str]]:
    """The setpoint made safe, and the reasons for every change (empty = unchanged)."""
    reasons: list[str] = []
    q = np.asarray(raw.q_ned_frd, dtype=float)
    omega = np.asarray(raw.omega_ff_frd_rad_s, dtype=float)
    thrust = float(raw.thrust_n)
    if not _finite(q, omega, thrust) or float(np.linalg.norm(q)) < 1e-9:
        yaw = euler_from_quat(measured_q_ned_frd)[2]
        q = quat_from_rotmat(attitude_from_thrust_axis(np.array([0.0, 0.0, 1.0]), yaw))
        reasons.append("non-finite setpoint replaced by level hover")
        return AttitudeThrustSetpoint(q, np.zeros(3), limits.hover_thrust_n), reasons
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > 1e-6:
        reasons.append(f"quaternion norm {norm:.6g} renormalised")
    q = q / norm
    if q[0] < 0.0:
        q = -q
    tilt = tilt_angle_rad(q)
    if tilt > limits.max_tilt_rad + 1e-9:
        reasons.append(
            f"tilt {math.degrees(tilt):.1f} deg > limit {math.degrees(limits.max_tilt_rad):.1f} deg"
        )
        q = limit_tilt(q, limits.max_tilt_rad)
    rate = float(np.linalg.norm(omega))
    if rate > limits.max_body_rate_rad_s:
        reasons.append(f"rate feed-forward {rate:.3g} rad/s > {limits.max_body_rate_rad_s:.3g}")
        omega = omega * (limits.max_body_rate_rad_s / rate)
    thrust = _clamp_thrust(thrust, limits, reasons)
    return AttitudeThrustSetpoint(q, omega, thrust), reasons


def validate_torque(
    raw: TorqueThrustSetpoint, limits: Limits, measured_q_ned_frd: FloatArray
) -> tuple[TorqueThrustSetpoint, list[str]]:
    """The torque setpoint made safe, and the reasons for every change.

    A torque command cannot clamp the attitude itself; when the measured tilt is beyond the
    limit the torques are kept (the law is what brings it back) but the event is reported.
    """
    reasons: list[str] = []
    torque = np.asarray(raw.torque_frd_nm, dtype=float)
    thrust = float(raw.thrust_n)
    if not _finite(torque, thrust):
        reasons.append("non-finite setpoint replaced by zero torque, hover thrust")
        return TorqueThrustSetpoint(limits.hover_thrust_n, np.zeros(3)), reasons
    clipped = np.clip(torque, -limits.max_torque_frd_nm, limits.max_torque_frd_nm)
    if np.any(clipped != torque):
        reasons.append(f"torque {np.array2string(torque, precision=3)} N m clipped")
    thrust = _clamp_thrust(thrust, limits, reasons)
    tilt = tilt_angle_rad(measured_q_ned_frd)
    if tilt > limits.max_tilt_rad:
        reasons.append(f"measured tilt {math.degrees(tilt):.1f} deg beyond limit")
    return TorqueThrustSetpoint(thrust, clipped), reasons
