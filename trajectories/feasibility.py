"""Dynamic feasibility of a flat-output trajectory over its whole duration (not only at knots).

Flatness relations (NED, z down, g > 0 along +z): the thrust force the rotors must produce is
`f = m (a - g e_down)` (pointing up, along body -z), so the collective thrust is
`T = m |g e_down - a|`, the body z axis (down) is `z_b = (g e_down - a) / |g e_down - a|` and
the tilt is `acos(z_b . e_down)`. Differentiating `T z_b = m (g e_down - a)` gives the body
rate perpendicular to z_b from the jerk, `|omega_perp| = |z_b x j| / |g e_down - a|`, and the
yaw rate contributes `psi' (z_b . e_down)` along z_b.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from trajectories.flat_output import FlatOutputBatch, FloatArray, Trajectory

_EPS = 1e-9


@dataclass(frozen=True)
class FeasibilityLimits:
    """What the vehicle can do. Speed and acceleration limits are optional (None = unchecked)."""

    mass_kg: float
    gravity_m_s2: float
    max_thrust_n: float
    max_tilt_deg: float
    max_body_rate_rad_s: float
    min_thrust_n: float = 0.0
    max_speed_m_s: float | None = None
    max_acc_m_s2: float | None = None


@dataclass(frozen=True)
class LimitCheck:
    """One limit: the trajectory's extreme value, the bound, and when the extreme occurs."""

    name: str
    unit: str
    bound: Literal["max", "min"]
    value: float
    limit: float | None
    t_s: float

    @property
    def ok(self) -> bool:
        if self.limit is None:
            return True
        if self.bound == "max":
            return self.value <= self.limit
        return self.value >= self.limit


@dataclass(frozen=True)
class FeasibilityReport:
    """All checks over a dense time grid, peaks refined locally."""

    checks: tuple[LimitCheck, ...]
    n_samples: int

    @property
    def feasible(self) -> bool:
        return all(c.ok for c in self.checks)

    def get(self, name: str) -> LimitCheck:
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(name)

    @property
    def violations(self) -> tuple[LimitCheck, ...]:
        return tuple(c for c in self.checks if not c.ok)


@dataclass(frozen=True, eq=False)
class FlatnessProfile:
    """Quantities derived from flat outputs by the flatness relations, per sample."""

    t_s: FloatArray
    speed_m_s: FloatArray
    acc_m_s2: FloatArray
    tilt_rad: FloatArray
    thrust_n: FloatArray
    body_rate_rad_s: FloatArray


def flatness_profile(
    batch: FlatOutputBatch, mass_kg: float, gravity_m_s2: float
) -> FlatnessProfile:
    """Speed, acceleration, tilt, collective thrust and body-rate magnitude for each sample."""
    acc = batch.acc_ned_m_s2
    f = -acc.copy()
    f[:, 2] += gravity_m_s2  # g e_down - a, along body +z (down)
    f_norm = np.linalg.norm(f, axis=1)
    safe = np.maximum(f_norm, _EPS)
    z_b = f / safe[:, None]
    tilt = np.arccos(np.clip(z_b[:, 2], -1.0, 1.0))
    omega_perp = np.linalg.norm(np.cross(z_b, batch.jerk_ned_m_s3), axis=1) / safe
    omega_z = batch.yaw_rate_rad_s * z_b[:, 2]
    return FlatnessProfile(
        t_s=batch.t_s,
        speed_m_s=np.linalg.norm(batch.vel_ned_m_s, axis=1),
        acc_m_s2=np.linalg.norm(acc, axis=1),
        tilt_rad=tilt,
        thrust_n=mass_kg * f_norm,
        body_rate_rad_s=np.hypot(omega_perp, omega_z),
    )


def _grid(traj: Trajectory, n_samples: int | None) -> FloatArray:
    if n_samples is None:
        n_samples = int(np.clip(traj.duration_s / 0.005, 2001, 200_001))
    return np.linspace(traj.t0_s, traj.t0_s + traj.duration_s, n_samples)


