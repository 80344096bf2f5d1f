"""ff: flatness feed-forward only (the reference's exact attitude, rates and thrust)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from gcs.flatness import flat_attitude_f
from gcs.laws.base import LawStep, OutputKind
from gcs.laws.common import build, errors_of, finish_attitude, law_inputs, limits_from_gains
from gcs.laws.gains import GainsDoc
from gcs.laws.validation import Limits, ThrustIntent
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

    def step(self, law_state: FfState, state: VehicleState, ref: FlatOutput) -> LawStep:
        m = self.model
        p, v, _, rp, rv, ra, jerk = law_inputs(state, ref)
        thrust, q, omega = flat_attitude_f(
            ra,
            jerk,
            ref.yaw_rad,
            ref.yaw_rate_rad_s,
            m.mass_kg,
            m.gravity_m_s2,
        )
        pos_err, vel_err = errors_of(p, v, rp, rv)
        nan4 = (math.nan,) * 4
        return finish_attitude(
            q,
            omega,
            thrust,
            self.limits,
            state,
            build(FfState, t_s=state.t_s),
            (pos_err, vel_err, nan4, nan4),
            ThrustIntent(
                (-m.mass_kg * ra[0], -m.mass_kg * ra[1], m.mass_kg * (m.gravity_m_s2 - ra[2])),
                ref.yaw_rad,
                ref.yaw_rate_rad_s,
            ),
        )


__all__ = ["FeedForward"]
