"""The reference the law tracks: the mission's trajectory placed where the vehicle is (the
mission's origin rule, `Mission.origin_offset_ned_m`) and started at the vehicle time tracking
begins, held at its end point afterwards; before tracking, the start point held still.

Pure: no I/O, no clock; every time is on the vehicle clock. Why not `Mission.placed`
(`trajectories.Shifted`): the loop samples one instant per step through the trajectory's scalar
`sample` (the batch path would cost microseconds every step and round differently), clamps
the time to the trajectory's end (a held end point, not zeroed derivatives past it), and the
tracking error reuses the step's sample when the state is of the same instant.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from trajectories import FlatOutput

if TYPE_CHECKING:
    from gcs.mission import Mission

PLANNED_PATH_POINTS = 200


def shift_reference(ref: FlatOutput, offset_ned_m: np.ndarray[Any, Any], yaw_offset_rad: float,
                    t_s: float) -> FlatOutput:  # fmt: skip
    """A trajectory sample moved to the mission origin and stamped with vehicle time."""
    return replace(
        ref,
        t_s=t_s,
        pos_ned_m=ref.pos_ned_m + offset_ned_m,
        yaw_rad=ref.yaw_rad + yaw_offset_rad,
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

    def place(self, pos_ned_m: np.ndarray[Any, Any]) -> None:
        """Put the trajectory where the vehicle is now (origin "takeoff"; "absolute": as
        written) and hold its start point until tracking begins."""
        traj = self.trajectory
        start = traj.sample(traj.t0_s)
        self.origin_ned_m = self.mission.origin_offset_ned_m(pos_ned_m, start.pos_ned_m)
        self._hold = shift_reference(start, self.origin_ned_m, self.yaw_offset_rad, 0.0)

    def start(self, t_vehicle_s: float) -> None:
        self.track_t0_s = t_vehicle_s

    def elapsed_s(self, t_vehicle_s: float) -> float:
        """Vehicle seconds since tracking began."""
        return t_vehicle_s - self.track_t0_s

    def finished(self, t_vehicle_s: float, settle_s: float) -> bool:
        return t_vehicle_s - self.track_t0_s >= self.trajectory.duration_s + settle_s

    def at(self, t_vehicle_s: float, tracking: bool) -> tuple[FlatOutput, float, FlatOutput | None]:
        """The reference at `t_vehicle_s`, with the trajectory time and the raw (unplaced)
        sample it came from (None when holding the start point)."""
        if tracking:
            traj = self.trajectory
            t = traj.t0_s + min(t_vehicle_s - self.track_t0_s, traj.duration_s)
            raw = traj.sample(t)
            ref = shift_reference(raw, self.origin_ned_m, self.yaw_offset_rad, t_vehicle_s)
            return ref, t, raw
        assert self._hold is not None, "place() before the first reference"
        return replace(self._hold, t_s=t_vehicle_s), 0.0, None

    def position_at_state(self, t_state_s: float, t_ref: float,
                          raw: FlatOutput | None) -> np.ndarray[Any, Any]:  # fmt: skip
        """The reference position at a measurement's own time (for the tracking error); the
        step's raw sample is reused when it is of the same trajectory time."""
        traj = self.trajectory
        t_meas = traj.t0_s + min(max(t_state_s - self.track_t0_s, 0.0), traj.duration_s)
        meas = raw if raw is not None and t_meas == t_ref else traj.sample(t_meas)
        pos: np.ndarray[Any, Any] = meas.pos_ned_m + self.origin_ned_m
        return pos

    def planned_path_ned_m(self) -> np.ndarray[Any, Any]:
        """The placed path, for the log's 3D view."""
        traj = self.trajectory
        ts = np.linspace(traj.t0_s, traj.t0_s + traj.duration_s, PLANNED_PATH_POINTS)
        path: np.ndarray[Any, Any] = traj.sample_many(ts).pos_ned_m + self.origin_ned_m
        return path
