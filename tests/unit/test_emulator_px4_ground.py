"""PX4 on the ground: land detector, what OFFBOARD attitude setpoints do there, lockdown, land.

Sources: `src/modules/land_detector/MulticopterLandDetector.cpp` (ground contact / maybe
landed / landed, each after LNDMC_TRIG_TIME / 3; offboard attitude uses MPC_MANTHR_MIN + 0.01
as its minimal thrust), `src/modules/mc_rate_control/MulticopterRateControl.cpp` (no
integration while maybe landed or landed), `src/modules/mc_att_control` (nothing levels an
offboard attitude setpoint; only `MulticopterPositionControl::limit_thrust_during_landing` does,
for PX4's own position control), `src/modules/commander/Commander.cpp` (takeoff detection,
failure detector lockdown within COM_LKDOWN_TKO, auto-disarm COM_DISARM_LAND),
`failure_detector/FailureDetector.cpp` (FD_FAIL_R/P 60 deg for 0.3 s), TakeoffHandling
(COM_SPOOLUP_TIME), `mc_hover_thrust_estimator` (never writes MPC_THR_HOVER).
"""

from __future__ import annotations

import math

import pytest
from personality_helpers import attitude_target, command_result, make_emulator, run_for, texts
from pymavlink.dialects.v20 import common as mav

from flightdefs.rotations import quat_from_euler, rotmat_from_quat
from sitl_plant.endpoint import Emulator

LEVEL = (1.0, 0.0, 0.0, 0.0)


def _tilt_deg(em: Emulator) -> float:
    return math.degrees(math.acos(min(1.0, rotmat_from_quat(em.sim.truth.q_ned_frd)[2, 2])))


def _offboard_armed(**kw: object) -> Emulator:
    em = make_emulator("px4", hardened=True, ekf_warmup_s=0.0, **kw)
    for _ in range(110):  # > 1 s of setpoints, then OFFBOARD
        attitude_target(em, LEVEL, 0.0)
    assert command_result(em, mav.MAV_CMD_DO_SET_MODE, 1 | 128, 6) == mav.MAV_RESULT_ACCEPTED
    assert command_result(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    return em


def test_offboard_attitude_on_the_ground_is_flown_as_sent_not_levelled() -> None:
    em = _offboard_armed()
    roll = tuple(quat_from_euler(math.radians(30.0), 0.0, 0.0))
    for _ in range(100):  # 1 s: 30 deg of roll at 30 % thrust (cannot fly: hover is 50 %)
        attitude_target(em, roll, 0.3)
    assert _tilt_deg(em) == pytest.approx(30.0, abs=4.0)  # pivoted onto its right feet
    assert em.sim.landed
    ld = em.personality.land_detector()
    assert not ld.maybe_landed.state and not ld.landed.state  # 0.3 > MPC_MANTHR_MIN + 0.01
    assert em.sim._freeze_i is False  # so the rate integrators run


def test_land_detector_states_follow_their_hysteresis() -> None:
    em = _offboard_armed()
    p = em.personality
    ld = p.land_detector()
    run_for(em, 0.5)
    assert ld.landed.state and p.landed
    attitude_target(em, LEVEL, 0.2)
    assert not ld.maybe_landed.state and not ld.landed.state  # at once
    assert ld.ground_contact.state  # 0.2 is still "low thrust" for ground contact
    times: dict[str, float] = {}
    for k in range(1, 200):
        attitude_target(em, LEVEL, 0.05)
        for name in ("maybe_landed", "landed"):
            if name not in times and getattr(ld, name).state:
                times[name] = k * 0.01
    # ground contact held already: maybe landed after a third of LNDMC_TRIG_TIME, landed after
    # another third.
    assert times["maybe_landed"] == pytest.approx(1 / 3, abs=0.02)
    assert times["landed"] == pytest.approx(2 / 3, abs=0.02)


def test_a_tip_over_right_after_takeoff_locks_the_motors_down() -> None:
    em = _offboard_armed()
    for _ in range(40):
        attitude_target(em, LEVEL, 0.7)  # lift-off: takeoff detected
    roll = tuple(quat_from_euler(math.radians(100.0), 0.0, 0.0))
    for _ in range(150):
        attitude_target(em, roll, 0.3)
    assert "Critical failure detected: lockdown" in texts(em)
    assert em.personality.armed  # a lockdown keeps it armed, motors stopped
    assert em.sim.motor_command_n.sum() == 0.0


def test_tipping_over_later_than_com_lkdown_tko_is_not_stopped() -> None:
    """Offboard thrust above MPC_MANTHR_MIN + 0.01 clears `landed` (PX4 sees a take-off); 3 s
    later an attitude failure would terminate the flight, which CBRK_FLIGHTTERM disables by
    default: the motors keep running on the vehicle lying on its side."""
    em = _offboard_armed()
    for _ in range(400):
        attitude_target(em, LEVEL, 0.3)  # 4 s on the ground, spinning
    roll = tuple(quat_from_euler(math.radians(100.0), 0.0, 0.0))
    for _ in range(300):
        attitude_target(em, roll, 0.3)
    assert _tilt_deg(em) > 60.0
    assert "Critical failure detected: lockdown" not in texts(em)
    assert em.personality.armed and em.sim.motor_command_n.sum() > 0.0


def test_land_mode_touchdown_landed_then_disarm_after_com_disarm_land() -> None:
    em = make_emulator("px4", hardened=True, ekf_warmup_s=0.0)
    p = em.personality
    assert command_result(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert command_result(em, mav.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == 0
    run_for(em, 8.0)
    assert em.sim.truth.pos_ned_m[2] < -2.0 and not p.landed
    assert command_result(em, mav.MAV_CMD_NAV_LAND) == 0
    touchdown = landed = disarmed = None
    for k in range(2000):
        em.step()
        t = k * 0.01
        if touchdown is None and em.sim.landed:
            touchdown = t
        if landed is None and p.landed:
            landed = t
        if disarmed is None and not p.armed:
            disarmed = t
            break
    assert touchdown is not None and landed is not None and disarmed is not None
    # The velocity loop winds the thrust down to MPC_THR_MIN + 10 % of the hover range (its
    # integrator, MPC_Z_VEL_I_ACC 2), then the three thirds of LNDMC_TRIG_TIME.
    assert 1.0 < landed - touchdown < 5.0
    assert disarmed - landed == pytest.approx(2.0, abs=0.02)  # COM_DISARM_LAND
    assert texts(em)[-1] == "Disarmed: landed"


def test_takeoff_waits_com_spoolup_time_after_arming() -> None:
    em = make_emulator("px4", hardened=True, ekf_warmup_s=0.0)
    assert command_result(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert command_result(em, mav.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == 0
    run_for(em, 0.95)
    assert em.sim.truth.pos_ned_m[2] == 0.0
    run_for(em, 2.0)
    assert em.sim.truth.pos_ned_m[2] < -0.3


def test_mpc_thr_hover_is_never_written_back_even_when_wrong() -> None:
    em = make_emulator("px4", hardened=True, ekf_warmup_s=0.0, perturb_mass_pct=20.0)
    assert command_result(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert command_result(em, mav.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == 0
    run_for(em, 25.0)
    assert em.personality.params.get("MPC_THR_HOVER") == pytest.approx(0.5, abs=1e-4)
    assert em.sim.truth.pos_ned_m[2] == pytest.approx(-2.5, abs=0.3)  # holds on its integrator
