"""The estimator the emulated autopilots fly on: warm-up, GPS, EKF origin, no GPS, errors.

Sources: PX4 `src/modules/mavlink/streams/LOCAL_POSITION_NED.hpp` (sent only with
`xy_valid && v_xy_valid`), `streams/ODOMETRY.hpp` (sent whatever the validity),
`HealthAndArmingChecks/checks/modeCheck.cpp` + Commander ("Arming denied: Resolve system health
failures first"); ArduPilot `libraries/GCS_MAVLink/GCS_Common.cpp` (`send_local_position` needs
`get_relative_position_NED_origin`; `send_global_position_int` sends stale data;
`handle_set_gps_global_origin` / `set_ekf_origin` ignore a second origin),
`ArduCopter/AP_Arming_Copter.cpp` ("Need Position Estimate"), `ArduCopter/mode.cpp`
`Copter::set_mode` ("requires position"). Timings: `sitl_plant/estimator.py`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from personality_helpers import (
    attitude_target,
    command_result,
    elapsed_s,
    make_emulator,
    run_for,
    sent,
    texts,
)
from pymavlink.dialects.v20 import common as mav

from flightdefs.rotations import euler_from_quat
from sitl_plant.endpoint import Emulator
from sitl_plant.estimator import GND_EFFECT_TIMEOUT_NS, Estimator, EstimatorConfig, EstimatorFlags
from sitl_plant.simulator import Measurement

ARM = mav.MAV_CMD_COMPONENT_ARM_DISARM
MODE = mav.MAV_CMD_DO_SET_MODE


def _ap_streams(em: Emulator) -> None:
    """What a GCS asks ArduPilot for (it sends nothing but HEARTBEAT unasked)."""
    em.inject(mav.MAVLink_request_data_stream_message(1, 1, mav.MAV_DATA_STREAM_ALL, 10, 1))


def test_ardupilot_has_no_local_position_until_its_ekf_origin_is_set_about_40_s() -> None:
    em = make_emulator("ardupilot", hardened=True)
    _ap_streams(em)
    assert command_result(em, MODE, 1, 4) == mav.MAV_RESULT_ACCEPTED  # GUIDED (disarmed: ok)
    run_for(em, 10.0)
    assert not sent(em, "LOCAL_POSITION_NED")
    gpi = sent(em, "GLOBAL_POSITION_INT")
    assert gpi and all(m.lat == 0 and m.lon == 0 for m in gpi)  # type: ignore[attr-defined]
    assert command_result(em, ARM, 1) == mav.MAV_RESULT_FAILED
    assert texts(em)[-1] == "PreArm: Need Position Estimate"
    status = sent(em, "SYS_STATUS")[-1]
    assert not status.onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK  # type: ignore[attr-defined]
    assert status.onboard_control_sensors_health & mav.MAV_SYS_STATUS_AHRS  # type: ignore[attr-defined]
    run_for(em, 30.5)
    local = sent(em, "LOCAL_POSITION_NED")
    assert local and elapsed_s(em) > 40.0
    first_ms = local[0].time_boot_ms - em.personality.t_start_ns // 10**6  # type: ignore[attr-defined]
    assert first_ms == pytest.approx(40_000, abs=100)
    assert sent(em, "GLOBAL_POSITION_INT")[-1].lat == round(47.397742e7)  # type: ignore[attr-defined]
    assert command_result(em, ARM, 1) == mav.MAV_RESULT_ACCEPTED


def test_ardupilot_status_texts_gps_fix_and_sensor_bits_during_warm_up() -> None:
    em = make_emulator("ardupilot", hardened=True)
    _ap_streams(em)
    seen: list[tuple[float, int, int, int]] = []  # (t, fix, gps present, gps healthy)
    for _ in range(42):
        run_for(em, 1.0)
        fix = sent(em, "GPS_RAW_INT")[-1].fix_type  # type: ignore[attr-defined]
        st = sent(em, "SYS_STATUS")[-1]
        gps = mav.MAV_SYS_STATUS_SENSOR_GPS
        seen.append((elapsed_s(em), fix, st.onboard_control_sensors_present & gps,  # type: ignore[attr-defined]
                     st.onboard_control_sensors_health & gps))  # type: ignore[attr-defined]  # fmt: skip
    fixes = {t: fix for t, fix, _, _ in seen}
    assert fixes[3.0] == 0 and fixes[5.0] == 1 and fixes[21.0] == 3  # no GPS, no fix, 3D fix
    assert all(bool(p) == (t >= 4.0) for t, _, p, _ in seen)
    assert all(bool(h) == (t >= 20.0) for t, _, _, h in seen)
    got = [t for t in texts(em) if t.startswith(("EKF3", "GPS"))]
    assert got == [
        "EKF3 IMU0 tilt alignment complete",
        "EKF3 IMU1 tilt alignment complete",
        "EKF3 IMU0 MAG0 initial yaw alignment complete",
        "EKF3 IMU1 MAG0 initial yaw alignment complete",
        "GPS 1: detected u-blox",
        "EKF3 IMU0 origin set",
        "EKF3 IMU1 origin set",
        "EKF3 IMU0 is using GPS",
        "EKF3 IMU1 is using GPS",
    ]


def test_px4_sends_odometry_but_no_local_position_before_the_position_is_valid() -> None:
    em = make_emulator("px4", hardened=True)  # SIH: ~5 s
    run_for(em, 3.0)
    assert not sent(em, "LOCAL_POSITION_NED") and not sent(em, "GLOBAL_POSITION_INT")
    odo = sent(em, "ODOMETRY")[-1]
    assert (odo.x, odo.y) == (0.0, 0.0)  # type: ignore[attr-defined]  # held by the EKF
    assert command_result(em, ARM, 1) == mav.MAV_RESULT_TEMPORARILY_REJECTED  # in HOLD
    assert texts(em)[-1] == "Arming denied: Resolve system health failures first"
    run_for(em, 2.5)
    assert sent(em, "LOCAL_POSITION_NED") and sent(em, "GLOBAL_POSITION_INT")
    assert command_result(em, mav.MAV_CMD_GET_HOME_POSITION) == mav.MAV_RESULT_ACCEPTED
    assert command_result(em, ARM, 1) == mav.MAV_RESULT_ACCEPTED


def test_without_gps_the_origin_comes_only_from_set_gps_global_origin() -> None:
    em = make_emulator("ardupilot", hardened=True, gps=False, ekf_warmup_s=2.0)
    _ap_streams(em)
    run_for(em, 3.0)
    assert sent(em, "LOCAL_POSITION_NED")  # external navigation is fused: local position
    assert all(m.fix_type == 0 for m in sent(em, "GPS_RAW_INT"))  # type: ignore[attr-defined]
    assert command_result(em, mav.MAV_CMD_REQUEST_MESSAGE, 49) == mav.MAV_RESULT_FAILED
    assert command_result(em, mav.MAV_CMD_GET_HOME_POSITION) == mav.MAV_RESULT_FAILED
    command_result(em, MODE, 1, 4)  # GUIDED needs a position estimate with an origin
    assert command_result(em, ARM, 1) == mav.MAV_RESULT_FAILED
    assert texts(em)[-1] == "PreArm: Need Position Estimate"
    em.inject(mav.MAVLink_set_gps_global_origin_message(1, 473_000_000, 85_000_000, 500_000))
    origin = sent(em, "GPS_GLOBAL_ORIGIN")[-1]
    assert (origin.latitude, origin.longitude, origin.altitude) == (  # type: ignore[attr-defined]
        473_000_000, 85_000_000, 500_000)  # fmt: skip
    assert texts(em)[-2:] == ["EKF3 IMU0 origin set", "EKF3 IMU1 origin set"]
    run_for(em, 0.5)
    assert sent(em, "GLOBAL_POSITION_INT")[-1].lat == pytest.approx(473_000_000, abs=20)  # type: ignore[attr-defined]
    assert command_result(em, mav.MAV_CMD_GET_HOME_POSITION) == mav.MAV_RESULT_ACCEPTED
    # A second origin is ignored (set_ekf_origin: "check if EKF origin has already been set").
    em.inject(mav.MAVLink_set_gps_global_origin_message(1, 100_000_000, 10_000_000, 0))
    assert command_result(em, mav.MAV_CMD_REQUEST_MESSAGE, 49) == mav.MAV_RESULT_ACCEPTED
    assert sent(em, "GPS_GLOBAL_ORIGIN")[-1].latitude == 473_000_000  # type: ignore[attr-defined]
    assert command_result(em, ARM, 1) == mav.MAV_RESULT_ACCEPTED


def test_guided_nogps_flies_attitude_targets_without_any_position() -> None:
    em = make_emulator("ardupilot", hardened=True, gps=False, ekf_warmup_s=1e4,
                       params=(("GUID_OPTIONS", 8.0),))  # fmt: skip
    run_for(em, 2.0)  # attitude aligned, no position for hours
    assert command_result(em, MODE, 1, 4) == mav.MAV_RESULT_ACCEPTED
    assert command_result(em, ARM, 1) == mav.MAV_RESULT_FAILED  # GUIDED: requires position
    assert command_result(em, MODE, 1, 20) == mav.MAV_RESULT_ACCEPTED  # GUIDED_NOGPS
    assert command_result(em, ARM, 1) == mav.MAV_RESULT_ACCEPTED
    # Armed without a position, GUIDED is refused as a mode (Copter::set_mode).
    assert command_result(em, MODE, 1, 4) == mav.MAV_RESULT_FAILED
    assert texts(em)[-1] == "Mode change to GUIDED failed: requires position"
    for _ in range(350):  # the 2 s arming delay, then 1.5 s of 0.7 thrust, level
        attitude_target(em, (1.0, 0.0, 0.0, 0.0), 0.7)
    assert em.sim.truth.pos_ned_m[2] < -0.5
    assert not sent(em, "LOCAL_POSITION_NED")


def test_px4_without_gps_flies_offboard_and_takes_an_origin() -> None:
    em = make_emulator("px4", hardened=True, gps=False, ekf_warmup_s=1.0)
    run_for(em, 1.5)
    assert sent(em, "LOCAL_POSITION_NED") and not sent(em, "GPS_RAW_INT")
    assert not sent(em, "GLOBAL_POSITION_INT")
    assert command_result(em, ARM, 1) == mav.MAV_RESULT_TEMPORARILY_REJECTED  # HOLD: global
    for _ in range(120):
        attitude_target(em, (1.0, 0.0, 0.0, 0.0), 0.0)
    assert command_result(em, MODE, 1 | 128, 6) == mav.MAV_RESULT_ACCEPTED  # OFFBOARD
    assert command_result(em, ARM, 1) == mav.MAV_RESULT_ACCEPTED
    em.inject(mav.MAVLink_set_gps_global_origin_message(1, 473_000_000, 85_000_000, 500_000))
    run_for(em, 0.5)
    assert sent(em, "GLOBAL_POSITION_INT")


def test_local_frame_stays_at_the_origin_while_home_moves_between_flights() -> None:
    """Flights end where the mission ends: the next one starts away from home, and
    LOCAL_POSITION_NED is still relative to the EKF origin, which never moved."""
    em = make_emulator("px4", hardened=True, ekf_warmup_s=0.5)
    run_for(em, 1.0)
    assert command_result(em, ARM, 1) == mav.MAV_RESULT_ACCEPTED
    assert command_result(em, mav.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == 0
    run_for(em, 6.0)
    for _ in range(150):  # stream position setpoints, then OFFBOARD: fly 3 m north
        em.inject(mav.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 0b110111111000, 3.0, 0.0, -2.5, 0, 0, 0, 0, 0, 0, 0, 0
        ))  # fmt: skip
        if _ == 120:
            command_result(em, MODE, 1 | 128, 6)
    for _ in range(600):
        em.inject(mav.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 0b110111111000, 3.0, 0.0, -2.5, 0, 0, 0, 0, 0, 0, 0, 0
        ))  # fmt: skip
    assert command_result(em, mav.MAV_CMD_NAV_LAND) == mav.MAV_RESULT_ACCEPTED
    run_for(em, 10.0)
    assert not em.personality.armed  # landed and disarmed by itself
    local = sent(em, "LOCAL_POSITION_NED")[-1]
    assert (local.x, local.y) == pytest.approx((3.0, 0.0), abs=0.3)  # type: ignore[attr-defined]
    home_before = em.personality.home_ned_m.copy()
    assert command_result(em, MODE, 1, 4, 3) == mav.MAV_RESULT_ACCEPTED  # HOLD (not LAND)
    assert command_result(em, ARM, 1) == mav.MAV_RESULT_ACCEPTED
    assert np.linalg.norm(em.personality.home_ned_m - home_before) > 2.5  # home moved
    assert em.personality.home_ned_m[0] == pytest.approx(3.0, abs=0.3)
    assert command_result(em, mav.MAV_CMD_REQUEST_MESSAGE, 49) == mav.MAV_RESULT_ACCEPTED
    origin = sent(em, "GPS_GLOBAL_ORIGIN")[-1]
    assert origin.latitude == round(47.397742e7)  # type: ignore[attr-defined]  # not moved


def _errors(seed: int, seconds: float) -> tuple[Emulator, np.ndarray]:
    em = make_emulator("px4", hardened=True, ekf_warmup_s=0.0, estimator_error=True, seed=seed)
    out = []
    for _ in range(round(seconds)):
        run_for(em, 1.0)
        m = em.personality.measurement
        err = m.pos_ned_m - em.sim.truth.pos_ned_m
        out.append(np.concatenate([err, [em.personality.yaw_rad()]]))
    return em, np.array(out)


def test_estimator_errors_are_correlated_seeded_and_leave_the_truth_alone() -> None:
    em, err = _errors(3, 40.0)
    assert np.allclose(em.sim.truth.pos_ned_m, 0.0, atol=1e-6)  # parked: the truth stays
    horizontal = np.linalg.norm(err[:, :2], axis=1)
    assert 0.02 < horizontal.mean() < 1.0  # tens of cm
    assert np.all(np.abs(np.diff(err[:, 0])) < 0.1)  # correlated: smooth from second to second
    est = em.personality.estimator
    # Parked disarmed (at rest, no ground effect): the baro-fused height channel stays within a
    # few cm, the 10 cm Gauss-Markov error is the rest of the vertical error.
    assert abs(est.height_err_up_m) < 0.05 and not est.gnd_effect_active
    assert err[-1, 2] == pytest.approx(est._z_err - est.height_err_up_m, abs=1e-9)
    assert np.ptp(err[-20:, 0]) < 1e-3  # at rest (zero-velocity fusion): it sits still
    heading_bias = math.degrees(err[-1, 3])  # the true yaw is 0
    assert 2.0 < abs(heading_bias) < 8.0
    local = sent(em, "LOCAL_POSITION_NED")[-1]
    assert local.z == pytest.approx(em.personality.measurement.pos_ned_m[2], abs=0.02)  # type: ignore[attr-defined]
    q = sent(em, "ATTITUDE_QUATERNION")[-1]
    assert math.degrees(euler_from_quat(np.array([q.q1, q.q2, q.q3, q.q4]))[2]) == pytest.approx(  # type: ignore[attr-defined]
        heading_bias, abs=0.5)  # fmt: skip
    again = _errors(3, 5.0)[1]
    assert np.array_equal(again, err[:5])  # seeded: the same run again
    assert not np.allclose(_errors(4, 5.0)[1], err[:5])


AT_REST = EstimatorFlags(at_rest=True, in_air=False, ground_effect=False)
SPINNING_IN_GROUND_EFFECT = EstimatorFlags(at_rest=False, in_air=True, ground_effect=True)
FLYING = EstimatorFlags(at_rest=False, in_air=True, ground_effect=False)


def _height_errors(seed: int, phases: list[tuple[EstimatorFlags, float]]) -> list[float]:
    """The height channel's error (m, up) at the end of each (flags, seconds) phase, 250 Hz."""
    est = Estimator(EstimatorConfig(error=True, seed=seed), 0, (47.0, 8.0, 488.0))
    m = Measurement(t_ns=0, pos_ned_m=np.zeros(3), vel_ned_m_s=np.zeros(3),
                    q_ned_frd=np.array([1.0, 0.0, 0.0, 0.0]), omega_frd_rad_s=np.zeros(3),
                    specific_force_frd_m_s2=np.zeros(3), landed=True)  # fmt: skip
    t_ns, out = 0, []
    for flags, seconds in phases:
        for _ in range(round(seconds * 250)):
            t_ns += 4_000_000
            est.apply(m, t_ns, flags)
        out.append(est.height_err_up_m)
    return out


