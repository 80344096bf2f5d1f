"""Bezier curves of any order with analytic derivatives, and the Bezier flat-output trajectory.

A Bezier curve of order n on `[t0, t0 + T]` with control points P_0..P_n is
`p(t) = sum_i P_i B_{i,n}(s)`, `s = (t - t0) / T`, `B_{i,n}(s) = C(n,i) s^i (1-s)^(n-i)`.
Its k-th time derivative is again a Bezier curve, of order n-k, whose control points are the
k-th forward differences of P scaled by `n!/(n-k)! / T^k` (exact, no finite differences).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike

from trajectories.flat_output import FlatOutput, FlatOutputBatch, FloatArray
from trajectories.polynomial import PiecewisePolynomial

MAX_DERIVATIVE = 4  # snap: the highest derivative a flat output needs


@lru_cache(maxsize=64)
def _binomials(degree: int) -> FloatArray:
    out = np.array([math.comb(degree, k) for k in range(degree + 1)], dtype=float)
    out.setflags(write=False)
    return out


def bernstein_basis(s: FloatArray, degree: int) -> FloatArray:
    """Bernstein basis B_{i,degree}(s) for each s: shape (len(s), degree + 1)."""
    i = np.arange(degree + 1)
    binom = _binomials(degree)
    s_col = s[:, None]
    return binom * s_col**i * (1.0 - s_col) ** (degree - i)


def _forward_differences(points: FloatArray, k: int) -> FloatArray:
    """k-th forward differences Delta^k P_i, shape (n + 1 - k, d)."""
    return np.diff(points, n=k, axis=0) if k > 0 else points


class Bezier:
    """A d-dimensional Bezier curve of any order on `[t0_s, t0_s + duration_s]`.

    Outside the interval the curve holds its end value and all derivatives are zero (the
    Trajectory convention: a plan that has ended keeps the vehicle at its last point).
    """

    def __init__(self, control_points: ArrayLike, duration_s: float, t0_s: float = 0.0) -> None:
        points = np.array(control_points, dtype=float)
        if points.ndim == 1:
            points = points[:, None]
        if points.ndim != 2 or points.shape[0] < 2:
            raise ValueError(f"need >= 2 control points of shape (n+1, d), got {points.shape}")
        if not np.all(np.isfinite(points)):
            raise ValueError("control points must be finite")
        if not (math.isfinite(duration_s) and duration_s > 0.0):
            raise ValueError(f"duration_s = {duration_s}: must be positive and finite")
        if not math.isfinite(t0_s):
            raise ValueError(f"t0_s = {t0_s}: must be finite")
        points.setflags(write=False)
        self._points = points
        self._duration_s = float(duration_s)
        self._t0_s = float(t0_s)
        n = self.order
        # Control points of the k-th derivative curve (time-scaled), for k = 0..n.
        self._deriv_points = [
            _forward_differences(points, k) * (math.perm(n, k) / self._duration_s**k)
            for k in range(n + 1)
        ]

    @property
    def control_points(self) -> FloatArray:
        return self._points

    @property
    def order(self) -> int:
        return int(self._points.shape[0] - 1)

    @property
    def dim(self) -> int:
        return int(self._points.shape[1])

    @property
    def t0_s(self) -> float:
        return self._t0_s

    @property
    def duration_s(self) -> float:
        return self._duration_s

    def derivative_control_points(self, k: int) -> FloatArray:
        """Control points of the k-th time derivative (order n-k); empty if k > n."""
        if k > self.order:
            return np.zeros((0, self.dim))
        return self._deriv_points[k]

    def power_coefficients(self) -> FloatArray:
        """Monomial coefficients in s: p = sum_j a_j s^j, a_j = C(n,j) (Delta^j P)_0."""
        n = self.order
        return np.array(
            [math.comb(n, j) * _forward_differences(self._points, j)[0] for j in range(n + 1)]
        )

    def evaluate(self, t_s: ArrayLike, k: int = 0) -> FloatArray:
        """k-th time derivative at the times `t_s`: shape (len(t_s), d)."""
        if k < 0:
            raise ValueError(f"derivative order must be >= 0, got {k}")
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        if k > self.order:
            return np.zeros((t.shape[0], self.dim))
        s_raw = (t - self._t0_s) / self._duration_s
        s = np.clip(s_raw, 0.0, 1.0)
        values = bernstein_basis(s, self.order - k) @ self._deriv_points[k]
        if k > 0:
            outside = (s_raw < 0.0) | (s_raw > 1.0)
            values[outside] = 0.0
        return values

    @classmethod
    def from_boundary_conditions(
        cls,
        start: Sequence[ArrayLike],
        end: Sequence[ArrayLike],
        free_points: ArrayLike,
        duration_s: float,
        t0_s: float = 0.0,
        order: int | None = None,
    ) -> Bezier:
        """Solve the end control points from derivatives at both ends.

        `start[k]` / `end[k]` is the k-th derivative (0 = position, 1 = velocity, ...) at
        `t0_s` / `t0_s + duration_s`. With a start and b end conditions, P_0..P_{a-1} follow
        from the start (a triangular solve) and P_{n-b+1}..P_n from the end; the
        `n + 1 - a - b` middle points are the caller's `free_points` (shape (m, d), m may be 0).
        """
        a, b = len(start), len(end)
        if a < 1 or b < 1:
            raise ValueError("need at least the position at both ends")
        start_v = [np.atleast_1d(np.asarray(v, dtype=float)) for v in start]
        end_v = [np.atleast_1d(np.asarray(v, dtype=float)) for v in end]
        d = start_v[0].shape[0]
        for v in (*start_v, *end_v):
            if v.shape != (d,):
                raise ValueError(f"boundary conditions must all have shape ({d},), got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ValueError("boundary conditions must be finite")
        free = np.asarray(free_points, dtype=float).reshape(-1, d)
        n = a + b + free.shape[0] - 1
        if order is not None:
            if order < a + b - 1:
                raise ValueError(
                    f"order {order} is too low for {a} start and {b} end conditions "
                    f"(needs order >= {a + b - 1})"
                )
            if order != n:
                raise ValueError(
                    f"order {order} with {a} start and {b} end conditions needs "
                    f"{order + 1 - a - b} free points, got {free.shape[0]}"
                )
        if not (math.isfinite(duration_s) and duration_s > 0.0):
            raise ValueError(f"duration_s = {duration_s}: must be positive and finite")
        points = np.zeros((n + 1, d))
        # Start: k-th derivative at s=0 is n!/(n-k)!/T^k * sum_j (-1)^(k-j) C(k,j) P_j.
        for k in range(a):
            delta = start_v[k] * duration_s**k / math.perm(n, k)
            acc = delta.copy()
            for j in range(k):
                acc -= (-1) ** (k - j) * math.comb(k, j) * points[j]
            points[k] = acc
        # End: k-th derivative at s=1 uses P_{n-k}..P_n; P_{n-k} has coefficient (-1)^k.
        for k in range(b):
            delta = end_v[k] * duration_s**k / math.perm(n, k)
            acc = delta.copy()
            for j in range(1, k + 1):
                acc -= (-1) ** (k - j) * math.comb(k, j) * points[n - k + j]
            points[n - k] = acc * (-1) ** k
        points[a : a + free.shape[0]] = free
        return cls(points, duration_s, t0_s)


class BezierTrajectory:
    """Flat-output trajectory: a 3-D Bezier in NED position plus a constant or Bezier yaw."""

    def __init__(self, position: Bezier, yaw: Bezier | float = 0.0) -> None:
        if position.dim != 3:
            raise ValueError(f"position curve must be 3-D, got {position.dim}-D")
        if isinstance(yaw, Bezier):
            if yaw.dim != 1:
                raise ValueError("yaw curve must be 1-D")
            if yaw.t0_s != position.t0_s or yaw.duration_s != position.duration_s:
                raise ValueError("yaw and position curves must share their time interval")
        elif not math.isfinite(yaw):
            raise ValueError(f"yaw = {yaw}: must be finite")
        self.position = position
        self.yaw = yaw
        # Sampling goes through the equivalent power-basis polynomial: one Horner pass gives
        # all derivatives at once (Bezier.evaluate stays the reference evaluation).
        pos_c = position.power_coefficients()
        yaw_c = yaw.power_coefficients() if isinstance(yaw, Bezier) else np.array([[yaw]])
        deg = max(pos_c.shape[0], yaw_c.shape[0])
        coeffs = np.zeros((1, deg, 4))
        coeffs[0, : pos_c.shape[0], :3] = pos_c
        coeffs[0, : yaw_c.shape[0], 3] = yaw_c[:, 0]
        t0 = position.t0_s
        self._poly = PiecewisePolynomial([t0, t0 + position.duration_s], coeffs)
        # the per-step call bound straight to the polynomial's (one Python frame fewer than the
        # method below, which stays the documented one)
        self.sample = self._poly.sample  # type: ignore[method-assign]

    @property
    def t0_s(self) -> float:
        return self.position.t0_s

    @property
    def duration_s(self) -> float:
        return self.position.duration_s

    @property
    def segments(self) -> int:
        return 1

    def sample(self, t_s: float) -> FlatOutput:
        return self._poly.sample(t_s)

    def sample_exact(self, t_s: float) -> FlatOutput:
        """One sample, bit-identical to `sample_many` there (see PiecewisePolynomial)."""
        return self._poly.sample_exact(t_s)

    def sample_exact_floats(self, t_s: float) -> list[float]:
        """`sample_exact`'s 20 values as floats (see PiecewisePolynomial)."""
        return self._poly.sample_exact_floats(t_s)

    def sample_many(self, t_s: FloatArray) -> FlatOutputBatch:
        return self._poly.sample_many(t_s)
