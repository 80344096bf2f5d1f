"""PX4-style attitude and rate loops: signs, priorities, PID details, tuned step responses."""

from __future__ import annotations

import numpy as np
import pytest

from flightdefs.rotations import euler_from_quat, quat_from_euler
from sitl_plant.attitude_control import (
    RateControllerState,
    attitude_rate_setpoint,
    rate_control_step,
)
from sitl_plant.params import PlantParams, load_plant_params
from sitl_plant.physics import RigidBodyState
from sitl_plant.simulator import Simulator

MS = 1_000_000
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module", params=["ardrone", "x500"])
def vehicle(request: pytest.FixtureRequest) -> PlantParams:
    return load_plant_params(request.param)


def test_attitude_error_signs_in_frd(vehicle: PlantParams) -> None:
    g = vehicle.attitude_control
    zero = np.zeros(3)
    # Desired right wing down / nose up / nose right -> positive p / q / r.
    for axis in range(3):
        e = [0.0, 0.0, 0.0]
        e[axis] = 0.1
        rate = attitude_rate_setpoint(LEVEL, quat_from_euler(*e), zero, g)
        assert rate[axis] > 0.0
        assert np.allclose(np.delete(rate, axis), 0.0, atol=1e-9)
        assert rate[axis] == pytest.approx(0.1 * g.attitude_p_1_s[axis], rel=0.01)
    # On target, the output is the feed-forward; it is limited to the max body rate.
    ff = np.array([0.3, -0.2, 0.5])
    assert np.allclose(attitude_rate_setpoint(LEVEL, LEVEL, ff, g), ff)
    big = attitude_rate_setpoint(LEVEL, quat_from_euler(3.0, 0.0, 0.0), zero, g)
    assert abs(big[0]) == pytest.approx(g.max_body_rate_rad_s)


def test_tilt_is_corrected_before_yaw(vehicle: PlantParams) -> None:
    g = vehicle.attitude_control
    q_sp = quat_from_euler(0.3, 0.0, 1.0)
    rate = attitude_rate_setpoint(LEVEL, q_sp, np.zeros(3), g)
    # The yaw part is weighted down (yaw P < roll P): roll dominates the rate demand.
    assert rate[0] > 0.0 and rate[2] > 0.0
    assert rate[0] / 0.3 > rate[2] / 1.0
    # In closed loop the tilt error shrinks faster than the yaw error.
    sim = Simulator(
        vehicle, initial_state=RigidBodyState.hovering(vehicle, np.array([0.0, 0.0, -30.0]))
    )
    sim.command_attitude(q_sp, vehicle.hover_thrust_n)
    sim.advance(150 * MS)
    roll, _, yaw = euler_from_quat(sim.truth.q_ned_frd)
    assert (0.3 - roll) / 0.3 < (1.0 - yaw) / 1.0


def test_rate_pid_derivative_on_measurement_and_integrator_limit(vehicle: PlantParams) -> None:
    g = vehicle.attitude_control
    dt = 1e-3
    state = RateControllerState.zero()
    omega = np.zeros(3)
    # A setpoint step with a still vehicle: P only, no derivative kick.
    sp = np.array([1.0, -1.0, 0.5])
    state, torque = rate_control_step(state, sp, omega, g, dt)
    assert np.allclose(torque, g.rate_p_nm_s_rad * sp)
    # A measured angular acceleration is damped by D (opposite sign), a setpoint ramp is not.
    _, t2 = rate_control_step(state, sp, np.array([0.01, 0.0, 0.0]), g, dt)
    expected_p_i = g.rate_p_nm_s_rad[0] * 0.99 + state.integral_nm[0]
    if g.rate_d_nm_s2_rad[0] > 0.0:
        assert t2[0] < expected_p_i
    # A persistent error winds the integrator only up to its limit.
    for _ in range(20_000):
        state, _ = rate_control_step(state, sp, omega, g, dt)
    assert np.allclose(np.abs(state.integral_nm), g.rate_integrator_limit_nm)
    assert np.all(np.sign(state.integral_nm) == np.sign(sp))


def _step(vehicle: PlantParams, euler: tuple[float, float, float], ms: int) -> np.ndarray:
    """Angles (roll, pitch, yaw) every ms after an attitude step from level hover."""
    sim = Simulator(
        vehicle, initial_state=RigidBodyState.hovering(vehicle, np.array([0.0, 0.0, -50.0]))
    )
    sim.command_attitude(quat_from_euler(*euler), vehicle.hover_thrust_n)
    out = []
    for _ in range(ms):
        sim.advance(MS)
        out.append(euler_from_quat(sim.truth.q_ned_frd))
    return np.array(out)


# Tuning targets per vehicle: roll/pitch 90 % rise time (ms), settling to 2 % (ms).
_TARGETS = {"ardrone": (130, 200), "x500": (170, 250)}


@pytest.mark.parametrize("axis", [0, 1])
def test_roll_pitch_step_response(vehicle: PlantParams, axis: int) -> None:
    rise_ms, settle_ms = _TARGETS[vehicle.name]
    target = [0.0, 0.0, 0.0]
    target[axis] = 0.2
    y = _step(vehicle, (target[0], target[1], target[2]), 500)[:, axis] / 0.2
    assert int(np.argmax(y > 0.9)) <= rise_ms
    assert y.max() <= 1.02  # overshoot at most 2 %
    late = np.abs(y[settle_ms:] - 1.0)
    assert late.max() <= 0.02
    # Fast enough for an outer loop: the first 30 ms already move the right way.
    assert y[30] > 0.05


def test_yaw_step_response(vehicle: PlantParams) -> None:
    y = _step(vehicle, (0.0, 0.0, 0.5), 1200)
    yaw = y[:, 2] / 0.5
    assert yaw.max() <= 1.05
    assert np.all(np.abs(yaw[800:] - 1.0) <= 0.03)
    # Heading changes do not tilt the vehicle noticeably.
    assert np.max(np.abs(y[:, :2])) < 0.01


def test_rate_command_tracks(vehicle: PlantParams) -> None:
    sim = Simulator(
        vehicle, initial_state=RigidBodyState.hovering(vehicle, np.array([0.0, 0.0, -50.0]))
    )
    sp = np.array([1.0, -0.5, 0.3])
    sim.command_rates(sp, vehicle.hover_thrust_n)
    sim.advance(250 * MS)
    assert np.allclose(sim.truth.omega_frd_rad_s[:2], sp[:2], rtol=0.05)
    sim.advance(500 * MS)
    assert np.allclose(sim.truth.omega_frd_rad_s, sp, rtol=0.05)


def test_gains_keep_nominal_tuning_on_perturbed_plant(vehicle: PlantParams) -> None:
    """+-20 % inertia: still no overshoot beyond 5 % and still settles."""
    for scale in (0.8, 1.2):
        p = vehicle.perturbed(scale, scale)
        y = _step(p, (0.2, 0.0, 0.0), 500)[:, 0] / 0.2
        assert y.max() <= 1.05
        assert abs(y[-1] - 1.0) <= 0.02
