"""se3: the geometric tracking controller of Lee, Leok and McClamroch (CDC 2010), attitude out.

In NED with thrust along body -z: A = -kx e_x - kv e_v - m g e3 + m a_d, desired body z
b3d = -A/|A|, heading b1d = (cos psi, sin psi, 0), b2d = b3d x b1d / |.|,
R_d = [b2d x b3d, b2d, b3d], thrust f = -A . (R e3) (projected on the current body axis, as
in the paper). The autopilot's attitude loop plays the role of Lee's attitude controller; the
body-rate feed-forward is the reference's flatness rates (Lee's Omega_d without the feedback
terms' derivatives).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gcs.flatness import flat_state
from gcs.laws.base import LawDiagnostics, LawStep, OutputKind, no_diagnostics_vector
from gcs.laws.common import errors, finish, limits_from_gains
from gcs.laws.gains import GainsDoc
from gcs.laws.validation import Limits
from gcs.types import AttitudeThrustSetpoint, VehicleState
from gcs.vehicle_model import ControllerModel
from trajectories import FlatOutput
from trajectories.rotations import quat_from_rotmat, rotmat_from_quat

_E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Se3State:
    """No memory."""

    t_s: float | None = None


@dataclass(frozen=True)
class Se3:
    """Lee et al.'s position loop on SE(3)."""

    model: ControllerModel
    kx: float
    kv: float
    limits: Limits
    name: str = "se3"

    @property
    def output_kind(self) -> OutputKind:
        return "attitude"

    @staticmethod
    def from_doc(model: ControllerModel, doc: GainsDoc) -> Se3:
        return Se3(
            model,
            doc.number("se3.kx_per_kg") * model.mass_kg,
            doc.number("se3.kv_per_kg") * model.mass_kg,
            limits_from_gains(model, doc),
        )

    def initial_state(self) -> Se3State:
        return Se3State()

    def step(self, law_state: Se3State, state: VehicleState, ref: FlatOutput) -> LawStep:
        m, g = self.model.mass_kg, self.model.gravity_m_s2
        e, ed = errors(state, ref)
        A = -self.kx * e - self.kv * ed - m * g * _E3 + m * ref.acc_ned_m_s2
        n = float(np.linalg.norm(A))
        b3d = -A / n if n > 1e-9 else _E3.copy()
        b1d = np.array([math.cos(ref.yaw_rad), math.sin(ref.yaw_rad), 0.0])
        b2d = np.cross(b3d, b1d)
        b2d /= max(float(np.linalg.norm(b2d)), 1e-9)
        Rd = np.column_stack((np.cross(b2d, b3d), b2d, b3d))
        thrust = float(-A @ (rotmat_from_quat(state.q_ned_frd) @ _E3))
        ff = flat_state(
            ref.acc_ned_m_s2,
            ref.jerk_ned_m_s3,
            ref.snap_ned_m_s4,
            ref.yaw_rad,
            ref.yaw_rate_rad_s,
            ref.yaw_acc_rad_s2,
            mass_kg=m,
            gravity_m_s2=g,
            inertia_kg_m2=self.model.inertia_kg_m2,
        )
        raw = AttitudeThrustSetpoint(quat_from_rotmat(Rd), ff.omega_frd_rad_s, thrust)
        diag = LawDiagnostics(e, ed, no_diagnostics_vector(4), no_diagnostics_vector(4))
        return finish(raw, self.limits, state, Se3State(state.t_s), diag)
