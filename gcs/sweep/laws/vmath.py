"""The scalar laws' float maths (`gcs.flatness`, `gcs.laws.validation`, `flightdefs.rotations`)
written on (N,) numpy arrays, one array per scalar, operation for operation in the same order,
so that each vehicle's numbers match the scalar code's (to the last bit where numpy's and
math's elementary functions agree, within a few ulps where they do not).

Branches become `np.where` over both sides: call these inside `np.errstate(all="ignore")`, as
the engine does, since the side not taken may divide by zero or take the root of a negative.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

A = np.ndarray[Any, np.dtype[np.float64]]
B = np.ndarray[Any, np.dtype[np.bool_]]
Q = tuple[A, A, A, A]
V3 = tuple[A, A, A]
M9 = tuple[A, A, A, A, A, A, A, A, A]

_MIN_SPECIFIC_THRUST = 1e-6


def quat_normalize(w: A, x: A, y: A, z: A) -> Q:
    """`quat_normalize_f` (no error on a zero quaternion: the callers never pass one)."""
    n = np.sqrt(w * w + x * x + y * y + z * z)
    n = np.where(w < 0.0, -n, n)
    return (w / n, x / n, y / n, z / n)


def quat_from_rotmat(m00: A, m01: A, m02: A, m10: A, m11: A, m12: A, m20: A, m21: A, m22: A) -> Q:
    """`quat_from_rotmat_f`: Shepperd's four branches, chosen per vehicle."""
    trace = m00 + m11 + m22
    b0 = trace > 0.0
    b1 = ~b0 & (m00 > m11) & (m00 > m22)
    b2 = ~b0 & ~b1 & (m11 > m22)
    s0 = 2.0 * np.sqrt(1.0 + trace)
    s1 = 2.0 * np.sqrt(1.0 + m00 - m11 - m22)
    s2 = 2.0 * np.sqrt(1.0 + m11 - m00 - m22)
    s3 = 2.0 * np.sqrt(1.0 + m22 - m00 - m11)
    s = np.where(b0, s0, np.where(b1, s1, np.where(b2, s2, s3)))
    a, b_, c = m21 - m12, m02 - m20, m10 - m01
    d, e, f = m01 + m10, m02 + m20, m12 + m21
    q = 0.25 * s
    w = np.where(b0, q, np.where(b1, a / s, np.where(b2, b_ / s, c / s)))
    x = np.where(b0, a / s, np.where(b1, q, np.where(b2, d / s, e / s)))
    y = np.where(b0, b_ / s, np.where(b1, d / s, np.where(b2, q, f / s)))
    z = np.where(b0, c / s, np.where(b1, e / s, np.where(b2, f / s, q)))
    return quat_normalize(w, x, y, z)


def euler_from_quat(w: A, x: A, y: A, z: A) -> V3:
    """`euler_from_quat`: (roll, pitch, yaw), ZYX."""
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def yaw_of(w: A, x: A, y: A, z: A) -> A:
    out: A = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return out


def tilt_angle(x: A, y: A) -> A:
    """`tilt_angle_rad` from the quaternion's x, y."""
    out: A = np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0))
    return out


def thrust_direction(ax: A, ay: A, az: A, g: float) -> tuple[V3, A]:
    """`thrust_direction_f`: body down axis and specific thrust (upright, 0 in free fall)."""
    fx, fy, fz = -ax, -ay, g - az
    c = np.sqrt(fx * fx + fy * fy + fz * fz)
    free = ~np.isfinite(c) | (c < _MIN_SPECIFIC_THRUST)
    zero = np.zeros_like(c)
    return (
        np.where(free, zero, fx / c),
        np.where(free, zero, fy / c),
        np.where(free, zero + 1.0, fz / c),
    ), np.where(free, zero, c)


