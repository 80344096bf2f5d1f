"""pid: a PX4-style cascaded position controller (like PX4's PositionControl).

Position P -> velocity setpoint (plus the reference velocity), velocity PID with the
reference acceleration as feed-forward -> acceleration setpoint; the D term acts on the
measured acceleration (here the finite difference of the measured velocity), as PX4's does.
The acceleration goes to a thrust direction the PX4 way (body z from (-ax, -ay, g)) and a
collective thrust scaled by the nominal hover thrust, then to an attitude with the reference
yaw. Only the yaw rate is fed forward, as PX4 sends it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gcs.flatness import attitude_from_thrust_axis
from gcs.laws.base import LawDiagnostics, LawStep, OutputKind, no_diagnostics_vector
from gcs.laws.common import errors, finish, limits_from_gains, time_step
from gcs.laws.gains import GainsDoc
from gcs.laws.validation import Limits
from gcs.types import AttitudeThrustSetpoint, FloatArray, VehicleState
from gcs.vehicle_model import ControllerModel
from trajectories import FlatOutput
from trajectories.rotations import quat_from_rotmat


@dataclass(frozen=True, eq=False)
class PidState:
    """Last time, velocity integrator (m/s^2) and last measured velocity."""

    t_s: float | None = None
    integral_m_s2: FloatArray = field(default_factory=lambda: np.zeros(3))
    prev_vel_ned_m_s: FloatArray | None = None


@dataclass(frozen=True, eq=False)
class PidGains:
    """Per NED axis (x, y, z)."""

    p: FloatArray
    vel_p: FloatArray
    vel_i: FloatArray
    vel_d: FloatArray
    max_integral_m_s2: float

    @staticmethod
    def from_doc(doc: GainsDoc) -> PidGains:
        def axes(name: str) -> FloatArray:
            xy = doc.number(f"pid.xy_{name}", allow_zero=True)
            return np.array([xy, xy, doc.number(f"pid.z_{name}", allow_zero=True)])

        return PidGains(
            axes("p"),
            axes("vel_p"),
            axes("vel_i"),
            axes("vel_d"),
            doc.number("pid.max_integral_m_s2"),
        )


@dataclass(frozen=True)
class Pid:
    """PX4-style cascaded P / PID position control."""

    model: ControllerModel
    gains: PidGains
    limits: Limits
    name: str = "pid"

    @property
    def output_kind(self) -> OutputKind:
        return "attitude"

    @staticmethod
    def from_doc(model: ControllerModel, doc: GainsDoc) -> Pid:
        return Pid(model, PidGains.from_doc(doc), limits_from_gains(model, doc))

    def initial_state(self) -> PidState:
        return PidState()

    def step(self, law_state: PidState, state: VehicleState, ref: FlatOutput) -> LawStep:
        gk, g = self.gains, self.model.gravity_m_s2
        e, ed = errors(state, ref)
        vel = np.asarray(state.vel_ned_m_s, dtype=float)
        dt = time_step(law_state.t_s, state.t_s)
        vel_sp = ref.vel_ned_m_s - gk.p * e
        vel_err = vel_sp - vel
        if dt > 0.0 and law_state.prev_vel_ned_m_s is not None:
            acc_meas = (vel - law_state.prev_vel_ned_m_s) / dt
        else:
            acc_meas = np.zeros(3)
        integral = np.clip(
            law_state.integral_m_s2 + gk.vel_i * vel_err * dt,
            -gk.max_integral_m_s2,
            gk.max_integral_m_s2,
        )
        acc = ref.acc_ned_m_s2 + gk.vel_p * vel_err + integral - gk.vel_d * acc_meas
        z_b = np.array([-acc[0], -acc[1], g])
        z_b /= float(np.linalg.norm(z_b))
        thrust = self.model.mass_kg * (g - float(acc[2])) / float(z_b[2])
        q = quat_from_rotmat(attitude_from_thrust_axis(z_b, ref.yaw_rad))
        raw = AttitudeThrustSetpoint(q, np.array([0.0, 0.0, ref.yaw_rate_rad_s]), thrust)
        diag = LawDiagnostics(e, ed, no_diagnostics_vector(4), np.concatenate((acc, [np.nan])))
        return finish(raw, self.limits, state, PidState(state.t_s, integral, vel.copy()), diag)
