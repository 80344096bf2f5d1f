"""smc4 at any heading: the paper mission flown with the reference yaw held at 90 deg (and at
-143 deg), and with a yaw ramp, on the paper's own model (eqs. 1-6), tracks as well as at yaw 0
(~0.38 mm RMS). The vehicle starts at yaw 0, so the constant-yaw cases also turn in flight at
the yaw channel's ~0.5 rad/s slew rate.

Before the heading-frame fix the x/y errors drove the wrong torque axes: 1.08 m RMS at a
constant 1.57 rad, 0.50 m on a 0.157 rad/s ramp.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gcs.laws import make_law
from gcs.mission import DEFAULT_MISSION, load_mission
from gcs.sim import SimResult, compute_metrics, run_closed_loop
from gcs.types import FloatArray
from sitl_plant.params import load_plant_params
from sitl_plant.simulator import Simulator
from trajectories import FlatOutput, FlatOutputBatch, Trajectory

pytestmark = pytest.mark.slow


@dataclasses.dataclass(frozen=True)
class YawProfile:
    """`inner` with its yaw replaced by yaw0 + rate (t - t0) (a constant yaw when rate = 0)."""

    inner: Trajectory
    yaw0_rad: float
    rate_rad_s: float

    @property
    def t0_s(self) -> float:
        return self.inner.t0_s

    @property
    def duration_s(self) -> float:
        return self.inner.duration_s

    def sample(self, t_s: float) -> FlatOutput:
        yaw = self.yaw0_rad + self.rate_rad_s * (t_s - self.t0_s)
        return dataclasses.replace(
            self.inner.sample(t_s), yaw_rad=yaw, yaw_rate_rad_s=self.rate_rad_s, yaw_acc_rad_s2=0.0
        )

    def sample_many(self, t_s: FloatArray) -> FlatOutputBatch:
        b = self.inner.sample_many(t_s)
        yaw = self.yaw0_rad + self.rate_rad_s * (np.asarray(t_s) - self.t0_s)
        rate = np.full_like(yaw, self.rate_rad_s)
        return dataclasses.replace(
            b, yaw_rad=yaw, yaw_rate_rad_s=rate, yaw_acc_rad_s2=np.zeros_like(yaw)
        )


def fly(yaw0_rad: float, rate_rad_s: float) -> SimResult:
    mission = load_mission(DEFAULT_MISSION)
    law = make_law("smc4", mission.vehicle_model)
    sim = Simulator(load_plant_params(mission.vehicle), model="paper", physics_rate_hz=1000.0)
    placed = mission.placed(sim.measure().pos_ned_m, sim.t_ns * 1e-9)
    trajectory = YawProfile(placed, yaw0_rad, rate_rad_s)
    return run_closed_loop(
        law, trajectory, sim, control_rate_hz=250.0, duration_s=trajectory.duration_s + 1.0
    )


def yaw_of(q: FloatArray) -> FloatArray:
    out: FloatArray = np.arctan2(
        2.0 * (q[:, 0] * q[:, 3] + q[:, 1] * q[:, 2]), 1.0 - 2.0 * (q[:, 2] ** 2 + q[:, 3] ** 2)
    )
    return out


@pytest.mark.parametrize(
    ("yaw0_rad", "rate_rad_s"),
    [(1.57, 0.0), (0.0, 0.3), (-2.5, 0.0)],
    ids=["yaw-90deg", "yaw-ramp-0.3rad_s", "yaw-minus-143deg"],
)
def test_smc4_tracks_the_paper_mission_at_any_heading(yaw0_rad: float, rate_rad_s: float) -> None:
    result = fly(yaw0_rad, rate_rad_s)
    metrics = compute_metrics(result, load_mission(DEFAULT_MISSION).vehicle_model)
    # yaw 0 gives 0.385 mm RMS; a wrong heading frame gives decimetres to metres.
    assert metrics.rms_pos_err_m <= 0.6e-3
    assert metrics.max_pos_err_m <= 2.5e-3
    # and the heading is really flown: the yaw channel slews at about 0.5 rad/s (alpha4/b41),
    # so a 143 deg step has converged after 7 s;
    # the end is skipped (on the ground, contact holds the yaw)
    up = (result.ref_pos_ned_m[:, 2] < -0.02) & (result.t_s > result.t_s[0] + 7.0)
    assert np.count_nonzero(up) > 250
    yaw_err = np.angle(np.exp(1j * (yaw_of(result.q_ned_frd[up]) - result.ref_yaw_rad[up])))
    assert np.max(np.abs(yaw_err)) < 1e-3