def test_height_estimate_climbs_only_with_the_motors_spinning_in_ground_effect() -> None:
    """PX4 EKF2 (`height_fusion` / `baro_height_control.cpp`): in ground effect negative baro
    innovations within EKF2_GND_EFF_DZ are dropped, for GNDEFFECT_TIMEOUT (10 s) after the land
    detector last reported it and only in air (`Ekf::updateGroundEffect`). With the motors
    spinning on the ground an upward drift of the height prediction is then not corrected:
    ~0.3 m in 2-3 s, as PX4 SIH showed (issue 12); outside ground effect it stays centimetres."""
    assert GND_EFFECT_TIMEOUT_NS == 10_000_000_000
    ups = 0
    for seed in range(10):
        drift = Estimator(EstimatorConfig(error=True, seed=seed), 0, (0.0, 0.0, 0.0))
        rest, ground, flown, later = _height_errors(seed, [
            (AT_REST, 5.0), (SPINNING_IN_GROUND_EFFECT, 2.5), (FLYING, 5.0), (FLYING, 6.0)
        ])  # fmt: skip
        assert abs(rest) < 0.03  # parked: the baro holds it
        if drift.spin_drift_up_m_s > 0.0:
            ups += 1
            assert 0.18 < ground < 0.4  # climbed, uncorrected
            assert ground - 0.05 < flown  # the EKF's flag lasts 10 s: still up after 5 s
        else:
            assert -0.1 < ground < 0.05  # drifting down: the baro corrects it
        assert abs(later) < 0.1  # 11 s out of ground effect: corrected again
        (flying,) = _height_errors(seed, [(FLYING, 8.0)])
        assert abs(flying) < 0.1  # the same drift with the deadzone off: centimetres
    assert 3 <= ups <= 7  # the drift's direction is seeded


