"""ff: flatness feed-forward only (the reference's exact attitude, rates and thrust)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

from gcs.flatness import flat_state_f
from gcs.laws.base import LawStep, OutputKind
from gcs.laws.common import errors_f, finish_attitude, floats, limits_from_gains
from gcs.laws.gains import GainsDoc
from gcs.laws.validation import Limits
from gcs.types import VehicleState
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

    @cached_property
    def _inertia(self) -> list[float]:
        return floats(self.model.inertia_kg_m2)

    def step(self, law_state: FfState, state: VehicleState, ref: FlatOutput) -> LawStep:
        m = self.model
        fs = flat_state_f(
            floats(ref.acc_ned_m_s2),
            floats(ref.jerk_ned_m_s3),
            floats(ref.snap_ned_m_s4),
            ref.yaw_rad,
            ref.yaw_rate_rad_s,
            ref.yaw_acc_rad_s2,
            m.mass_kg,
            m.gravity_m_s2,
            self._inertia,
        )
        pos_err, vel_err = errors_f(state, ref)
        nan4 = (math.nan,) * 4
        return finish_attitude(
            fs.q_ned_frd,
            fs.omega_frd_rad_s,
            fs.thrust_n,
            self.limits,
            state,
            FfState(state.t_s),
            (pos_err, vel_err, nan4, nan4),
        )


__all__ = ["FeedForward"]
