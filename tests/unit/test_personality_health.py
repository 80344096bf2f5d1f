"""SYS_STATUS present/enabled/health bits as each autopilot sets them (issue 13 item 3)."""

from __future__ import annotations

from personality_helpers import make_emulator, run_for
from pymavlink.dialects.v20 import common as mav

GEOFENCE = int(mav.MAV_SYS_STATUS_GEOFENCE)


def _mavproxy_fence_says(statuses: list[tuple[int, int, int]]) -> list[str]:
    """What MAVProxy's fence module (`MAVProxy/modules/mavproxy_fence.py`) says for a run of
    SYS_STATUS (present, enabled, health): it starts believing the fence healthy and says
    "fence breach" as soon as the GEOFENCE health bit is clear."""
    said: list[str] = []
    present_was, healthy_was = False, True
    for present, _enabled, health in statuses:
        present_now, healthy_now = bool(present & GEOFENCE), bool(health & GEOFENCE)
        if present_now and not present_was:
            said.append("fence present")
        if healthy_was and not healthy_now:
            said.append("fence breach")
        present_was, healthy_was = present_now, healthy_now
    return said


def test_ardupilot_without_fence_reports_geofence_healthy_so_mavproxy_sees_no_breach() -> None:
    """ArduPilot `libraries/AC_Fence/AC_Fence.cpp` `sys_status_failed`: "not failed if not
    present", and `GCS_Common.cpp` `update_sensor_status_flags` sets the health bit unless it
    failed: GEOFENCE health set, present and enabled clear, with no fence configured."""
    em = make_emulator("ardupilot")
    bits = [em.personality.sensor_bits() for _ in range(3)]
    present, enabled, health = bits[0]
    assert health & GEOFENCE and not present & GEOFENCE and not enabled & GEOFENCE
    assert _mavproxy_fence_says(bits) == []


def test_ardupilot_copter_control_bits_follow_the_mode() -> None:
    """ArduCopter `GCS_MAVLink_Copter.cpp` `update_vehicle_sensor_status_flags`: rate/attitude/
    yaw control always enabled; altitude control enabled in ALT_HOLD and the position modes,
    horizontal position control only in the position modes (not in STABILIZE)."""
    em = make_emulator("ardupilot")
    z = int(mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL)
    xy = int(mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL)
    att = int(mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION)
    _, enabled, _ = em.personality.sensor_bits()  # boots in STABILIZE
    assert enabled & att and not enabled & z and not enabled & xy
    em.personality.enter_mode("ALT_HOLD")
    _, enabled, _ = em.personality.sensor_bits()
    assert enabled & z and not enabled & xy
    em.personality.enter_mode("GUIDED")
    _, enabled, _ = em.personality.sensor_bits()
    assert enabled & z and enabled & xy


def test_px4_sets_no_geofence_bit_and_enables_only_present_or_failing_components() -> None:
    """PX4 `src/modules/mavlink/streams/SYS_STATUS.hpp`: GEOFENCE is not among the health
    components (never present, enabled nor healthy); a component is healthy unless it has an
    error (so the absent differential pressure sensor is "healthy" but not enabled), enabled
    if present or unhealthy; PREARM_CHECK is a health bit only."""
    em = make_emulator("px4")
    present, enabled, health = em.personality.sensor_bits()
    assert not (present | enabled | health) & GEOFENCE
    diff = int(mav.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE)
    assert health & diff and not present & diff and not enabled & diff
    prearm = int(mav.MAV_SYS_STATUS_PREARM_CHECK)
    assert health & prearm and not present & prearm and not enabled & prearm
    assert enabled == present  # everything present is healthy on a ready vehicle


def test_px4_warming_up_gps_is_present_unhealthy_then_healthy() -> None:
    """SYS_STATUS.hpp enabled = present or unhealthy: while the receiver has no 3D fix the GPS
    is present, enabled and unhealthy, the local position estimate unhealthy, and PREARM_CHECK
    clear; once the estimator is up all three are healthy."""
    em = make_emulator("px4", ekf_warmup_s=5.0)
    gps = int(mav.MAV_SYS_STATUS_SENSOR_GPS)
    xy = int(mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL)
    prearm = int(mav.MAV_SYS_STATUS_PREARM_CHECK)
    run_for(em, 1.5)  # receiver detected at 0.5 s, 3D fix at 2.5 s, position at 5 s
    present, enabled, health = em.personality.sensor_bits()
    assert present & gps and enabled & gps and not health & gps
    assert not health & xy and enabled & xy and not health & prearm
    run_for(em, 5.0)
    present, enabled, health = em.personality.sensor_bits()
    assert present & gps and health & gps and health & xy and health & prearm
