"""Minimum-snap/jerk/acc piecewise polynomials: derivatives, continuity, constraints, optimality."""

from __future__ import annotations

import numpy as np
import pytest

from trajectories import DerivativeConstraint, PiecewisePolynomial, allocate_durations, min_snap
from trajectories.min_snap import from_knot_derivatives

RNG = np.random.default_rng(3)


def _problem(n: int = 9) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    wp = RNG.uniform(-4, 4, (n, 3))
    T = RNG.uniform(0.4, 3.0, n - 1)
    yaw = np.cumsum(RNG.uniform(-1, 1, n))
    return wp, T, yaw


@pytest.mark.parametrize("r", [2, 3, 4])
def test_derivatives_match_finite_differences_up_to_snap(r: int) -> None:
    wp, T, yaw = _problem()
    traj = min_snap(wp, T, yaw_rad=yaw, cost_order=r)
    knots = traj.knots_s
    mids = 0.5 * (knots[:-1] + knots[1:])  # away from knots
    t = np.concatenate([mids, knots[:-1] + 0.3 * T])
    h = 1e-5
    for k in range(1, 5):
        analytic = traj.evaluate(t, k)
        numeric = (traj.evaluate(t + h, k - 1) - traj.evaluate(t - h, k - 1)) / (2 * h)
        scale = max(1.0, float(np.max(np.abs(analytic))))
        assert np.max(np.abs(analytic - numeric)) < 1e-6 * scale, f"derivative {k}"


@pytest.mark.parametrize("r", [2, 3, 4])
def test_passes_waypoints_and_rest_at_ends(r: int) -> None:
    wp, T, yaw = _problem()
    traj = min_snap(wp, T, yaw_rad=yaw, cost_order=r)
    at_knots = traj.evaluate(traj.knots_s, 0)
    assert np.max(np.abs(at_knots[:, :3] - wp)) < 1e-9
    assert np.max(np.abs(at_knots[:, 3] - yaw)) < 1e-9
    for k in range(1, r):
        ends = traj.evaluate(traj.knots_s[[0, -1]], k)
        assert np.max(np.abs(ends)) < 1e-9


def test_min_snap_continuous_up_to_snap_at_every_interior_knot() -> None:
    wp, T, yaw = _problem(12)
    traj = min_snap(wp, T, yaw_rad=yaw)
    inner = traj.knots_s[1:-1]
    eps = 1e-9
    for k in range(5):
        left = traj.evaluate(inner - eps, k)
        right = traj.evaluate(inner + eps, k)
        scale = max(1.0, float(np.max(np.abs(left))))
        assert np.max(np.abs(left - right)) < 1e-6 * scale, f"derivative {k} jumps"


def test_fixed_and_free_constraints_are_honoured() -> None:
    wp, T, _ = _problem(6)
    v2 = (0.5, -1.0, 0.25)
    a3 = (0.1, 0.2, -0.3)
    traj = min_snap(
        wp,
        T,
        constraints=[
            DerivativeConstraint(2, 1, v2),
            DerivativeConstraint(3, 2, a3),
            DerivativeConstraint(5, 1, None),  # free end velocity
        ],
    )
    k = traj.knots_s
    assert np.max(np.abs(traj.evaluate(k[2:3], 1)[0, :3] - v2)) < 1e-9
    assert np.max(np.abs(traj.evaluate(k[3:4], 2)[0, :3] - a3)) < 1e-9
    assert np.linalg.norm(traj.evaluate(k[5:6] - 1e-12, 1)[0, :3]) > 1e-3


def test_constraining_a_derivative_at_or_above_the_cost_order_is_rejected() -> None:
    wp, T, _ = _problem(4)
    with pytest.raises(ValueError, match="cannot be constrained"):
        min_snap(wp, T, cost_order=2, constraints=[DerivativeConstraint(1, 2, (0.0, 0.0, 0.0))])


