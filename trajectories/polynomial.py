"""Piecewise-polynomial flat-output trajectories (position 3-D + yaw), NED, SI units.

Each segment i covers `[knots[i], knots[i+1]]` and is stored as monomial coefficients in the
normalised time `tau = (t - knots[i]) / T_i`, `T_i = knots[i+1] - knots[i]`, so that
`p^(k)(t) = q^(k)(tau) / T_i^k`. Normalising keeps the coefficients well scaled for any segment
length.
"""

from __future__ import annotations

import bisect
import math

import numpy as np
from numpy.typing import ArrayLike

from trajectories.flat_output import FlatOutput, FlatOutputBatch, FloatArray

MAX_DERIVATIVE = 4


def _derivative_coefficients(coeffs: FloatArray, k: int) -> FloatArray:
    """Coefficients (in tau) of the k-th tau-derivative: shape (N, deg + 1 - k, d)."""
    deg = coeffs.shape[1] - 1
    if k > deg:
        return np.zeros((coeffs.shape[0], 1, coeffs.shape[2]))
    factor = np.array([math.perm(i, k) for i in range(k, deg + 1)], dtype=float)
    out: FloatArray = coeffs[:, k:, :] * factor[None, :, None]
    return out


def monomial_cost_matrix(degree: int, r: int) -> FloatArray:
    """Q with a^T Q a = integral over [0,1] of (q^(r)(tau))^2 for q(tau) = sum a_i tau^i."""
    Q = np.zeros((degree + 1, degree + 1))
    for i in range(r, degree + 1):
        for j in range(r, degree + 1):
            Q[i, j] = math.perm(i, r) * math.perm(j, r) / (i + j - 2 * r + 1)
    return Q


