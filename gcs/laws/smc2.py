"""smc2: flatness + sliding mode one level up, producing attitude/thrust for an autopilot.

Per NED axis the surface s = e' + c1 e + c0 int(e) (relative degree 2 with the acceleration,
i.e. the attitude and thrust, as the virtual input) and the reaching law s' = -k s - alpha sw(s)
give the corrected acceleration a = a_d - c1 e' - c0 e - k s - alpha sw(s). The exact flatness
map turns (a, reference jerk, reference yaw) into the attitude quaternion, the body-rate
feed-forward and the thrust (nominal mass). The integral term absorbs constant disturbances
(a wrong mass is a constant vertical acceleration error) that a boundary layer alone leaves
as an offset.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from gcs.errors import UserError
from gcs.flatness import flat_attitude_f
from gcs.laws.base import LawStep, OutputKind
from gcs.laws.common import (
    build,
    finish_attitude,
    floats,
    law_inputs,
    limits_from_gains,
    time_step,
)
from gcs.laws.gains import SWITCHING_NAMES, GainsDoc, poly_from_poles, switching_function
from gcs.laws.validation import Limits, ThrustIntent
from gcs.types import FloatArray, VehicleState
from gcs.vehicle_model import ControllerModel
from trajectories import FlatOutput


@dataclass(frozen=True, eq=False)
class Smc2State:
    """Last state time and the integral of the position error (NED, m s)."""

    t_s: float | None = None
    integral_ned_m_s: FloatArray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True, eq=False)
class Smc2Gains:
    """Per NED axis (x, y, z): surface coefficients c1, c0, reaching gains k, alpha, tau."""

    c1: FloatArray
    c0: FloatArray
    k: FloatArray
    alpha: FloatArray
    tau: FloatArray
    switching: str
    max_integral_m_s: float

    @staticmethod
    def from_doc(doc: GainsDoc) -> Smc2Gains:
        integral = doc.flag("smc2.integral")
        c1, c0, k, alpha, tau = [], [], [], [], []
        for axis in ("xy", "xy", "z"):
            # (s + p1)(s + p2) with the integral term; one pole (c1 = p1, c0 = 0) without it
            try:
                poles = doc.poles(f"smc2.{axis}.poles_rad_s", 2 if integral else 1)
            except UserError as exc:
                mode = "true takes two poles" if integral else "false takes one pole"
                raise UserError(f"{exc} (smc2.integral = {mode})") from None
            if integral:
                a1, a0 = poly_from_poles(poles)
            else:
                a1, a0 = float(poles[0]), 0.0
            c1.append(a1)
            c0.append(a0)
            k.append(doc.number(f"smc2.{axis}.k", allow_zero=True))
            alpha.append(doc.number(f"smc2.{axis}.alpha", allow_zero=True))
            tau.append(doc.number(f"smc2.{axis}.tau"))
        return Smc2Gains(
            np.array(c1),
            np.array(c0),
            np.array(k),
            np.array(alpha),
            np.array(tau),
            doc.choice("smc2.switching", SWITCHING_NAMES),
            doc.number("smc2.max_integral_m_s"),
        )


@dataclass(frozen=True)
class Smc2:
    """Position sliding mode -> nonlinear flatness map -> attitude setpoint."""

    model: ControllerModel
    gains: Smc2Gains
    limits: Limits
    name: str = "smc2"

    @property
    def output_kind(self) -> OutputKind:
        return "attitude"

    @staticmethod
    def from_doc(model: ControllerModel, doc: GainsDoc) -> Smc2:
        return Smc2(model, Smc2Gains.from_doc(doc), limits_from_gains(model, doc))

    def initial_state(self) -> Smc2State:
        return Smc2State()

    @cached_property
    def _gain_floats(self) -> tuple[list[float], list[float], list[float], list[float]]:
        """(c1, c0, k, alpha) as plain-float (x, y, z) triples, built once."""
        gk = self.gains
        return gk.c1.tolist(), gk.c0.tolist(), gk.k.tolist(), gk.alpha.tolist()

    @cached_property
    def _switching(self) -> tuple[Callable[[float], float], ...]:
        """The switching function of each NED axis, built once."""
        return tuple(switching_function(self.gains.switching, t) for t in self.gains.tau.tolist())

    @cached_property
    def _boundary_tau(self) -> tuple[float, float, float] | None:
        """tau per axis when the switching is the boundary layer s/(|s| + tau) (the default),
        which the step then computes in place (the same expression, no call); else None."""
        if self.gains.switching != "boundary":
            return None
        tx, ty, tz = self.gains.tau.tolist()
        return tx, ty, tz

    def step(self, law_state: Smc2State, state: VehicleState, ref: FlatOutput) -> LawStep:
        (c1x, c1y, c1z), (c0x, c0y, c0z), (kx, ky, kz), (alx, aly, alz) = self._gain_floats
        lim = self.gains.max_integral_m_s
        dt = time_step(law_state.t_s, state.t_s)
        (px, py, pz), (vx, vy, vz), _, rp, rv, ra, jerk = law_inputs(state, ref)
        (rpx, rpy, rpz), (rvx, rvy, rvz), (rax, ray, raz) = rp, rv, ra
        ix, iy, iz = floats(law_state.integral_ned_m_s)
        # Errors e, e' and the (clamped) integral of e, per NED axis.
        ex, ey, ez = px - rpx, py - rpy, pz - rpz
        edx, edy, edz = vx - rvx, vy - rvy, vz - rvz
        ix = min(max(ix + ex * dt, -lim), lim)
        iy = min(max(iy + ey * dt, -lim), lim)
        iz = min(max(iz + ez * dt, -lim), lim)
        # Surfaces s = e' + c1 e + c0 int(e).
        sx = edx + c1x * ex + c0x * ix
        sy = edy + c1y * ey + c0y * iy
        sz = edz + c1z * ez + c0z * iz
        # Corrected acceleration a = a_d - c1 e' - c0 e - k s - alpha sw(s).
        boundary = self._boundary_tau
        if boundary is not None:
            tx, ty, tz = boundary
            wx, wy, wz = sx / (abs(sx) + tx), sy / (abs(sy) + ty), sz / (abs(sz) + tz)
        else:
            swx, swy, swz = self._switching
            wx, wy, wz = swx(sx), swy(sy), swz(sz)
        ax = rax - c1x * edx - c0x * ex - kx * sx - alx * wx
        ay = ray - c1y * edy - c0y * ey - ky * sy - aly * wy
        az = raz - c1z * edz - c0z * ez - kz * sz - alz * wz
        m = self.model
        thrust, q, omega = flat_attitude_f(
            (ax, ay, az),
            jerk,
            ref.yaw_rad,
            ref.yaw_rate_rad_s,
            m.mass_kg,
            m.gravity_m_s2,
        )
        nan = math.nan
        return finish_attitude(
            q,
            omega,
            thrust,
            self.limits,
            state,
            build(Smc2State, t_s=state.t_s, integral_ned_m_s=np.array((ix, iy, iz))),
            ((ex, ey, ez), (edx, edy, edz), (sx, sy, sz, nan), (ax, ay, az, nan)),
            ThrustIntent(
                (-m.mass_kg * ax, -m.mass_kg * ay, m.mass_kg * (m.gravity_m_s2 - az)),
                ref.yaw_rad,
                ref.yaw_rate_rad_s,
            ),
        )
