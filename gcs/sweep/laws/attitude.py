"""Batched smc2, se3, pid and ff: the scalar laws (gcs/laws/*.py) line for line on arrays."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.laws.base import ControlLaw
from gcs.sweep.laws.base import BatchOut, BatchRef, BatchState, stack, switch, time_step
from gcs.sweep.laws.vmath import (
    V3,
    A,
    BatchIntent,
    BatchLimits,
    Q,
    attitude_from_thrust_axis,
    flat_attitude,
    quat_from_rotmat,
    validate_attitude,
)


def _out(
    q: Q, omega: V3, thrust: A, lim: BatchLimits, state: BatchState, intent: BatchIntent
) -> BatchOut:
    qv, wv, tv, clamped = validate_attitude(q, omega, thrust, lim, state.q, intent)
    return BatchOut(tv, thrust, clamped, qv, wv)


@dataclass(frozen=True, eq=False)
class Smc2State:
    t_s: float | None
    integral: V3
    surface_filtered: V3 | None = None  # the low-pass sliding variable (None: first step)


def smc2_batchable(law: ControlLaw) -> bool:
    """Whether `BatchSmc2` has this smc2's options: the surface low-pass and both gravity
    terms, not the adaptive boundary layer or super-twisting (those fly one by one)."""
    g = law.gains  # type: ignore[attr-defined]
    return bool(g.switching != "super_twisting" and g.boundary == "fixed")


class _BatchAttitude:
    """What every batched attitude law keeps of its N laws: the nominal mass and gravity (one
    model for the batch, as the sweep builds it) and the stacked output limits."""

    output_kind = "attitude"
    mass: float
    g: float
    limits: BatchLimits

    def initial_state(self) -> Any:  # None: no memory (se3, ff); smc2 and pid override it
        return None

    def _model_and_limits(self, laws: list[ControlLaw]) -> None:
        m = laws[0].model  # type: ignore[attr-defined]
        self.mass, self.g = m.mass_kg, m.gravity_m_s2
        self.limits = BatchLimits.stack([law.limits for law in laws])  # type: ignore[attr-defined]


class BatchSmc2(_BatchAttitude):
    """`gcs.laws.smc2.Smc2` for N vehicles (per-vehicle gains)."""

    name = "smc2"

    def __init__(self, laws: list[ControlLaw]) -> None:
        gs = [law.gains for law in laws]  # type: ignore[attr-defined]
        switching = {g.switching for g in gs}
        if len(switching) != 1:
            raise ValueError("smc2: one switching function per batch")
        self.switching = switching.pop()
        self.c1, self.c0, self.k = (
            stack([g.c1 for g in gs]),
            stack([g.c0 for g in gs]),
            stack([g.k for g in gs]),
        )
        self.alpha, self.tau = stack([g.alpha for g in gs]), stack([g.tau for g in gs])
        self.lim_i = np.array([g.max_integral_m_s for g in gs])
        if not all(smc2_batchable(law) for law in laws):
            raise ValueError("smc2: adaptive boundary / super-twisting have no batched form")
        gravity = {g.gravity_term for g in gs}
        if len(gravity) != 1:
            raise ValueError("smc2: one gravity_term per batch")
        self.reference_gravity = gravity.pop() == "reference"
        self.filter_hz = stack([g.surface_filter_hz for g in gs])
        self.smooth = np.array([g.smooth for g in gs])  # per vehicle: Smc2SmoothState
        self.filtered = bool(np.any(self.smooth))
        self._model_and_limits(laws)
        self.n = len(laws)

    def initial_state(self) -> Smc2State:
        z = np.zeros(self.n)
        return Smc2State(None, (z, z.copy(), z.copy()))

    def _filter(self, s: A, prev: V3 | None, j: int, dt: float) -> A:
        """`Smc2._smooth_reaching`'s low-pass: s_f + (1 - exp(-2 pi f dt)) (s - s_f) where
        f > 0, s on the first step."""
        if prev is None:
            return s
        f, p = self.filter_hz[j], prev[j]
        out: A = np.where(f > 0.0, p + (1.0 - np.exp(-2.0 * math.pi * f * dt)) * (s - p), s)
        return out

    def _map(self, acc: V3, ref: BatchRef) -> tuple[A, Q, V3, V3]:
        """The flatness map of `Smc2.step`: exact, or with `gravity_term = "reference"` the
        axis from (a_x, a_y, a_z,ref) and T = M (g - a_z) |f| / f_z (`_map_reference_gravity`)
        where g - a_z,ref > 0.1 g; last, the thrust vector validation falls back on (the
        scalar law's `ThrustIntent`)."""
        m, g = self.mass, self.g
        exact = flat_attitude(acc, ref.jerk, ref.yaw, ref.yaw_rate, m, g)
        vec: V3 = (-m * acc[0], -m * acc[1], m * (g - acc[2]))
        if not self.reference_gravity:
            return (*exact, vec)
        raz = ref.acc[2]
        use = g - raz > 0.1 * g
        if not np.any(use):
            return (*exact, vec)
        _, q, omega = flat_attitude((acc[0], acc[1], raz), ref.jerk, ref.yaw, ref.yaw_rate, m, g)
        fx, fy, fz = -acc[0], -acc[1], g - raz
        norm = np.sqrt(fx * fx + fy * fy + fz * fz)
        thrust = m * (g - acc[2]) * norm / np.where(use, fz, 1.0)
        t = np.maximum(thrust, self.limits.min_thrust_n) / norm
        t0, q0, w0 = exact
        return (
            np.where(use, thrust, t0),
            (
                np.where(use, q[0], q0[0]),
                np.where(use, q[1], q0[1]),
                np.where(use, q[2], q0[2]),
                np.where(use, q[3], q0[3]),
            ),
            (
                np.where(use, omega[0], w0[0]),
                np.where(use, omega[1], w0[1]),
                np.where(use, omega[2], w0[2]),
            ),
            (
                np.where(use, t * fx, vec[0]),
                np.where(use, t * fy, vec[1]),
                np.where(use, t * fz, vec[2]),
            ),
        )

    def step(self, ls: Smc2State, st: BatchState, ref: BatchRef) -> tuple[BatchOut, Smc2State]:
        dt = time_step(ls.t_s, st.t_s)
        lim = self.lim_i
        ints, acc, used = [], [], []
        for j in range(3):
            e = st.pos[j] - ref.pos[j]
            ed = st.vel[j] - ref.vel[j]
            i = np.minimum(np.maximum(ls.integral[j] + e * dt, -lim), lim)
            c1, c0 = self.c1[j], self.c0[j]
            s = ed + c1 * e + c0 * i
            if self.filtered:
                s = self._filter(s, ls.surface_filtered, j, dt)
            k_s, a_sw = self.k[j] * s, self.alpha[j] * switch(self.switching, s, self.tau[j])
            base = ref.acc[j] - c1 * ed - c0 * e
            # the scalar law's two groupings: a - k s - alpha sw, or (options on) a - (k s + ...)
            a = np.where(self.smooth, base - (k_s + a_sw), base - k_s - a_sw)
            ints.append(i)
            acc.append(a)
            used.append(s)
        thrust, q, omega, vec = self._map((acc[0], acc[1], acc[2]), ref)
        filtered = (used[0], used[1], used[2]) if self.filtered else None
        intent = BatchIntent(vec, ref.yaw, ref.yaw_rate)
        return _out(q, omega, thrust, self.limits, st, intent), Smc2State(
            st.t_s, (ints[0], ints[1], ints[2]), filtered
        )


class BatchSe3(_BatchAttitude):
    """`gcs.laws.se3.Se3` for N vehicles."""

    name = "se3"

    def __init__(self, laws: list[ControlLaw]) -> None:
        self.kx = np.array([law.kx for law in laws])  # type: ignore[attr-defined]
        self.kv = np.array([law.kv for law in laws])  # type: ignore[attr-defined]
        # the vertical gains (None: Lee's scalar gains, the horizontal ones)
        self.kx_z = np.array([law.kx if law.kx_z is None else law.kx_z for law in laws])  # type: ignore[attr-defined]
        self.kv_z = np.array([law.kv if law.kv_z is None else law.kv_z for law in laws])  # type: ignore[attr-defined]
        self._model_and_limits(laws)

    def step(self, ls: None, st: BatchState, ref: BatchRef) -> tuple[BatchOut, None]:
        m, g, kx, kv = self.mass, self.g, self.kx, self.kv
        e = [st.pos[j] - ref.pos[j] for j in range(3)]
        ed = [st.vel[j] - ref.vel[j] for j in range(3)]
        ra = ref.acc
        Ax = -kx * e[0] - kv * ed[0] + m * ra[0]
        Ay = -kx * e[1] - kv * ed[1] + m * ra[1]
        Az = -self.kx_z * e[2] - self.kv_z * ed[2] - m * g + m * ra[2]
        n = np.sqrt(Ax * Ax + Ay * Ay + Az * Az)
        big = n > 1e-9
        b3x = np.where(big, -Ax / n, 0.0)
        b3y = np.where(big, -Ay / n, 0.0)
        b3z = np.where(big, -Az / n, 1.0)
        c, s = np.cos(ref.yaw), np.sin(ref.yaw)
        b2x, b2y, b2z = -b3z * s, b3z * c, b3x * s - b3y * c
        nb = np.maximum(np.sqrt(b2x * b2x + b2y * b2y + b2z * b2z), 1e-9)
        b2x, b2y, b2z = b2x / nb, b2y / nb, b2z / nb
        b1x, b1y, b1z = b2y * b3z - b2z * b3y, b2z * b3x - b2x * b3z, b2x * b3y - b2y * b3x
        q = quat_from_rotmat(b1x, b2x, b3x, b1y, b2y, b3y, b1z, b2z, b3z)
        w, x, y, z = st.q
        thrust = -(
            Ax * (2.0 * (x * z + w * y))
            + Ay * (2.0 * (y * z - w * x))
            + Az * (1.0 - 2.0 * (x * x + y * y))
        )
        _, _, omega = flat_attitude(ra, ref.jerk, ref.yaw, ref.yaw_rate, m, g)
        intent = BatchIntent((-Ax, -Ay, -Az), ref.yaw, ref.yaw_rate, lee=True)
        return _out(q, omega, thrust, self.limits, st, intent), None


@dataclass(frozen=True, eq=False)
class PidState:
    t_s: float | None
    integral: V3
    prev_vel: V3 | None


class BatchPid(_BatchAttitude):
    """`gcs.laws.pid.Pid` for N vehicles."""

    name = "pid"

    def __init__(self, laws: list[ControlLaw]) -> None:
        gs = [law.gains for law in laws]  # type: ignore[attr-defined]
        self.p, self.vp = stack([g.p for g in gs]), stack([g.vel_p for g in gs])
        self.vi, self.vd = stack([g.vel_i for g in gs]), stack([g.vel_d for g in gs])
        self.lim_i = np.array([g.max_integral_m_s2 for g in gs])
        self._model_and_limits(laws)
        self.n = len(laws)

    def initial_state(self) -> PidState:
        z = np.zeros(self.n)
        return PidState(None, (z, z.copy(), z.copy()), None)

    def step(self, ls: PidState, st: BatchState, ref: BatchRef) -> tuple[BatchOut, PidState]:
        g, lim = self.g, self.lim_i
        dt = time_step(ls.t_s, st.t_s)
        use_d = dt > 0.0 and ls.prev_vel is not None
        integral, acc = [], []
        for j in range(3):
            ei = st.pos[j] - ref.pos[j]
            vel_err = (ref.vel[j] - self.p[j] * ei) - st.vel[j]
            assert not use_d or ls.prev_vel is not None
            acc_meas: A | float = (st.vel[j] - ls.prev_vel[j]) / dt if use_d else 0.0  # type: ignore[index]
            ii = np.minimum(np.maximum(ls.integral[j] + self.vi[j] * vel_err * dt, -lim), lim)
            integral.append(ii)
            acc.append(ref.acc[j] + self.vp[j] * vel_err + ii - self.vd[j] * acc_meas)
        zx, zy, zz = -acc[0], -acc[1], np.full(self.n, g)
        n = np.sqrt(zx * zx + zy * zy + zz * zz)
        zx, zy, zz = zx / n, zy / n, zz / n
        thrust = self.mass * (g - acc[2]) / zz
        q = quat_from_rotmat(*attitude_from_thrust_axis(zx, zy, zz, ref.yaw))
        z = np.zeros(self.n)
        t = np.maximum(thrust, self.limits.min_thrust_n)
        intent = BatchIntent((t * zx, t * zy, t * zz), ref.yaw, ref.yaw_rate)
        out = _out(q, (z, z, ref.yaw_rate), thrust, self.limits, st, intent)
        return out, PidState(st.t_s, (integral[0], integral[1], integral[2]), st.vel)


class BatchFf(_BatchAttitude):
    """`gcs.laws.ff.FeedForward` for N vehicles."""

    name = "ff"

    def __init__(self, laws: list[ControlLaw]) -> None:
        self._model_and_limits(laws)

    def step(self, ls: Any, st: BatchState, ref: BatchRef) -> tuple[BatchOut, None]:
        m, g, ra = self.mass, self.g, ref.acc
        thrust, q, omega = flat_attitude(ra, ref.jerk, ref.yaw, ref.yaw_rate, m, g)
        intent = BatchIntent((-m * ra[0], -m * ra[1], m * (g - ra[2])), ref.yaw, ref.yaw_rate)
        return _out(q, omega, thrust, self.limits, st, intent), None
