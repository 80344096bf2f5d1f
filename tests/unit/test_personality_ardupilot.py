"""ArduPilot personality in-process: GUIDED setpoint rules, arming rules, streams on request."""

from __future__ import annotations

import math

import numpy as np
import pytest
from personality_helpers import command_result as _cmd
from personality_helpers import make_emulator
from personality_helpers import sent as _sent
from pymavlink.dialects.v20 import common as mav

from sitl_plant.endpoint import Emulator


def _emulator(**kw: object) -> Emulator:
    return make_emulator("ardupilot", **kw)


def _guided_armed(em: Emulator) -> None:
    assert _cmd(em, mav.MAV_CMD_DO_SET_MODE, 1, 4) == mav.MAV_RESULT_ACCEPTED
    assert _cmd(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED


def test_only_heartbeat_until_streams_are_requested() -> None:
    em = _emulator()
    for _ in range(200):
        em.step()
    assert em.outgoing is not None
    assert {m.get_type() for m in em.outgoing} == {"HEARTBEAT"}
    hb = _sent(em, "HEARTBEAT")[-1]
    assert hb.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA  # type: ignore[attr-defined]
    assert hb.custom_mode == 0  # type: ignore[attr-defined]  # STABILIZE
    em.inject(mav.MAVLink_request_data_stream_message(1, 1, mav.MAV_DATA_STREAM_POSITION, 10, 1))
    em.outgoing.clear()
    for _ in range(100):
        em.step()
    assert len(_sent(em, "GLOBAL_POSITION_INT")) == 10


def test_arming_refused_in_land_with_reason() -> None:
    em = _emulator()
    _cmd(em, mav.MAV_CMD_DO_SET_MODE, 1, 9)
    assert _cmd(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_FAILED
    assert any("not armable" in t.text for t in _sent(em, "STATUSTEXT"))  # type: ignore[attr-defined]


def test_invalid_targets_make_guided_hold_position_silently() -> None:
    # GCS_Mavlink.cpp: non-unit q (|q|^2 off by >= 1e-3), partial rates or throttle ignored ->
    # mode_guided.init(true): stop and hold, no STATUSTEXT.
    em = _emulator()
    _guided_armed(em)
    p = em.personality
    bad = [
        (7, [1.002, 0.0, 0.0, 0.0]),
        (0b011, [1.0, 0.0, 0.0, 0.0]),
        (7 | 64, [1.0, 0.0, 0.0, 0.0]),
        (7, [math.nan, 0.0, 0.0, 0.0]),
    ]
    for mask, q in bad:
        em.inject(mav.MAVLink_set_attitude_target_message(0, 1, 1, mask, q, 0, 0, 0, 0.5))
        assert p.setpoint_silence_ns() is None
        assert p._nav is not None and p._nav.kind == "hold"
    assert not _sent(em, "STATUSTEXT")[2:]  # only "Mode GUIDED" and "Armed by GCS"
    q_ok = [1.0004, 0.0, 0.0, 0.0]
    em.inject(mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, q_ok, 0, 0, 0, 0.5))
    assert p.setpoint_silence_ns() == em.config.lockstep_period_ns


def test_thrust_is_constrained_not_rejected() -> None:
    em = _emulator(params=(("GUID_OPTIONS", 8.0),))
    _guided_armed(em)
    for thrust, want in ((7.0, 1.0), (-3.0, -1.0), (math.nan, 0.0)):
        em.inject(
            mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, thrust)
        )
        sp = em.personality._setpoint
        assert sp is not None and sp.thrust_norm == want


def test_auto_disarm_after_disarm_delay_without_takeoff() -> None:
    em = _emulator(params=(("DISARM_DELAY", 2.0),))
    _guided_armed(em)
    for _ in range(150):
        em.step()
    assert em.personality.armed
    for _ in range(100):
        em.step()
    assert not em.personality.armed


def test_guid_timeout_levels_the_vehicle() -> None:
    em = _emulator()
    _guided_armed(em)
    roll = 0.3
    q = [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]
    for _ in range(150):  # 1.5 s climbing with a 0.3 rad roll
        em.inject(mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, q, 0, 0, 0, 0.8))
    for _ in range(500):  # 5 s silence: GUID_TIMEOUT (3 s) levels it
        em.inject(mav.MAVLink_system_time_message(0, 0))
    qt = em.sim.truth.q_ned_frd
    assert abs(2 * math.asin(min(1.0, abs(qt[1])))) < 0.05
    assert abs(em.sim.truth.vel_ned_m_s[2]) < 0.3
    assert np.isfinite(em.sim.truth.pos_ned_m).all()


def test_guided_thrust_option_is_linear_in_newtons() -> None:
    # GUID_OPTIONS bit 3: thrust goes to the motors, whose MOT_THST_EXPO curve ArduPilot
    # linearises (Thrust_Linearization), so F = thrust * F_max and MOT_THST_HOVER = F_hover/F_max.
    em = _emulator(vehicle="x500", params=(("GUID_OPTIONS", 8.0),))
    f_max = em.truth.max_collective_thrust_n
    hover = em.personality.params.get("MOT_THST_HOVER")
    assert hover == pytest.approx(em.truth.hover_thrust_n / f_max, abs=1e-4)
    _guided_armed(em)
    calls: list[float] = []
    real = em.sim.command_attitude

    def spy(q: object, thrust_n: float, ff: object = None) -> None:
        calls.append(thrust_n)
        real(q, thrust_n, ff)  # type: ignore[arg-type]

    em.sim.command_attitude = spy  # type: ignore[method-assign,assignment]
    target = mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.25)
    em.inject(target)
    assert calls[-1] == 0.0  # landed: no throttle until the motors have spooled up
    for _ in range(60):  # MOT_SPOOL_TIME 0.5 s
        em.inject(target)
    assert not em.personality.landed
    assert calls[-1] == pytest.approx(0.25 * f_max)


def test_base_mode_follows_the_position_controller_not_the_mode() -> None:
    """`ArduCopter/GCS_MAVLink_Copter.cpp` `GCS_MAVLINK_Copter::base_mode`: STABILIZE (16) |
    MANUAL_INPUT (64) | CUSTOM_MODE (1) always, SAFETY_ARMED (128) when armed, GUIDED (8)
    only while `pos_control->is_active_NE()`. So disarmed 81, armed GUIDED on attitude targets
    209, on position targets 217, and back to 209 once attitude targets return."""
    em = _emulator()
    assert em.personality.msg_heartbeat().base_mode == 81  # STABILIZE, disarmed
    _guided_armed(em)
    for _ in range(100):  # 1 s climbing on attitude targets
        em.inject(mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.7))
    assert em.personality.msg_heartbeat().base_mode == 209
    here = em.sim.truth.pos_ned_m
    pos_only = 0b110111111000
    for _ in range(50):
        em.inject(
            mav.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, mav.MAV_FRAME_LOCAL_NED, pos_only, here[0], here[1], here[2],
                0, 0, 0, 0, 0, 0, 0, 0,
            )
        )  # fmt: skip
    assert em.personality.msg_heartbeat().base_mode == 217
    em.inject(mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.5))
    assert em.personality.msg_heartbeat().base_mode == 209
