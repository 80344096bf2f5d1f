"""ArduCopter on the ground: spool-up, land detector, angle boost, crash check, hover learning,
streams it does not have.

Sources: `ArduCopter/mode_guided.cpp` `ModeGuided::angle_control_run` (land_complete + positive
thrust -> zero throttle, relaxed attitude, THROTTLE_UNLIMITED wanted, land_complete cleared once
there), `ArduCopter/motors.cpp` `Copter::motors_output` + `config.h` (ARMING_DELAY_SEC = 2 s
after arming with the motor interlock off), `libraries/AP_Motors/AP_MotorsMulticopter.cpp`
`output_logic` (no interlock: forced SHUT_DOWN; MOT_SPOOL_TIME ramps),
`ArduCopter/land_detector.cpp` + `config.h` (throttle at its lower limit, accel < 1 m/s^2,
|vz| < 1 m/s for LAND_DETECTOR_TRIGGER_SEC = 1 s), `ArduCopter/motors.cpp` auto_disarm_check
(DISARM_DELAY), `libraries/AC_AttitudeControl/AC_AttitudeControl_Multi.cpp`
`get_throttle_boosted`, `ArduCopter/crash_check.cpp`, `ArduCopter/Attitude.cpp`
`update_throttle_hover` + `AP_MotorsMulticopter::update_throttle_hover` (10 s time constant),
`libraries/GCS_MAVLink/GCS_Common.cpp` `set_mavlink_message_id_interval`.
"""

from __future__ import annotations

import math

import pytest
from personality_helpers import (
    attitude_target,
    command_result,
    make_emulator,
    run_for,
    sent,
    texts,
)
from pymavlink.dialects.v20 import common as mav

from flightdefs.rotations import quat_from_euler, rotmat_from_quat
from sitl_plant.ardupilot_motors import SHUT_DOWN, THROTTLE_UNLIMITED, angle_boost
from sitl_plant.endpoint import Emulator

LEVEL = (1.0, 0.0, 0.0, 0.0)
GUIDED_THRUST = (("GUID_OPTIONS", 8.0),)


