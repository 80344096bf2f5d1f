"""smc4: the paper's flatness-based sliding-mode law at torque level (thrust + three torques).

Written in the paper's frame (north-west-up world, FLU body; conversions in flightdefs.frames) on
the small-angle model x'' = theta G, y'' = -phi G, z'' = u1/M - g, theta'' = l u2/Iy,
phi'' = l u3/Ix (eqs. 7-11), with G = g + z''. Sliding surfaces (30-32), reaching law (36),
corrected flat-output derivatives v1..v3 (48-50) fed to the flatness inversion (16, 28, 29).
The paper leaves yaw uncontrolled; we add psi'' = l u4/Iz (eq. 6 without coupling) with the
surface s_psi = e4' + b41 e4. e2'' and e2''' come from the measured attitude through the model:
x'' = theta G, x''' = theta' G + theta z''' (z''' := zd'''). At any yaw the model is eqs. 1-2
linearised at the measured psi: (theta G, -phi G) is the acceleration in the heading frame,
rotated into the world frame with the exact psi' terms. See docs/theory.md (Part III, 3).

`smc4.switching = "super_twisting"` replaces each channel's alpha sw(s) by the super-twisting
term k1 |s|^(1/2) sgn(s) - v, v' = -k2 sgn(s) (a second-order sliding mode: the discontinuity
only in v', so the command is continuous without a boundary layer; Part III section 4.1).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property, partial

import numpy as np

from flightdefs.frames import paper_euler_f, paper_torque_to_frd_f, wrap_angle
from gcs.laws.base import LawStep
from gcs.laws.common import (
    GainedLaw,
    build,
    finish_torque,
    floats,
    law_inputs,
    time_step,
)
from gcs.laws.gains import SWITCHING_NAMES, GainsDoc, poly_from_poles, switching_function
from gcs.types import FloatArray, VehicleState
from trajectories import FlatOutput


@dataclass(frozen=True, eq=False)
class Smc4State:
    """Last time; for the optional acceleration observer, the last paper-frame velocity, the
    model's horizontal acceleration (theta G, -phi G) then, and the disturbance estimate."""

    t_s: float | None = None
    vel_paper_m_s: FloatArray | None = None
    model_acc_xy_m_s2: FloatArray | None = None
    disturbance_xy_m_s2: FloatArray = field(default_factory=lambda: np.zeros(2))


@dataclass(frozen=True, eq=False)
class Smc4TwistState(Smc4State):
    """`Smc4State` plus the super-twisting integrals v of the channels (z, x, y, yaw), in the
    paper frame, in the unit of each channel's v (m/s^2, m/s^4, m/s^4, rad/s^2)."""

    twist: FloatArray = field(default_factory=lambda: np.zeros(4))


SMC4_SWITCHING_NAMES = (*SWITCHING_NAMES, "super_twisting")


@dataclass(frozen=True)
class Smc4Gains:
    """Sliding-surface coefficients and reaching-law gains (paper notation)."""

    b11: float
    b2: FloatArray  # (b23, b22, b21) for x and (b33, b32, b31) for y
    b41: float
    alpha: FloatArray  # alpha1 (z), alpha2 (x), alpha3 (y), alpha4 (yaw)
    tau: FloatArray  # same order
    switching: str
    gravity_term: str
    tilt_compensation: bool
    observer_time_constant_s: float  # 0 = off (the paper's pure model-based e'', e''')
    st_k1: FloatArray = field(default_factory=lambda: np.zeros(4))  # same order as alpha
    st_k2: FloatArray = field(default_factory=lambda: np.zeros(4))
    max_twist: FloatArray = field(default_factory=lambda: np.zeros(4))

    @staticmethod
    def from_doc(doc: GainsDoc) -> Smc4Gains:
        return Smc4Gains(
            b11=float(poly_from_poles(doc.poles("smc4.z.poles_rad_s", 1))[0]),
            b2=poly_from_poles(doc.poles("smc4.xy.poles_rad_s", 3)),
            b41=float(poly_from_poles(doc.poles("smc4.yaw.poles_rad_s", 1))[0]),
            alpha=np.array(
                [
                    doc.number("smc4.z.alpha", allow_zero=True),
                    doc.number("smc4.xy.alpha", allow_zero=True),
                    doc.number("smc4.xy.alpha", allow_zero=True),
                    doc.number("smc4.yaw.alpha", allow_zero=True),
                ]
            ),
            tau=np.array(
                [
                    doc.number("smc4.z.tau"),
                    doc.number("smc4.xy.tau"),
                    doc.number("smc4.xy.tau"),
                    doc.number("smc4.yaw.tau"),
                ]
            ),
            switching=doc.choice("smc4.switching", SMC4_SWITCHING_NAMES),
            gravity_term=doc.choice("smc4.gravity_term", ("reference", "command")),
            tilt_compensation=doc.flag("smc4.tilt_compensation"),
            observer_time_constant_s=doc.number("smc4.observer_time_constant_s", allow_zero=True),
            st_k1=_per_channel(doc, "st_k1"),
            st_k2=_per_channel(doc, "st_k2"),
            max_twist=_per_channel(doc, "max_twist"),
        )