class PiecewisePolynomial:
    """Flat-output trajectory made of polynomial segments; axes are (north, east, down, yaw).

    `coeffs` has shape (N, degree + 1, 4): ascending monomial coefficients in normalised time
    per segment. Outside `[knots[0], knots[-1]]` it holds the end point with zero derivatives.
    """

    def __init__(self, knots_s: ArrayLike, coeffs: ArrayLike) -> None:
        knots = np.array(knots_s, dtype=float)
        c = np.array(coeffs, dtype=float)
        if knots.ndim != 1 or knots.shape[0] < 2:
            raise ValueError("need at least two knot times")
        if c.ndim != 3 or c.shape[0] != knots.shape[0] - 1 or c.shape[2] != 4:
            raise ValueError(f"coeffs must have shape (N, degree + 1, 4), got {c.shape}")
        if not (np.all(np.isfinite(knots)) and np.all(np.isfinite(c))):
            raise ValueError("knots and coefficients must be finite")
        if np.any(np.diff(knots) <= 0.0):
            raise ValueError("knot times must be strictly increasing")
        knots.setflags(write=False)
        c.setflags(write=False)
        self._knots = knots
        self._coeffs = c
        self._durations = np.diff(knots)
        self._dcoeffs = [_derivative_coefficients(c, k) for k in range(MAX_DERIVATIVE + 1)]
        # All derivatives 0..4 stacked, zero-padded to a common length: (N, deg + 1, 5, 4).
        stacked = np.zeros((c.shape[0], c.shape[1], MAX_DERIVATIVE + 1, 4))
        for k, dc in enumerate(self._dcoeffs):
            stacked[:, : dc.shape[1], k, :] = dc
        self._stacked = stacked
        self._k_pow = np.arange(MAX_DERIVATIVE + 1, dtype=float)
        # For `sample`: per segment, the stacked coefficients divided by T_i^k and flattened to
        # (deg + 1, 5 * 4), so that one sample is the row of powers tau^j times this matrix.
        scale = self._durations[:, None] ** -self._k_pow[None, :]  # (N, 5)
        self._sample_coeffs = (stacked * scale[:, None, :, None]).reshape(
            c.shape[0], c.shape[1], -1
        )
        self._sample_rows = list(self._sample_coeffs)  # per-segment views, indexed once
        self._tau_pow = np.arange(c.shape[1], dtype=float)
        self._knot_list = [float(x) for x in knots]
        self._dur_list = [float(x) for x in self._durations]
        self._one_segment = len(self._dur_list) == 1
        # For `sample_exact`: the divisors T_i^k exactly as `evaluate_all` computes them, and
        # each segment's Horner lanes, built on its first sample (~20 us a segment: building
        # all of them here made a 1,000-segment min-snap solve 2.4x slower)
        self._stacked = stacked
        self._t_pow = self._durations[:, None] ** self._k_pow[None, :]  # (N, 5)
        self._lanes: list[list[_Lane] | None] = [None] * c.shape[0]

    @property
    def knots_s(self) -> FloatArray:
        return self._knots

    @property
    def coeffs(self) -> FloatArray:
        return self._coeffs

    @property
    def degree(self) -> int:
        return int(self._coeffs.shape[1] - 1)

    @property
    def segments(self) -> int:
        return int(self._coeffs.shape[0])

    @property
    def t0_s(self) -> float:
        return float(self._knots[0])

    @property
    def duration_s(self) -> float:
        return float(self._knots[-1] - self._knots[0])

    def evaluate(self, t_s: ArrayLike, k: int = 0) -> FloatArray:
        """k-th time derivative of all four axes at `t_s`: shape (len(t_s), 4)."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        idx = np.clip(np.searchsorted(self._knots, t, side="right") - 1, 0, self.segments - 1)
        T = self._durations[idx]
        tau_raw = (t - self._knots[idx]) / T
        tau = np.clip(tau_raw, 0.0, 1.0)[:, None]
        dc = self._dcoeffs[k] if k <= MAX_DERIVATIVE else _derivative_coefficients(self._coeffs, k)
        sel = dc[idx]  # (m, deg+1-k, 4)
        out = sel[:, -1, :].copy()
        for i in range(sel.shape[1] - 2, -1, -1):
            out = out * tau + sel[:, i, :]
        if k > 0:
            out /= (T**k)[:, None]
            outside = (t < self._knots[0]) | (t > self._knots[-1])
            out[outside] = 0.0
        return out

    def cost(self, r: int, axes: slice = slice(0, 3)) -> float:
        """Exact integral of |p^(r)|^2 over the trajectory (position axes by default)."""
        Q = monomial_cost_matrix(self.degree, r)
        c = self._coeffs[:, :, axes]
        per_seg = np.einsum("nia,ij,nja->n", c, Q, c)
        return float(np.sum(per_seg * self._durations ** (1 - 2 * r)))

    def sample(self, t_s: float) -> FlatOutput:
        """One flat output: the controller's per-step call (the maths of `evaluate_all`, as one
        row-times-matrix product: p^(k)(t) = sum_j tau^j (j!/(j-k)!) a_j / T^k)."""
        t = float(t_s)
        knots = self._knot_list
        # the segment evaluate_all picks (searchsorted, clipped); always 0 with one segment
        i = (
            0
            if self._one_segment
            else min(max(bisect.bisect_right(knots, t) - 1, 0), len(self._dur_list) - 1)
        )
        x = (t - knots[i]) / self._dur_list[i]
        # min(max(x, 0.0), 1.0) without the two builtin calls (the same value, -0.0 and NaN
        # included: max keeps its first argument unless the second is greater, min likewise)
        x = 0.0 if x < 0.0 else x
        tau = 1.0 if x > 1.0 else x
        # (5 * 4,): derivative k, axis a. np.dot is the BLAS gemv `@` calls for a vector times
        # a C-contiguous matrix, with less dispatch (tests/unit/test_fastpath_equivalence.py)
        out = np.dot(tau**self._tau_pow, self._sample_rows[i])
        if t < knots[0] or t > knots[-1]:
            out[4:] = 0.0
        item = out.item  # the yaw terms as Python floats, without a strided view
        return FlatOutput.of(
            t, out[0:3], out[4:7], out[8:11], out[12:15], out[16:19], item(3), item(7), item(11)
        )

    def sample_exact(self, t_s: float) -> FlatOutput:
        """One flat output, bit-identical to `sample_many([t_s]).at(0)`.

        The same Horner recurrence and divisions as `evaluate_all`, element by element on plain
        floats (IEEE arithmetic is the same in numpy and Python), in `sample_exact_floats`,
        which the wrappers that promise `sample_many`'s values (`Shifted`, `FixedYaw`) call
        to adjust the floats before building one `FlatOutput`. `sample`
        evaluates differently (one row-times-matrix product) and agrees with this to ~1e-15
        relative, not to the bit.
        """
        return FlatOutput.from_floats(float(t_s), self.sample_exact_floats(t_s))

    def sample_exact_floats(self, t_s: float) -> list[float]:
        """`sample_exact`'s 20 values as a new list of Python floats, derivative-major
        (position, velocity, ..., snap; each north, east, down, yaw): what the wrappers adjust
        in place before building the one `FlatOutput` (`FlatOutput.from_floats`, which
        ignores slots 15 and 19, the yaw's jerk and snap: here the polynomial's own)."""
        t = float(t_s)
        if not math.isfinite(t):  # NaN/inf: numpy's own rules
            nonfinite: list[float] = self.evaluate_all(np.array([t]))[0].ravel().tolist()
            return nonfinite
        knots = self._knot_list
        # the segment evaluate_all picks (searchsorted, clipped); always 0 with one segment
        i = (
            0
            if self._one_segment
            else min(max(bisect.bisect_right(knots, t) - 1, 0), len(self._dur_list) - 1)
        )
        x = (t - knots[i]) / self._dur_list[i]
        # np.clip(x, 0, 1) (x is never NaN here), but for -0.0 (t = -0.0 at a knot at +0.0):
        # numpy 2's clip keeps it and the lanes assume tau >= +0.0 (`_horner_lanes`), so that
        # one point takes evaluate_all itself (tests/unit/test_clamp_forms.py)
        if x > 0.0:
            tau = x if x < 1.0 else 1.0
        elif x == 0.0 and math.copysign(1.0, x) < 0.0:
            minus_zero: list[float] = self.evaluate_all(np.array([t]))[0].ravel().tolist()
            return minus_zero
        else:
            tau = 0.0
        lanes = self._lanes[i]
        if lanes is None:
            lanes = self._lanes[i] = _horner_lanes(self._stacked[i], self._t_pow[i])
        out = _horner(lanes, tau)
        if t < knots[0] or t > knots[-1]:
            out[4:] = [0.0] * 16
        return out

    def evaluate_all(self, t_s: ArrayLike) -> FloatArray:
        """Derivatives 0..4 of all four axes in one pass: shape (len(t_s), 5, 4)."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        idx = np.clip(np.searchsorted(self._knots, t, side="right") - 1, 0, self.segments - 1)
        T = self._durations[idx]
        tau = np.clip((t - self._knots[idx]) / T, 0.0, 1.0)[:, None, None]
        out: FloatArray = self._stacked[idx, -1].copy()
        for i in range(self._stacked.shape[1] - 2, -1, -1):
            out = out * tau + self._stacked[idx, i]
        out /= (T[:, None] ** self._k_pow[None, :])[:, :, None]
        outside = (t < self._knots[0]) | (t > self._knots[-1])
        out[outside, 1:, :] = 0.0
        return out

    def sample_many(self, t_s: FloatArray) -> FlatOutputBatch:
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        all_d = self.evaluate_all(t)
        d = [all_d[:, k, :] for k in range(MAX_DERIVATIVE + 1)]
        return FlatOutputBatch(
            t,
            d[0][:, :3],
            d[1][:, :3],
            d[2][:, :3],
            d[3][:, :3],
            d[4][:, :3],
            d[0][:, 3],
            d[1][:, 3],
            d[2][:, 3],
        )


