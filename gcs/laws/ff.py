"""ff: flatness feed-forward only (the reference's exact attitude, rates and thrust)."""

from __future__ import annotations

from dataclasses import dataclass

from gcs.flatness import flat_attitude_f
from gcs.laws.base import LawStep
from gcs.laws.common import (
    MemorylessLaw,
    MemorylessState,
    errors_of,
    finish_memoryless,
    law_inputs,
)
from gcs.laws.validation import ThrustIntent
from gcs.types import VehicleState
from trajectories import FlatOutput


@dataclass(frozen=True)
class FeedForward(MemorylessLaw):
    """Open loop: what the nominal model needs to fly the reference exactly."""

    name: str = "ff"

    def step(self, law_state: MemorylessState, state: VehicleState, ref: FlatOutput) -> LawStep:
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
        return finish_memoryless(
            q,
            omega,
            thrust,
            self.limits,
            state,
            errors_of(p, v, rp, rv),
            ThrustIntent(
                (-m.mass_kg * ra[0], -m.mass_kg * ra[1], m.mass_kg * (m.gravity_m_s2 - ra[2])),
                ref.yaw_rad,
                ref.yaw_rate_rad_s,
            ),
        )


__all__ = ["FeedForward"]