def check_feasibility(
    traj: Trajectory, limits: FeasibilityLimits, n_samples: int | None = None
) -> FeasibilityReport:
    """Check every limit over a dense grid (5 ms steps by default, at least 2001 samples).

    Each extreme found on the grid is refined on a 201-point grid spanning the two
    neighbouring intervals, so the reported peak and its time are accurate well below the
    grid step.
    """
    t = _grid(traj, n_samples)
    m, g = limits.mass_kg, limits.gravity_m_s2
    prof = flatness_profile(traj.sample_many(t), m, g)

    def peak(
        values: FloatArray, pick: Callable[[FlatnessProfile], FloatArray], bound: str
    ) -> tuple[float, float]:
        i = int(np.argmax(values) if bound == "max" else np.argmin(values))
        lo, hi = t[max(i - 1, 0)], t[min(i + 1, t.shape[0] - 1)]
        tf = np.linspace(lo, hi, 201)
        vf = pick(flatness_profile(traj.sample_many(tf), m, g))
        j = int(np.argmax(vf) if bound == "max" else np.argmin(vf))
        best_grid, best_fine = float(values[i]), float(vf[j])
        if (bound == "max") == (best_fine >= best_grid):
            return best_fine, float(tf[j])
        return best_grid, float(t[i])

    def check(
        name: str,
        unit: str,
        bound: Literal["max", "min"],
        pick: Callable[[FlatnessProfile], FloatArray],
        limit: float | None,
        scale: float = 1.0,
    ) -> LimitCheck:
        value, t_peak = peak(pick(prof), pick, bound)
        return LimitCheck(name, unit, bound, value * scale, limit, t_peak)

    checks = (
        check("speed", "m/s", "max", lambda p: p.speed_m_s, limits.max_speed_m_s),
        check("acceleration", "m/s^2", "max", lambda p: p.acc_m_s2, limits.max_acc_m_s2),
        check("tilt", "deg", "max", lambda p: p.tilt_rad, limits.max_tilt_deg, 180.0 / math.pi),
        check("thrust_max", "N", "max", lambda p: p.thrust_n, limits.max_thrust_n),
        check("thrust_min", "N", "min", lambda p: p.thrust_n, limits.min_thrust_n),
        check("body_rate", "rad/s", "max", lambda p: p.body_rate_rad_s, limits.max_body_rate_rad_s),
    )
    return FeasibilityReport(checks, int(t.shape[0]))


def time_scale_needed(report: FeasibilityReport, limits: FeasibilityLimits) -> float:
    """Estimate by how much to stretch time so that every violated limit is met (>= 1).

    Stretching time by k divides speed by k, acceleration by k^2 and jerk by k^3; tilt and
    thrust depend on the acceleration relative to gravity, body rate mostly on jerk / g.
    The estimate is a guide for the iterative rescaling, which re-checks after each step.
    """
    g = limits.gravity_m_s2
    m = limits.mass_kg
    k = 1.0
    for c in report.violations:
        assert c.limit is not None
        if c.name == "speed":
            k = max(k, c.value / c.limit)
        elif c.name == "acceleration":
            k = max(k, math.sqrt(c.value / c.limit))
        elif c.name == "tilt":
            ratio = math.tan(math.radians(min(c.value, 89.0))) / math.tan(
                math.radians(max(c.limit, 0.1))
            )
            k = max(k, math.sqrt(ratio))
        elif c.name == "thrust_max":
            excess, room = c.value / m - g, c.limit / m - g
            k = max(k, math.sqrt(excess / room) if room > 0 else 2.0)
        elif c.name == "thrust_min":
            excess, room = g - c.value / m, g - c.limit / m
            k = max(k, math.sqrt(excess / room) if room > 0 else 2.0)
        elif c.name == "body_rate":
            k = max(k, (c.value / c.limit) ** (1.0 / 3.0))
    return k
