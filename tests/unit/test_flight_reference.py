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


def _same_record(a: object, b: object) -> bool:
    """Same class and, per field, the same type, and for arrays the same shape, dtype and
    bytes (for scalars the same float bits): what `dataclasses.replace` would have built."""
    from dataclasses import fields

    if type(a) is not type(b) or set(vars(a)) != set(vars(b)):
        return False
    for f in fields(a):  # type: ignore[arg-type]
        x, y = getattr(a, f.name), getattr(b, f.name)
        if type(x) is not type(y):
            return False
        if isinstance(x, np.ndarray):
            if x.shape != y.shape or x.dtype != y.dtype or x.tobytes() != y.tobytes():
                return False
        elif np.asarray(x).tobytes() != np.asarray(y).tobytes():
            return False
    return True


def test_same_record_tells_type_shape_and_dtype_apart() -> None:
    """The comparison below must fail on each difference a hand-built record could have."""
    from gcs.types import VehicleState

    v = np.array([0.1, 0.2, -1.0])
    q = np.array([1.0, 0.0, 0.0, 0.0])
    st = VehicleState(1.0, v, v, q, v)
    assert _same_record(st, VehicleState(1.0, v.copy(), v, q, v))
    for other in (
        VehicleState(1, v, v, q, v),  # int time, the same bytes as a float? not the same type
        VehicleState(1.0, v.astype(np.float32), v, q, v),  # dtype
        VehicleState(1.0, v.reshape(3, 1), v, q, v),  # shape
        VehicleState(1.0, v.tolist(), v, q, v),  # type: ignore[arg-type]  # a list
        VehicleState(1.0, v, v, -q, v),  # bits
    ):
        assert not _same_record(st, other)


def test_per_step_builders_give_what_dataclasses_replace_gives() -> None:
    """The flight loop's per-step records are built without `dataclasses.replace` (issue 18,
    H21): the placed reference, the restamped hold point and the predicted state must carry
    exactly the fields, types, shapes, dtypes and bits that `replace` (or the constructor)
    would have given."""
    from dataclasses import fields, replace

    from flightdefs.rotations import quat_integrate
    from gcs.flight.config import MAX_EXTRAPOLATION_S
    from gcs.flight.control import extrapolate
    from gcs.flight.reference import restamp, shift_reference
    from gcs.types import VehicleState

    traj = load_mission(MISSIONS / "paper.toml").trajectory
    raw = traj.sample(traj.t0_s + 3.3)
    offset = np.array([1.0, -2.0, 0.25])
    want = replace(raw, t_s=7.0, pos_ned_m=raw.pos_ned_m + offset, yaw_rad=raw.yaw_rad + 0.3)
    assert _same_record(shift_reference(raw, offset, 0.3, 7.0), want)
    assert _same_record(restamp(raw, 9.5), replace(raw, t_s=9.5))
    st = VehicleState(
        1.0, np.array([0.1, 0.2, -1.0]), np.array([1.0, -0.5, 0.2]),
        np.array([0.99, 0.1, 0.0, 0.0]) / np.linalg.norm([0.99, 0.1, 0.0, 0.0]),
        np.array([0.3, -0.2, 0.1]),
    )  # fmt: skip
    for t_s in (1.01, 1.0 + 1e-9, 5.0):  # within and beyond MAX_EXTRAPOLATION_S
        moved = extrapolate(st, t_s)
        dt = min(t_s - st.t_s, MAX_EXTRAPOLATION_S)  # extrapolate's step
        constructed = VehicleState(  # the constructor form the builder replaced
            t_s=st.t_s + dt,
            pos_ned_m=st.pos_ned_m + st.vel_ned_m_s * dt,
            vel_ned_m_s=st.vel_ned_m_s,
            q_ned_frd=quat_integrate(st.q_ned_frd, st.omega_frd_rad_s, dt),
            omega_frd_rad_s=st.omega_frd_rad_s,
        )
        assert _same_record(moved, constructed), t_s
    assert extrapolate(st, 0.5) is st  # a state from the future is not moved back
    assert _same_record(
        VehicleState.of(5.0, *(getattr(st, f.name) for f in fields(st)[1:])),
        replace(st, t_s=5.0),
    )
