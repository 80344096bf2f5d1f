"""Setpoint encoding with validation. pymavlink packs NaN, zero quaternions and thrust 7.0
without complaint, so every setpoint is checked here before it can reach the wire.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

QUAT_UNIT_TOLERANCE = 1e-3  # ArduPilot's acceptance bound on |q| - 1
MAX_BODY_RATE_RAD_S = 35.0  # well above any quadrotor rate limit; rejects garbage
UINT32_MAX = 2**32 - 1

# SET_ATTITUDE_TARGET type_mask bits (MAVLink ATTITUDE_TARGET_TYPEMASK)
IGNORE_ROLL_RATE = 1
IGNORE_PITCH_RATE = 2
IGNORE_YAW_RATE = 4
IGNORE_THRUST = 64
IGNORE_ATTITUDE = 128


class SetpointError(ValueError):
    """A setpoint that must not be sent (non-finite, non-unit quaternion, out of range)."""


def _finite(name: str, values: Sequence[float] | np.ndarray[Any, Any]) -> None:
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise SetpointError(f"{name} is not finite: {arr.tolist()}")


def validate_attitude_target(
    q_ned_frd: Sequence[float] | np.ndarray[Any, Any],
    body_rates_frd_rad_s: Sequence[float] | np.ndarray[Any, Any] | None,
    thrust_norm: float,
) -> None:
    """Raise SetpointError unless q is unit (within 1e-3), rates finite and bounded, thrust in
    [0, 1]."""
    q = np.asarray(q_ned_frd, dtype=float)
    if q.shape != (4,):
        raise SetpointError(f"quaternion must have 4 components, got shape {q.shape}")
    _finite("quaternion", q)
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUAT_UNIT_TOLERANCE:
        raise SetpointError(f"quaternion is not unit length (|q| = {norm:.6g})")
    if body_rates_frd_rad_s is not None:
        rates = np.asarray(body_rates_frd_rad_s, dtype=float)
        if rates.shape != (3,):
            raise SetpointError(f"body rates must have 3 components, got shape {rates.shape}")
        _finite("body rates", rates)
        if np.any(np.abs(rates) > MAX_BODY_RATE_RAD_S):
            raise SetpointError(f"body rates out of range: {rates.tolist()} rad/s")
    if not math.isfinite(thrust_norm) or not 0.0 <= thrust_norm <= 1.0:
        raise SetpointError(f"thrust {thrust_norm!r} is outside [0, 1]")


def encode_attitude_target(
    mav: Any,
    target_system: int,
    target_component: int,
    time_boot_ms: int,
    q_ned_frd: Sequence[float] | np.ndarray[Any, Any],
    body_rates_frd_rad_s: Sequence[float] | np.ndarray[Any, Any] | None,
    thrust_norm: float,
) -> Any:
    """A validated SET_ATTITUDE_TARGET: q NED->FRD (w first), optional body-rate feed-forward
    (all three or none, as ArduPilot requires), normalised thrust (or climb-rate for ArduPilot
    without GUID_OPTIONS bit 3 — the caller decides what the number means)."""
    validate_attitude_target(q_ned_frd, body_rates_frd_rad_s, thrust_norm)
    q = [float(v) for v in q_ned_frd]
    if body_rates_frd_rad_s is None:
        mask = IGNORE_ROLL_RATE | IGNORE_PITCH_RATE | IGNORE_YAW_RATE
        rates = [0.0, 0.0, 0.0]
    else:
        mask = 0
        rates = [float(v) for v in body_rates_frd_rad_s]
    return mav.set_attitude_target_encode(
        int(time_boot_ms) & UINT32_MAX,
        target_system,
        target_component,
        mask,
        q,
        rates[0],
        rates[1],
        rates[2],
        float(thrust_norm),
    )


def validate_actuator_controls(controls: Sequence[float] | np.ndarray[Any, Any]) -> None:
    """Group-0 controls: roll/pitch/yaw torque in [-1, 1], thrust in [0, 1], all finite."""
    c = np.asarray(controls, dtype=float)
    if c.shape != (4,):
        raise SetpointError(f"actuator controls must have 4 components, got shape {c.shape}")
    _finite("actuator controls", c)
    if np.any(np.abs(c[:3]) > 1.0):
        raise SetpointError(f"normalised torque outside [-1, 1]: {c[:3].tolist()}")
    if not 0.0 <= c[3] <= 1.0:
        raise SetpointError(f"thrust {c[3]!r} is outside [0, 1]")


def encode_actuator_control_target(
    mav: Any,
    target_system: int,
    target_component: int,
    time_usec: int,
    controls: Sequence[float] | np.ndarray[Any, Any],
) -> Any:
    """A validated SET_ACTUATOR_CONTROL_TARGET, group 0 (controls 0..2 torque/max, 3 thrust)."""
    validate_actuator_controls(controls)
    padded = [float(v) for v in controls] + [0.0] * 4
    return mav.set_actuator_control_target_encode(
        int(time_usec), 0, target_system, target_component, padded
    )
