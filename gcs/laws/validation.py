"""Setpoint validation at every law's output: clamp what is out of range and say why.

Guarantees for what leaves a law: no NaN/inf, a unit quaternion (w >= 0), thrust within
[min_thrust_n, max_collective_thrust_n], tilt within the limit, body-rate feed-forward within
max_body_rate_rad_s, torques within +-max_torque_frd_nm. A non-finite raw setpoint is replaced
by a level, hover-thrust setpoint holding the measured yaw (the safest thing that still flies).

An attitude setpoint outside the tilt or thrust bounds is rebuilt from the law's thrust vector
(`ThrustIntent`) the way PX4's PositionControl bounds its thrust setpoint (vertical priority,
`bound_thrust_vector_f`) and turned into an attitude on the reference heading: a law asking to
fall faster than gravity gets a level attitude at minimum thrust, not a flipped one, and the
commanded attitude is a continuous function of what the law asked for (docs/theory.md, Part III
section 6). A setpoint within the bounds is passed on unchanged, to the bit.

The checks run on plain floats (`*_f`, what the laws call every step); the array functions wrap
them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from flightdefs.rotations import (
    Quat,
    QuatLike,
    euler_from_quat,
    quat_from_rotmat_f,
    tilt_angle_rad,
)
from gcs.flatness import Vec3, attitude_from_thrust_axis_f, attitude_projected_heading_f
from gcs.types import AttitudeThrustSetpoint, FloatArray, TorqueThrustSetpoint
from gcs.vehicle_model import ControllerModel


@dataclass(frozen=True)
class Limits:
    """What a setpoint may ask for."""

    min_thrust_n: float
    max_thrust_n: float
    hover_thrust_n: float
    max_tilt_rad: float
    max_body_rate_rad_s: float
    max_torque_frd_nm: FloatArray
    horizontal_margin_n: float = 0.0
    """Thrust kept for horizontal control when the vertical demand saturates (PX4's
    MPC_THR_XY_MARG, as a force)."""

    def __post_init__(self) -> None:
        # validate_attitude_f's tilt shortcut (`_upright_cos`) takes cos of the limit, which
        # is even: a negative limit would pass every upright setpoint, a NaN one every setpoint
        if not self.max_tilt_rad >= 0.0:
            raise ValueError(f"Limits.max_tilt_rad = {self.max_tilt_rad!r}: must be >= 0 (not NaN)")

    @staticmethod
    def from_model(
        model: ControllerModel,
        min_thrust_fraction: float,
        max_tilt_deg: float | None,
        horizontal_margin_fraction: float = 0.0,
    ) -> Limits:
        tilt = model.max_tilt_deg if max_tilt_deg is None else max_tilt_deg
        return Limits(
            min_thrust_n=min_thrust_fraction * model.max_collective_thrust_n,
            max_thrust_n=model.max_collective_thrust_n,
            hover_thrust_n=model.hover_thrust_n,
            max_tilt_rad=math.radians(tilt),
            max_body_rate_rad_s=model.max_body_rate_rad_s,
            max_torque_frd_nm=np.asarray(model.max_torque_frd_nm, dtype=float),
            horizontal_margin_n=horizontal_margin_fraction * model.max_collective_thrust_n,
        )


class ThrustIntent(NamedTuple):
    """What an attitude law asked for, for validation to fall back on at the bounds.

    `thrust_vec_ned_n` is the thrust force the law wants as a vector along the body-down axis
    it would give the vehicle (T z_b, N, NED: m (g e3 - a) for an acceleration a; its down
    component is positive for an upright vehicle). `yaw_rad` / `yaw_rate_rad_s` are the
    reference heading and its rate. `lee` selects se3's constructions (Lee et al.): the heading
    b1d = (cos psi, sin psi, 0) projected on the plane normal to the thrust axis, and the
    thrust projected on the measured body-down axis; otherwise the flatness map's (PX4's
    `bodyzToAttitude`: x_b = y_c x z_b, thrust |T z_b|).
    """

    thrust_vec_ned_n: Vec3
    yaw_rad: float
    yaw_rate_rad_s: float
    lee: bool = False


def _clamp_thrust(thrust_n: float, limits: Limits, reasons: list[str]) -> float:
    if thrust_n > limits.max_thrust_n:
        reasons.append(f"thrust {thrust_n:.3g} N > max {limits.max_thrust_n:.3g} N")
        return limits.max_thrust_n
    if thrust_n < limits.min_thrust_n:
        reasons.append(f"thrust {thrust_n:.3g} N < min {limits.min_thrust_n:.3g} N")
        return limits.min_thrust_n
    return thrust_n


def bound_thrust_vector_f(tx: float, ty: float, tz: float, limits: Limits) -> Vec3:
    """The thrust vector T z_b (NED, N) brought into the bounds, vertical first, as PX4's
    PositionControl bounds its thrust setpoint (mc_pos_control `_accelerationControl`,
    `_velocityControl`; `ControlMath::limitTilt`). In order, with h = |t_xy| (its direction
    kept throughout):

    1. upright: t_z >= min_thrust cos(max_tilt) (a thrust axis pointing sideways or up, a law
       asking to fall faster than gravity, is turned back to the floor of the bounds);
    2. tilt: h <= t_z tan(max_tilt);
    3. minimum thrust: |t| >= min_thrust, scaling t up (t is not 0 after step 1);
    4. maximum thrust, vertical priority with PX4's horizontal margin (MPC_THR_XY_MARG):
       t_z <= sqrt(max^2 - min(h, margin)^2), then h <= sqrt(max^2 - t_z^2).

    The identity on the bounds' set (tilt <= max, min <= |t| <= max) and continuous in t, so
    the setpoint is continuous across the bounds and wherever the law asks for."""
    t_min, t_max = limits.min_thrust_n, limits.max_thrust_n
    tan_tilt, cos_tilt = math.tan(limits.max_tilt_rad), math.cos(limits.max_tilt_rad)
    h = math.sqrt(tx * tx + ty * ty)
    vz = max(tz, t_min * cos_tilt)
    hh = min(h, vz * tan_tilt)
    n = math.sqrt(vz * vz + hh * hh)
    if n < t_min:
        vz, hh = vz * (t_min / n), hh * (t_min / n)
    margin = min(hh, limits.horizontal_margin_n)
    vz = min(vz, math.sqrt(max(t_max * t_max - margin * margin, 0.0)))
    hh = min(hh, math.sqrt(max(t_max * t_max - vz * vz, 0.0)))
    if hh == h:
        return tx, ty, vz
    k = hh / h
    return tx * k, ty * k, vz


def bounded_attitude_f(
    intent: ThrustIntent, limits: Limits, measured_q_ned_frd: QuatLike
) -> tuple[Quat, Vec3, float]:
    """(q_ned_frd, omega_ff_frd, thrust_n) of the bounded thrust vector on the reference
    heading. The rate feed-forward is the reference yaw rate about the world vertical
    (omega = R^T e3 psi'): at the bounds the law's roll/pitch feed-forward belonged to a thrust
    trajectory that is not flown, so it is dropped."""
    tx, ty, tz = intent.thrust_vec_ned_n
    bx, by, bz = bound_thrust_vector_f(tx, ty, tz, limits)
    thrust = math.sqrt(bx * bx + by * by + bz * bz)
    zx, zy, zz = (bx / thrust, by / thrust, bz / thrust) if thrust > 0.0 else (0.0, 0.0, 1.0)
    # gcs/sweep/laws/vmath.py's bounded_attitude is this on arrays, bit for bit on purpose
    # (tests/slow/test_sweep_equivalence.py: a clamped hop batched equals one by one)
    if intent.lee:
        R = attitude_projected_heading_f(zx, zy, zz, intent.yaw_rad)
        w, x, y, z = measured_q_ned_frd
        projected = (
            bx * (2.0 * (x * z + w * y))
            + by * (2.0 * (y * z - w * x))
            + bz * (1.0 - 2.0 * (x * x + y * y))
        )
        thrust = min(max(projected, limits.min_thrust_n), limits.max_thrust_n)
    else:
        R = attitude_from_thrust_axis_f(zx, zy, zz, intent.yaw_rad)
        thrust = min(max(thrust, limits.min_thrust_n), limits.max_thrust_n)  # rounding only
    r = intent.yaw_rate_rad_s
    return quat_from_rotmat_f(*R), (R[6] * r, R[7] * r, R[8] * r), thrust


def intent_of_attitude_f(q: Quat, thrust_n: float, omega: Vec3) -> ThrustIntent:
    """The intent a bare attitude setpoint implies (for callers that have no law's intent):
    its thrust (>= 0) along its body-down axis, the heading of its body x axis taken on the
    upright side (x_b = y_c x z_b flips with z_b, so an upside-down attitude from the
    flatness map keeps its heading) and its yaw-rate feed-forward."""
    w, x, y, z = q
    zx, zy, zz = 2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)
    xx, xy = 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z)
    side = -1.0 if zz < 0.0 else 1.0
    t = max(thrust_n, 0.0)
    return ThrustIntent((t * zx, t * zy, t * zz), math.atan2(side * xy, side * xx), omega[2])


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


def _finite_intent(intent: ThrustIntent) -> bool:
    """Every number of `intent` is finite (the rebuild divides by and scales with them)."""
    tx, ty, tz = intent.thrust_vec_ned_n
    fin = math.isfinite
    return fin(tx) and fin(ty) and fin(tz) and fin(intent.yaw_rad) and fin(intent.yaw_rate_rad_s)


@lru_cache(maxsize=64)
def _upright_cos(max_tilt_rad: float) -> float:
    """A body-down z component above which a unit quaternion's tilt is certainly within
    `max_tilt_rad` (+ validation's 1e-9): cos of the limit plus a margin of 1e-12, far above
    the rounding of acos and cos (~1e-16), so skipping the acos there changes no decision."""
    return math.cos(min(max_tilt_rad, math.pi)) + 1e-12


def validate_attitude_f(
    q: Sequence[float],
    omega: Sequence[float],
    thrust_n: float,
    limits: Limits,
    measured_q_ned_frd: QuatLike,
    intent: ThrustIntent | None = None,
) -> tuple[Quat, Vec3, float, list[str]]:
    """`validate_attitude` on plain floats: (q, omega_ff, thrust, reasons).

    Every input must be a Python float (or int), not a numpy scalar: the finite check on the
    sum and the squares below may overflow, which numpy scalars report as a RuntimeWarning
    (an error under the test suite's -W error). `finish_attitude`'s callers, the laws, pass
    floats (pinned by tests/unit/test_law_records.py); `validate_attitude` converts.

    Outside the tilt or thrust bounds the setpoint is rebuilt from `intent` (the law's thrust
    vector and reference heading; None: the one the setpoint implies, `intent_of_attitude_f`)
    by `bounded_attitude_f`."""
    reasons: list[str] = []
    w, x, y, z = q[0], q[1], q[2], q[3]
    p, r, yr = omega[0], omega[1], omega[2]
    fin = math.isfinite
    # a finite sum has finite terms (a NaN or an inf anywhere makes it NaN or inf); only a
    # non-finite sum, which finite terms can also give by overflowing, checks them one by one
    finite = fin(w + x + y + z + p + r + yr + thrust_n) or (
        fin(w) and fin(x) and fin(y) and fin(z) and fin(p) and fin(r) and fin(yr) and fin(thrust_n)
    )
    norm = math.sqrt(w * w + x * x + y * y + z * z) if finite else 0.0
    if norm == math.inf:
        # a finite component above ~1.3e154 overflows when squared: scale by the largest
        # first (only then, so every ordinary setpoint keeps its bits)
        big = max(abs(w), abs(x), abs(y), abs(z))
        norm = big * math.sqrt((w / big) ** 2 + (x / big) ** 2 + (y / big) ** 2 + (z / big) ** 2)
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
    # tilt_angle_rad((w, x, y, z)) > limit, written out (this runs every control step); the
    # acos only near the limit: above `_upright_cos` the tilt is clearly within it
    zz = 1.0 - 2.0 * (x * x + y * y)
    tilted = False
    if zz <= _upright_cos(limits.max_tilt_rad):
        tilt = math.acos(max(-1.0, min(1.0, zz)))
        tilted = tilt > limits.max_tilt_rad + 1e-9
    if tilted or thrust_n > limits.max_thrust_n or thrust_n < limits.min_thrust_n:
        if tilted:
            limit = math.degrees(limits.max_tilt_rad)
            reasons.append(f"tilt {math.degrees(tilt):.1f} deg > limit {limit:.1f} deg")
        _clamp_thrust(thrust_n, limits, reasons)  # the reason only: the bound is below
        if intent is not None and not _finite_intent(intent):
            # a law whose own thrust vector overflowed (huge gains or state): its setpoint is
            # finite and normalised by now, so rebuild from what that setpoint implies
            reasons.append("the law's thrust vector is not finite: rebuilt from its setpoint")
            intent = None
        if intent is None:
            intent = intent_of_attitude_f((w, x, y, z), thrust_n, (p, r, yr))
        (w, x, y, z), (p, r, yr), thrust_n = bounded_attitude_f(intent, limits, measured_q_ned_frd)
    rate = math.sqrt(p * p + r * r + yr * yr)
    if rate > limits.max_body_rate_rad_s:
        reasons.append(f"rate feed-forward {rate:.3g} rad/s > {limits.max_body_rate_rad_s:.3g}")
        k = limits.max_body_rate_rad_s / rate
        p, r, yr = p * k, r * k, yr * k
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
