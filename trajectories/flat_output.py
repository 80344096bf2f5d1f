"""The flat-output sample: what a trajectory gives the controller at one instant."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
_F64 = np.dtype(np.float64)


@dataclass(frozen=True, eq=False)
class FlatOutput:
    """Position and yaw with their derivatives at one time, NED world frame, SI units.

    Position derivatives go up to snap (4th), which the torque-level flatness map needs;
    yaw goes up to its 2nd derivative.
    """

    t_s: float
    pos_ned_m: FloatArray
    vel_ned_m_s: FloatArray
    acc_ned_m_s2: FloatArray
    jerk_ned_m_s3: FloatArray
    snap_ned_m_s4: FloatArray
    yaw_rad: float = 0.0
    yaw_rate_rad_s: float = 0.0
    yaw_acc_rad_s2: float = 0.0

    @classmethod
    def of(
        cls,
        # every field, positional (the per-step path); gcs.flatness.flat_state takes the same
        t_s: float,
        pos_ned_m: FloatArray,
        vel_ned_m_s: FloatArray,
        acc_ned_m_s2: FloatArray,
        jerk_ned_m_s3: FloatArray,
        snap_ned_m_s4: FloatArray,
        yaw_rad: float,
        yaw_rate_rad_s: float,
        yaw_acc_rad_s2: float,
    ) -> FlatOutput:
        """The same object as the constructor builds, built faster (the per-step path).

        A frozen dataclass's `__init__` sets each of the 9 fields through
        `object.__setattr__`, about 1 us per sample on a slow core; this stores them straight
        into the instance dictionary (item by item: ~25 % quicker than `dict.update` with
        keywords). The values are stored as given (no conversion in either).
        """
        out = object.__new__(cls)
        d = out.__dict__
        d["t_s"] = t_s
        d["pos_ned_m"] = pos_ned_m
        d["vel_ned_m_s"] = vel_ned_m_s
        d["acc_ned_m_s2"] = acc_ned_m_s2
        d["jerk_ned_m_s3"] = jerk_ned_m_s3
        d["snap_ned_m_s4"] = snap_ned_m_s4
        d["yaw_rad"] = yaw_rad
        d["yaw_rate_rad_s"] = yaw_rate_rad_s
        d["yaw_acc_rad_s2"] = yaw_acc_rad_s2
        return out

    @classmethod
    def from_floats(cls, t_s: float, d: list[float]) -> FlatOutput:
        """The flat output of 20 floats laid out derivative-major (position, velocity,
        acceleration, jerk, snap; each north, east, down, yaw), as the single-point sample
        paths compute them: one array, the five vectors views of it, the yaw terms floats."""
        v = np.array(d, _F64)  # the dtype given: ~30 % quicker than inferring it from a list
        return cls.of(t_s, v[0:3], v[4:7], v[8:11], v[12:15], v[16:19], d[3], d[7], d[11])

    def derivative(self, order: int) -> FloatArray:
        """Position derivative of the given order (0 = position ... 4 = snap)."""
        return (
            self.pos_ned_m,
            self.vel_ned_m_s,
            self.acc_ned_m_s2,
            self.jerk_ned_m_s3,
            self.snap_ned_m_s4,
        )[order]

    @staticmethod
    def hover(pos_ned_m: FloatArray, yaw_rad: float = 0.0, t_s: float = 0.0) -> FlatOutput:
        """A stationary reference at `pos_ned_m` (all derivatives zero)."""
        z = np.zeros(3)
        return FlatOutput(t_s, np.asarray(pos_ned_m, dtype=float), z, z, z, z, yaw_rad, 0.0, 0.0)


@dataclass(frozen=True, eq=False)
class FlatOutputBatch:
    """Flat outputs at many times: shape (n,) for times and yaw, (n, 3) for vectors."""

    t_s: FloatArray
    pos_ned_m: FloatArray
    vel_ned_m_s: FloatArray
    acc_ned_m_s2: FloatArray
    jerk_ned_m_s3: FloatArray
    snap_ned_m_s4: FloatArray
    yaw_rad: FloatArray
    yaw_rate_rad_s: FloatArray
    yaw_acc_rad_s2: FloatArray

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    def at(self, i: int) -> FlatOutput:
        """The i-th sample as a single FlatOutput."""
        return FlatOutput(
            float(self.t_s[i]),
            self.pos_ned_m[i],
            self.vel_ned_m_s[i],
            self.acc_ned_m_s2[i],
            self.jerk_ned_m_s3[i],
            self.snap_ned_m_s4[i],
            float(self.yaw_rad[i]),
            float(self.yaw_rate_rad_s[i]),
            float(self.yaw_acc_rad_s2[i]),
        )


class Trajectory(Protocol):
    """Anything that yields flat outputs over `[t0_s, t0_s + duration_s]`.

    Outside that interval a trajectory holds its end state (zero derivatives), so a controller
    that outlives the plan keeps hovering at the last point.

    Optional, not part of the Protocol (found by `getattr` in `trajectories.transform`):
    `sample_exact(t_s) -> FlatOutput`, one sample bit-identical to `sample_many([t_s]).at(0)`,
    and `sample_exact_floats(t_s) -> list[float]`, its 20 values derivative-major (position,
    velocity, acceleration, jerk, snap; each north, east, down, yaw; `FlatOutput.from_floats`'
    layout). `sample_exact_floats` must return a NEW list on every call: the wrappers
    (`Shifted`, `FixedYaw`) write into it.
    """

    @property
    def t0_s(self) -> float: ...

    @property
    def duration_s(self) -> float: ...

    def sample(self, t_s: float) -> FlatOutput: ...

    def sample_many(self, t_s: FloatArray) -> FlatOutputBatch: ...
