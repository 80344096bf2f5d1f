"""Batched smc4: `gcs.laws.smc4.Smc4` (the paper's torque-level law) line for line on arrays."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gcs.laws.base import ControlLaw
from gcs.sweep.laws.base import BatchOut, BatchRef, BatchState, stack, switch, time_step
from gcs.sweep.laws.vmath import V3, A, BatchLimits, euler_from_quat, validate_torque


@dataclass(frozen=True, eq=False)
class Smc4State:
    t_s: float | None
    vel: V3 | None  # paper-frame velocity at the last step
    model_acc: tuple[A, A] | None  # (theta G, -phi G) rotated to the world, last step
    dist: tuple[A, A]


def _surface(e: tuple[A, A, A, A], b: tuple[A, A, A]) -> A:
    """Eqs. 31-32: s = e3 + b3 e2 + b2 e1 + b1 e0 for the errors e0..e3 of one channel."""
    b3, b2, b1 = b
    out: A = e[3] + b3 * e[2] + b2 * e[1] + b1 * e[0]
    return out


def _snap(e: tuple[A, A, A, A], ref4: A, b: tuple[A, A, A], alpha: A, sw: A) -> A:
    """Eqs. 49-50: v = ref4 - b3 e3 - b2 e2 - b1 e1 - alpha sw(s)."""
    b3, b2, b1 = b
    out: A = ref4 - b3 * e[3] - b2 * e[2] - b1 * e[1] - alpha * sw
    return out


def _angle_acc(v: A, d2: A, d3: A, G: A, z3: A, z4: A) -> A:
    out: A = v / G - (2.0 * d3 * z3 + d2 * z4) / G**2 + 2.0 * d2 * z3**2 / G**3
    return out


class BatchSmc4:
    """`Smc4` for N vehicles (per-vehicle gains; one switching / gravity-term choice)."""

    name = "smc4"
    output_kind = "torque"

    def __init__(self, laws: list[ControlLaw]) -> None:
        gs = [law.gains for law in laws]  # type: ignore[attr-defined]
        for attr in ("switching", "gravity_term", "tilt_compensation"):
            if len({getattr(g, attr) for g in gs}) != 1:
                raise ValueError(f"smc4: one {attr} per batch")
        g0 = gs[0]
        self.switching, self.gravity_term = g0.switching, g0.gravity_term
        self.tilt_compensation = g0.tilt_compensation
        self.b11 = np.array([g.b11 for g in gs])
        self.b41 = np.array([g.b41 for g in gs])
        b = stack([g.b2 for g in gs])
        self.b2 = (b[0], b[1], b[2])
        self.alpha = stack([g.alpha for g in gs])
        self.tau = stack([g.tau for g in gs])
        self.T = np.array([g.observer_time_constant_s for g in gs])
        m = laws[0].model  # type: ignore[attr-defined]
        self.g, self.M, self.arm = m.gravity_m_s2, m.mass_kg, m.arm_length_m
        self.Ix, self.Iy, self.Iz = (float(x) for x in m.inertia_kg_m2)
        self.limits = BatchLimits.stack([law.limits for law in laws])  # type: ignore[attr-defined]
        self.n = len(laws)

    def initial_state(self) -> Smc4State:
        z = np.zeros(self.n)
        return Smc4State(None, None, None, (z, z.copy()))

    def _sw(self, k: int, s: A) -> A:
        return switch(self.switching, s, self.tau[k])

    def step(self, ls: Smc4State, st: BatchState, ref: BatchRef) -> tuple[BatchOut, Smc4State]:
        g, M, arm = self.g, self.M, self.arm
        alpha = self.alpha
        p = (st.pos[0], -st.pos[1], -st.pos[2])
        v = (st.vel[0], -st.vel[1], -st.vel[2])
        rd = [(d[0], -d[1], -d[2]) for d in (ref.derivative(k) for k in range(5))]
        roll, pitch, yaw = euler_from_quat(*st.q)
        wp, wq, wr = st.omega
        sr, cr = np.sin(roll), np.cos(roll)
        cp, tp = np.cos(pitch), np.tan(pitch)
        qr = wq * sr + wr * cr
        phi, theta, psi = roll, -pitch, -yaw
        phi1, theta1, psi1 = wp + qr * tp, -(wq * cr - wr * sr), -(qr / cp)
        psi_d, psi_d1, psi_d2 = -ref.yaw, -ref.yaw_rate, -ref.yaw_acc

        e1, e1d = p[2] - rd[0][2], v[2] - rd[1][2]
        s_z = e1d + self.b11 * e1
        v1 = rd[2][2] - self.b11 * e1d - alpha[0] * self._sw(0, s_z)
        u1 = M * (g + v1)
        if self.tilt_compensation:
            u1 = u1 / np.maximum(np.cos(phi) * np.cos(theta), 0.5)
        G = g + (rd[2][2] if self.gravity_term == "reference" else v1)
        G = np.maximum(G, 0.1 * g)
        z3, z4 = rd[3][2], rd[4][2]

        e4 = np.mod(psi - psi_d + math.pi, 2.0 * math.pi) - math.pi
        e4d = psi1 - psi_d1
        s_psi = e4d + self.b41 * e4
        v4 = psi_d2 - self.b41 * e4d - alpha[3] * self._sw(3, s_psi)
        u4 = (self.Iz / arm) * v4

        cps, sps = np.cos(psi), np.sin(psi)
        h1, h2 = theta * G, -phi * G
        hd1, hd2 = theta1 * G + theta * z3, -(phi1 * G + phi * z3)
        mx, my = cps * h1 - sps * h2, sps * h1 + cps * h2
        dx, dy = ls.dist
        dt = time_step(ls.t_s, st.t_s)
        if dt > 0.0 and ls.vel is not None and ls.model_acc is not None:
            on = self.T > 0.0
            pvx, pvy = ls.vel[0], ls.vel[1]
            pmx, pmy = ls.model_acc
            gain = dt / (self.T + dt)
            dx = np.where(on, dx + gain * ((0.5 * (pmx + mx) - (v[0] - pvx) / dt) - dx), dx)
            dy = np.where(on, dy + gain * ((0.5 * (pmy + my) - (v[1] - pvy) / dt) - dy), dy)

        x2, y2 = mx - dx, my - dy
        x3 = cps * (hd1 - psi1 * h2) - sps * (hd2 + psi1 * h1)
        y3 = sps * (hd1 - psi1 * h2) + cps * (hd2 + psi1 * h1)
        ex = (p[0] - rd[0][0], v[0] - rd[1][0], x2 - rd[2][0], x3 - rd[3][0])
        v2 = _snap(ex, rd[4][0], self.b2, alpha[1], self._sw(1, _surface(ex, self.b2)))
        ey = (p[1] - rd[0][1], v[1] - rd[1][1], y2 - rd[2][1], y3 - rd[3][1])
        v3 = _snap(ey, rd[4][1], self.b2, alpha[2], self._sw(2, _surface(ey, self.b2)))

        k1, k2 = cps * x2 + sps * y2, -sps * x2 + cps * y2
        w2 = psi1 * psi1
        hdd1 = cps * v2 + sps * v3 + 2.0 * psi1 * hd2 + psi_d2 * h2 + w2 * h1
        hdd2 = -sps * v2 + cps * v3 - 2.0 * psi1 * hd1 - psi_d2 * h1 + w2 * h2
        u2 = (self.Iy / arm) * _angle_acc(hdd1, k1, hd1, G, z3, z4)
        u3 = (self.Ix / arm) * -_angle_acc(hdd2, k2, hd2, G, z3, z4)
        torque = (arm * u3, -(arm * u2), -(arm * u4))
        tv, cv, clamped = validate_torque(u1, torque, self.limits, st.q)
        new = Smc4State(st.t_s, v, (mx, my), (dx, dy))
        return BatchOut(tv, u1, clamped, torque=cv), new