def test_px4_estimate_climbs_while_the_motors_spin_on_the_ground_in_offboard() -> None:
    """The whole chain on the PX4 personality: OFFBOARD thrust 0.3 (hover 0.5) keeps the
    vehicle on its feet but above the land detector's thresholds (MulticopterLandDetector: not
    landed -> EKF in air; takeoff state FLIGHT below LNDMC_ALT_GND -> ground effect), so the
    reported height climbs while the truth stays on the ground; disarmed it does not move."""
    em = make_emulator("px4", hardened=True, ekf_warmup_s=0.0, estimator_error=True, seed=1)
    est = em.personality.estimator
    assert est.spin_drift_up_m_s > 0.0  # seed 1 drifts up
    run_for(em, 2.5)
    parked = [m.z for m in sent(em, "LOCAL_POSITION_NED")]  # type: ignore[attr-defined]
    assert max(parked[-60:]) - min(parked[-60:]) < 0.05
    xy_parked = em.personality.measurement.pos_ned_m[:2].copy()
    for _ in range(120):
        attitude_target(em, (1.0, 0.0, 0.0, 0.0), 0.3)
    assert command_result(em, MODE, 1, 6) == mav.MAV_RESULT_ACCEPTED
    assert command_result(em, ARM, 1) == mav.MAV_RESULT_ACCEPTED
    z0 = sent(em, "LOCAL_POSITION_NED")[-1].z  # type: ignore[attr-defined]
    for _ in range(250):  # 2.5 s spinning on the ground
        attitude_target(em, (1.0, 0.0, 0.0, 0.0), 0.3)
    assert em.sim.truth.pos_ned_m[2] == pytest.approx(0.0, abs=0.01)  # still on its feet
    assert not em.personality.land_detected() and est.gnd_effect_active
    z1 = sent(em, "LOCAL_POSITION_NED")[-1].z  # type: ignore[attr-defined]
    assert 0.15 < z0 - z1 < 0.45  # the estimate says ~0.3 m up
    moved = np.linalg.norm(em.personality.measurement.pos_ned_m[:2] - xy_parked)
    assert moved > 0.02  # the horizontal estimate wanders again once the motors spin


