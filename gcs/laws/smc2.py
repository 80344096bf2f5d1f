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

from dataclasses import dataclass, field

import numpy as np

from gcs.flatness import flat_state
from gcs.laws.base import LawDiagnostics, LawStep, OutputKind
from gcs.laws.common import errors, finish, limits_from_gains, time_step
from gcs.laws.gains import SWITCHING_NAMES, GainsDoc, poly_from_poles, switching_function
from gcs.laws.validation import Limits
from gcs.types import AttitudeThrustSetpoint, FloatArray, VehicleState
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
            poles = doc.poles(f"smc2.{axis}.poles_rad_s", 2)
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

    def step(self, law_state: Smc2State, state: VehicleState, ref: FlatOutput) -> LawStep:
        gk = self.gains
        e, ed = errors(state, ref)
        dt = time_step(law_state.t_s, state.t_s)
        integral = np.clip(
            law_state.integral_ned_m_s + e * dt, -gk.max_integral_m_s, gk.max_integral_m_s
        )
        s = ed + gk.c1 * e + gk.c0 * integral
        sw = np.array(
            [switching_function(gk.switching, float(gk.tau[i]))(float(s[i])) for i in range(3)]
        )
        acc = ref.acc_ned_m_s2 - gk.c1 * ed - gk.c0 * e - gk.k * s - gk.alpha * sw
        fs = flat_state(
            acc,
            ref.jerk_ned_m_s3,
            ref.snap_ned_m_s4,
            ref.yaw_rad,
            ref.yaw_rate_rad_s,
            ref.yaw_acc_rad_s2,
            mass_kg=self.model.mass_kg,
            gravity_m_s2=self.model.gravity_m_s2,
            inertia_kg_m2=self.model.inertia_kg_m2,
        )
        raw = AttitudeThrustSetpoint(fs.q_ned_frd, fs.omega_frd_rad_s, fs.thrust_n)
        diag = LawDiagnostics(
            pos_err_ned_m=e,
            vel_err_ned_m_s=ed,
            sliding_surface=np.concatenate((s, [np.nan])),
            v=np.concatenate((acc, [np.nan])),
        )
        return finish(raw, self.limits, state, Smc2State(state.t_s, integral), diag)
