"""The paper frame <-> NED/FRD conversion, and the signs the whole project relies on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flightdefs.frames import (
    euler_rates_from_body_rates,
    flu_to_frd,
    frd_to_flu,
    ned_to_paper,
    paper_euler,
    paper_euler_f,
    paper_to_ned,
    paper_torque_to_frd,
    paper_torque_to_frd_f,
    reflect_c,
    reflect_c_f,
)
from flightdefs.rotations import (
    euler_from_quat,
    quat_from_euler,
    quat_integrate,
    rotmat_from_quat,
)
from gcs.laws import make_law
from gcs.types import AttitudeThrustSetpoint, FloatArray, TorqueThrustSetpoint, VehicleState
from gcs.vehicle_model import ControllerModel, load_controller_model
from trajectories import FlatOutput


@pytest.fixture(scope="module")
def model() -> ControllerModel:
    return load_controller_model("ardrone")


def level_state(pos: FloatArray | None = None) -> VehicleState:
    p = np.zeros(3) if pos is None else pos
    return VehicleState(0.0, p, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))


def test_paper_world_is_north_west_up() -> None:
    assert np.allclose(ned_to_paper(np.array([1.0, 2.0, 3.0])), [1.0, -2.0, -3.0])
    v = np.array([0.3, -0.7, 1.1])
    assert np.allclose(paper_to_ned(ned_to_paper(v)), v)


def test_paper_euler_signs() -> None:
    # FRD pitch up 10 deg is the paper's theta = -10 deg (theta > 0 is nose down about y-left).
    angles, _ = paper_euler(quat_from_euler(0.0, math.radians(10.0), 0.0), np.zeros(3))
    assert angles == pytest.approx([0.0, math.radians(-10.0), 0.0])
    angles, _ = paper_euler(
        quat_from_euler(math.radians(5.0), 0.0, math.radians(30.0)), np.zeros(3)
    )
    assert angles == pytest.approx([math.radians(5.0), 0.0, math.radians(-30.0)])


def test_euler_rates_match_numerical_derivative() -> None:
    q0 = quat_from_euler(0.2, -0.3, 0.5)
    omega = np.array([0.4, -0.7, 0.9])
    h = 1e-6
    e_plus = np.array(euler_from_quat(quat_integrate(q0, omega, h)))
    e_minus = np.array(euler_from_quat(quat_integrate(q0, omega, -h)))
    roll, pitch, _ = euler_from_quat(q0)
    assert euler_rates_from_body_rates(roll, pitch, omega) == pytest.approx(
        (e_plus - e_minus) / (2 * h), rel=1e-5
    )


def test_paper_pitch_torque_is_nose_down_in_frd() -> None:
    # u2 > 0 accelerates theta (nose down): a negative FRD pitch torque.
    torque = paper_torque_to_frd(1.0, 0.0, 0.0, 0.2)
    assert torque == pytest.approx([0.0, -0.2, 0.0])
    assert paper_torque_to_frd(0.0, 1.0, 0.0, 0.2) == pytest.approx([0.2, 0.0, 0.0])
    assert paper_torque_to_frd(0.0, 0.0, 1.0, 0.2) == pytest.approx([0.0, 0.0, -0.2])


def test_one_reflection_for_every_conversion() -> None:
    v = np.array([0.3, -0.7, 1.1])
    for convert in (ned_to_paper, paper_to_ned, frd_to_flu, flu_to_frd):
        assert convert is reflect_c
    assert reflect_c_f(0.3, -0.7, 1.1) == tuple(reflect_c(v)) == (0.3, 0.7, -1.1)


@pytest.mark.parametrize(
    ("euler", "omega"),
    [
        ((0.0, math.radians(10.0), 0.0), (0.0, 0.0, 0.0)),
        ((0.2, -0.3, 0.5), (0.4, -0.7, 0.9)),
        ((-0.4, 0.6, -2.9), (-1.0, 0.2, -0.3)),
    ],
)
def test_float_fast_paths_match_the_array_functions(
    euler: tuple[float, float, float], omega: tuple[float, float, float]
) -> None:
    q = quat_from_euler(*euler)
    angles, rates = paper_euler(q, np.array(omega))
    fast = paper_euler_f(tuple(q.tolist()), omega)
    assert fast == pytest.approx([*angles, *rates], abs=1e-15)
    # paper psi = -yaw and psi' = -yaw' (the fast path smc4 uses)
    assert fast[2] == pytest.approx(-euler[2])
    assert paper_torque_to_frd_f(1.0, 2.0, 3.0, 0.2) == tuple(
        paper_torque_to_frd(1.0, 2.0, 3.0, 0.2)
    )
    assert paper_torque_to_frd_f(1.0, 0.0, 0.0, 0.2) == pytest.approx((0.0, -0.2, 0.0))


Z3 = np.zeros(3)
NORTH = FlatOutput(
    0.0, np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0]), np.zeros(3), np.zeros(3)
)
CLIMB = FlatOutput(
    0.0, np.zeros(3), np.zeros(3), np.array([0.0, 0.0, -1.0]), np.zeros(3), np.zeros(3)
)


@pytest.mark.parametrize("name", ["smc2", "ff", "pid", "se3"])
def test_north_acceleration_pitches_nose_down(name: str, model: ControllerModel) -> None:
    law = make_law(name, model)
    sp = law.step(law.initial_state(), level_state(), NORTH).setpoint
    assert isinstance(sp, AttitudeThrustSetpoint)
    roll, pitch, yaw = euler_from_quat(sp.q_ned_frd)
    assert pitch < math.radians(-3.0)
    assert abs(roll) < 1e-9 and abs(yaw) < 1e-9


@pytest.mark.parametrize("name", ["smc2", "smc4", "ff", "pid", "se3"])
def test_more_climb_means_more_thrust(name: str, model: ControllerModel) -> None:
    law = make_law(name, model)
    hover = law.step(law.initial_state(), level_state(), FlatOutput.hover(np.zeros(3)))
    climb = law.step(law.initial_state(), level_state(), CLIMB)
    assert climb.setpoint.thrust_n > hover.setpoint.thrust_n + 0.3
    assert hover.setpoint.thrust_n == pytest.approx(model.hover_thrust_n)


def test_smc4_north_acceleration_is_nose_down_torque(model: ControllerModel) -> None:
    law = make_law("smc4", model)
    sp = law.step(law.initial_state(), level_state(), NORTH).setpoint
    assert isinstance(sp, TorqueThrustSetpoint)
    assert sp.torque_frd_nm[1] < 0.0
    assert abs(sp.torque_frd_nm[0]) < 1e-12 and abs(sp.torque_frd_nm[2]) < 1e-12


def _fly_smc4(
    model: ControllerModel, target_ned: FloatArray, yaw: float, t_end: float
) -> VehicleState:
    """A minimal NED rigid body (Euler's equations, exact thrust direction) under smc4."""
    law = make_law("smc4", model)
    law_state = law.initial_state()
    J = np.asarray(model.inertia_kg_m2)
    p, v = np.zeros(3), np.zeros(3)
    q, w = np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3)
    dt = 0.002
    ref = FlatOutput.hover(target_ned, yaw_rad=yaw)
    for i in range(int(t_end / dt)):
        st = VehicleState(i * dt, p, v, q, w)
        out = law.step(law_state, st, ref)
        law_state = out.law_state
        sp = out.setpoint
        assert isinstance(sp, TorqueThrustSetpoint)
        acc = np.array([0.0, 0.0, model.gravity_m_s2]) - sp.thrust_n / model.mass_kg * (
            rotmat_from_quat(q) @ np.array([0.0, 0.0, 1.0])
        )
        w_dot = (sp.torque_frd_nm - np.cross(w, J * w)) / J
        p, v = p + v * dt, v + acc * dt
        q, w = quat_integrate(q, w, dt), w + w_dot * dt
    return VehicleState(t_end, p, v, q, w)


