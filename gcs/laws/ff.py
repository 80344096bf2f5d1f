"""ff: flatness feed-forward only (the reference's exact attitude, rates and thrust)."""

from __future__ import annotations

from dataclasses import dataclass

from gcs.flatness import flat_state
from gcs.laws.base import LawDiagnostics, LawStep, OutputKind, no_diagnostics_vector
from gcs.laws.common import errors, finish, limits_from_gains
from gcs.laws.gains import GainsDoc
from gcs.laws.validation import Limits
from gcs.types import AttitudeThrustSetpoint, VehicleState
from gcs.vehicle_model import ControllerModel
from trajectories import FlatOutput


@dataclass(frozen=True)
class FfState:
    """No memory."""

    t_s: float | None = None


@dataclass(frozen=True)
class FeedForward:
    """Open loop: what the nominal model needs to fly the reference exactly."""

    model: ControllerModel
    limits: Limits
    name: str = "ff"

    @property
    def output_kind(self) -> OutputKind:
        return "attitude"

    @staticmethod
    def from_doc(model: ControllerModel, doc: GainsDoc) -> FeedForward:
        return FeedForward(model, limits_from_gains(model, doc))

    def initial_state(self) -> FfState:
        return FfState()

    def step(self, law_state: FfState, state: VehicleState, ref: FlatOutput) -> LawStep:
        fs = flat_state(
            ref.acc_ned_m_s2,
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
        e, ed = errors(state, ref)
        diag = LawDiagnostics(e, ed, no_diagnostics_vector(4), no_diagnostics_vector(4))
        return finish(raw, self.limits, state, FfState(state.t_s), diag)


__all__ = ["FeedForward"]