def _armed_guided(**kw: object) -> Emulator:
    kw.setdefault("params", GUIDED_THRUST)
    em = make_emulator("ardupilot", hardened=True, ekf_warmup_s=0.0, **kw)
    assert command_result(em, mav.MAV_CMD_DO_SET_MODE, 1, 4) == mav.MAV_RESULT_ACCEPTED
    assert command_result(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    return em


def _spool_up_s(em: Emulator, thrust: float, q: tuple[float, ...] = LEVEL) -> float:
    """Stream `thrust` until land_complete clears; seconds it took (motors at 0 meanwhile)."""
    p = em.personality
    for k in range(1, 400):
        attitude_target(em, q, thrust)
        if not p.landed:
            return k * em.config.lockstep_period_ns * 1e-9
        assert p._last_thrust_cmd == 0.0  # no throttle yet
        assert em.sim.truth.pos_ned_m[2] == 0.0  # still parked
    raise AssertionError("never spooled up")


def test_guided_thrust_from_the_ground_waits_for_the_motors_then_clears_land_complete() -> None:
    em = _armed_guided()
    # Straight after arming the interlock is off for ARMING_DELAY_SEC (2 s): the motors stay
    # in SHUT_DOWN whatever is asked, then come from there: a full MOT_SPOOL_TIME (0.5 s).
    for _ in range(199):
        attitude_target(em, LEVEL, 0.7)
        assert em.personality.motors()[0].state == SHUT_DOWN and em.personality.landed
    assert _spool_up_s(em, 0.7) + 1.99 == pytest.approx(2.5, abs=0.02)
    assert em.personality.motors()[0].state == THROTTLE_UNLIMITED
    assert em.personality._last_thrust_cmd == pytest.approx(0.7)
    run_for(em, 0.01)
    # Parked at ground idle (spin_arm / spin_min = 2/3 of the way), only the rest: 1/6 s.
    em2 = _armed_guided()
    for _ in range(300):  # past the arming delay, then zero thrust: landed, ground idle
        attitude_target(em2, LEVEL, 0.0)
    assert em2.personality.landed
    # During the spool-up the attitude controller is relaxed: a 20 deg roll is not flown.
    roll = tuple(quat_from_euler(math.radians(20.0), 0.0, 0.0))
    assert _spool_up_s(em2, 0.7, roll) == pytest.approx(0.5 / 3.0, abs=0.02)
    tilt = math.degrees(math.acos(rotmat_from_quat(em2.sim.truth.q_ned_frd)[2, 2]))
    assert tilt < 1.0


def test_touchdown_needs_the_throttle_at_its_lower_limit_then_disarm_after_disarm_delay() -> None:
    em = _armed_guided()
    p = em.personality
    _spool_up_s(em, 0.7)
    for _ in range(60):
        attitude_target(em, LEVEL, 0.7)  # climb
    assert em.sim.truth.pos_ned_m[2] < -0.2
    for _ in range(400):  # back onto the ground at 0.4 thrust (hover is 0.5): 4 s
        attitude_target(em, LEVEL, 0.4)
    assert em.sim.landed and not p.landed  # on the ground, but not landed for ArduCopter
    for _ in range(300):
        attitude_target(em, LEVEL, 0.4)
    assert not p.landed  # the throttle is not at its lower limit: never
    steps = 0
    while not p.landed:
        attitude_target(em, LEVEL, 0.0)
        steps += 1
        assert steps < 300
    assert steps * 0.01 == pytest.approx(1.0, abs=0.03)  # LAND_DETECTOR_TRIGGER_SEC
    for _ in range(990):  # DISARM_DELAY = 10 s of land_complete
        attitude_target(em, LEVEL, 0.0)
    assert p.armed
    for _ in range(20):
        attitude_target(em, LEVEL, 0.0)
    assert not p.armed and "Disarmed: landed" in texts(em)


def test_without_the_arming_delay_the_spool_up_starts_at_arming() -> None:
    em = _armed_guided(arming_delay_s=0.0)  # LENIENT_SETTINGS: motors live at arming
    assert _spool_up_s(em, 0.7) == pytest.approx(0.5, abs=0.02)


def test_takeoff_command_waits_for_the_arming_delay_and_the_spool_up_too() -> None:
    em = _armed_guided(params=())
    assert command_result(em, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0) == 0
    run_for(em, 2.45)  # 2 s arming delay + 0.5 s spool-up
    assert em.sim.truth.pos_ned_m[2] == 0.0
    run_for(em, 3.0)
    assert em.sim.truth.pos_ned_m[2] < -1.5


def test_angle_boost_divides_guided_thrust_by_the_cosine_of_the_lean() -> None:
    assert angle_boost(0.4, math.cos(math.radians(30.0)), True) == pytest.approx(0.4 / 0.8660254)
    assert angle_boost(0.4, 0.05, True) == pytest.approx(0.4 * 0.5 / 0.1)  # capped, fading out
    assert angle_boost(0.4, -0.5, True) == 0.0  # upside down: no thrust
    assert angle_boost(0.4, 0.5, False) == 0.4
    for boost, expect in ((1, True), (0, False)):
        em = _armed_guided(params=(*GUIDED_THRUST, ("ATC_ANGLE_BOOST", float(boost))))
        p = em.personality
        _spool_up_s(em, 0.8)
        for _ in range(50):
            attitude_target(em, LEVEL, 0.8)
        roll = tuple(quat_from_euler(math.radians(30.0), 0.0, 0.0))
        for _ in range(30):
            attitude_target(em, roll, 0.4)
        cos_lean = float(rotmat_from_quat(p.measurement.q_ned_frd)[2, 2])
        assert cos_lean == pytest.approx(math.cos(math.radians(30.0)), abs=0.02)
        want = 0.4 / cos_lean if expect else 0.4
        assert p._last_thrust_cmd == pytest.approx(want, rel=1e-6)


def test_climb_rate_guided_is_not_boosted_as_a_thrust() -> None:
    em = _armed_guided(params=())  # GUID_OPTIONS 0: thrust is a climb rate
    assert not em.personality._boost_wanted()


def test_odometry_is_refused_as_arducopter_does_and_px4_streams_it() -> None:
    em = make_emulator("ardupilot", hardened=True)
    for msg_id in (331, 330):
        assert command_result(em, mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 10_000) == (
            mav.MAV_RESULT_DENIED)  # fmt: skip
        assert texts(em)[-1] == f"No ap_message for mavlink id ({msg_id})"
    assert command_result(em, mav.MAV_CMD_REQUEST_MESSAGE, 331) == mav.MAV_RESULT_DENIED
    run_for(em, 1.0)
    assert not sent(em, "ODOMETRY")
    assert command_result(em, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 32, 10_000) == 0  # LOCAL_POS
    px4 = make_emulator("px4", hardened=True)
    assert command_result(px4, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 331, 10_000) == 0
    run_for(px4, 0.5)
    assert len(sent(px4, "ODOMETRY")) >= 45


def _hover_for(em: Emulator, seconds: float) -> None:
    assert command_result(em, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0) == 0
    run_for(em, 5.0)
    run_for(em, seconds)


def test_hover_throttle_is_learnt_in_level_hover_with_a_10_s_time_constant() -> None:
    heavy = {"perturb_mass_pct": 20.0}  # true hover 0.6, configured 0.5
    em = _armed_guided(params=(), **heavy)
    assert em.personality.params.get("MOT_THST_HOVER") == pytest.approx(0.5, abs=1e-4)
    _hover_for(em, 20.0)
    learnt = em.personality.params.get("MOT_THST_HOVER")
    # ~25 s of learning toward 0.6: 0.5 + 0.1 (1 - exp(-t / 10 s)), t shortened by the climb.
    assert 0.57 < learnt < 0.605
    off = _armed_guided(params=(("MOT_HOVER_LEARN", 0.0),), **heavy)
    _hover_for(off, 20.0)
    assert off.personality.params.get("MOT_THST_HOVER") == pytest.approx(0.5, abs=1e-4)


def test_guided_thrust_hover_does_not_learn() -> None:
    em = _armed_guided(perturb_mass_pct=20.0)
    _spool_up_s(em, 0.62)
    for _ in range(1500):  # 15 s hovering on the GCS's thrust
        attitude_target(em, LEVEL, 0.6)
    assert em.personality.params.get("MOT_THST_HOVER") == pytest.approx(0.5, abs=1e-4)


def test_a_vehicle_that_tips_over_is_disarmed_by_the_crash_check_and_stays_down() -> None:
    em = _armed_guided()
    p = em.personality
    _spool_up_s(em, 0.3)
    roll = tuple(quat_from_euler(math.radians(80.0), 0.0, 0.0))
    k = 0
    while p.armed:
        attitude_target(em, roll, 0.3)  # low thrust, hard over: it pivots and falls over
        k += 1
        assert k < 600
    crash = [t for t in texts(em) if t.startswith("Crash: Disarming: AngErr=")]
    assert crash and crash[0].endswith("<3.0")
    assert 2.0 <= k * 0.01 < 6.0  # 2 s of "crashed" (CRASH_CHECK_TRIGGER_SEC)
    run_for(em, 3.0)
    tilt = math.degrees(math.acos(rotmat_from_quat(em.sim.truth.q_ned_frd)[2, 2]))
    assert tilt > 60.0 and em.sim.landed  # lying on its side or back, motors off
