"""The attitude setpoint at the corner of the flatness map (issue 12 item 7).

When the desired specific force f = g e3 - a points sideways or down (a law asking to fall faster
than gravity: thrust near zero), the map's body-down axis flips and the attitude's yaw jumps by
180 deg between two steps; on the wire (MAVSDK's Euler angles) the heading setpoint flips by
+-180 deg, as seen on real PX4 SIH. The commanded attitude must stay continuous: upright within
the tilt limit (vertical priority, as PX4's PositionControl limits the thrust vector), on the
reference heading, at no less than the minimum thrust.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.laws import make_law
from gcs.types import VehicleState
from gcs.vehicle_model import load_controller_model
from trajectories import FlatOutput
from trajectories.rotations import euler_from_quat, quat_from_euler, tilt_angle_rad

YAW_RAD = 0.7


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


_FLIPS = pytest.mark.xfail(strict=True, reason="issue 12 item 7: the yaw flips at the map's corner")


@pytest.mark.parametrize(
    "law_name",
    [
        pytest.param("smc2", marks=_FLIPS),
        pytest.param("se3", marks=_FLIPS),
        pytest.param("ff", marks=_FLIPS),
        "pid",  # its tilt limit acts on the acceleration before the map: already upright
    ],
)
def test_attitude_stays_upright_and_on_heading_when_the_law_asks_to_fall(law_name: str) -> None:
    model = load_controller_model("ardrone")
    law = make_law(law_name, model)
    limits = law.limits  # type: ignore[attr-defined]
    law_state = law.initial_state()
    q_hover = np.asarray(quat_from_euler(0.0, 0.0, YAW_RAD), dtype=float)
    zero = np.zeros(3)
    t = 100.0
    # from hover to three g downward, straight down and with a sideways demand too
    for az in np.linspace(0.0, 30.0, 61):
        for ax in (0.0, 15.0, -40.0):
            t += 0.01
            state = VehicleState(t, zero, zero, q_hover, zero)
            acc = np.array([ax, 0.0, az])
            ref = FlatOutput(t, zero, zero, acc, zero, zero, YAW_RAD, 0.0, 0.0)
            step = law.step(law_state, state, ref)
            law_state = step.law_state
            sp = step.setpoint
            q = np.asarray(sp.q_ned_frd, dtype=float)
            where = f"a = ({ax}, 0, {az:.1f}) m/s^2"
            assert tilt_angle_rad(q) <= limits.max_tilt_rad + 1e-9, where
            assert abs(_wrap(euler_from_quat(q)[2] - YAW_RAD)) < 1e-6, where
            assert sp.thrust_n >= limits.min_thrust_n - 1e-12, where