def test_smc4_north_error_at_yaw_90_is_a_roll_torque(model: ControllerModel) -> None:
    # Facing east (yaw 90 deg), a north acceleration command is a leftward one in the body:
    # roll left (negative FRD roll torque), no pitch torque.
    law = make_law("smc4", model)
    ref = FlatOutput(0.0, Z3, Z3, np.array([1.0, 0.0, 0.0]), Z3, Z3, math.pi / 2)
    st = VehicleState(0.0, Z3, Z3, quat_from_euler(0.0, 0.0, math.pi / 2), Z3)
    sp = law.step(law.initial_state(), st, ref).setpoint
    assert isinstance(sp, TorqueThrustSetpoint)
    assert sp.torque_frd_nm[0] < 0.0
    assert abs(sp.torque_frd_nm[1]) < 1e-9 * abs(sp.torque_frd_nm[0])


def test_paper_frame_law_and_ned_plant_agree(model: ControllerModel) -> None:
    # smc4 computes in the paper frame; flown on a NED/FRD rigid body it must go where asked.
    target = np.array([0.1, -0.08, -0.1])  # north, west, up
    end = _fly_smc4(model, target, yaw=0.3, t_end=4.0)
    assert np.linalg.norm(end.pos_ned_m - target) < 0.01
    assert euler_from_quat(end.q_ned_frd)[2] == pytest.approx(0.3, abs=0.02)