def _knot_derivatives(traj, r: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    return np.stack([traj.evaluate(traj.knots_s, k) for k in range(r)], axis=1)


@pytest.mark.parametrize("r", [3, 4])
def test_perturbing_free_coefficients_never_lowers_the_cost(r: int) -> None:
    wp, T, _ = _problem(8)
    traj = min_snap(wp, T, cost_order=r)
    best = traj.cost(r)
    D = _knot_derivatives(traj, r)
    for scale in (1e-4, 1e-2, 1.0):
        for _ in range(50):
            P = D.copy()
            P[1:-1, 1:, :3] += scale * RNG.standard_normal(P[1:-1, 1:, :3].shape)
            assert from_knot_derivatives(traj.knots_s, P).cost(r) >= best * (1 - 1e-12)
    # Also outside the degree-(2r-1) family: adding tau^r (1-tau)^r to one segment keeps every
    # knot derivative below r (so all constraints and continuity) and must cost more.
    bump = np.polynomial.polynomial.polyfromroots([0.0] * r + [1.0] * r)
    widened = np.zeros((traj.segments, 2 * r + 1, 4))
    widened[:, : traj.coeffs.shape[1]] = traj.coeffs
    for eps in (1e-3, -1e-3, 0.5):
        bumped = widened.copy()
        bumped[3, :, 0] += eps * bump
        assert PiecewisePolynomial(traj.knots_s, bumped).cost(r) > best


def test_solution_matches_a_dense_reference_solve() -> None:
    """The O(N) elimination returns the same optimum as a dense least-squares reference."""
    wp, T, _ = _problem(7)
    r = 4
    traj = min_snap(wp, T, cost_order=r)
    D = _knot_derivatives(traj, r)
    free_idx = [(i, k) for i in range(1, 6) for k in range(1, r)]

    def cost_of(x: np.ndarray) -> float:
        P = D.copy()
        for j, (i, k) in enumerate(free_idx):
            P[i, k, 0] = x[j]
        return from_knot_derivatives(traj.knots_s, P).cost(r, slice(0, 1))

    x0 = np.array([D[i, k, 0] for i, k in free_idx])
    n = x0.size
    # Exact quadratic: recover gradient and Hessian by symmetric differences, then solve.
    c0 = cost_of(x0)
    H = np.zeros((n, n))
    g = np.zeros(n)
    e = np.eye(n)
    for a in range(n):
        g[a] = (cost_of(x0 + e[a]) - cost_of(x0 - e[a])) / 2
        for b in range(n):
            H[a, b] = cost_of(x0 + e[a] + e[b]) - cost_of(x0 + e[a]) - cost_of(x0 + e[b]) + c0
    step = np.linalg.solve(H, -g)
    assert np.max(np.abs(step)) < 1e-6 * max(1.0, float(np.max(np.abs(x0))))


def test_time_allocation_from_limits() -> None:
    wp = np.array([[0.0, 0, 0], [10.0, 0, 0], [10.0, 0.5, 0], [10.0, 0.5, 0]])
    T = allocate_durations(wp, max_speed_m_s=2.0, max_acc_m_s2=1.0, min_duration_s=0.2)
    assert T[0] == pytest.approx(10 / 2 + 2 / 1)  # reaches the speed limit
    assert T[1] == pytest.approx(2 * np.sqrt(0.5 / 1.0))  # triangular profile
    assert T[2] == pytest.approx(0.2)  # zero-length segment gets the floor


def test_large_problem_solves_and_stays_accurate() -> None:
    n = 3000
    wp = np.cumsum(RNG.uniform(-1, 1, (n, 3)), axis=0)
    traj = min_snap(wp, np.ones(n - 1))
    assert traj.segments == n - 1
    assert np.max(np.abs(traj.evaluate(traj.knots_s, 0)[:, :3] - wp)) < 1e-8


def test_single_sample_matches_batch_inside_and_outside() -> None:
    wp, T, yaw = _problem(5)
    traj = min_snap(wp, T, yaw_rad=yaw, t0_s=2.0)
    times = np.concatenate([[0.0, 2.0], traj.knots_s, traj.knots_s[:-1] + 0.37, [1e3]])
    batch = traj.sample_many(times)
    for i, t in enumerate(times):
        one, ref = traj.sample(float(t)), batch.at(i)
        for k in range(5):
            assert np.allclose(one.derivative(k), ref.derivative(k), rtol=1e-12, atol=1e-12)
        assert one.yaw_rad == pytest.approx(ref.yaw_rad)
        assert one.yaw_rate_rad_s == pytest.approx(ref.yaw_rate_rad_s, abs=1e-12)
        assert one.yaw_acc_rad_s2 == pytest.approx(ref.yaw_acc_rad_s2, abs=1e-12)