def attitude_from_thrust_axis(zx: A, zy: A, zz: A, yaw: A) -> M9:
    """`attitude_from_thrust_axis_f`: R_ned_frd row by row."""
    sy, cy = np.sin(yaw), np.cos(yaw)
    xx, xy, xz = cy * zz, sy * zz, -sy * zy - cy * zx
    n = np.sqrt(xx * xx + xy * xy + xz * xz)
    vert = n < 1e-9
    if np.any(vert):
        d = cy * zx + sy * zy
        xx = np.where(vert, cy - zx * d, xx)
        xy = np.where(vert, sy - zy * d, xy)
        xz = np.where(vert, -zz * d, xz)
        n = np.where(vert, np.sqrt(xx * xx + xy * xy + xz * xz), n)
    xx, xy, xz = xx / n, xy / n, xz / n
    yx, yy, yz = zy * xz - zz * xy, zz * xx - zx * xz, zx * xy - zy * xx
    return (xx, yx, zx, xy, yy, zy, xz, yz, zz)


def flat_attitude(
    acc: V3, jerk: V3, yaw: A, yaw_rate: A, mass: float | A, g: float
) -> tuple[A, Q, V3]:
    """`flat_attitude_f`: (thrust, q_ned_frd, omega_frd) of the flatness map."""
    (zx, zy, zz), c = thrust_direction(acc[0], acc[1], acc[2], g)
    R = attitude_from_thrust_axis(zx, zy, zz, yaw)
    q = quat_from_rotmat(*R)
    xbx, ybx, _, xby, yby, _, xbz, ybz, _ = R
    f1x, f1y, f1z = -jerk[0], -jerk[1], -jerk[2]
    c1 = zx * f1x + zy * f1y + zz * f1z
    z1x, z1y, z1z = (f1x - zx * c1) / c, (f1y - zy * c1) / c, (f1z - zz * c1) / c
    roll, pitch, _ = euler_from_quat(*q)
    sr, cr = np.sin(roll), np.cos(roll)
    cp = np.cos(pitch)
    wx = -(ybx * z1x + yby * z1y + ybz * z1z)
    wy = xbx * z1x + xby * z1y + xbz * z1z
    th1 = (wy - yaw_rate * cp * sr) / cr
    wz = -th1 * sr + yaw_rate * cp * cr
    free = c <= 0.0
    zero = np.zeros_like(c)
    omega = (np.where(free, zero, wx), np.where(free, zero, wy), np.where(free, zero, wz))
    return mass * c, q, omega


@dataclass(frozen=True, eq=False)
class BatchLimits:
    """`gcs.laws.validation.Limits` of every vehicle, as (N,) arrays."""

    min_thrust_n: A
    max_thrust_n: A
    hover_thrust_n: A
    max_tilt_rad: A
    max_body_rate_rad_s: A
    max_torque_frd_nm: tuple[A, A, A]
    horizontal_margin_n: A
    tan_tilt: A  # math.tan / math.cos of max_tilt_rad per vehicle, as the scalar code takes them
    cos_tilt: A

    @staticmethod
    def stack(limits: list[Any]) -> BatchLimits:
        def col(name: str) -> A:
            return np.array([getattr(lim, name) for lim in limits], dtype=float)

        tq = np.array([lim.max_torque_frd_nm for lim in limits], dtype=float)
        return BatchLimits(
            col("min_thrust_n"),
            col("max_thrust_n"),
            col("hover_thrust_n"),
            col("max_tilt_rad"),
            col("max_body_rate_rad_s"),
            (tq[:, 0], tq[:, 1], tq[:, 2]),
            col("horizontal_margin_n"),
            np.array([math.tan(lim.max_tilt_rad) for lim in limits], dtype=float),
            np.array([math.cos(lim.max_tilt_rad) for lim in limits], dtype=float),
        )


def _level(mq: Q) -> Q:
    yaw = yaw_of(*mq)
    z = np.zeros_like(yaw)
    return quat_from_rotmat(*attitude_from_thrust_axis(z, z, z + 1.0, yaw))


