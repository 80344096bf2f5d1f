"""Feasibility over the whole trajectory from the flatness relations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.mission import DEFAULT_MISSION, load_mission
from trajectories import (
    Bezier,
    BezierTrajectory,
    FeasibilityLimits,
    check_feasibility,
    flatness_profile,
    min_snap,
    rescale_until_feasible,
)

AR_DRONE = FeasibilityLimits(
    mass_kg=0.5,
    gravity_m_s2=9.81,
    max_thrust_n=9.81,
    max_tilt_deg=35.0,
    max_body_rate_rad_s=6.0,
    max_speed_m_s=3.0,
    max_acc_m_s2=4.0,
)


def test_paper_mission_is_feasible() -> None:
    mission = load_mission(DEFAULT_MISSION)
    report = check_feasibility(mission.trajectory, mission.limits)
    assert report.feasible, report.violations
    # Rest to rest, symmetric control polygon: fastest at the midpoint.
    assert report.get("speed").t_s == pytest.approx(5.0, abs=0.01)
    assert report.get("tilt").value < 10.0


def test_too_fast_trajectory_is_flagged_where_it_peaks() -> None:
    z = np.zeros(3)
    # 20 m north in 1.5 s, rest to rest: needs far more tilt and thrust than the AR.Drone has.
    pos = Bezier.from_boundary_conditions([z, z, z], [np.array([20.0, 0, 0]), z, z], [], 1.5)
    report = check_feasibility(BezierTrajectory(pos), AR_DRONE)
    assert not report.feasible
    names = {c.name for c in report.violations}
    assert {"speed", "acceleration", "tilt", "thrust_max"} <= names
    assert 0.0 <= report.get("tilt").t_s <= 1.5
    assert report.get("speed").t_s == pytest.approx(0.75, abs=1e-3)


def test_hover_and_constant_acceleration_match_the_flatness_relations() -> None:
    a = 3.0
    T = 2.0
    # Order 2: constant acceleration a north (second difference / T^2 * 2).
    pos = Bezier([[0, 0, 0], [0, 0, 0], [a * T * T / 2, 0, 0]], T)
    prof = flatness_profile(BezierTrajectory(pos).sample_many(np.array([0.5, 1.5])), 0.5, 9.81)
    assert np.allclose(prof.tilt_rad, math.atan2(a, 9.81))
    assert np.allclose(prof.thrust_n, 0.5 * math.hypot(a, 9.81))
    assert np.allclose(prof.body_rate_rad_s, 0.0)
    hover = Bezier([[1, 2, -3], [1, 2, -3]], 1.0)
    prof = flatness_profile(BezierTrajectory(hover).sample_many(np.array([0.3])), 0.5, 9.81)
    assert prof.thrust_n[0] == pytest.approx(0.5 * 9.81) and prof.tilt_rad[0] == 0.0


def test_body_rate_from_jerk_matches_the_rotation_of_the_thrust_axis() -> None:
    rng = np.random.default_rng(5)
    traj = BezierTrajectory(Bezier(rng.uniform(-3, 3, (8, 3)), 4.0))
    t = np.linspace(0.5, 3.5, 9)
    h = 1e-5

    def z_body(tt: np.ndarray) -> np.ndarray:
        acc = traj.sample_many(tt).acc_ned_m_s2
        f = np.column_stack([-acc[:, 0], -acc[:, 1], 9.81 - acc[:, 2]])
        return f / np.linalg.norm(f, axis=1)[:, None]

    zdot = (z_body(t + h) - z_body(t - h)) / (2 * h)
    prof = flatness_profile(traj.sample_many(t), 0.5, 9.81)
    assert np.allclose(prof.body_rate_rad_s, np.linalg.norm(zdot, axis=1), rtol=1e-5)


def test_rescaling_time_makes_an_infeasible_plan_feasible() -> None:
    wp = np.array([[0, 0, 0], [4, 0, -1], [4, 4, -1], [0, 4, 0]], dtype=float)

    def build(T: np.ndarray):  # type: ignore[no-untyped-def]
        return min_snap(wp, T)

    first = check_feasibility(build(np.full(3, 0.8)), AR_DRONE)
    assert not first.feasible
    res = rescale_until_feasible(build, np.full(3, 0.8), AR_DRONE)
    assert res.report.feasible and res.iterations >= 1
    assert res.trajectory.duration_s > 2.4
