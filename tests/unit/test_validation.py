"""Setpoint validation: nothing unsafe leaves a law, and every clamp is reported."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flightdefs.rotations import euler_from_quat, quat_from_euler, tilt_angle_rad
from gcs.laws import make_law
from gcs.laws.validation import Limits, validate_attitude, validate_torque
from gcs.types import AttitudeThrustSetpoint, TorqueThrustSetpoint, VehicleState
from gcs.vehicle_model import ControllerModel, load_controller_model
from trajectories import FlatOutput

LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def model() -> ControllerModel:
    return load_controller_model("ardrone")


@pytest.fixture(scope="module")
def limits(model: ControllerModel) -> Limits:
    return Limits.from_model(model, 0.05, None)


def test_nan_becomes_level_hover_at_measured_yaw(limits: Limits, model: ControllerModel) -> None:
    raw = AttitudeThrustSetpoint(np.array([np.nan, 0, 0, 0]), np.zeros(3), 3.0)
    sp, why = validate_attitude(raw, limits, quat_from_euler(0.1, 0.0, 1.0))
    assert why and "non-finite" in why[0]
    assert euler_from_quat(sp.q_ned_frd) == pytest.approx((0.0, 0.0, 1.0))
    assert sp.thrust_n == pytest.approx(model.hover_thrust_n)
    t_sp, why = validate_torque(TorqueThrustSetpoint(np.inf, np.zeros(3)), limits, LEVEL)
    assert why and np.all(np.isfinite(t_sp.torque_frd_nm)) and math.isfinite(t_sp.thrust_n)


def test_zero_quaternion_is_reported_as_such(limits: Limits, model: ControllerModel) -> None:
    raw = AttitudeThrustSetpoint(np.zeros(4), np.zeros(3), 3.0)
    sp, why = validate_attitude(raw, limits, quat_from_euler(0.0, 0.0, -0.5))
    assert why == ["zero quaternion replaced by level hover"]
    assert euler_from_quat(sp.q_ned_frd) == pytest.approx((0.0, 0.0, -0.5))
    assert sp.thrust_n == pytest.approx(model.hover_thrust_n)


def test_quaternion_renormalised(limits: Limits) -> None:
    sp, why = validate_attitude(AttitudeThrustSetpoint(2 * LEVEL, np.zeros(3), 5.0), limits, LEVEL)
    assert np.linalg.norm(sp.q_ned_frd) == pytest.approx(1.0) and "renormalised" in why[0]


def test_tilt_limited_keeping_yaw_and_direction(limits: Limits) -> None:
    q = quat_from_euler(0.0, math.radians(-60.0), 0.8)
    sp, why = validate_attitude(AttitudeThrustSetpoint(q, np.zeros(3), 5.0), limits, LEVEL)
    assert tilt_angle_rad(sp.q_ned_frd) == pytest.approx(math.radians(35.0))
    assert euler_from_quat(sp.q_ned_frd)[2] == pytest.approx(0.8)
    assert euler_from_quat(sp.q_ned_frd)[1] < 0.0 and "tilt" in why[0]


@pytest.mark.parametrize(("thrust", "expect"), [(50.0, 9.81), (-1.0, 0.05 * 9.81)])
def test_thrust_clamped(limits: Limits, thrust: float, expect: float) -> None:
    sp, why = validate_attitude(AttitudeThrustSetpoint(LEVEL, np.zeros(3), thrust), limits, LEVEL)
    assert sp.thrust_n == pytest.approx(expect) and why
    t_sp, why = validate_torque(TorqueThrustSetpoint(thrust, np.zeros(3)), limits, LEVEL)
    assert t_sp.thrust_n == pytest.approx(expect) and why


def test_torque_and_rate_clamped(limits: Limits) -> None:
    t_sp, why = validate_torque(
        TorqueThrustSetpoint(5.0, np.array([2.0, -2.0, 0.01])), limits, LEVEL
    )
    assert t_sp.torque_frd_nm == pytest.approx([0.607, -0.607, 0.01]) and why
    sp, why = validate_attitude(
        AttitudeThrustSetpoint(LEVEL, np.array([10.0, 0, 0]), 5.0), limits, LEVEL
    )
    assert sp.omega_ff_frd_rad_s == pytest.approx([6.0, 0.0, 0.0]) and why


def test_valid_setpoint_passes_unchanged(limits: Limits) -> None:
    q = quat_from_euler(0.1, -0.2, 0.3)
    sp, why = validate_attitude(
        AttitudeThrustSetpoint(q, np.array([0.1, 0, 0]), 5.0), limits, LEVEL
    )
    assert not why and np.allclose(sp.q_ned_frd, q) and sp.thrust_n == 5.0


@pytest.mark.parametrize("name", ["smc2", "smc4", "ff", "pid", "se3"])
def test_law_reports_clamp_and_keeps_raw(name: str, model: ControllerModel) -> None:
    # Ask for 3 g north and 2 g up: beyond tilt and thrust limits for every law.
    z = np.zeros(3)
    ref = FlatOutput(0.0, z, z, np.array([30.0, 0.0, -20.0]), z, z)
    law = make_law(name, model)
    st = VehicleState(0.0, z, z, LEVEL, z)
    out = law.step(law.initial_state(), st, ref)
    assert out.diagnostics.clamped and out.diagnostics.clamp_reason
    assert out.setpoint.thrust_n <= model.max_collective_thrust_n
    assert out.raw_setpoint.thrust_n > model.max_collective_thrust_n
    if isinstance(out.setpoint, AttitudeThrustSetpoint):
        assert tilt_angle_rad(out.setpoint.q_ned_frd) <= math.radians(35.0) + 1e-9


def test_tilt_decision_at_the_limit_is_the_acos_one(limits: Limits) -> None:
    """validate_attitude_f skips the acos well inside the tilt limit: around the limit, to the
    last bits of the angle, it must still decide exactly as acos(z_b,z) > limit + 1e-9 on the
    normalised quaternion (the decision before the shortcut)."""
    from dataclasses import replace

    from gcs.laws.validation import validate_attitude_f

    rng = np.random.default_rng(18)
    for max_tilt in (1e-6, 0.3, math.radians(35.0), 1.5, math.pi - 1e-3, 4.0):
        lim = replace(limits, max_tilt_rad=max_tilt)
        for k in range(400):
            # angles within a few ulp, then a few 1e-12 / 1e-9, of the limit
            step = (1e-16, 1e-12, 1e-9)[k % 3] * rng.uniform(-3.0, 3.0)
            angle = min(max_tilt + 1e-9 + step, math.pi)
            q = quat_from_euler(angle, 0.0, rng.uniform(-3.0, 3.0)).tolist()
            w, x, y, z = q
            n = math.sqrt(w * w + x * x + y * y + z * z)  # normalised as validation does
            x, y = x / n, y / n
            expect = math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))) > max_tilt + 1e-9
            *_, reasons = validate_attitude_f(q, (0.0, 0.0, 0.0), 3.0, lim, LEVEL)
            assert any("tilt" in r for r in reasons) == expect, (max_tilt, angle)


def test_finite_components_whose_sum_overflows_are_not_non_finite(limits: Limits) -> None:
    """The finite check sums the components first; a sum that overflows (finite terms) must
    fall back to the one-by-one check, not replace the setpoint by a level hover."""
    from gcs.laws.validation import validate_attitude_f

    q = (1e308, 1e308, 0.0, 0.0)  # the sum overflows to inf; each term is finite
    *_, reasons = validate_attitude_f(q, (0.0, 0.0, 0.0), 3.0, limits, LEVEL)
    assert not any("non-finite" in r for r in reasons), reasons
    *_, reasons = validate_attitude_f((1.0, 0.0, 0.0, 0.0), (math.inf, 0, 0), 3.0, limits, LEVEL)
    assert any("non-finite" in r for r in reasons), reasons


@pytest.mark.parametrize("bad", [-0.1, -1e-300, -math.inf, math.nan])
def test_a_negative_or_nan_tilt_limit_is_refused(limits: Limits, bad: float) -> None:
    """validate_attitude_f skips the acos above cos(limit) (`_upright_cos`); cos is even, so a
    negative limit would let an upright setpoint through as within it, and a NaN limit would
    pass every setpoint. `Limits` refuses both where they are built, naming the field."""
    from dataclasses import replace

    with pytest.raises(ValueError, match=r"^Limits\.max_tilt_rad = .*must be >= 0"):
        replace(limits, max_tilt_rad=bad)
    with pytest.raises(ValueError, match="max_tilt_rad"):
        Limits(1.0, 10.0, 5.0, bad, 5.0, np.ones(3))


def test_a_zero_tilt_limit_still_clamps_any_tilt(limits: Limits) -> None:
    """The boundary of what `Limits` accepts: 0 passes only an upright setpoint."""
    from dataclasses import replace

    from gcs.laws.validation import validate_attitude_f

    lim = replace(limits, max_tilt_rad=0.0)
    *_, reasons = validate_attitude_f((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 3.0, lim, LEVEL)
    assert not any("tilt" in r for r in reasons), reasons
    q = quat_from_euler(0.01, 0.0, 0.0).tolist()
    *_, reasons = validate_attitude_f(q, (0.0, 0.0, 0.0), 3.0, lim, LEVEL)
    assert any("tilt" in r for r in reasons), reasons