def _per_channel(doc: GainsDoc, key: str) -> FloatArray:
    """A smc4 gain of every channel in the order z, x, y, yaw (x and y share smc4.xy)."""
    tables = ("z", "xy", "xy", "yaw")
    return np.array([doc.number(f"smc4.{t}.{key}", allow_zero=True) for t in tables])


class _Twist:
    """The super-twisting terms of one step: term(i, s) = k1 |s|^(1/2) sgn(s) - v_i with
    v_i <- clamp(v_i - k2 sgn(s) dt, +-max) (the v of this step; `v` keeps them)."""

    def __init__(self, gains: Smc4Gains, twist: FloatArray, dt: float) -> None:
        self.k1: list[float] = gains.st_k1.tolist()
        self.k2: list[float] = gains.st_k2.tolist()
        self.lim: list[float] = gains.max_twist.tolist()
        self.v: list[float] = twist.tolist()
        self.dt = dt

    def term(self, i: int, s: float) -> float:
        sign = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
        self.v[i] = min(max(self.v[i] - self.k2[i] * sign * self.dt, -self.lim[i]), self.lim[i])
        return self.k1[i] * math.sqrt(abs(s)) * sign - self.v[i]


def _chain(
    e: Sequence[float],
    ref4: float,
    b: Sequence[float],
    alpha: float,
    sw: Callable[[float], float],
) -> tuple[float, float]:
    """Relative-degree-4 channel: (s, v) for errors e = (e, e', e'', e''') (eqs. 31, 49)."""
    b3, b2, b1 = b
    s = e[3] + b3 * e[2] + b2 * e[1] + b1 * e[0]
    v = ref4 - b3 * e[3] - b2 * e[2] - b1 * e[1] - alpha * sw(s)
    return s, v


def _reaching_terms(
    alpha: list[float], sws: list[Callable[[float], float]], twist: _Twist | None
) -> list[Callable[[float], float]]:
    """Each channel's reaching term as a function of s: alpha sw(s), or super-twisting's."""
    if twist is None:
        return [partial(_scaled, a, sw) for a, sw in zip(alpha, sws, strict=True)]
    return [partial(twist.term, i) for i in range(4)]


def _scaled(alpha: float, sw: Callable[[float], float], s: float) -> float:
    return alpha * sw(s)


def _angle_acc(v: float, d2: float, d3: float, G: float, z3: float, z4: float) -> float:
    """Eq. (28): theta'' for x'''' := v, given x'', x''' and z''', z'''' (G = g + z'')."""
    return v / G - (2.0 * d3 * z3 + d2 * z4) / G**2 + 2.0 * d2 * z3**2 / G**3


