"""Trajectory wrappers: translate/re-time a plan, or replace its yaw by a constant."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike

from trajectories.flat_output import FlatOutput, FlatOutputBatch, FloatArray, Trajectory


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

    @property
    def t0_s(self) -> float:
        return self._t0_s

    @property
    def duration_s(self) -> float:
        return self.base.duration_s

    def sample(self, t_s: float) -> FlatOutput:
        return self.sample_many(np.array([t_s])).at(0)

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
        return self.sample_many(np.array([t_s])).at(0)

    def sample_many(self, t_s: FloatArray) -> FlatOutputBatch:
        b = self.base.sample_many(t_s)
        n = len(b)
        return replace(
            b,
            yaw_rad=np.full(n, self.yaw_rad),
            yaw_rate_rad_s=np.zeros(n),
            yaw_acc_rad_s2=np.zeros(n),
        )
