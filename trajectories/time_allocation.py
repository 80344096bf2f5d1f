"""Segment durations from velocity/acceleration limits, and rescaling time until feasible."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from trajectories.feasibility import (
    FeasibilityLimits,
    FeasibilityReport,
    check_feasibility,
    time_scale_needed,
)
from trajectories.flat_output import FloatArray, Trajectory

TrajT = TypeVar("TrajT", bound=Trajectory)


def allocate_durations(
    waypoints_ned_m: ArrayLike,
    max_speed_m_s: float,
    max_acc_m_s2: float,
    *,
    min_duration_s: float = 0.1,
) -> FloatArray:
    """Rest-to-rest trapezoidal-profile time for each segment's straight-line distance.

    A segment of length d takes `2 sqrt(d / a)` if it never reaches the speed limit
    (d < v^2 / a), else `d / v + v / a`. Smooth polynomials through the waypoints then have
    roughly the limited speed; `rescale_until_feasible` fixes what the estimate misses.
    """
    if not (max_speed_m_s > 0.0 and max_acc_m_s2 > 0.0):
        raise ValueError("speed and acceleration limits must be positive")
    wp = np.asarray(waypoints_ned_m, dtype=float)
    d = np.linalg.norm(np.diff(wp, axis=0), axis=1)
    v, a = float(max_speed_m_s), float(max_acc_m_s2)
    t = np.where(d < v * v / a, 2.0 * np.sqrt(d / a), d / v + v / a)
    out: FloatArray = np.maximum(t, min_duration_s)
    return out


@dataclass(frozen=True)
class RescaleResult(Generic[TrajT]):
    """The last trajectory tried, its durations and report, and how many rescalings it took."""

    trajectory: TrajT
    durations_s: FloatArray
    report: FeasibilityReport
    iterations: int


def rescale_until_feasible(
    build: Callable[[FloatArray], TrajT],
    durations_s: ArrayLike,
    limits: FeasibilityLimits,
    *,
    max_iterations: int = 20,
    margin: float = 1.05,
    n_samples: int | None = None,
) -> RescaleResult[TrajT]:
    """Stretch all durations uniformly until `build(durations)` passes every limit.

    Each step multiplies the durations by the estimated needed factor times `margin` (at least
    `margin`). Stops after `max_iterations`: then the result's report is still infeasible
    (some limits, such as hover thrust above the maximum, cannot be fixed by slowing down).
    """
    T = np.asarray(durations_s, dtype=float).copy()
    traj = build(T)
    report = check_feasibility(traj, limits, n_samples)
    it = 0
    while not report.feasible and it < max_iterations:
        factor = max(time_scale_needed(report, limits), 1.0) * margin
        T = T * factor
        traj = build(T)
        report = check_feasibility(traj, limits, n_samples)
        it += 1
    return RescaleResult(traj, T, report, it)
