"""Per-flight result columns, computed step by step on (N,) arrays (N = 1 for one flight).

Both engines feed the same accumulators with the same per-step data (`StepData`), so a column
means exactly the same thing, to the bit, whichever engine flew the flight. A metric is a class
in `METRICS`: it declares its columns, takes every control step of the vehicles still flying
and returns one value per vehicle and column at the end. A new column (issue 17's spectrum
share, say) is one more class appended to `METRICS`; no engine changes.

Columns (errors are |p - p_ref| at every control step, the reference taken at that instant):
- err_truth_{rms,max,final}_m: the true position against the reference (what the vehicle did);
- err_est_{rms,max,final}_m: what the law saw (noisy, delayed, extrapolated) against it;
- completed: every value finite and the true error never above `fail_error_m`;
- peak_tilt_deg: largest true tilt; thrust_sat_s: seconds the law asked for more than the
  maximum or less than the minimum collective thrust (before validation clamped it);
- thrust_tv_per_s, attitude_tv_rad_per_s, high_freq_share: the setpoint smoothness of
  `gcs.smoothness` (issue 17; the one definition every report uses), on the validated thrust
  setpoint / nominal F_max and the attitude setpoint of the flight's steps: total variation of
  the thrust per second, total rotation of the attitude setpoint per second (attitude laws; NaN
  for torque laws), share of the signal power above 10 Hz (thrust and attitude; thrust alone
  for torque laws);
- tv_torque_per_s: total variation per second of the torque setpoint / max torque, summed over
  the axes (torque laws; NaN for attitude laws);
- clamped_steps: control steps where validation changed the setpoint.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import numpy as np

from gcs.smoothness import smoothness

FloatArray = np.ndarray[Any, np.dtype[np.float64]]
BoolArray = np.ndarray[Any, np.dtype[np.bool_]]


@dataclass(frozen=True, eq=False)
class MetricContext:
    """What the accumulators need to know about the vehicles of one batch (one law)."""

    n: int
    dt_s: float
    output_kind: str
    max_thrust_n: FloatArray  # (N,) the law's validation limits
    min_thrust_n: FloatArray
    max_collective_thrust_n: float  # nominal F_max (normalises the thrust setpoint)
    max_torque_frd_nm: FloatArray  # (3,)
    fail_error_m: float
    n_steps: int  # control steps of the longest flight (the smoothness buffers' length)


@dataclass(frozen=True, eq=False)
class StepData:
    """One control step of N vehicles (rows of inactive vehicles are ignored)."""

    t_s: float
    active: BoolArray  # (N,)
    truth_pos_ned_m: FloatArray  # (N, 3)
    truth_q_ned_frd: FloatArray  # (N, 4)
    est_pos_ned_m: FloatArray  # (N, 3)
    ref_pos_ned_m: FloatArray  # (N, 3)
    thrust_n: FloatArray  # (N,) validated
    raw_thrust_n: FloatArray  # (N,)
    q_sp_ned_frd: FloatArray  # (N, 4), NaN for torque laws
    torque_frd_nm: FloatArray  # (N, 3), NaN for attitude laws
    clamped: BoolArray  # (N,)


class Metric(Protocol):
    """One family of columns."""

    columns: ClassVar[tuple[tuple[str, str, str], ...]]  # (name, unit, description)

    def __init__(self, ctx: MetricContext) -> None: ...

    def update(self, d: StepData) -> None: ...

    def finish(self) -> dict[str, FloatArray]: ...


def _norm3(v: FloatArray) -> FloatArray:
    out: FloatArray = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2])
    return out


class _ErrorStats:
    """RMS, max and final of |pos - ref| over the active steps."""

    which: ClassVar[str]

    def __init__(self, ctx: MetricContext) -> None:
        self.sumsq = np.zeros(ctx.n)
        self.count = np.zeros(ctx.n)
        self.max = np.zeros(ctx.n)
        self.final = np.full(ctx.n, np.nan)

    def _pos(self, d: StepData) -> FloatArray:
        raise NotImplementedError

    def update(self, d: StepData) -> None:
        e = _norm3(self._pos(d) - d.ref_pos_ned_m)
        a = d.active
        self.sumsq = np.where(a, self.sumsq + e * e, self.sumsq)
        self.count = self.count + a
        bigger = (e > self.max) | np.isnan(e)
        self.max = np.where(a & bigger, e, self.max)
        self.final = np.where(a, e, self.final)

    def finish(self) -> dict[str, FloatArray]:
        w = self.which
        with np.errstate(invalid="ignore", divide="ignore"):
            rms = np.sqrt(self.sumsq / self.count)
        return {f"err_{w}_rms_m": rms, f"err_{w}_max_m": self.max, f"err_{w}_final_m": self.final}


class TruthError(_ErrorStats):
    which = "truth"
    columns: ClassVar[tuple[tuple[str, str, str], ...]] = (
        ("err_truth_rms_m", "m", "RMS of the true position error"),
        ("err_truth_max_m", "m", "largest true position error"),
        ("err_truth_final_m", "m", "true position error at the last step"),
    )

    def _pos(self, d: StepData) -> FloatArray:
        return d.truth_pos_ned_m


class EstimateError(_ErrorStats):
    which = "est"
    columns: ClassVar[tuple[tuple[str, str, str], ...]] = (
        ("err_est_rms_m", "m", "RMS of the error the law saw (estimate vs reference)"),
        ("err_est_max_m", "m", "largest error the law saw"),
        ("err_est_final_m", "m", "error the law saw at the last step"),
    )

    def _pos(self, d: StepData) -> FloatArray:
        return d.est_pos_ned_m


class Completion:
    """Finite everywhere and the true error never above the failure threshold."""

    columns: ClassVar[tuple[tuple[str, str, str], ...]] = (
        ("completed", "", "1 = flew the mission (finite, true error <= fail_error_m)"),
    )

    def __init__(self, ctx: MetricContext) -> None:
        self.ok = np.ones(ctx.n, dtype=bool)
        self.limit = ctx.fail_error_m

    def update(self, d: StepData) -> None:
        e = _norm3(d.truth_pos_ned_m - d.ref_pos_ned_m)
        good = (e <= self.limit) & np.isfinite(d.raw_thrust_n)
        self.ok &= good | ~d.active

    def finish(self) -> dict[str, FloatArray]:
        return {"completed": self.ok.astype(float)}


class TiltAndSaturation:
    """Peak true tilt, seconds of thrust demand outside the limits, clamped steps."""

    columns: ClassVar[tuple[tuple[str, str, str], ...]] = (
        ("peak_tilt_deg", "deg", "largest true tilt"),
        ("thrust_sat_s", "s", "time the law asked for thrust beyond its limits"),
        ("clamped_steps", "", "steps where validation changed the setpoint"),
    )

    def __init__(self, ctx: MetricContext) -> None:
        self.ctx = ctx
        self.tilt = np.zeros(ctx.n)
        self.sat = np.zeros(ctx.n)
        self.clamped = np.zeros(ctx.n)

    def update(self, d: StepData) -> None:
        q = d.truth_q_ned_frd
        c = np.clip(1.0 - 2.0 * (q[:, 1] * q[:, 1] + q[:, 2] * q[:, 2]), -1.0, 1.0)
        tilt = np.degrees(np.arccos(c))
        a = d.active
        self.tilt = np.where(a & ((tilt > self.tilt) | np.isnan(tilt)), tilt, self.tilt)
        over = (d.raw_thrust_n > self.ctx.max_thrust_n) | (d.raw_thrust_n < self.ctx.min_thrust_n)
        self.sat = np.where(a & over, self.sat + self.ctx.dt_s, self.sat)
        self.clamped = self.clamped + (a & d.clamped)

    def finish(self) -> dict[str, FloatArray]:
        return {"peak_tilt_deg": self.tilt, "thrust_sat_s": self.sat, "clamped_steps": self.clamped}


class SetpointSmoothness:
    """`gcs.smoothness.smoothness` of each flight's setpoint stream: the normalised thrust and
    the attitude setpoints are kept for every step (one (steps, N) buffer per batch; the
    figures need the whole stream) and measured per flight at the end."""

    columns: ClassVar[tuple[tuple[str, str, str], ...]] = (
        ("thrust_tv_per_s", "1/s", "total variation per second of thrust / F_max"),
        ("attitude_tv_rad_per_s", "rad/s", "total rotation per second of the attitude setpoint"),
        ("high_freq_share", "", "share of the setpoints' signal power above 10 Hz"),
    )

    def __init__(self, ctx: MetricContext) -> None:
        self.ctx = ctx
        steps = ctx.n_steps
        self.k = 0
        self.t = np.zeros(steps)
        self.active = np.zeros((steps, ctx.n), dtype=bool)
        self.thrust = np.zeros((steps, ctx.n))
        self.q = np.zeros((steps, ctx.n, 4)) if ctx.output_kind == "attitude" else None

    def update(self, d: StepData) -> None:
        k = self.k
        if k >= self.ctx.n_steps:
            raise ValueError(f"SetpointSmoothness: more than n_steps = {self.ctx.n_steps} steps")
        self.t[k] = d.t_s
        self.active[k] = d.active
        self.thrust[k] = d.thrust_n / self.ctx.max_collective_thrust_n
        if self.q is not None:
            self.q[k] = d.q_sp_ned_frd
        self.k = k + 1

    def finish(self) -> dict[str, FloatArray]:
        n = self.ctx.n
        out = {name: np.full(n, np.nan) for name, _, _ in self.columns}
        k = self.k
        for i in range(n):
            on = self.active[:k, i]
            q = None if self.q is None else self.q[:k, i][on]
            s = smoothness(self.t[:k][on], self.thrust[:k, i][on], q)
            out["thrust_tv_per_s"][i] = s.thrust_tv_per_s
            out["attitude_tv_rad_per_s"][i] = s.attitude_tv_rad_per_s
            out["high_freq_share"][i] = s.high_freq_share
        return out


class TorqueVariation:
    """Total variation per second of the torque setpoint / max torque (torque laws)."""

    columns: ClassVar[tuple[tuple[str, str, str], ...]] = (
        ("tv_torque_per_s", "1/s", "total variation per second of torque / max torque"),
    )

    def __init__(self, ctx: MetricContext) -> None:
        self.ctx = ctx
        n = ctx.n
        self.torque = np.zeros(n)
        self.t_first = np.full(n, np.nan)
        self.t_last = np.full(n, np.nan)
        self.prev: StepData | None = None

    def update(self, d: StepData) -> None:
        if self.ctx.output_kind != "torque":
            return
        a = d.active
        self.t_first = np.where(a & np.isnan(self.t_first), d.t_s, self.t_first)
        self.t_last = np.where(a, d.t_s, self.t_last)
        p = self.prev
        self.prev = d
        if p is None:
            return
        a = a & p.active
        dt = np.abs(d.torque_frd_nm - p.torque_frd_nm) / self.ctx.max_torque_frd_nm
        self.torque = np.where(a, self.torque + dt[:, 0] + dt[:, 1] + dt[:, 2], self.torque)

    def finish(self) -> dict[str, FloatArray]:
        if self.ctx.output_kind != "torque":
            return {"tv_torque_per_s": np.full(self.ctx.n, np.nan)}
        span = self.t_last - self.t_first
        span = np.where(span > 0.0, span, 1.0)
        return {"tv_torque_per_s": self.torque / span}


METRICS: list[type[Metric]] = [
    TruthError,
    EstimateError,
    Completion,
    TiltAndSaturation,
    SetpointSmoothness,
    TorqueVariation,
]
"""Every metric, in column order (append here to add columns)."""


def metric_columns() -> list[str]:
    return [name for m in METRICS for name, _, _ in m.columns]


class MetricSet:
    """All registered metrics for one batch."""

    def __init__(self, ctx: MetricContext) -> None:
        self.metrics = [m(ctx) for m in METRICS]

    def update(self, d: StepData) -> None:
        for m in self.metrics:
            m.update(d)

    def finish(self) -> dict[str, FloatArray]:
        out: dict[str, FloatArray] = {}
        for m in self.metrics:
            out.update(m.finish())
        return out
