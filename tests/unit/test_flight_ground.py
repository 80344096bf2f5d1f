"""The lift-off ramp and the touchdown (gcs/flight/ground.py), against a small vertical model
of a vehicle on the ground: thrust acts only once the autopilot has spooled up (ArduCopter's
2 s arming delay + MOT_SPOOL_TIME with land_complete set, `motors.cpp`, `mode_guided.cpp`), the
ground holds it until the thrust exceeds the weight, and its height estimate may drift up while
landed (PX4 SIH's baro, issue 12)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from gcs.flight import ground

G = 9.81
DT = 0.01


@dataclass
class GroundVehicle:
    hover_norm: float = 0.5
    spool_delay_s: float = 0.0  # thrust does nothing for this long (arming delay + spool)
    drift_m_s: float = 0.0  # the estimate's landed upward drift
    landed_state: bool = True  # reports a landed state at all
    t_s: float = 100.0
    down_m: float = 0.0  # the truth
    vd_m_s: float = 0.0
    drift_m: float = 0.0
    thrust_norm: float = 0.0
    spooled: bool = False

    def step(self, thrust_norm: float) -> None:
        self.t_s += DT
        self.thrust_norm = thrust_norm
        t_up = self.t_s - 100.0
        spooled = t_up >= self.spool_delay_s
        acc_down = G - (G * thrust_norm / self.hover_norm if spooled else 0.0)
        on_ground = self.down_m >= 0.0
        if on_ground and acc_down >= 0.0:
            self.vd_m_s, acc_down = 0.0, 0.0
            self.drift_m += self.drift_m_s * DT
        self.vd_m_s += acc_down * DT
        self.down_m = min(self.down_m + self.vd_m_s * DT, 0.0)
        if self.down_m >= 0.0 and self.vd_m_s > 0.0:
            self.vd_m_s = 0.0
        self.spooled = spooled

    def obs(self) -> ground.GroundObservation:
        landed: bool | None = None
        if self.landed_state:  # on the ground, motors not spooled or thrust at idle
            idle = not self.spooled or self.thrust_norm <= 0.1
            landed = idle and self.down_m >= 0.0
        est_vd = self.vd_m_s - (self.drift_m_s if self.down_m >= 0.0 else 0.0)
        return ground.GroundObservation(self.t_s, self.down_m - self.drift_m, est_vd, landed)


def lift(v: GroundVehicle, seed: float) -> tuple[ground.LiftoffStep, list[float]]:
    lo = ground.start_liftoff(v.t_s, seed, 0.0)
    thrusts = []
    for _ in range(3000):
        step = ground.liftoff_step(lo, v.obs())
        lo = step.state
        thrusts.append(step.thrust_norm)
        if step.lifted_off or step.failure:
            return step, thrusts
        v.step(step.thrust_norm)
    raise AssertionError("the ramp never ended")


@pytest.mark.parametrize("true_hover", [0.4, 0.5, 0.6])
def test_liftoff_measures_the_true_hover_thrust_whatever_the_parameter(true_hover: float) -> None:
    v = GroundVehicle(hover_norm=true_hover)
    step, thrusts = lift(v, seed=0.5)  # the parameter says 0.5 (nominal)
    assert step.lifted_off
    assert -v.down_m < 0.1 and -v.vd_m_s < 0.6  # released gently, a few cm up
    assert step.liftoff_thrust_norm == pytest.approx(true_hover, rel=0.05)
    assert max(thrusts) < 1.25 * true_hover  # never far past what it needed


def test_liftoff_waits_for_the_spool_up_instead_of_ramping_into_it() -> None:
    """ArduCopter: 2 s of arming delay and 0.5 s of spool with land_complete set (landed)."""
    v = GroundVehicle(spool_delay_s=2.5)
    step, thrusts = lift(v, seed=0.5)
    assert step.lifted_off
    spool_ticks = round(2.5 / DT)
    assert max(thrusts[:spool_ticks]) <= ground.SPOOL_MIN_NORM + 0.5 * ground.SPOOL_FRACTION
    assert step.liftoff_thrust_norm == pytest.approx(0.5, rel=0.05)


def test_a_drifting_height_estimate_does_not_fake_a_liftoff() -> None:
    """0.03 m/s of landed drift (PX4 SIH's 0.3 m over 10 s) on a vehicle that is too heavy to
    fly: no lift-off is declared, the ramp gives up at its ceiling."""
    v = GroundVehicle(hover_norm=0.99, drift_m_s=0.03)
    step, _ = lift(v, seed=0.5)
    assert not step.lifted_off and "no lift-off" in step.failure


@pytest.mark.parametrize("drift_m_s", [0.12, 0.22])
def test_a_ground_effect_drift_as_fast_as_a_climb_is_not_a_liftoff(drift_m_s: float) -> None:
    """PX4 EKF2 in ground effect (docs/emulator.md "Estimator"): with the motors spinning on the
    ground the reported height climbs at 0.12-0.22 m/s while the vehicle sits. The lift-off is
    the real one, measured at the true hover thrust."""
    v = GroundVehicle(hover_norm=0.5, drift_m_s=drift_m_s, landed_state=False)
    step, _ = lift(v, seed=0.5)
    assert step.lifted_off
    assert -v.down_m > 0.0  # the truth has left the ground
    assert step.liftoff_thrust_norm == pytest.approx(0.5, rel=0.08)


def test_without_a_landed_state_the_ramp_starts_after_the_minimum_spool() -> None:
    v = GroundVehicle(landed_state=False)
    step, thrusts = lift(v, seed=0.5)
    assert step.lifted_off
    assert thrusts[round(ground.SPOOL_MIN_S / DT) + 5] > thrusts[0]


def test_motors_that_never_spool_up_fail_with_the_reason() -> None:
    v = GroundVehicle(spool_delay_s=math.inf)
    step, _ = lift(v, seed=0.5)
    assert not step.lifted_off and "did not spool up" in step.failure


def touchdown(v: GroundVehicle, end_down_m: float, law: bool = True) -> list[tuple[str, float]]:
    """Fly the touchdown: while descending, a PD 'law' tracks the descending reference."""
    td = ground.start_touchdown(v.t_s, end_down_m)
    trace = []
    thrust = v.hover_norm
    for _ in range(3000):
        obs = v.obs()
        step = ground.touchdown_step(td, obs, thrust)
        td = step.state
        if step.landed or step.failure:
            assert not step.failure, step.failure
            return trace
        if step.thrust_norm is None:
            ref_down, ref_vd = td.reference_down(obs.t_s)
            acc = 4.0 * (ref_down - obs.down_m) + 3.0 * (ref_vd - obs.vd_m_s)
            thrust = min(max(v.hover_norm * (1.0 - acc / G), 0.0), 1.0)
        else:
            thrust = step.thrust_norm
        trace.append((td.stage, thrust))
        v.step(thrust)
    raise AssertionError("no touchdown")


@pytest.mark.parametrize("above_m", [0.0, 0.3])
def test_touchdown_descends_onto_the_ground_and_spools_down(above_m: float) -> None:
    """The trajectory ends on the ground as estimated at lift-off; an estimate that drifted
    since leaves the vehicle up to 0.3 m above the real ground: it descends onto it gently."""
    v = GroundVehicle(down_m=-above_m)
    v.spooled, v.thrust_norm = True, v.hover_norm
    trace = touchdown(v, end_down_m=-above_m)
    stages = [s for s, _ in trace]
    assert stages[0] == "descend" and "spooldown" in stages and stages[-1] == "idle"
    assert v.down_m == 0.0
    thrust = np.array([t for _, t in trace])
    spool = [t for s, t in trace if s == "spooldown"]
    assert np.all(np.diff(spool) <= 1e-12)  # monotone down to idle
    assert thrust[-1] == 0.0


def test_level_torque_pushes_back_to_level_on_heading() -> None:
    q = np.array([math.cos(0.05), math.sin(0.05), 0.0, 0.0])  # rolled 0.1 rad right
    tq = ground.level_torque_frd(q, np.zeros(3), 0.0, np.array([0.002, 0.002, 0.004]))
    assert tq[0] < 0.0 and abs(tq[1]) < 1e-12 and abs(tq[2]) < 1e-12
    yawed = ground.level_quat(0.3)
    tq = ground.level_torque_frd(yawed, np.zeros(3), 0.0, np.array([0.002, 0.002, 0.004]))
    assert tq[2] < 0.0 and abs(tq[0]) < 1e-12
