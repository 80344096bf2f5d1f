"""FlightReference's release on a drifted estimate (gcs/flight/reference.py `lift_start_to`):
after a lift-off the placed trajectory starts where the estimate is, whole, so the law is not
told to push the vehicle back into the ground (PX4 EKF2 in ground effect, docs/emulator.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gcs.flight.reference import FlightReference
from gcs.mission import load_mission

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def test_release_moves_the_whole_trajectory_to_the_estimate_vertically() -> None:
    ref = FlightReference(load_mission(MISSIONS / "paper.toml"))
    ref.place(np.array([1.0, 2.0, 0.03]))  # the ground as estimated before the ramp
    start_before, _, _ = ref.at(0.0, False)
    end_before = ref.end_point().pos_ned_m.copy()
    ref.lift_start_to(-0.25)  # the estimate drifted up while the vehicle sat
    ref.start(100.0)
    start, _, _ = ref.at(100.0, True)
    assert np.allclose(start.pos_ned_m, [1.0, 2.0, -0.25])
    assert np.allclose(start_before.pos_ned_m[:2], start.pos_ned_m[:2])
    assert np.allclose(ref.end_point().pos_ned_m - end_before, [0.0, 0.0, -0.28])
    # the tracking error is measured against the same moved trajectory
    assert np.allclose(ref.position_at_state(100.0, 0.0, None), start.pos_ned_m)
    held, _, _ = ref.at(99.0, False)
    assert np.allclose(held.pos_ned_m, [1.0, 2.0, -0.25])