@dataclass(frozen=True, eq=False)
class BatchIntent:
    """`gcs.laws.validation.ThrustIntent` of N vehicles: the thrust vector T z_b (NED, N) the
    law asked for, the reference heading and its rate; `lee` (one per law) selects se3's
    heading projection and measured-axis thrust."""

    thrust_vec_ned_n: V3
    yaw_rad: A
    yaw_rate_rad_s: A
    lee: bool = False


def bound_thrust_vector(tx: A, ty: A, tz: A, lim: BatchLimits) -> V3:
    """`bound_thrust_vector_f`: vertical first, then tilt, minimum and maximum thrust."""
    t_min, t_max = lim.min_thrust_n, lim.max_thrust_n
    h = np.sqrt(tx * tx + ty * ty)
    vz = np.maximum(tz, t_min * lim.cos_tilt)
    hh = np.minimum(h, vz * lim.tan_tilt)
    n = np.sqrt(vz * vz + hh * hh)
    low = n < t_min
    vz = np.where(low, vz * (t_min / n), vz)
    hh = np.where(low, hh * (t_min / n), hh)
    margin = np.minimum(hh, lim.horizontal_margin_n)
    vz = np.minimum(vz, np.sqrt(np.maximum(t_max * t_max - margin * margin, 0.0)))
    hh = np.minimum(hh, np.sqrt(np.maximum(t_max * t_max - vz * vz, 0.0)))
    same = hh == h
    k = hh / h
    return np.where(same, tx, tx * k), np.where(same, ty, ty * k), vz


def attitude_projected_heading(b3x: A, b3y: A, b3z: A, yaw: A) -> M9:
    """`attitude_projected_heading_f`: Lee et al.'s heading construction, row by row."""
    c, s = np.cos(yaw), np.sin(yaw)
    b2x, b2y, b2z = -b3z * s, b3z * c, b3x * s - b3y * c
    nb = np.maximum(np.sqrt(b2x * b2x + b2y * b2y + b2z * b2z), 1e-9)
    b2x, b2y, b2z = b2x / nb, b2y / nb, b2z / nb
    b1x, b1y, b1z = b2y * b3z - b2z * b3y, b2z * b3x - b2x * b3z, b2x * b3y - b2y * b3x
    return (b1x, b2x, b3x, b1y, b2y, b3y, b1z, b2z, b3z)


def bounded_attitude(intent: BatchIntent, lim: BatchLimits, mq: Q) -> tuple[Q, V3, A]:
    """`bounded_attitude_f`: (q, omega_ff, thrust) of the bounded thrust vector on the
    reference heading, the rate feed-forward the yaw rate about the world vertical."""
    bx, by, bz = bound_thrust_vector(*intent.thrust_vec_ned_n, lim)
    thrust = np.sqrt(bx * bx + by * by + bz * bz)
    pos = thrust > 0.0
    zx = np.where(pos, bx / thrust, 0.0)
    zy = np.where(pos, by / thrust, 0.0)
    zz = np.where(pos, bz / thrust, 1.0)
    # gcs/laws/validation.py's bounded_attitude_f on arrays, bit for bit on purpose
    # (tests/slow/test_sweep_equivalence.py: a clamped hop batched equals one by one)
    if intent.lee:
        R = attitude_projected_heading(zx, zy, zz, intent.yaw_rad)
        w, x, y, z = mq
        thrust = (
            bx * (2.0 * (x * z + w * y))
            + by * (2.0 * (y * z - w * x))
            + bz * (1.0 - 2.0 * (x * x + y * y))
        )
    else:
        R = attitude_from_thrust_axis(zx, zy, zz, intent.yaw_rad)
    thrust = np.minimum(np.maximum(thrust, lim.min_thrust_n), lim.max_thrust_n)
    r = intent.yaw_rate_rad_s
    return quat_from_rotmat(*R), (R[6] * r, R[7] * r, R[8] * r), thrust


