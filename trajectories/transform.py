"""Trajectory wrappers: translate/re-time a plan, or replace its yaw by a constant."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike

from trajectories.flat_output import FlatOutput, FlatOutputBatch, FloatArray, Trajectory


def sample_exact_floats(traj: Trajectory, t_s: float) -> list[float]:
    """`sample_exact(traj, t_s)`'s 20 values as a new list of floats, derivative-major
    (`FlatOutput.from_floats`' layout), from the trajectory's own `sample_exact_floats` when it
    has one (found by `getattr`; see the `Trajectory` Protocol), else from `sample_exact`.

    In the fallback the yaw jerk and snap slots (15 and 19) are 0.0: a `FlatOutput` carries
    no yaw derivative above the second (`from_floats` ignores those slots either way). The
    caller owns the list and may change it in place (the wrappers do)."""
    fast = getattr(traj, "sample_exact_floats", None)
    if fast is not None:
        out: list[float] = fast(t_s)
        return out
    b = sample_exact(traj, t_s)
    d: list[float] = []
    for vec, yaw in (
        (b.pos_ned_m, b.yaw_rad),
        (b.vel_ned_m_s, b.yaw_rate_rad_s),
        (b.acc_ned_m_s2, b.yaw_acc_rad_s2),
        (b.jerk_ned_m_s3, 0.0),
        (b.snap_ned_m_s4, 0.0),
    ):
        d.extend(np.asarray(vec, dtype=float).tolist())
        d.append(float(yaw))
    return d


def sample_exact(traj: Trajectory, t_s: float) -> FlatOutput:
    """`traj` at one time, bit-identical to `traj.sample_many([t_s]).at(0)`.

    Uses the trajectory's own single-point path when it has one (`sample_exact`: the bundled
    trajectory types), else goes through `sample_many`.
    """
    fast = getattr(traj, "sample_exact", None)
    if fast is not None:
        out: FlatOutput = fast(t_s)
        return out
    return traj.sample_many(np.array([t_s], dtype=float)).at(0)


class Shifted:
    """`base` translated by `offset_ned_m` and started at `t0_s` instead of `base.t0_s`."""

    def __init__(self, base: Trajectory, offset_ned_m: ArrayLike, t0_s: float) -> None:
        offset = np.array(offset_ned_m, dtype=float)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise ValueError(f"offset_ned_m = {offset_ned_m!r}: need 3 finite numbers")
        if not math.isfinite(t0_s):
            raise ValueError(f"t0_s = {t0_s}: must be finite")
        offset.setflags(write=False)
        self.base = base
        self.offset_ned_m = offset
        self._t0_s = float(t0_s)
        self._dt_s = float(t0_s) - base.t0_s
        self._offset: tuple[float, float, float] = tuple(offset.tolist())

    @property
    def t0_s(self) -> float:
        return self._t0_s

    @property
    def duration_s(self) -> float:
        return self.base.duration_s

    def sample(self, t_s: float) -> FlatOutput:
        """One sample, bit-identical to `sample_many` at that time (the per-step path)."""
        t = float(t_s)
        return FlatOutput.from_floats(t, self.sample_exact_floats(t))

    sample_exact = sample

    def sample_exact_floats(self, t_s: float) -> list[float]:
        """`sample`'s 20 values as floats (`FlatOutput.from_floats`' layout): the base's at
        the shifted time, the offset added to the position (one float addition per axis, as
        `sample_many`'s array addition does)."""
        d = sample_exact_floats(self.base, float(t_s) - self._dt_s)
        ox, oy, oz = self._offset
        d[0] += ox
        d[1] += oy
        d[2] += oz
        return d

    def sample_many(self, t_s: FloatArray) -> FlatOutputBatch:
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        b = self.base.sample_many(t - self._dt_s)
        return replace(b, t_s=t, pos_ned_m=b.pos_ned_m + self.offset_ned_m)


class FixedYaw:
    """`base` with its yaw replaced by the constant `yaw_rad` (rate and acceleration zero)."""

    def __init__(self, base: Trajectory, yaw_rad: float) -> None:
        if not math.isfinite(yaw_rad):
            raise ValueError(f"yaw_rad = {yaw_rad}: must be finite")
        self.base = base
        self.yaw_rad = float(yaw_rad)

    @property
    def t0_s(self) -> float:
        return self.base.t0_s

    @property
    def duration_s(self) -> float:
        return self.base.duration_s

    def sample(self, t_s: float) -> FlatOutput:
        """One sample, bit-identical to `sample_many` at that time (the per-step path)."""
        t = float(t_s)
        return FlatOutput.from_floats(t, self.sample_exact_floats(t))

    sample_exact = sample

    def sample_exact_floats(self, t_s: float) -> list[float]:
        """`sample`'s 20 values as floats: the base's, yaw held (rate and acceleration 0)."""
        d = sample_exact_floats(self.base, t_s)
        d[3], d[7], d[11] = self.yaw_rad, 0.0, 0.0
        return d

    def sample_many(self, t_s: FloatArray) -> FlatOutputBatch:
        b = self.base.sample_many(t_s)
        n = len(b)
        return replace(
            b,
            yaw_rad=np.full(n, self.yaw_rad),
            yaw_rate_rad_s=np.zeros(n),
            yaw_acc_rad_s2=np.zeros(n),
        )
