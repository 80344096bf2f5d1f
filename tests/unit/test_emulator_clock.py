"""The vehicle clock: a vehicle that has been up for a while (issue 10 "Clocks").

A real autopilot is met minutes or hours after it booted; every stamp it sends counts from
its boot. The emulator's clock starts at `boot_uptime_s` (drawn from the seed when not given),
and every timestamp follows it: time_boot_ms, time_usec, TIMESYNC tc1 (PX4
`src/modules/mavlink/mavlink_timesync.cpp`, ArduPilot `GCS_Common.cpp` handle_timesync: tc1 =
the vehicle's own clock in ns), SYSTEM_TIME, HOME_POSITION.
"""

from __future__ import annotations

import pytest
from personality_helpers import command_result, make_emulator, run_for, sent
from pymavlink.dialects.v20 import common as mav

from sitl_plant.endpoint import UPTIME_RANGE_S, EmulatorConfig

UPTIME_S = 3723.456


def test_first_stamps_are_the_configured_uptime_and_timesync_maps_consistently() -> None:
    em = make_emulator("px4", boot_uptime_s=UPTIME_S, ekf_warmup_s=0.0)
    up_ns = round(UPTIME_S * 1e9)
    assert em.sim.t_ns == up_ns and em.personality.t_ns == up_ns
    em.inject(mav.MAVLink_timesync_message(0, 123_456_789))
    ts = sent(em, "TIMESYNC")[-1]
    assert ts.tc1 == up_ns and ts.ts1 == 123_456_789  # type: ignore[attr-defined]
    assert command_result(em, mav.MAV_CMD_REQUEST_MESSAGE, 2) == mav.MAV_RESULT_ACCEPTED
    st = sent(em, "SYSTEM_TIME")[-1]
    assert st.time_boot_ms == up_ns // 1_000_000  # type: ignore[attr-defined]
    em.step()  # one 10 ms lockstep period: the first streamed messages are stamped from here
    run_for(em, 1.0)
    now_ns = em.personality.t_ns
    assert now_ns == up_ns + 101 * em.config.lockstep_period_ns  # periods unchanged
    odo = sent(em, "ODOMETRY")
    att = sent(em, "ATTITUDE")
    assert odo and att
    assert all(up_ns // 1000 < m.time_usec <= now_ns // 1000 for m in odo)  # type: ignore[attr-defined]
    assert all(up_ns // 10**6 < m.time_boot_ms <= now_ns // 10**6 for m in att)  # type: ignore[attr-defined]
    # Stream grids count from the emulator's start: 30 Hz ODOMETRY 1/30 s apart from it.
    first = odo[0].time_usec  # type: ignore[attr-defined]
    assert first - up_ns // 1000 == pytest.approx(1e6 / 30, abs=1)
    em.inject(mav.MAVLink_timesync_message(0, 7))
    assert sent(em, "TIMESYNC")[-1].tc1 == now_ns  # type: ignore[attr-defined]


def test_home_position_is_stamped_on_the_vehicle_clock() -> None:
    em = make_emulator("ardupilot", boot_uptime_s=UPTIME_S, ekf_warmup_s=0.0)
    run_for(em, 0.05)
    assert command_result(em, mav.MAV_CMD_REQUEST_MESSAGE, 242) == mav.MAV_RESULT_ACCEPTED
    home = sent(em, "HOME_POSITION")[-1]
    assert home.time_usec == em.personality.t_ns // 1000  # type: ignore[attr-defined]
    assert home.time_usec > UPTIME_S * 1e6  # type: ignore[attr-defined]


def test_undrawn_uptime_comes_from_the_seed_minutes_to_hours_never_zero() -> None:
    draws = [EmulatorConfig(seed=s).uptime_s() for s in range(50)]
    assert all(UPTIME_RANGE_S[0] <= u <= UPTIME_RANGE_S[1] for u in draws)
    assert len(set(draws)) == 50  # seeds give different clocks
    assert EmulatorConfig(seed=7).uptime_s() == EmulatorConfig(seed=7).uptime_s()
    em = make_emulator("px4", hardened=True, seed=7)
    assert em.sim.t_ns == pytest.approx(EmulatorConfig(seed=7).uptime_s() * 1e9, abs=1e6)
    assert em.sim.t_ns % em.sim.dt_ns == 0  # on the physics grid


def test_cut_windows_and_sim_arm_delay_count_from_the_start() -> None:
    from sitl_plant.link_impairment import ImpairmentConfig

    cut = ImpairmentConfig(cuts_ns=((1_000_000_000, 2_000_000_000),))
    em = make_emulator("px4", boot_uptime_s=500.0, downlink=cut, params=(("SIM_ARM_DELAY", 2.0),))
    assert em.downlink.config.cuts_ns == ((501_000_000_000, 502_000_000_000),)
    run_for(em, 1.5)
    assert command_result(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) != mav.MAV_RESULT_ACCEPTED
    run_for(em, 1.0)
    assert command_result(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