def _clamp_thrust(t: A, lim: BatchLimits) -> tuple[A, B]:
    hi, lo = t > lim.max_thrust_n, t < lim.min_thrust_n
    out = np.where(hi, lim.max_thrust_n, np.where(lo, lim.min_thrust_n, t))
    return out, hi | lo


def validate_attitude(
    q: Q, omega: V3, thrust: A, lim: BatchLimits, mq: Q, intent: BatchIntent
) -> tuple[Q, V3, A, B]:
    """`validate_attitude_f`: (q, omega_ff, thrust, clamped); a setpoint outside the tilt or
    thrust bounds is rebuilt from the law's `intent` (`bounded_attitude`), as the scalar one."""
    w, x, y, z = q
    p, r, yr = omega
    finite = (
        np.isfinite(w)
        & np.isfinite(x)
        & np.isfinite(y)
        & np.isfinite(z)
        & np.isfinite(p)
        & np.isfinite(r)
        & np.isfinite(yr)
        & np.isfinite(thrust)
    )
    norm = np.where(finite, np.sqrt(w * w + x * x + y * y + z * z), 0.0)
    bad = norm < 1e-9
    clamped = bad | (np.abs(norm - 1.0) > 1e-6)
    norm = np.where(w < 0.0, -norm, norm)
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    tilt = tilt_angle(x, y)
    out = (tilt > lim.max_tilt_rad + 1e-9) | (thrust > lim.max_thrust_n)
    out = (out | (thrust < lim.min_thrust_n)) & ~bad
    clamped |= out
    if np.any(out):
        bq, bw, bt = bounded_attitude(intent, lim, mq)
        (w, x, y, z), (p, r, yr) = _where(out, bq, (w, x, y, z)), _where(out, bw, (p, r, yr))
        thrust = np.where(out, bt, thrust)
    rate = np.sqrt(p * p + r * r + yr * yr)
    fast = rate > lim.max_body_rate_rad_s
    clamped |= fast
    k = np.where(fast, lim.max_body_rate_rad_s / rate, 1.0)
    p, r, yr = np.where(fast, p * k, p), np.where(fast, r * k, r), np.where(fast, yr * k, yr)
    if np.any(bad):
        zero = np.zeros_like(w)
        (w, x, y, z), (p, r, yr) = (
            _where(bad, _level(mq), (w, x, y, z)),
            _where(bad, (zero, zero, zero), (p, r, yr)),
        )
        thrust = np.where(bad, lim.hover_thrust_n, thrust)
    return (w, x, y, z), (p, r, yr), thrust, clamped


def _where(cond: B, new: tuple[A, ...], old: tuple[A, ...]) -> tuple[A, ...]:
    """`np.where(cond, n, o)` for each component pair of two vectors (q or rates)."""
    return tuple(np.where(cond, n, o) for n, o in zip(new, old, strict=True))


def validate_torque(thrust: A, torque: V3, lim: BatchLimits, mq: Q) -> tuple[A, V3, B]:
    """`validate_torque_f`: (thrust, torque, clamped)."""
    tx, ty, tz = torque
    finite = np.isfinite(tx) & np.isfinite(ty) & np.isfinite(tz) & np.isfinite(thrust)
    lx, ly, lz = lim.max_torque_frd_nm
    cx = np.minimum(np.maximum(tx, -lx), lx)
    cy = np.minimum(np.maximum(ty, -ly), ly)
    cz = np.minimum(np.maximum(tz, -lz), lz)
    clamped = (cx != tx) | (cy != ty) | (cz != tz)
    thrust_c, hit = _clamp_thrust(thrust, lim)
    clamped |= hit | (tilt_angle(mq[1], mq[2]) > lim.max_tilt_rad)
    zero = np.zeros_like(tx)
    bad = ~finite
    out = (np.where(bad, zero, cx), np.where(bad, zero, cy), np.where(bad, zero, cz))
    return np.where(bad, lim.hover_thrust_n, thrust_c), out, clamped | bad
