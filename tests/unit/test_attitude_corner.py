"""The attitude setpoint at the corner of the flatness map (issue 12 item 7).

When the desired specific force f = g e3 - a points sideways or down (a law asking to fall faster
than gravity: thrust near zero), the map's body-down axis flips and the attitude's yaw jumps by
180 deg between two steps; on the wire (MAVSDK's Euler angles) the heading setpoint flipped by
+-180 deg, as seen on real PX4 SIH. The commanded attitude must stay continuous: upright within
the tilt limit (vertical priority, as PX4's PositionControl bounds the thrust vector:
`mc_pos_control/PositionControl/PositionControl.cpp`, `_accelerationControl` and
`_velocityControl`; `ControlMath.cpp` `limitTilt` / `bodyzToAttitude`), on the reference heading,
at no less than the minimum thrust. `gcs/laws/validation.py` does it once for every attitude law.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from flightdefs.rotations import (
    euler_from_quat,
    quat_from_euler,
    rotmat_from_quat,
    tilt_angle_rad,
)
from gcs.laws import make_law
from gcs.laws.validation import Limits, bound_thrust_vector_f
from gcs.sim import run_closed_loop
from gcs.types import VehicleState
from gcs.vehicle_model import load_controller_model
from sitl_plant.params import load_plant_params
from sitl_plant.physics import RigidBodyState
from sitl_plant.simulator import Simulator
from trajectories import FlatOutput

YAW_RAD = 0.7
ATTITUDE_LAWS = ("smc2", "se3", "ff", "pid")


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _angle_between(q1: np.ndarray, q2: np.ndarray) -> float:
    return 2.0 * math.acos(min(1.0, abs(float(np.dot(q1, q2)))))


def _heading_error_rad(law_name: str, q: np.ndarray) -> float:
    """How far the attitude is off the reference heading, in the law's own construction: the
    ZYX yaw for the flatness-map laws (PX4's `bodyzToAttitude`); for se3 (Lee et al.) the body
    y axis normal to b1d = (cos psi, sin psi, 0) with the body x axis forward (its ZYX yaw
    differs from psi by up to 11 deg at 35 deg of diagonal tilt, in normal flight too)."""
    if law_name != "se3":
        return abs(_wrap(euler_from_quat(q)[2] - YAW_RAD))
    R = rotmat_from_quat(q)
    b1d = np.array([math.cos(YAW_RAD), math.sin(YAW_RAD), 0.0])
    forward = float(R[:, 0] @ b1d) > 0.0
    return abs(float(R[:, 1] @ b1d)) if forward else math.pi


def _step_through(law_name: str, accelerations: list[tuple[float, float, float]]) -> list:
    """The validated setpoints of `law_name` for a hovering, level vehicle whose reference asks
    for each acceleration in turn (the law's state carried along, 10 ms apart)."""
    law = make_law(law_name, load_controller_model("ardrone"))
    law_state = law.initial_state()
    q_hover = np.asarray(quat_from_euler(0.0, 0.0, YAW_RAD), dtype=float)
    zero = np.zeros(3)
    out = []
    for i, acc in enumerate(accelerations):
        t = 100.0 + 0.01 * i
        state = VehicleState(t, zero, zero, q_hover, zero)
        ref = FlatOutput(t, zero, zero, np.array(acc), zero, zero, YAW_RAD, 0.0, 0.0)
        step = law.step(law_state, state, ref)
        law_state = step.law_state
        out.append(step)
    return out


@pytest.mark.parametrize("law_name", ATTITUDE_LAWS)
def test_attitude_stays_upright_and_on_heading_when_the_law_asks_to_fall(law_name: str) -> None:
    limits = make_law(law_name, load_controller_model("ardrone")).limits  # type: ignore[attr-defined]
    # from hover to three g downward, straight down and with a sideways demand too
    accs = [(ax, 0.0, az) for az in np.linspace(0.0, 30.0, 61) for ax in (0.0, 15.0, -40.0)]
    for acc, step in zip(accs, _step_through(law_name, accs), strict=True):
        sp = step.setpoint
        q = np.asarray(sp.q_ned_frd, dtype=float)
        where = f"a = {acc} m/s^2"
        assert tilt_angle_rad(q) <= limits.max_tilt_rad + 1e-9, where
        assert _heading_error_rad(law_name, q) < 1e-6, where
        assert sp.thrust_n >= limits.min_thrust_n - 1e-12, where


def _sweep(n: int) -> list[tuple[float, float, float]]:
    """A closed path of reference accelerations through the corner in n steps: from hover
    down past free fall to 2.5 g downward and back, swinging sideways (+-8 m/s^2 north,
    +-3 east; the horizontal demand changes sign while the thrust is at its floor)."""
    s = np.linspace(0.0, 2.0 * math.pi, n)
    return [
        (8.0 * math.sin(2.0 * u), 3.0 * math.cos(3.0 * u), 12.26 * (1.0 - math.cos(u))) for u in s
    ]


def _worst_steps(law_name: str, n: int) -> tuple[float, float, list]:
    """(largest rotation between consecutive setpoints (rad), largest thrust step (N), steps)."""
    steps = _step_through(law_name, _sweep(n))
    qs = [np.asarray(st.setpoint.q_ned_frd, dtype=float) for st in steps]
    thrusts = [st.setpoint.thrust_n for st in steps]
    turn = max(_angle_between(a, b) for a, b in itertools.pairwise(qs))
    dthrust = max(abs(a - b) for a, b in itertools.pairwise(thrusts))
    return turn, dthrust, steps


@pytest.mark.parametrize("law_name", ATTITUDE_LAWS)
def test_setpoint_is_continuous_on_a_sweep_through_the_corner(law_name: str) -> None:
    """Refining the sweep 4x shrinks the largest step of the setpoint about 4x (a continuous
    map; a flip would stay a half turn however fine the steps), and every setpoint stays on
    the reference heading. Near the thrust floor the attitude is steep in the horizontal demand
    (a force of 0.5 N turned by a demand of 0.03 N is 3 deg) but never jumps."""
    turn, dthrust, steps = _worst_steps(law_name, 1000)
    turn_fine, dthrust_fine, _ = _worst_steps(law_name, 4000)
    assert turn_fine < 0.4 * turn and math.degrees(turn_fine) < 3.0
    assert dthrust_fine < 0.4 * dthrust + 1e-3
    for st in steps:
        assert _heading_error_rad(law_name, np.asarray(st.setpoint.q_ned_frd)) < 1e-6
    assert any(st.diagnostics.clamped for st in steps)  # the sweep does cross the bounds
    if law_name in ("smc2", "ff"):  # the unbounded map itself flips there (what is fixed)
        raw_tilts = [tilt_angle_rad(st.raw_setpoint.q_ned_frd) for st in steps]
        assert max(raw_tilts) > math.radians(90.0)


@pytest.fixture(scope="module")
def limits() -> Limits:
    return Limits.from_model(load_controller_model("ardrone"), 0.05, None, 0.3)


def test_bounded_thrust_vector_is_the_identity_inside_the_bounds(limits: Limits) -> None:
    for t in [(0.0, 0.0, 4.905), (1.0, -2.0, 5.0), (-3.0, 0.5, 6.0), (0.0, 0.0, 0.5)]:
        assert bound_thrust_vector_f(*t, limits) == t  # the same floats: bit-identical


def test_bounded_thrust_vector_vertical_priority(limits: Limits) -> None:
    t_min, t_max = limits.min_thrust_n, limits.max_thrust_n
    tan_tilt = math.tan(limits.max_tilt_rad)
    # asked to fall: level at minimum thrust; a small sideways demand keeps its direction
    assert bound_thrust_vector_f(0.0, 0.0, -5.0, limits) == pytest.approx((0.0, 0.0, t_min))
    bx, by, bz = bound_thrust_vector_f(0.1, 0.0, -5.0, limits)
    assert math.hypot(bx, bz) == pytest.approx(t_min) and bx > 0.0 and by == 0.0
    assert bx < bz * tan_tilt
    # a large sideways demand at the floor: on the tilt cone, in its direction, min thrust
    bx, by, bz = bound_thrust_vector_f(-20.0, 0.0, -5.0, limits)
    assert bx / bz == pytest.approx(-tan_tilt) and math.hypot(bx, bz) == pytest.approx(t_min)
    # beyond the tilt limit with the vertical demand met: the vertical part is kept
    bx, by, bz = bound_thrust_vector_f(6.0, 8.0, 4.0, limits)
    assert bz == 4.0 and math.hypot(bx, by) == pytest.approx(4.0 * tan_tilt)
    assert bx / by == pytest.approx(6.0 / 8.0)
    # vertical saturation keeps the horizontal margin, then the horizontal gets what is left
    margin = limits.horizontal_margin_n
    bx, by, bz = bound_thrust_vector_f(5.0, 0.0, 20.0, limits)
    assert bz == pytest.approx(math.sqrt(t_max**2 - margin**2))
    assert math.hypot(bx, by, bz) == pytest.approx(t_max)
    assert bound_thrust_vector_f(0.0, 0.0, 20.0, limits) == (0.0, 0.0, t_max)


def test_bounded_thrust_vector_is_continuous(limits: Limits) -> None:
    rng = np.random.default_rng(3)
    for _ in range(2000):
        t = rng.normal(0.0, 8.0, 3)
        d = rng.normal(0.0, 1e-6, 3)
        a = np.array(bound_thrust_vector_f(*t, limits))
        b = np.array(bound_thrust_vector_f(*(t + d), limits))
        assert np.linalg.norm(a - b) <= 3.0 * np.linalg.norm(d) + 1e-12
        n = float(np.linalg.norm(a))
        assert limits.min_thrust_n - 1e-12 <= n <= limits.max_thrust_n + 1e-9
        assert math.acos(a[2] / n) <= limits.max_tilt_rad + 1e-9


@pytest.mark.parametrize("law_name", ["smc2", "se3"])
def test_a_vehicle_far_above_its_reference_descends_upright(law_name: str) -> None:
    """In the closed loop (full plant): hovering 4 m above a hover reference, the laws ask for
    a fall faster than gravity. The vehicle comes down level on the reference heading and
    settles, instead of being commanded upside down."""
    params = load_plant_params("ardrone")
    start = np.array([0.0, 0.0, -6.0])
    sim = Simulator(params, initial_state=RigidBodyState.hovering(params, start, YAW_RAD))
    model = load_controller_model("ardrone")
    law = make_law(law_name, model)

    class Hover:
        duration_s = 6.0

        def sample(self, t_s: float) -> FlatOutput:
            return FlatOutput.hover(np.array([0.0, 0.0, -2.0]), YAW_RAD)

    result = run_closed_loop(law, Hover(), sim, control_rate_hz=250.0, duration_s=6.0)  # type: ignore[arg-type]
    sp_tilt = np.array([tilt_angle_rad(q) for q in result.q_sp_ned_frd])
    sp_yaw = np.array([euler_from_quat(q)[2] for q in result.q_sp_ned_frd])
    true_tilt = np.array([tilt_angle_rad(q) for q in result.truth_q_ned_frd])
    assert np.max(sp_tilt) <= math.radians(35.0) + 1e-9
    assert np.max(np.abs(sp_yaw - YAW_RAD)) < 1e-6
    assert np.max(true_tilt) < math.radians(10.0)
    assert np.any(result.clamped)  # it did ask for the fall
    assert abs(result.truth_pos_ned_m[-1, 2] + 2.0) < 0.1
