"""The sending half of the codec: setpoint encoding with validation (the receiving half,
telemetry decoding, is gcs/link/telemetry.py). pymavlink packs NaN, zero quaternions and thrust 7.0
without complaint, so every setpoint is checked here before it can reach the wire.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from typing import Any

import numpy as np

from flightdefs.mavlink_frame import CHECKSUM, HEADER_LEN_V2, HEADER_V2, MAGIC_V2, frame_crc
from flightdefs.mavlink_ids import IGNORE_PITCH_RATE, IGNORE_ROLL_RATE, IGNORE_YAW_RATE

QUAT_UNIT_TOLERANCE = 1e-3  # ArduPilot's acceptance bound on |q| - 1
MAX_BODY_RATE_RAD_S = 35.0  # well above any quadrotor rate limit; rejects garbage
UINT32_MAX = 2**32 - 1


class SetpointError(ValueError):
    """A setpoint that must not be sent (non-finite, non-unit quaternion, out of range)."""


def _floats(name: str, values: Sequence[float] | np.ndarray[Any, Any], n: int) -> list[float]:
    """`values` as n plain floats, all finite; SetpointError otherwise.

    Plain-float checks (math.isfinite) instead of numpy reductions: this runs once per control
    step, and a numpy reduction costs microseconds for three or four numbers. What the laws
    pass (a float64 vector, a list of floats) takes the short way, with the same result."""
    if type(values) is np.ndarray and values.dtype == np.float64 and values.shape == (n,):
        fast: list[float] = values.tolist()
        if all(map(math.isfinite, fast)):
            return fast
    elif (type(values) is list and len(values) == n
          and all(type(v) is float and math.isfinite(v) for v in values)):  # fmt: skip
        return list(values)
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


def attitude_target_args(
    target_system: int,
    target_component: int,
    time_boot_ms: int,
    q_ned_frd: Sequence[float] | np.ndarray[Any, Any],
    body_rates_frd_rad_s: Sequence[float] | np.ndarray[Any, Any] | None,
    thrust_norm: float,
    yaw_rate_only: bool = False,
) -> tuple[Any, ...]:
    """A validated SET_ATTITUDE_TARGET as the arguments of pymavlink's
    `set_attitude_target_encode` (and of the message class): q NED->FRD (w first), optional
    body-rate feed-forward (all three or none, as ArduPilot requires), normalised thrust (or
    climb-rate for ArduPilot without GUID_OPTIONS bit 3 — the caller decides what the number
    means).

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
    return (int(time_boot_ms) & UINT32_MAX, target_system, target_component, mask, q,
            rates[0], rates[1], rates[2], float(thrust_norm))  # fmt: skip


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
    """A validated SET_ATTITUDE_TARGET message object (`attitude_target_args`); the flight
    loop packs the same arguments with `AttitudeTargetPacker` instead."""
    args = attitude_target_args(target_system, target_component, time_boot_ms, q_ned_frd,
                                body_rates_frd_rad_s, thrust_norm, yaw_rate_only)  # fmt: skip
    return mav.set_attitude_target_encode(*args)


class AttitudeTargetPacker:
    """SET_ATTITUDE_TARGET framed into one preallocated buffer: the payload with the message
    class's struct (`pack_into`), MAVLink 2 trailing-zero truncation, the header with the
    link's sequence number, the x25 checksum + CRC_EXTRA (`flightdefs/mavlink_frame.py`). The
    bytes are pymavlink's own for the same arguments (`set_attitude_target_encode(*args)
    .pack(mav)`, unsigned: a signed link signs in its transport, gcs/link/signing.py), without
    a message object per setpoint.

    Raises ValueError when the dialect's SET_ATTITUDE_TARGET layout is not the one `pack`
    fills (`PACKED_FORMAT`, the 39-byte MAVLink 2 payload without extensions) or when `mav`
    itself signs outgoing frames (the packer writes unsigned frames)."""

    PACKED_FORMAT = "<I4fffffBBB"
    """time_boot_ms, q[4], body roll/pitch/yaw rate, thrust, target sys/comp, type_mask."""

    def __init__(self, mav: Any) -> None:
        import importlib

        dialect = importlib.import_module(type(mav).__module__)
        self.cls: Any = dialect.MAVLink_set_attitude_target_message
        fmt = self.cls.unpacker.format
        if fmt != self.PACKED_FORMAT:
            packed = self.PACKED_FORMAT
            raise ValueError(
                f"{dialect.__name__}: SET_ATTITUDE_TARGET struct format {fmt!r} is not the one "
                f"AttitudeTargetPacker packs ({packed!r})"
            )
        signing = getattr(mav, "signing", None)
        if signing is not None and getattr(signing, "sign_outgoing", False):
            raise ValueError(
                "AttitudeTargetPacker: the pymavlink MAVLink object signs outgoing frames; "
                "signing is the transport's (gcs/link/signing.py)"
            )
        self._struct: struct.Struct = self.cls.unpacker
        self._crc_extra = bytes([int(self.cls.crc_extra)])
        self._size = self._struct.size
        self._buf = bytearray(HEADER_LEN_V2 + self._size + CHECKSUM.size)
        self._view = memoryview(self._buf)
        self.msg_id = int(self.cls.id)

    def pack(self, mav: Any, args: tuple[Any, ...]) -> bytes:
        """The frame for `args` (attitude_target_args) with `mav`'s seq and ids (the caller
        increments mav.seq after writing it, as for any frame)."""
        t_ms, sysid, compid, mask, q, roll, pitch, yaw, thrust = args
        buf = self._buf
        self._struct.pack_into(buf, HEADER_LEN_V2, t_ms, q[0], q[1], q[2], q[3], roll, pitch, yaw,
                               thrust, sysid, compid, mask)  # fmt: skip
        plen = self._size
        while plen > 1 and buf[HEADER_LEN_V2 + plen - 1] == 0:
            plen -= 1  # MAVLink 2 drops the payload's trailing zeros, keeping one byte
        msg_id = self.msg_id
        HEADER_V2.pack_into(buf, 0, MAGIC_V2, plen, 0, 0, mav.seq, mav.srcSystem,
                                mav.srcComponent, msg_id & 0xFFFF, msg_id >> 16)  # fmt: skip
        end = HEADER_LEN_V2 + plen
        CHECKSUM.pack_into(buf, end, frame_crc(self._view[1:end], self._crc_extra))
        return bytes(self._view[: end + 2])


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
