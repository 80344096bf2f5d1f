"""Batched smc2, se3, pid and ff: the scalar laws (gcs/laws/*.py) line for line on arrays."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.laws.base import ControlLaw
from gcs.sweep.laws.base import BatchOut, BatchRef, BatchState, stack, switch, time_step
from gcs.sweep.laws.vmath import (
    V3,
    A,
    BatchLimits,
    Q,
    attitude_from_thrust_axis,
    flat_attitude,
    quat_from_rotmat,
    validate_attitude,
)


def _out(q: Q, omega: V3, thrust: A, lim: BatchLimits, state: BatchState) -> BatchOut:
    qv, wv, tv, clamped = validate_attitude(q, omega, thrust, lim, state.q)
    return BatchOut(tv, thrust, clamped, qv, wv)


@dataclass(frozen=True, eq=False)
class Smc2State:
    t_s: float | None
    integral: V3


class BatchSmc2:
    """`gcs.laws.smc2.Smc2` for N vehicles (per-vehicle gains)."""

    name = "smc2"
    output_kind = "attitude"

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
        m = laws[0].model  # type: ignore[attr-defined]
        self.mass, self.g = m.mass_kg, m.gravity_m_s2
        self.limits = BatchLimits.stack([law.limits for law in laws])  # type: ignore[attr-defined]
        self.n = len(laws)

    def initial_state(self) -> Smc2State:
        z = np.zeros(self.n)
        return Smc2State(None, (z, z.copy(), z.copy()))

    def step(self, ls: Smc2State, st: BatchState, ref: BatchRef) -> tuple[BatchOut, Smc2State]:
        dt = time_step(ls.t_s, st.t_s)
        lim = self.lim_i
        ints, acc = [], []
        for j in range(3):
            e = st.pos[j] - ref.pos[j]
            ed = st.vel[j] - ref.vel[j]
            i = np.minimum(np.maximum(ls.integral[j] + e * dt, -lim), lim)
            c1, c0 = self.c1[j], self.c0[j]
            s = ed + c1 * e + c0 * i
            a = (
                ref.acc[j]
                - c1 * ed
                - c0 * e
                - self.k[j] * s
                - self.alpha[j] * switch(self.switching, s, self.tau[j])
            )
            ints.append(i)
            acc.append(a)
        thrust, q, omega = flat_attitude(
            (acc[0], acc[1], acc[2]), ref.jerk, ref.yaw, ref.yaw_rate, self.mass, self.g
        )
        return _out(q, omega, thrust, self.limits, st), Smc2State(
            st.t_s, (ints[0], ints[1], ints[2])
        )


class BatchSe3:
    """`gcs.laws.se3.Se3` for N vehicles."""

    name = "se3"
    output_kind = "attitude"

    def __init__(self, laws: list[ControlLaw]) -> None:
        self.kx = np.array([law.kx for law in laws])  # type: ignore[attr-defined]
        self.kv = np.array([law.kv for law in laws])  # type: ignore[attr-defined]
        m = laws[0].model  # type: ignore[attr-defined]
        self.mass, self.g = m.mass_kg, m.gravity_m_s2
        self.limits = BatchLimits.stack([law.limits for law in laws])  # type: ignore[attr-defined]

    def initial_state(self) -> None:
        return None

    def step(self, ls: None, st: BatchState, ref: BatchRef) -> tuple[BatchOut, None]:
        m, g, kx, kv = self.mass, self.g, self.kx, self.kv
        e = [st.pos[j] - ref.pos[j] for j in range(3)]
        ed = [st.vel[j] - ref.vel[j] for j in range(3)]
        ra = ref.acc
        Ax = -kx * e[0] - kv * ed[0] + m * ra[0]
        Ay = -kx * e[1] - kv * ed[1] + m * ra[1]
        Az = -kx * e[2] - kv * ed[2] - m * g + m * ra[2]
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
        return _out(q, omega, thrust, self.limits, st), None


@dataclass(frozen=True, eq=False)
class PidState:
    t_s: float | None
    integral: V3
    prev_vel: V3 | None


class BatchPid:
    """`gcs.laws.pid.Pid` for N vehicles."""

    name = "pid"
    output_kind = "attitude"

    def __init__(self, laws: list[ControlLaw]) -> None:
        gs = [law.gains for law in laws]  # type: ignore[attr-defined]
        self.p, self.vp = stack([g.p for g in gs]), stack([g.vel_p for g in gs])
        self.vi, self.vd = stack([g.vel_i for g in gs]), stack([g.vel_d for g in gs])
        self.lim_i = np.array([g.max_integral_m_s2 for g in gs])
        m = laws[0].model  # type: ignore[attr-defined]
        self.mass, self.g = m.mass_kg, m.gravity_m_s2
        self.limits = BatchLimits.stack([law.limits for law in laws])  # type: ignore[attr-defined]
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
        out = _out(q, (z, z, ref.yaw_rate), thrust, self.limits, st)
        return out, PidState(st.t_s, (integral[0], integral[1], integral[2]), st.vel)


class BatchFf:
    """`gcs.laws.ff.FeedForward` for N vehicles."""

    name = "ff"
    output_kind = "attitude"

    def __init__(self, laws: list[ControlLaw]) -> None:
        m = laws[0].model  # type: ignore[attr-defined]
        self.mass, self.g = m.mass_kg, m.gravity_m_s2
        self.limits = BatchLimits.stack([law.limits for law in laws])  # type: ignore[attr-defined]

    def initial_state(self) -> None:
        return None

    def step(self, ls: Any, st: BatchState, ref: BatchRef) -> tuple[BatchOut, None]:
        thrust, q, omega = flat_attitude(
            ref.acc, ref.jerk, ref.yaw, ref.yaw_rate, self.mass, self.g
        )
        return _out(q, omega, thrust, self.limits, st), None
