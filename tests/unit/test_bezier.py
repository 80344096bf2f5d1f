"""Bezier curves: analytic derivatives, boundary-condition solve, the paper's order-8 case."""

from __future__ import annotations

import numpy as np
import pytest

from trajectories import Bezier, BezierTrajectory, FixedYaw, Shifted

RNG = np.random.default_rng(42)


def central_difference(f, t: np.ndarray, h: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    return (f(t + h) - f(t - h)) / (2.0 * h)


@pytest.mark.parametrize("order", [1, 3, 5, 8, 12])
def test_derivatives_match_finite_differences_up_to_snap(order: int) -> None:
    curve = Bezier(RNG.uniform(-3, 3, (order + 1, 3)), duration_s=2.5, t0_s=1.0)
    t = np.linspace(1.1, 3.4, 17)
    h = 1e-5
    for k in range(1, 5):
        analytic = curve.evaluate(t, k)
        numeric = central_difference(lambda tt, k=k: curve.evaluate(tt, k - 1), t, h)
        scale = max(1.0, float(np.max(np.abs(analytic))))
        assert np.max(np.abs(analytic - numeric)) < 1e-6 * scale, f"derivative {k}"


def test_trajectory_and_wrappers_derivatives_match_finite_differences() -> None:
    pos = Bezier(RNG.uniform(-3, 3, (9, 3)), 4.0)
    yaw = Bezier(RNG.uniform(-1, 1, (9, 1)), 4.0)
    base = BezierTrajectory(pos, yaw)
    t = np.linspace(0.2, 3.8, 11)
    h = 1e-5
    for traj in (base, Shifted(base, [1.0, -2.0, 3.0], 10.0)):
        tt = t + (traj.t0_s - base.t0_s)
        b, bp, bm = traj.sample_many(tt), traj.sample_many(tt + h), traj.sample_many(tt - h)
        for k in range(1, 5):
            num = (bp.pos_ned_m if k == 1 else _deriv(bp, k - 1)) - (
                bm.pos_ned_m if k == 1 else _deriv(bm, k - 1)
            )
            assert np.allclose(_deriv(b, k), num / (2 * h), rtol=1e-6, atol=1e-6)
        assert np.allclose(b.yaw_rate_rad_s, (bp.yaw_rad - bm.yaw_rad) / (2 * h), atol=1e-6)
        assert np.allclose(
            b.yaw_acc_rad_s2, (bp.yaw_rate_rad_s - bm.yaw_rate_rad_s) / (2 * h), atol=1e-6
        )
    # Sampling (power basis, one Horner pass) agrees with the Bernstein evaluation.
    b = base.sample_many(t)
    for k in range(5):
        assert np.allclose(_deriv(b, k), pos.evaluate(t, k), rtol=1e-10, atol=1e-10)
    assert np.allclose(b.yaw_rad, yaw.evaluate(t)[:, 0], atol=1e-12)
    fixed = FixedYaw(base, 0.3).sample_many(t)
    assert np.all(fixed.yaw_rad == 0.3) and np.all(fixed.yaw_rate_rad_s == 0.0)


def _deriv(batch, k: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    return (
        batch.pos_ned_m,
        batch.vel_ned_m_s,
        batch.acc_ned_m_s2,
        batch.jerk_ned_m_s3,
        batch.snap_ned_m_s4,
    )[k]


@pytest.mark.parametrize(
    ("n_start", "n_end", "n_free"), [(3, 3, 3), (4, 4, 1), (2, 3, 0), (1, 1, 2)]
)
def test_boundary_conditions_met(n_start: int, n_end: int, n_free: int) -> None:
    start = [RNG.uniform(-2, 2, 3) for _ in range(n_start)]
    end = [RNG.uniform(-2, 2, 3) for _ in range(n_end)]
    curve = Bezier.from_boundary_conditions(
        start, end, RNG.uniform(-2, 2, (n_free, 3)), duration_s=3.0, t0_s=2.0
    )
    assert curve.order == n_start + n_end + n_free - 1
    for k, v in enumerate(start):
        assert np.max(np.abs(curve.evaluate(2.0, k)[0] - v)) < 1e-9
    for k, v in enumerate(end):
        assert np.max(np.abs(curve.evaluate(5.0, k)[0] - v)) < 1e-9


def test_paper_case_order_8_three_conditions_three_free_points() -> None:
    zero = np.zeros(3)
    end = np.array([2.0, -8.0, 0.0])
    free = np.array([[0.5, -2.0, -1.4], [1.0, -4.0, -1.4], [1.5, -6.0, -1.4]])
    curve = Bezier.from_boundary_conditions([zero, zero, zero], [end, zero, zero], free, 10.0)
    assert curve.order == 8
    P = curve.control_points
    assert np.allclose(P[:3], 0.0) and np.allclose(P[6:], end)
    assert np.allclose(P[3:6], free)
    # It leaves the ground (down < 0 is up) and comes back.
    assert curve.evaluate(5.0)[0, 2] < -0.9
    assert abs(curve.evaluate(10.0)[0, 2]) < 1e-12


def test_order_too_low_and_wrong_free_count_rejected() -> None:
    z = np.zeros(3)
    with pytest.raises(ValueError, match="too low"):
        Bezier.from_boundary_conditions([z, z, z], [z, z, z], np.zeros((0, 3)), 1.0, order=4)
    with pytest.raises(ValueError, match="free points"):
        Bezier.from_boundary_conditions([z, z, z], [z, z, z], np.zeros((2, 3)), 1.0, order=8)


def test_holds_end_state_outside_interval() -> None:
    curve = Bezier(RNG.uniform(-1, 1, (6, 3)), 2.0, t0_s=1.0)
    after = curve.evaluate(np.array([5.0]))[0]
    assert np.allclose(after, curve.control_points[-1])
    for k in range(1, 5):
        assert np.all(curve.evaluate(np.array([0.0, 5.0]), k) == 0.0)