def test_ardupilot_home_position_carries_no_local_offset() -> None:
    """GCS_Common.cpp send_home_position: x = y = z = 0 whatever home is; lat/lon move."""
    em = make_emulator("ardupilot", hardened=True, ekf_warmup_s=0.0)
    em.personality.home_ned_m[:] = (3.0, -4.0, 0.0)  # as if it had armed there
    em.personality.home_set = True
    assert command_result(em, mav.MAV_CMD_GET_HOME_POSITION) == mav.MAV_RESULT_ACCEPTED
    home = sent(em, "HOME_POSITION")[-1]
    assert (home.x, home.y, home.z) == (0.0, 0.0, 0.0)  # type: ignore[attr-defined]
    assert home.latitude > round(47.397742e7)  # type: ignore[attr-defined]  # 3 m north
    px4 = make_emulator("px4", hardened=True, ekf_warmup_s=0.0)
    px4.personality.home_ned_m[:] = (3.0, -4.0, 0.0)
    run_for(px4, 0.05)
    assert command_result(px4, mav.MAV_CMD_GET_HOME_POSITION) == mav.MAV_RESULT_ACCEPTED
    home = sent(px4, "HOME_POSITION")[-1]
    assert (home.x, home.y) == (3.0, -4.0)  # type: ignore[attr-defined]
