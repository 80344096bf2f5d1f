"""The sending half of the codec: setpoint encoding with validation (the receiving half,
telemetry decoding, is gcs/link/telemetry.py). pymavlink packs NaN, zero quaternions and thrust 7.0
without complaint, so every setpoint is checked here before it can reach the wire.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from flightdefs.mavlink_ids import IGNORE_PITCH_RATE, IGNORE_ROLL_RATE, IGNORE_YAW_RATE

QUAT_UNIT_TOLERANCE = 1e-3  # ArduPilot's acceptance bound on |q| - 1
MAX_BODY_RATE_RAD_S = 35.0  # well above any quadrotor rate limit; rejects garbage
UINT32_MAX = 2**32 - 1


class SetpointError(ValueError):
    """A setpoint that must not be sent (non-finite, non-unit quaternion, out of range)."""


def _floats(name: str, values: Sequence[float] | np.ndarray[Any, Any], n: int) -> list[float]:
    """`values` as n plain floats, all finite; SetpointError otherwise.

    Plain-float checks (math.isfinite) instead of numpy reductions: this runs once per control
    step, and a numpy reduction costs microseconds for three or four numbers."""
    try:
        out = values.tolist() if isinstance(values, np.ndarray) else [float(v) for v in values]
    except (TypeError, ValueError):
        raise SetpointError(f"{name} must be {n} numbers, got {values!r}") from None
    if len(out) != n or not all(isinstance(v, float | int) for v in out):
        shape = np.shape(values)
        raise SetpointError(f"{name} must have {n} components, got shape {shape}")
    out = [float(v) for v in out]
    if not all(map(math.isfinite, out)):
        raise SetpointError(f"{name} is not finite: {out}")
    return out


def validate_attitude_target(
    q_ned_frd: Sequence[float] | np.ndarray[Any, Any],
    body_rates_frd_rad_s: Sequence[float] | np.ndarray[Any, Any] | None,
    thrust_norm: float,
) -> None:
    """Raise SetpointError unless q is unit (within 1e-3), rates finite and bounded, thrust in
    [0, 1]."""
    _validated_attitude_target(q_ned_frd, body_rates_frd_rad_s, thrust_norm)


def _validated_attitude_target(
    q_ned_frd: Sequence[float] | np.ndarray[Any, Any],
    body_rates_frd_rad_s: Sequence[float] | np.ndarray[Any, Any] | None,
    thrust_norm: float,
) -> tuple[list[float], list[float] | None]:
    """The checks of `validate_attitude_target`; returns q and the rates as plain floats."""
    q = _floats("quaternion", q_ned_frd, 4)
    w, x, y, z = q
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if abs(norm - 1.0) > QUAT_UNIT_TOLERANCE:
        raise SetpointError(f"quaternion is not unit length (|q| = {norm:.6g})")
    rates = None
    if body_rates_frd_rad_s is not None:
        rates = _floats("body rates", body_rates_frd_rad_s, 3)
        if max(map(abs, rates)) > MAX_BODY_RATE_RAD_S:
            raise SetpointError(f"body rates out of range: {rates} rad/s")
    if not math.isfinite(thrust_norm) or not 0.0 <= thrust_norm <= 1.0:
        raise SetpointError(f"thrust {thrust_norm!r} is outside [0, 1]")
    return q, rates


def encode_attitude_target(
    mav: Any,
    target_system: int,
    target_component: int,
    time_boot_ms: int,
    q_ned_frd: Sequence[float] | np.ndarray[Any, Any],
    body_rates_frd_rad_s: Sequence[float] | np.ndarray[Any, Any] | None,
    thrust_norm: float,
    yaw_rate_only: bool = False,
) -> Any:
    """A validated SET_ATTITUDE_TARGET: q NED->FRD (w first), optional body-rate feed-forward
    (all three or none, as ArduPilot requires), normalised thrust (or climb-rate for ArduPilot
    without GUID_OPTIONS bit 3 — the caller decides what the number means).

    `yaw_rate_only` (PX4): only the third rate is sent, roll/pitch rates masked out; PX4 reads
    body_yaw_rate with an attitude as a world-z yaw-rate feed-forward, so the caller puts the
    reference's psi' there, not the body omega_z."""
    q, checked_rates = _validated_attitude_target(q_ned_frd, body_rates_frd_rad_s, thrust_norm)
    if checked_rates is None:
        mask = IGNORE_ROLL_RATE | IGNORE_PITCH_RATE | IGNORE_YAW_RATE
        rates = [0.0, 0.0, 0.0]
    elif yaw_rate_only:
        mask = IGNORE_ROLL_RATE | IGNORE_PITCH_RATE
        rates = [0.0, 0.0, checked_rates[2]]
    else:
        mask = 0
        rates = checked_rates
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
    c = _floats("actuator controls", controls, 4)
    if max(map(abs, c[:3])) > 1.0:
        raise SetpointError(f"normalised torque outside [-1, 1]: {c[:3]}")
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
