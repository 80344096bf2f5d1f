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


def test_per_step_builders_give_what_dataclasses_replace_gives() -> None:
    """The flight loop's per-step records are built without `dataclasses.replace` (issue 18,
    H21): the placed reference, the restamped hold point and the predicted state must carry
    exactly the fields, types and bits that `replace` would have given."""
    from dataclasses import fields, replace

    from gcs.flight.control import extrapolate
    from gcs.flight.reference import restamp, shift_reference
    from gcs.types import VehicleState

    def same(a: object, b: object) -> bool:
        return type(a) is type(b) and all(
            np.asarray(getattr(a, f.name)).tobytes() == np.asarray(getattr(b, f.name)).tobytes()
            for f in fields(a)  # type: ignore[arg-type]
        )

    traj = load_mission(MISSIONS / "paper.toml").trajectory
    raw = traj.sample(traj.t0_s + 3.3)
    offset = np.array([1.0, -2.0, 0.25])
    want = replace(raw, t_s=7.0, pos_ned_m=raw.pos_ned_m + offset, yaw_rad=raw.yaw_rad + 0.3)
    assert same(shift_reference(raw, offset, 0.3, 7.0), want)
    assert same(restamp(raw, 9.5), replace(raw, t_s=9.5))
    st = VehicleState(
        1.0, np.array([0.1, 0.2, -1.0]), np.array([1.0, -0.5, 0.2]),
        np.array([0.99, 0.1, 0.0, 0.0]) / np.linalg.norm([0.99, 0.1, 0.0, 0.0]),
        np.array([0.3, -0.2, 0.1]),
    )  # fmt: skip
    moved = extrapolate(st, 1.01)
    assert moved.t_s == st.t_s + 0.01 and np.array_equal(moved.vel_ned_m_s, st.vel_ned_m_s)
    assert same(VehicleState.of(5.0, *(getattr(st, f.name) for f in fields(st)[1:])),
                replace(st, t_s=5.0))  # fmt: skip
