"""The reference the law tracks: the mission's trajectory placed where the vehicle is (the
mission's origin rule, `Mission.origin_offset_ned_m`) and started at the vehicle time tracking
begins, held at its end point afterwards; before tracking, the start point held still. When
the core flies the takeoff itself (an autopilot mode without a takeoff command: ArduCopter
GUIDED_NOGPS), a vertical climb from the ground to the takeoff altitude comes first
(`set_climb`): a 7th-order smooth step, zero velocity, acceleration and jerk at both ends.

Pure: no I/O, no clock; every time is on the vehicle clock. Why not `Mission.placed`
(`trajectories.Shifted`): the loop samples one instant per step through the trajectory's scalar
`sample` (the batch path would cost microseconds every step and round differently), clamps
the time to the trajectory's end (a held end point, not zeroed derivatives past it), and the
tracking error reuses the step's sample when the state is of the same instant.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from trajectories import FlatOutput

if TYPE_CHECKING:
    from gcs.mission import Mission

PLANNED_PATH_POINTS = 200
CLIMB_SPEED_M_S = 0.8  # the climb's peak vertical speed
CLIMB_MIN_S = 2.0


def smooth_step(tau: float) -> tuple[float, float, float, float, float]:
    """s(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7 on [0, 1] and its first four
    derivatives in tau (zero velocity, acceleration and jerk at both ends; peak s' = 35/16)."""
    t = min(max(tau, 0.0), 1.0)
    t2, t3 = t * t, t * t * t
    s = t2 * t2 * (35.0 - 84.0 * t + 70.0 * t2 - 20.0 * t3)
    d1 = t3 * (140.0 - 420.0 * t + 420.0 * t2 - 140.0 * t3)
    d2 = t2 * (420.0 - 1680.0 * t + 2100.0 * t2 - 840.0 * t3)
    d3 = t * (840.0 - 5040.0 * t + 8400.0 * t2 - 4200.0 * t3)
    d4 = 840.0 - 10080.0 * t + 25200.0 * t2 - 16800.0 * t3
    if tau <= 0.0 or tau >= 1.0:
        return s, 0.0, 0.0, 0.0, 0.0
    return s, d1, d2, d3, d4


def shift_reference(ref: FlatOutput, offset_ned_m: np.ndarray[Any, Any], yaw_offset_rad: float,
                    t_s: float) -> FlatOutput:  # fmt: skip
    """A trajectory sample moved to the mission origin and stamped with vehicle time (the
    per-step call: `replace(ref, t_s=..., pos_ned_m=..., yaw_rad=...)` built with
    `FlatOutput.of`, without the frozen dataclass's per-field `__setattr__`)."""
    return type(ref).of(
        t_s,
        ref.pos_ned_m + offset_ned_m,
        ref.vel_ned_m_s,
        ref.acc_ned_m_s2,
        ref.jerk_ned_m_s3,
        ref.snap_ned_m_s4,
        ref.yaw_rad + yaw_offset_rad,
        ref.yaw_rate_rad_s,
        ref.yaw_acc_rad_s2,
    )


def restamp(ref: FlatOutput, t_vehicle_s: float) -> FlatOutput:
    """`ref` stamped with vehicle time `t_vehicle_s`: `replace(ref, t_s=t_vehicle_s)` without
    the frozen dataclass's per-field `__setattr__` (the hold reference, every step before
    tracking starts)."""
    return type(ref).of(
        t_vehicle_s,
        ref.pos_ned_m,
        ref.vel_ned_m_s,
        ref.acc_ned_m_s2,
        ref.jerk_ned_m_s3,
        ref.snap_ned_m_s4,
        ref.yaw_rad,
        ref.yaw_rate_rad_s,
        ref.yaw_acc_rad_s2,
    )


class FlightReference:
    """The placed, timed trajectory of one flight (explicit state: origin, start time)."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.trajectory = mission.trajectory
        self.origin_ned_m: np.ndarray[Any, Any] = np.zeros(3)
        self.yaw_offset_rad = 0.0  # missions give absolute yaw; kept explicit for placement
        self.track_t0_s = 0.0  # vehicle time the trajectory starts
        self._hold: FlatOutput | None = None
        self.climb_m = 0.0  # a climb the core flies before the trajectory (m), and its time
        self.climb_s = 0.0
        self._climb_from_ned_m: np.ndarray[Any, Any] = np.zeros(3)

    def start_point_for(self, pos_ned_m: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
        """Where the placed trajectory starts if placed from `pos_ned_m` (the fence centre)."""
        traj = self.trajectory
        start = traj.sample(traj.t0_s).pos_ned_m
        out: np.ndarray[Any, Any] = start + self.mission.origin_offset_ned_m(pos_ned_m, start)
        return out

    def set_climb(self, height_m: float) -> None:
        """Fly a vertical climb of `height_m` from the placement point before the trajectory."""
        self.climb_m = max(height_m, 0.0)
        self.climb_s = max(CLIMB_MIN_S, 35.0 / 16.0 * self.climb_m / CLIMB_SPEED_M_S)

    def place(self, pos_ned_m: np.ndarray[Any, Any]) -> None:
        """Put the trajectory where the vehicle is now (origin "takeoff"; "absolute": as
        written) and hold its start point until tracking begins."""
        traj = self.trajectory
        start = traj.sample(traj.t0_s)
        above = np.array([0.0, 0.0, -self.climb_m])
        self._climb_from_ned_m = np.asarray(pos_ned_m, dtype=float).copy()
        self.origin_ned_m = self.mission.origin_offset_ned_m(pos_ned_m + above, start.pos_ned_m)
        self._hold = shift_reference(start, self.origin_ned_m - above, self.yaw_offset_rad, 0.0)

    def start(self, t_vehicle_s: float) -> None:
        self.track_t0_s = t_vehicle_s

    def lift_start_to(self, down_m: float) -> None:
        """At a lift-off's release: move the placed trajectory vertically so it starts at the
        estimate's `down_m` (origin "takeoff" only). The vehicle is then just off the ground,
        but the estimate may have drifted while it sat (PX4 EKF2 in ground effect climbs
        0.1-0.3 m, docs/emulator.md): a reference left at the ground as estimated before the
        ramp would push the vehicle back into the ground. The end point moves with it; the
        touchdown phase finds the real ground below it."""
        if self.mission.origin == "absolute" or self.climb_m > 0.0:
            return
        traj = self.trajectory
        start_down = float(traj.sample(traj.t0_s).pos_ned_m[2] + self.origin_ned_m[2])
        self.origin_ned_m = self.origin_ned_m + np.array([0.0, 0.0, down_m - start_down])
        if self._hold is not None:
            pos = self._hold.pos_ned_m.copy()
            pos[2] = down_m
            self._hold = replace(self._hold, pos_ned_m=pos)

    def elapsed_s(self, t_vehicle_s: float) -> float:
        """Vehicle seconds since tracking began."""
        return t_vehicle_s - self.track_t0_s

    @property
    def duration_s(self) -> float:
        """The climb (if any) and the trajectory."""
        return self.climb_s + self.trajectory.duration_s

    def finished(self, t_vehicle_s: float, settle_s: float) -> bool:
        return t_vehicle_s - self.track_t0_s >= self.duration_s + settle_s

    def end_point(self) -> FlatOutput:
        """The placed trajectory's last point, at rest."""
        traj = self.trajectory
        raw = traj.sample(traj.t0_s + traj.duration_s)
        zero = np.zeros(3)
        end = shift_reference(raw, self.origin_ned_m, self.yaw_offset_rad, 0.0)
        return replace(end, vel_ned_m_s=zero, acc_ned_m_s2=zero, jerk_ned_m_s3=zero,
                       snap_ned_m_s4=zero, yaw_rate_rad_s=0.0, yaw_acc_rad_s2=0.0)  # fmt: skip

    def _in_climb(self, t_vehicle_s: float) -> bool:
        return self.climb_s > 0.0 and t_vehicle_s - self.track_t0_s < self.climb_s

    def _climb_at(self, t_vehicle_s: float) -> FlatOutput:
        assert self._hold is not None
        T = self.climb_s
        s, d1, d2, d3, d4 = smooth_step((t_vehicle_s - self.track_t0_s) / T)
        h = self.climb_m
        up = np.array([0.0, 0.0, -1.0])
        return replace(
            self._hold, t_s=t_vehicle_s, pos_ned_m=self._climb_from_ned_m + up * (h * s),
            vel_ned_m_s=up * (h * d1 / T), acc_ned_m_s2=up * (h * d2 / T**2),
            jerk_ned_m_s3=up * (h * d3 / T**3), snap_ned_m_s4=up * (h * d4 / T**4),
        )  # fmt: skip

    def at(self, t_vehicle_s: float, tracking: bool) -> tuple[FlatOutput, float, FlatOutput | None]:
        """The reference at `t_vehicle_s`, with the trajectory time and the raw (unplaced)
        sample it came from (None when holding the start point)."""
        if tracking and self._in_climb(t_vehicle_s):
            return self._climb_at(t_vehicle_s), math.nan, None
        if tracking:
            traj = self.trajectory
            t = traj.t0_s + min(t_vehicle_s - self.track_t0_s - self.climb_s, traj.duration_s)
            raw = traj.sample(t)
            ref = shift_reference(raw, self.origin_ned_m, self.yaw_offset_rad, t_vehicle_s)
            return ref, t, raw
        assert self._hold is not None, "place() before the first reference"
        return restamp(self._hold, t_vehicle_s), 0.0, None

    def position_at_state(self, t_state_s: float, t_ref: float,
                          raw: FlatOutput | None) -> np.ndarray[Any, Any]:  # fmt: skip
        """The reference position at a measurement's own time (for the tracking error); the
        step's raw sample is reused when it is of the same trajectory time."""
        traj = self.trajectory
        if self._in_climb(t_state_s):
            return self._climb_at(t_state_s).pos_ned_m
        t_in = t_state_s - self.track_t0_s - self.climb_s
        t_meas = traj.t0_s + min(max(t_in, 0.0), traj.duration_s)
        meas = raw if raw is not None and t_meas == t_ref else traj.sample(t_meas)
        pos: np.ndarray[Any, Any] = meas.pos_ned_m + self.origin_ned_m
        return pos

    def planned_path_ned_m(self) -> np.ndarray[Any, Any]:
        """The placed path, for the log's 3D view."""
        traj = self.trajectory
        ts = np.linspace(traj.t0_s, traj.t0_s + traj.duration_s, PLANNED_PATH_POINTS)
        path: np.ndarray[Any, Any] = traj.sample_many(ts).pos_ned_m + self.origin_ned_m
        return path
