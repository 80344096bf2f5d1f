"""Minimum-snap (or -jerk, -acceleration) piecewise polynomials through N waypoints, in O(N).

Formulation (see docs/theory.md (Part I)): minimising the integral of the squared r-th
derivative, every segment of the optimum is a polynomial of degree 2r-1, fixed by the
derivatives 0..r-1 at its two knots (Hermite data). Taking the knot derivatives as the unknowns,
continuity up to r-1 holds by construction, and each segment's cost is a quadratic form in the
data of its two knots only, so the Hessian is block-tridiagonal with r x r blocks. Fixed
derivatives are eliminated in place (identity rows), the system is Jacobi-scaled, and block
cyclic reduction (vectorised block elimination) solves it in O(N r^3), one factorisation shared
by all axes with the same constraint pattern.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike

from trajectories.flat_output import FloatArray
from trajectories.polynomial import PiecewisePolynomial, monomial_cost_matrix

COST_ORDERS: dict[str, int] = {"acc": 2, "jerk": 3, "snap": 4}


@dataclass(frozen=True)
class DerivativeConstraint:
    """A position-derivative constraint at one vertex (waypoint index).

    `order` is 1 (velocity) .. r-1 for a cost of order r (so jerk at most, for minimum snap).
    `value` is the NED 3-vector it is fixed to, or None for free: optimised and continuous
    (derivatives below the cost order are always continuous at interior vertices).
    """

    vertex: int
    order: int
    value: tuple[float, float, float] | None = None


@lru_cache(maxsize=8)
def hermite_matrices(r: int) -> tuple[FloatArray, FloatArray]:
    """(M_inv, Q_hat) for degree 2r-1 on the unit interval.

    `a = M_inv @ c` maps Hermite data c = [q^(k)(0), k<r ; q^(k)(1), k<r] to monomial
    coefficients; `c^T Q_hat c` is the integral of (q^(r))^2 over [0, 1].
    """
    n = 2 * r
    M = np.zeros((n, n))
    for k in range(r):
        M[k, k] = math.factorial(k)
        for i in range(k, n):
            M[r + k, i] = math.perm(i, k)
    M_inv = np.asarray(np.linalg.inv(M), dtype=np.float64)
    Q_hat = M_inv.T @ monomial_cost_matrix(n - 1, r) @ M_inv
    Q_hat = 0.5 * (Q_hat + Q_hat.T)
    M_inv.setflags(write=False)
    Q_hat.setflags(write=False)
    return M_inv, Q_hat


def from_knot_derivatives(knots_s: ArrayLike, knot_derivs: ArrayLike) -> PiecewisePolynomial:
    """Hermite segments from derivatives 0..r-1 at every knot: shape (N+1, r, 4)."""
    knots = np.asarray(knots_s, dtype=float)
    D = np.asarray(knot_derivs, dtype=float)
    r = D.shape[1]
    M_inv, _ = hermite_matrices(r)
    T = np.diff(knots)
    scale = T[:, None] ** np.arange(r)[None, :]  # (N, r): tau-derivative = T^k * t-derivative
    c = np.concatenate([D[:-1] * scale[:, :, None], D[1:] * scale[:, :, None]], axis=1)
    coeffs = np.einsum("ij,njd->nid", M_inv, c)
    return PiecewisePolynomial(knots, coeffs)


def _block_cyclic_reduction(
    A: FloatArray, L: FloatArray, U: FloatArray, b: FloatArray
) -> FloatArray:
    """Solve a block-tridiagonal system by block cyclic reduction, in O(K) work.

    Row k reads `L[k] x[k-1] + A[k] x[k] + U[k] x[k+1] = b[k]` (L[0] and U[-1] are zero);
    A, L, U are (K, r, r) and b is (K, r, d). Each level eliminates the odd-numbered unknowns
    from their even neighbours with batched numpy operations, halving the system, so the
    work is K + K/2 + K/4 + ... = O(K) and there are only log2(K) levels of Python overhead.
    This is block Gaussian elimination in a permuted order, stable without pivoting because
    the system is symmetric positive definite (Schur complements stay SPD).
    """
    K = A.shape[0]
    if K == 1:
        return np.linalg.solve(A[0], b[0])[None]
    r, d = A.shape[1], b.shape[2]
    A_od_inv = np.asarray(np.linalg.inv(A[1::2]), dtype=np.float64)
    L_od, U_od, b_od = L[1::2], U[1::2], b[1::2]
    A_ev, L_ev, U_ev, b_ev = A[0::2], L[0::2], U[0::2], b[0::2]
    n_ev = A_ev.shape[0]
    zr = np.zeros((1, r, r))
    zb = np.zeros((1, r, d))

    def padded(x: FloatArray, zero: FloatArray) -> FloatArray:
        return np.concatenate((zero, x, zero))[: n_ev + 1]

    inv_p, L_p, U_p, b_p = (
        padded(A_od_inv, zr),
        padded(L_od, zr),
        padded(U_od, zr),
        padded(b_od, zb),
    )
    # Even row k meets odd row k-1 (padded index k/2) on the left, k+1 (k/2 + 1) on the right.
    alpha = L_ev @ inv_p[:-1]
    beta = U_ev @ inv_p[1:]
    A_new = A_ev - alpha @ U_p[:-1] - beta @ L_p[1:]
    L_new = -(alpha @ L_p[:-1])
    U_new = -(beta @ U_p[1:])
    b_new = b_ev - alpha @ b_p[:-1] - beta @ b_p[1:]
    x_ev = _block_cyclic_reduction(A_new, L_new, U_new, b_new)
    n_od = A_od_inv.shape[0]
    x_right = np.concatenate((x_ev, zb))[1 : n_od + 1]
    x_od = A_od_inv @ (b_od - L_od @ x_ev[:n_od] - U_od @ x_right)
    x = np.empty((K, r, d))
    x[0::2] = x_ev
    x[1::2] = x_od
    return x


def solve_knot_derivatives(
    durations_s: FloatArray, fixed_mask: FloatArray, fixed_values: FloatArray
) -> FloatArray:
    """Optimal knot derivatives (N+1, r, d) given which are fixed (mask (N+1, r)) and to what."""
    r = fixed_mask.shape[1]
    T = np.asarray(durations_s, dtype=float)
    _check_determined(T, fixed_mask)
    _, Q_hat = hermite_matrices(r)
    kk = np.concatenate([np.arange(r), np.arange(r)])
    exps = 1 - 2 * r + kk[:, None] + kk[None, :]
    Qs = Q_hat[None, :, :] * T[:, None, None] ** exps[None, :, :]  # (N, 2r, 2r)
    K = T.shape[0] + 1
    A = np.zeros((K, r, r))
    A[:-1] += Qs[:, :r, :r]
    A[1:] += Qs[:, r:, r:]
    B = Qs[:, :r, r:].copy()
    fixed = fixed_mask.astype(bool)
    xc = np.where(fixed[:, :, None], fixed_values, 0.0)
    # Move the fixed unknowns to the right-hand side: rhs = -H x_c.
    rhs = -np.einsum("kij,kjd->kid", A, xc)
    rhs[:-1] -= np.einsum("kij,kjd->kid", B, xc[1:])
    rhs[1:] -= np.einsum("kji,kjd->kid", B, xc[:-1])
    free = (~fixed).astype(float)
    A = A * free[:, :, None] * free[:, None, :] + np.eye(r)[None] * (1.0 - free)[:, :, None]
    B = B * free[:-1, :, None] * free[1:, None, :]
    rhs = np.where(fixed[:, :, None], fixed_values, rhs)
    # Symmetric Jacobi scaling: the unknowns mix metres with m/s^3 over very different T.
    diag = np.einsum("kii->ki", A)
    if np.any(diag <= 0.0) or not np.all(np.isfinite(diag)):
        raise ValueError("min-snap system is singular (fix more derivatives)")
    s = 1.0 / np.sqrt(diag)
    A = A * s[:, :, None] * s[:, None, :]
    B = B * s[:-1, :, None] * s[1:, None, :]
    rhs = rhs * s[:, :, None]
    try:
        L = np.concatenate((np.zeros((1, r, r)), np.transpose(B, (0, 2, 1))))
        U = np.concatenate((B, np.zeros((1, r, r))))
        x = _block_cyclic_reduction(A, L, U, rhs)
    except np.linalg.LinAlgError:
        raise ValueError("min-snap system is singular (fix more derivatives)") from None
    x = x * s[:, :, None]
    if not np.all(np.isfinite(x)):
        raise ValueError("min-snap system is singular (fix more derivatives)")
    out: FloatArray = x
    return out


def _check_determined(durations_s: FloatArray, fixed_mask: FloatArray) -> None:
    """Raise if the optimum is not unique.

    A perturbation of zero cost has p^(r) = 0 on every segment; with derivatives 0..r-1 shared
    at the knots that is one global polynomial of degree < r, so the optimum is unique exactly
    when no such nonzero polynomial meets all the fixed conditions (rank test on r columns).
    """
    r = fixed_mask.shape[1]
    knots = np.concatenate([[0.0], np.cumsum(durations_s)])
    tau = knots / knots[-1]
    k_idx, order = np.nonzero(fixed_mask)
    i = np.arange(r)
    power = i[None, :] - order[:, None]
    falling = np.array([[math.perm(int(a), int(j)) for a in i] for j in range(r)])[order]
    rows = falling * np.where(power >= 0, tau[k_idx, None] ** np.maximum(power, 0), 0.0)
    if rows.shape[0] < r or np.linalg.matrix_rank(rows) < r:
        raise ValueError(
            "the minimum is not unique: too few fixed conditions for the free ends "
            f"(fix more derivatives or add waypoints; need {r} independent conditions)"
        )


def default_fixed_mask(n_vertices: int, r: int, rest_at_ends: bool = True) -> FloatArray:
    """Positions fixed everywhere; derivatives 1..r-1 fixed (to zero) at the ends if at rest."""
    mask = np.zeros((n_vertices, r), dtype=bool)
    mask[:, 0] = True
    if rest_at_ends:
        mask[0, :] = True
        mask[-1, :] = True
    return mask


def min_snap(
    waypoints_ned_m: ArrayLike,
    durations_s: ArrayLike,
    *,
    yaw_rad: ArrayLike | None = None,
    cost_order: int = 4,
    constraints: Sequence[DerivativeConstraint] = (),
    rest_at_ends: bool = True,
    t0_s: float = 0.0,
) -> PiecewisePolynomial:
    """Minimum-derivative trajectory through `waypoints_ned_m` (N+1, 3) with segment durations.

    `cost_order` r = 4 minimises snap (degree-7 segments), 3 jerk (degree 5), 2 acceleration
    (degree 3). By default the ends are at rest (derivatives 1..r-1 zero) and interior
    derivatives are free and continuous; `constraints` override that per vertex. Yaw (radians,
    one per waypoint, unwrapped by the caller) uses the same cost with rest at both ends.
    """
    r = int(cost_order)
    if r not in (2, 3, 4):
        raise ValueError(f"cost_order = {cost_order}: must be 2 (acc), 3 (jerk) or 4 (snap)")
    wp = np.asarray(waypoints_ned_m, dtype=float)
    T = np.asarray(durations_s, dtype=float)
    if wp.ndim != 2 or wp.shape[1] != 3 or wp.shape[0] < 2:
        raise ValueError(f"need at least 2 waypoints of shape (n, 3), got {wp.shape}")
    if T.shape != (wp.shape[0] - 1,):
        raise ValueError(f"need {wp.shape[0] - 1} durations, got shape {T.shape}")
    if not (np.all(np.isfinite(wp)) and np.all(np.isfinite(T))):
        raise ValueError("waypoints and durations must be finite")
    if np.any(T <= 0.0):
        raise ValueError("segment durations must be positive")
    n_v = wp.shape[0]
    yaw = np.zeros(n_v) if yaw_rad is None else np.asarray(yaw_rad, dtype=float)
    if yaw.shape != (n_v,) or not np.all(np.isfinite(yaw)):
        raise ValueError(f"yaw_rad must be {n_v} finite values")

    pos_mask = default_fixed_mask(n_v, r, rest_at_ends)
    pos_vals = np.zeros((n_v, r, 3))
    pos_vals[:, 0, :] = wp
    for c in constraints:
        if not 0 <= c.vertex < n_v:
            raise ValueError(f"constraint vertex {c.vertex} out of range 0..{n_v - 1}")
        if not 1 <= c.order <= r - 1:
            raise ValueError(
                f"derivative order {c.order} cannot be constrained when minimising derivative "
                f"{r} (orders 1..{r - 1} only)"
            )
        if c.value is None:
            pos_mask[c.vertex, c.order] = False
        else:
            v = np.asarray(c.value, dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ValueError(f"constraint value {c.value!r} must be 3 finite numbers")
            pos_mask[c.vertex, c.order] = True
            pos_vals[c.vertex, c.order] = v

    yaw_mask = default_fixed_mask(n_v, r, rest_at_ends=True)
    yaw_vals = np.zeros((n_v, r, 1))
    yaw_vals[:, 0, 0] = yaw
    if np.array_equal(pos_mask, yaw_mask):
        D = solve_knot_derivatives(T, pos_mask, np.concatenate([pos_vals, yaw_vals], axis=2))
    else:
        D = np.concatenate(
            [
                solve_knot_derivatives(T, pos_mask, pos_vals),
                solve_knot_derivatives(T, yaw_mask, yaw_vals),
            ],
            axis=2,
        )
    knots = float(t0_s) + np.concatenate([[0.0], np.cumsum(T)])
    return from_knot_derivatives(knots, D)
