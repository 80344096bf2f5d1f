"""Setpoint smoothness: how much a controller makes the vehicle's actuators work (issue 17).

Sliding-mode laws turn measurement noise into chattering, which motors and batteries pay for.
Three figures, computed the same way for every report (`gcs fly` summary, `gcs replay`,
`gcs paper`, `gcs sweep`), on setpoints sampled at (nearly) uniform steps:

- `thrust_tv_per_s`: total variation of the normalised thrust command per second,
  sum |t[k+1] - t[k]| / duration (1/s). A sine of amplitude A and frequency f gives 4 A f;
  white noise of standard deviation sigma sampled at fs gives fs * 2 sigma / sqrt(pi).
- `attitude_tv_rad_per_s`: total rotation of the attitude setpoint per second,
  sum angle(q[k] -> q[k+1]) / duration, with angle = 2 acos(|<q[k], q[k+1]>|) (rad/s): the
  geodesic distance, independent of the parametrisation and of the quaternion's sign.
- `high_freq_share`: the share of the setpoints' signal power above `cutoff_hz` (10 Hz by
  default): over the normalised thrust and the attitude setpoint's rotation vector relative to
  its chordal mean, each detrended (least-squares line removed), periodogram power in bins
  above the cutoff divided by the power in all bins above DC. 0 for a slow manoeuvre, about
  (fs/2 - cutoff)/(fs/2) for white noise.

Pure: arrays in, numbers out; no clock, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

DEFAULT_CUTOFF_HZ = 10.0


@dataclass(frozen=True)
class Smoothness:
    """The three smoothness figures of one setpoint stream (NaN where not measurable)."""

    thrust_tv_per_s: float
    attitude_tv_rad_per_s: float
    high_freq_share: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)  # every field, in order


NOT_MEASURED = Smoothness(math.nan, math.nan, math.nan)


def total_variation_per_s(t_s: ArrayLike, x: ArrayLike) -> float:
    """sum |x[k+1] - x[k]| / (t[-1] - t[0]); NaN with fewer than two samples or no duration."""
    t = np.asarray(t_s, dtype=float)
    v = np.asarray(x, dtype=float)
    if t.size < 2 or v.shape[0] != t.size:
        return math.nan
    duration = float(t[-1] - t[0])
    if not duration > 0.0:
        return math.nan
    dv = np.abs(np.diff(v, axis=0))
    return float(np.sum(dv) / duration)


def rotation_steps_rad(q_ned_frd: ArrayLike) -> FloatArray:
    """Angle (rad) of each rotation q[k] -> q[k+1] of an (n, 4) quaternion sequence."""
    q = np.asarray(q_ned_frd, dtype=float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    dots = np.abs(np.sum(q[1:] * q[:-1], axis=1))
    out: FloatArray = 2.0 * np.arccos(np.clip(dots, -1.0, 1.0))
    return out


def attitude_tv_rad_per_s(t_s: ArrayLike, q_ned_frd: ArrayLike) -> float:
    """Total rotation of an attitude sequence per second (rad/s)."""
    t = np.asarray(t_s, dtype=float)
    q = np.asarray(q_ned_frd, dtype=float)
    if t.size < 2 or q.shape != (t.size, 4):
        return math.nan
    duration = float(t[-1] - t[0])
    if not duration > 0.0:
        return math.nan
    return float(np.sum(rotation_steps_rad(q)) / duration)


def _rotation_vectors(q_ned_frd: FloatArray) -> FloatArray:
    """Rotation vectors (n, 3) of each q relative to the sequence's chordal mean attitude."""
    q = q_ned_frd / np.linalg.norm(q_ned_frd, axis=1, keepdims=True)
    # Sign-align to the first sample so the chordal mean is well defined (q and -q agree).
    q = q * np.where(np.sum(q * q[0], axis=1) < 0.0, -1.0, 1.0)[:, None]
    mean = q.mean(axis=0)
    mean = mean / np.linalg.norm(mean)
    # delta = conj(mean) * q
    w0, x0, y0, z0 = mean
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    dw = w0 * w + x0 * x + y0 * y + z0 * z
    dx = w0 * x - x0 * w - y0 * z + z0 * y
    dy = w0 * y + x0 * z - y0 * w - z0 * x
    dz = w0 * z - x0 * y + y0 * x - z0 * w
    vec = np.column_stack((dx, dy, dz))
    sin_half = np.linalg.norm(vec, axis=1)
    angle = 2.0 * np.arctan2(sin_half, dw)
    scale = np.where(sin_half > 1e-12, angle / np.maximum(sin_half, 1e-300), 2.0)
    out: FloatArray = vec * scale[:, None]
    return out


def _detrended(t: FloatArray, x: FloatArray) -> FloatArray:
    """x (n, k) minus its least-squares straight line in t, per column."""
    a = np.column_stack((np.ones_like(t), t - t.mean()))
    coef, *_ = np.linalg.lstsq(a, x, rcond=None)
    out: FloatArray = x - a @ coef
    return out


def high_frequency_share(
    t_s: ArrayLike, channels: ArrayLike, cutoff_hz: float = DEFAULT_CUTOFF_HZ
) -> float:
    """Share of the (detrended) signal power above `cutoff_hz`, over all channels together.

    `channels` is (n,) or (n, k), sampled at the times `t_s` (assumed uniform: the median step
    sets the frequency axis). NaN for fewer than 8 samples, a cutoff at or above Nyquist, or a
    signal with no power at all (a constant)."""
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(channels, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if t.size < 8 or x.shape[0] != t.size:
        return math.nan
    dt = float(np.median(np.diff(t)))
    if not dt > 0.0:
        return math.nan
    fs = 1.0 / dt
    if cutoff_hz >= fs / 2.0:
        return math.nan
    residual = _detrended(t, x)
    # A constant (or a straight line) leaves only rounding residue: no power to share.
    if float(np.max(np.abs(residual))) <= 1e-12 * (1.0 + float(np.max(np.abs(x)))):
        return math.nan
    spec = np.abs(np.fft.rfft(residual, axis=0)) ** 2
    freqs = np.fft.rfftfreq(t.size, dt)
    total = float(np.sum(spec[1:]))
    return float(np.sum(spec[freqs > cutoff_hz]) / total)


def smoothness(
    t_s: ArrayLike,
    thrust_norm: ArrayLike,
    q_ned_frd: ArrayLike | None = None,
    cutoff_hz: float = DEFAULT_CUTOFF_HZ,
) -> Smoothness:
    """The three figures for a setpoint stream: times, normalised thrust, attitude setpoints
    (None for torque-level laws: attitude figures are NaN and the share is the thrust's)."""
    t = np.asarray(t_s, dtype=float)
    thrust = np.asarray(thrust_norm, dtype=float)
    if t.size < 2:
        return NOT_MEASURED
    thrust_tv = total_variation_per_s(t, thrust)
    if q_ned_frd is None:
        return Smoothness(thrust_tv, math.nan, high_frequency_share(t, thrust, cutoff_hz))
    q = np.asarray(q_ned_frd, dtype=float)
    att_tv = attitude_tv_rad_per_s(t, q)
    channels = np.column_stack((thrust, _rotation_vectors(q)))
    return Smoothness(thrust_tv, att_tv, high_frequency_share(t, channels, cutoff_hz))