@dataclass(frozen=True)
class Smc4(GainedLaw[Smc4Gains]):
    """The paper's law; see the module docstring."""

    name: str = "smc4"
    output_kind = "torque"
    gains_type = Smc4Gains

    def initial_state(self) -> Smc4State:
        return Smc4TwistState() if self.gains.switching == "super_twisting" else Smc4State()

    @cached_property
    def _consts(
        self,
    ) -> tuple[list[float], list[float], list[Callable[[float], float]], list[float]]:
        """(b2 coefficients, alphas, switching functions, inertia) as plain floats, built once."""
        gk = self.gains
        name = "boundary" if gk.switching == "super_twisting" else gk.switching
        sws = [switching_function(name, t) for t in gk.tau.tolist()]
        return gk.b2.tolist(), gk.alpha.tolist(), sws, floats(self.model.inertia_kg_m2)

    def _observe(
        self, law_state: Smc4State, v: Sequence[float], mx: float, my: float, dt: float
    ) -> tuple[FloatArray, float, float]:
        """The disturbance estimate (world frame; drag, wind) after this step, as an array and
        as floats: the velocity difference over the last step against the model acceleration
        averaged over it, through a first-order filter of `observer_time_constant_s` (0: off,
        the estimate stays 0)."""
        dist = law_state.disturbance_xy_m_s2
        dx, dy = floats(dist)
        T = self.gains.observer_time_constant_s
        if (
            T > 0.0
            and dt > 0.0
            and law_state.vel_paper_m_s is not None
            and law_state.model_acc_xy_m_s2 is not None
        ):
            pvx, pvy = floats(law_state.vel_paper_m_s[:2])
            pmx, pmy = floats(law_state.model_acc_xy_m_s2)
            gain = dt / (T + dt)
            dx = dx + gain * ((0.5 * (pmx + mx) - (v[0] - pvx) / dt) - dx)
            dy = dy + gain * ((0.5 * (pmy + my) - (v[1] - pvy) / dt) - dy)
            dist = np.array([dx, dy])
        return dist, dx, dy

    def step(self, law_state: Smc4State, state: VehicleState, ref: FlatOutput) -> LawStep:
        m, gk = self.model, self.gains
        g, M, arm = m.gravity_m_s2, m.mass_kg, m.arm_length_m
        _, alpha, sws, (Ix, Iy, Iz) = self._consts

        # Everything below is in the paper frame (x north, y west, z up; FLU body):
        # p_paper = (n, -e, -d), and likewise for every reference derivative.
        # (reflect_c_f written out: (x, y, z) -> (x, -y, -z))
        (pn, pe, pd), (vn, ve, vd), qm, *derivs = law_inputs(state, ref)
        p, v = (pn, -pe, -pd), (vn, -ve, -vd)
        rd = [(x, -y, -z) for x, y, z in (*derivs, floats(ref.snap_ned_m_s4))]
        # Paper Euler angles (phi, theta, psi) = (roll, -pitch, -yaw) and their rates.
        euler = paper_euler_f(qm, floats(state.omega_frd_rad_s))
        phi, theta, psi, _, _, psi1 = euler
        psi_d, psi_d1, psi_d2 = -ref.yaw_rad, -ref.yaw_rate_rad_s, -ref.yaw_acc_rad_s2

        # z channel (relative degree 2): eqs. (30), (48), (45).
        e1, e1d = p[2] - rd[0][2], v[2] - rd[1][2]
        s_z = e1d + gk.b11 * e1
        dt = time_step(law_state.t_s, state.t_s)
        twist = _Twist(gk, law_state.twist, dt) if isinstance(law_state, Smc4TwistState) else None
        reach = _reaching_terms(alpha, sws, twist)
        v1 = rd[2][2] - gk.b11 * e1d - reach[0](s_z)
        u1 = M * (g + v1)
        if gk.tilt_compensation:
            u1 /= max(math.cos(phi) * math.cos(theta), 0.5)

        G = g + (rd[2][2] if gk.gravity_term == "reference" else v1)
        G = max(G, 0.1 * g)  # the inversion divides by G; never by ~0 (free fall)

        # yaw channel (ours): psi'' = l u4 / Iz.
        e4, e4d = wrap_angle(psi - psi_d), psi1 - psi_d1
        s_psi = e4d + gk.b41 * e4
        v4 = psi_d2 - gk.b41 * e4d - reach[3](s_psi)
        u4 = (Iz / arm) * v4

        # x, y channels: sliding variables, snap commands, commanded theta'' and phi''.
        (s_x, s_y, v2, v3), (theta2, phi2), (mx, my), dist = self._horizontal(
            law_state, p, v, rd, euler, G, psi_d2, dt, reach
        )
        u2, u3 = (Iy / arm) * theta2, (Ix / arm) * phi2

        # Paper torque (l u3, l u2, l u4) about FLU is (l u3, -l u2, -l u4) about FRD.
        torque = paper_torque_to_frd_f(u2, u3, u4, arm)
        rp, rv = rd[0], rd[1]
        new_state = build(
            Smc4State if twist is None else Smc4TwistState,
            t_s=state.t_s,
            vel_paper_m_s=np.array(v),
            model_acc_xy_m_s2=np.array([mx, my]),
            disturbance_xy_m_s2=dist,
            **({} if twist is None else {"twist": np.array(twist.v)}),
        )
        return finish_torque(
            float(u1),
            torque,
            self.limits,
            qm,
            new_state,
            (
                (pn - rp[0], pe + rp[1], pd + rp[2]),
                (vn - rv[0], ve + rv[1], vd + rv[2]),
                # paper (x, y, z, psi) -> NED axes: (x, -y, -z, -psi)
                (s_x, -s_y, -s_z, -s_psi),
                (v2, -v3, -v1, -v4),
            ),
        )

    def _horizontal(
        self,
        law_state: Smc4State,
        p: Sequence[float],
        v: Sequence[float],
        rd: Sequence[Sequence[float]],
        euler: Sequence[float],
        G: float,
        psi_d2: float,
        dt: float,
        reach: Sequence[Callable[[float], float]],
    ) -> tuple[
        tuple[float, float, float, float], tuple[float, float], tuple[float, float], FloatArray
    ]:
        """The x, y channels in the paper frame: ((s_x, s_y, v2, v3), the commanded theta'' and
        phi'', the model's world acceleration (mx, my), the disturbance estimate after it)."""
        b2 = self._consts[0]
        phi, theta, psi, phi1, theta1, psi1 = euler
        z3, z4 = rd[3][2], rd[4][2]
        # Horizontal model in the heading frame (eqs. 1-2 linearised in phi, theta at the
        # measured psi): h = (theta G, -phi G) and h' = (theta' G + theta z''', -(phi' G +
        # phi z''')) are the heading-frame acceleration and its derivative; the world ones are
        # R(psi) h and R(psi)(h' + psi' J h), J = [[0, -1], [1, 0]]. At psi = 0 this is the
        # paper's x'' = theta G, y'' = -phi G.
        cps, sps = math.cos(psi), math.sin(psi)
        h1, h2 = theta * G, -phi * G
        hd1, hd2 = theta1 * G + theta * z3, -(phi1 * G + phi * z3)
        mx, my = cps * h1 - sps * h2, sps * h1 + cps * h2
        # Minus an optional first-order estimate (world frame) of what the model misses.
        dist, dx, dy = self._observe(law_state, v, mx, my, dt)

        # x, y channels (relative degree 4) on world-frame errors (eqs. 31-32, 49-50).
        x2, y2 = mx - dx, my - dy
        x3, y3 = (
            cps * (hd1 - psi1 * h2) - sps * (hd2 + psi1 * h1),
            sps * (hd1 - psi1 * h2) + cps * (hd2 + psi1 * h1),
        )
        ex = (p[0] - rd[0][0], v[0] - rd[1][0], x2 - rd[2][0], x3 - rd[3][0])
        s_x, v2 = _chain(ex, rd[4][0], b2, 1.0, reach[1])
        ey = (p[1] - rd[0][1], v[1] - rd[1][1], y2 - rd[2][1], y3 - rd[3][1])
        s_y, v3 = _chain(ey, rd[4][1], b2, 1.0, reach[2])

        # Back to the heading frame: the world snap command (v2, v3) = (R h)'' fixes
        # h'' = R(-psi)(v2, v3) - 2 psi' J h' - psi'' J h + psi'^2 h (psi'' := psi_d''), then eqs.
        # (28-29) invert theta = h1/G, phi = -h2/G with the disturbance-corrected acceleration.
        k1, k2 = cps * x2 + sps * y2, -sps * x2 + cps * y2
        w2 = psi1 * psi1
        hdd1 = cps * v2 + sps * v3 + 2.0 * psi1 * hd2 + psi_d2 * h2 + w2 * h1
        hdd2 = -sps * v2 + cps * v3 - 2.0 * psi1 * hd1 - psi_d2 * h1 + w2 * h2
        theta2 = _angle_acc(hdd1, k1, hd1, G, z3, z4)
        phi2 = -_angle_acc(hdd2, k2, hd2, G, z3, z4)
        return (s_x, s_y, v2, v3), (theta2, phi2), (mx, my), dist