_Lane = tuple[float, tuple[float, ...], float]
"""One (derivative, axis) polynomial for `_horner`: the first Horner value, the remaining
coefficients (highest power first) and the divisor T^k (1.0: no division)."""


def _horner_lanes(stacked: FloatArray, t_pow: FloatArray) -> list[_Lane]:
    """The 20 lanes (derivative k = 0..4, axis a = 0..3, k-major) of one segment.

    `evaluate_all` runs Horner over the zero-padded (deg + 1)-row stack: `out = S[deg]`, then
    `out = out * tau + S[j]`. Leading +0.0 coefficients (the padding, or true zeros) keep
    `out = +0.0` exactly for tau in [0, 1], and the first other coefficient c then gives
    `0.0 * tau + c = 0.0 + c`; so each lane starts at that value and skips the zeros, which
    changes no bit. The divisor is the one `evaluate_all` uses (T^k, from numpy's power).
    """
    deg = stacked.shape[0] - 1
    lanes: list[_Lane] = []
    for k in range(stacked.shape[1]):
        for a in range(stacked.shape[2]):
            coeffs = stacked[:, k, a].tolist()
            top = deg
            while top > 0 and coeffs[top] == 0.0 and math.copysign(1.0, coeffs[top]) > 0.0:
                top -= 1
            first = coeffs[top] + 0.0 if top < deg else coeffs[top]
            rest = tuple(coeffs[top - 1 :: -1]) if top > 0 else ()
            lanes.append((first, rest, float(t_pow[k]) if k > 0 else 1.0))
    return lanes


def _horner(lanes: list[_Lane], tau: float) -> list[float]:
    """Evaluate every lane at tau (see `_horner_lanes`), divided by its T^k."""
    out: list[float] = []
    for first, rest, divisor in lanes:
        o = first
        for c in rest:
            o = o * tau + c
        out.append(o / divisor if divisor != 1.0 else o)
    return out
