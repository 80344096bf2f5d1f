"""PX4 personality in-process (no sockets): mode encoding, parameters, arming, offboard rules."""

from __future__ import annotations

import dataclasses
import math
import struct

import numpy as np
import pytest
from personality_helpers import command_result as _cmd
from personality_helpers import make_emulator
from personality_helpers import sent as _sent
from pymavlink.dialects.v20 import common as mav

from flightdefs.mavlink_ids import MAV_PARAM_TYPE_INT32
from sitl_plant.endpoint import Emulator
from sitl_plant.params_store import float_bits_from_int


def _emulator(**kw: object) -> Emulator:
    return make_emulator("px4", lockstep_rate_hz=100, **kw)


def _att(em: Emulator, thrust: float = 0.5, q: tuple[float, ...] = (1, 0, 0, 0)) -> None:
    em.inject(mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, list(q), 0, 0, 0, thrust))


def test_boots_in_hold_and_heartbeat_encodes_px4_custom_mode() -> None:
    em = _emulator()
    hb = em.personality.msg_heartbeat()
    assert hb.autopilot == mav.MAV_AUTOPILOT_PX4
    assert hb.type == mav.MAV_TYPE_QUADROTOR
    assert hb.custom_mode == (4 << 16) | (3 << 24)
    assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert _cmd(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    assert em.personality.msg_heartbeat().base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED


def test_integer_parameters_travel_bytewise() -> None:
    em = _emulator()
    em.inject(mav.MAVLink_param_request_read_message(1, 1, b"COM_OBL_RC_ACT", -1))
    pv = _sent(em, "PARAM_VALUE")[-1]
    assert pv.param_type == MAV_PARAM_TYPE_INT32  # type: ignore[attr-defined]
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 0  # type: ignore[attr-defined]
    em.inject(mav.MAVLink_param_set_message(1, 1, b"COM_OBL_RC_ACT", float_bits_from_int(4), 6))
    assert em.personality.params.get_int("COM_OBL_RC_ACT") == 4


def test_hover_parameter_is_the_true_hover_throttle() -> None:
    nominal = _emulator().personality.params.get("MPC_THR_HOVER")
    heavy = _emulator(perturb_mass_pct=20.0).personality.params.get("MPC_THR_HOVER")
    assert heavy == pytest.approx(nominal * 1.2, rel=1e-3)


def test_arming_refused_while_estimator_not_ready() -> None:
    em = _emulator(params=(("SIM_EKF_OK", 0.0),))
    result = _cmd(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert result == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert not em.personality.armed
    texts = [t.text for t in _sent(em, "STATUSTEXT")]  # type: ignore[attr-defined]
    assert any("not ready" in t for t in texts)
    assert _cmd(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196) == mav.MAV_RESULT_ACCEPTED


def test_takeoff_nan_altitude_uses_mis_takeoff_alt() -> None:
    em = _emulator(params=(("MIS_TAKEOFF_ALT", 1.5),))
    _cmd(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert _cmd(em, mav.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == mav.MAV_RESULT_ACCEPTED
    assert em.personality.custom_mode() == (4 << 16) | (2 << 24)
    for _ in range(600):
        em.step()
    assert em.personality.mode == "HOLD"
    assert -em.sim.truth.pos_ned_m[2] == pytest.approx(1.5, abs=0.2)


def test_non_finite_and_zero_quaternion_targets_are_ignored() -> None:
    # Emulator deviation for safety: PX4 itself would pass NaN on.
    em = _emulator()
    _att(em, thrust=math.nan)
    _att(em, q=(0.0, 0.0, 0.0, 0.0))
    assert em.personality.setpoint_silence_ns() is None
    texts = [t.text for t in _sent(em, "STATUSTEXT")]  # type: ignore[attr-defined]
    assert any("invalid" in t for t in texts)


def test_px4_passes_out_of_range_thrust_and_non_unit_q_on() -> None:
    # mavlink_receiver.cpp validates neither; the allocator saturates thrust, q is normalised.
    em = _emulator()
    _att(em, thrust=1.5, q=(2.0, 0.0, 0.0, 0.0))
    sp = em.personality._setpoint
    assert sp is not None and sp.thrust_norm == 1.0
    assert sp.q_ned_frd is not None and sp.q_ned_frd[0] == pytest.approx(1.0)
    em.inject(mav.MAVLink_set_attitude_target_message(0, 1, 1, 7 | 64, [1, 0, 0, 0], 0, 0, 0, 0.6))
    sp = em.personality._setpoint
    assert sp is not None and sp.thrust_norm == 0.0  # THROTTLE_IGNORE: thrust_body stays 0


def test_unknown_command_is_unsupported_not_silent() -> None:
    em = _emulator()
    assert _cmd(em, mav.MAV_CMD_DO_SET_SERVO, 1, 1500) == mav.MAV_RESULT_UNSUPPORTED


def test_set_message_interval_honours_500_hz() -> None:
    em = _emulator()
    assert _cmd(em, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 331, 2000) == mav.MAV_RESULT_ACCEPTED
    assert em.outgoing is not None
    em.outgoing.clear()
    for _ in range(10):  # 100 ms of vehicle time
        em.step()
    assert len(_sent(em, "ODOMETRY")) == 50


def test_takeoff_ends_in_hold_at_the_takeoff_altitude() -> None:
    # PX4 loiters at the takeoff *target* once the takeoff is reached, not where it is then.
    em = _emulator()
    _cmd(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    start = em.sim.truth.pos_ned_m.copy()
    assert _cmd(em, mav.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 6), 488.0 + 2.5) == 0
    for _ in range(1500):  # 15 s of vehicle time
        em.step()
    assert em.personality.mode == "HOLD"
    pos = em.sim.truth.pos_ned_m
    assert -pos[2] == pytest.approx(2.5, abs=0.05)
    assert math.hypot(pos[0] - start[0], pos[1] - start[1]) < 0.05


OFFBOARD_MODE = 6 << 16
HOLD_MODE = (4 << 16) | (3 << 24)


def _texts(em: Emulator) -> list[str]:
    return [str(m.text) for m in _sent(em, "STATUSTEXT")]  # type: ignore[attr-defined]


def test_offboard_entry_follows_offboard_check_and_the_observed_acks() -> None:
    """PX4 `src/modules/commander/HealthAndArmingChecks/checks/offboardCheck.cpp`: offboard is
    available as soon as an offboard setpoint newer than COM_OF_LOSS_T has arrived (position /
    velocity setpoints also need a valid local position / velocity). Commander
    (`UserModeIntention::change`) lets any mode be selected while disarmed; armed, a mode that
    cannot run is not entered. Observed on PX4 main SIH (DESIGN.md section 4): DO_SET_MODE
    (OFFBOARD) is ACKed ACCEPTED in every case, with no STATUSTEXT; only the HEARTBEAT says."""
    em = _emulator()
    p = em.personality
    # Disarmed, no setpoint ever: accepted, and the heartbeat shows OFFBOARD.
    assert _cmd(em, mav.MAV_CMD_DO_SET_MODE, 1, 6) == mav.MAV_RESULT_ACCEPTED
    assert p.msg_heartbeat().custom_mode == OFFBOARD_MODE
    assert not any("not available" in t for t in _texts(em))
    for _ in range(200):  # 2 s disarmed in OFFBOARD without setpoints: no failsafe either
        em.step()
    assert p.mode == "OFFBOARD"
    # ... but it cannot arm there without its signal (the same offboard check).
    assert _cmd(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    # Armed in HOLD with no fresh setpoint: ACCEPTED, silently stays in HOLD.
    assert _cmd(em, mav.MAV_CMD_DO_SET_MODE, 1, 4, 3) == mav.MAV_RESULT_ACCEPTED
    assert _cmd(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    n_texts = len(_texts(em))
    assert _cmd(em, mav.MAV_CMD_DO_SET_MODE, 1 | 128, 6) == mav.MAV_RESULT_ACCEPTED
    assert p.msg_heartbeat().custom_mode == HOLD_MODE and len(_texts(em)) == n_texts
    # A refused request is not remembered: setpoints arriving later do not switch by themselves.
    for _ in range(20):
        _att(em, thrust=0.05)
    assert p.mode == "HOLD"
    # MAVSDK's example: one set_attitude, then offboard.start(): OFFBOARD at once.
    em2 = _emulator()
    assert _cmd(em2, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    _att(em2, thrust=0.05)
    assert _cmd(em2, mav.MAV_CMD_DO_SET_MODE, 1 | 128, 6) == mav.MAV_RESULT_ACCEPTED
    assert em2.personality.msg_heartbeat().custom_mode == OFFBOARD_MODE
    # A setpoint older than COM_OF_LOSS_T (1 s) no longer makes it available.
    em3 = _emulator()
    assert _cmd(em3, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    _att(em3, thrust=0.05)
    for _ in range(101):  # SYSTEM_TIME-free lockstep steps: 1.01 s of silence
        em3.step()
    assert _cmd(em3, mav.MAV_CMD_DO_SET_MODE, 1 | 128, 6) == mav.MAV_RESULT_ACCEPTED
    assert em3.personality.mode == "HOLD"


def test_offboard_position_setpoints_need_a_local_position() -> None:
    """offboardCheck.cpp: `offboard_control_mode.position && local_position_invalid` -> not
    available. Before the estimator has a position, position setpoints do not make OFFBOARD
    armable, attitude setpoints do (they need the attitude only)."""
    em = _emulator(ekf_warmup_s=30.0)
    for _ in range(150):
        em.step()  # attitude aligned, no position yet
    assert not em.personality.est.local_position
    assert _cmd(em, mav.MAV_CMD_DO_SET_MODE, 1, 6) == mav.MAV_RESULT_ACCEPTED  # disarmed
    em.inject(mav.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 0b110111111000, 0.0, 0.0, -1.0, 0, 0, 0, 0, 0, 0, 0, 0
    ))  # fmt: skip
    assert not em.personality._offboard_available()
    assert _cmd(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    _att(em, thrust=0.05)
    assert em.personality._offboard_available()
    assert _cmd(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED


def _offboard_armed(em: Emulator, thrust: float = 0.05) -> None:
    for _ in range(120):  # > 1 s of setpoints before the switch
        _att(em, thrust=thrust)
    assert _cmd(em, mav.MAV_CMD_DO_SET_MODE, 1, 6) == mav.MAV_RESULT_ACCEPTED
    assert _cmd(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED


def _record_attitude_commands(em: Emulator) -> list[tuple[object, float, object]]:
    calls: list[tuple[object, float, object]] = []
    real = em.sim.command_attitude

    def spy(q: object, thrust_n: float, ff: object = None) -> None:
        calls.append((q, thrust_n, ff))
        real(q, thrust_n, ff)  # type: ignore[arg-type]

    em.sim.command_attitude = spy  # type: ignore[method-assign,assignment]
    return calls


def test_collective_thrust_is_linear_despite_thr_mdl_fac() -> None:
    # PX4's FunctionMotors inverts THR_MDL_FAC, so the offboard thrust is linear in newtons.
    em = _emulator(vehicle="x500")
    p = em.personality
    f_max = em.truth.max_collective_thrust_n
    assert p.params.get("THR_MDL_FAC") == pytest.approx(0.3)
    assert p.params.get("MPC_THR_HOVER") == pytest.approx(em.truth.hover_thrust_n / f_max, abs=1e-4)
    _offboard_armed(em)
    calls = _record_attitude_commands(em)
    _att(em, thrust=0.25)
    assert calls[-1][1] == pytest.approx(0.25 * f_max)


def test_yaw_rate_is_a_world_z_feed_forward() -> None:
    # PX4 AttitudeControl: rate_sp += q.inversed().dcm_z() * yawspeed (current attitude q).
    em = _emulator()
    _offboard_armed(em)
    calls = _record_attitude_commands(em)
    roll = 0.4
    tilted = np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0])
    p = em.personality
    p._meas = dataclasses.replace(p._meas, q_ned_frd=tilted)
    em.inject(mav.MAVLink_set_attitude_target_message(0, 1, 1, 3, [1, 0, 0, 0], 0, 0, 0.7, 0.5))
    ff = np.asarray(calls[0][2])
    # world z seen from a body rolled by 0.4 rad: (0, sin, cos)
    assert ff == pytest.approx([0.0, 0.7 * math.sin(roll), 0.7 * math.cos(roll)], abs=1e-6)


def test_autopilot_version_carries_the_emulator_vendor_id() -> None:
    em = _emulator()
    assert _cmd(em, mav.MAV_CMD_REQUEST_MESSAGE, 148) == mav.MAV_RESULT_ACCEPTED
    av = _sent(em, "AUTOPILOT_VERSION")[-1]
    assert av.vendor_id == 0xF1A7  # type: ignore[attr-defined]
    assert av.uid >> 16 == 0x464C41545350  # type: ignore[attr-defined]  # "FLATSP"


def test_hover_parameter_defaults_to_the_configured_value() -> None:
    """PX4's hover-thrust estimator starts from MPC_THR_HOVER and never writes it back
    (src/modules/mc_hover_thrust_estimator/MulticopterHoverThrustEstimator.cpp): the parameter
    is what the vehicle was configured with, not what the 20 % heavier truth needs. The true
    value only on request (`hover_param="true"` or SIM_HOVER_TRUE = 1)."""
    configured = make_emulator("px4", hardened=True).personality.params.get("MPC_THR_HOVER")
    assert configured == pytest.approx(0.5, abs=1e-4)  # ardrone: 2 m g full thrust
    heavy = make_emulator("px4", hardened=True, perturb_mass_pct=20.0)
    assert heavy.personality.params.get("MPC_THR_HOVER") == pytest.approx(configured, abs=1e-4)
    assert heavy.personality.pos_ctrl.config.hover_thrust_norm == pytest.approx(configured)
    for kw in ({"hover_param": "true"}, {"params": (("SIM_HOVER_TRUE", 1.0),)}):
        true = make_emulator("px4", hardened=True, perturb_mass_pct=20.0, **kw)
        assert true.personality.params.get("MPC_THR_HOVER") == pytest.approx(0.6, abs=1e-4)


def test_takeoff_below_current_altitude_is_accepted_and_does_not_descend() -> None:
    """PX4 `src/modules/navigator/takeoff.cpp` (Takeoff::set_takeoff_position): a takeoff AMSL
    altitude below the current one is raised to the current altitude with "Already higher than
    takeoff altitude" (the event says "(not descending)"); the command is ACCEPTED. MAVProxy's
    `takeoff 2.5` sends 2.5 m AMSL, far below the field (488 m): the vehicle stays put."""
    em = _emulator()
    _cmd(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert _cmd(em, mav.MAV_CMD_NAV_TAKEOFF, *([0.0] * 6), 2.5) == mav.MAV_RESULT_ACCEPTED
    texts = [str(t.text) for t in _sent(em, "STATUSTEXT")]  # type: ignore[attr-defined]
    assert "Already higher than takeoff altitude" in texts
    assert not any("denied" in t for t in texts)
    for _ in range(300):
        em.step()
    assert em.personality.mode == "HOLD"
    assert abs(em.sim.truth.pos_ned_m[2]) < 0.1  # still on the ground


def test_takeoff_nan_in_the_air_climbs_mis_takeoff_alt_above_the_current_altitude() -> None:
    """takeoff.cpp: NaN param 7 = current altitude + MIS_TAKEOFF_ALT ("Using default takeoff
    altitude"), not home + MIS_TAKEOFF_ALT; a lower AMSL target in the air holds altitude."""
    em = _emulator(params=(("MIS_TAKEOFF_ALT", 1.5),))
    _cmd(em, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert _cmd(em, mav.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 6), 488.0 + 3.0) == 0
    for _ in range(800):
        em.step()
    assert -em.sim.truth.pos_ned_m[2] == pytest.approx(3.0, abs=0.2)
    assert _cmd(em, mav.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == mav.MAV_RESULT_ACCEPTED
    texts = [str(t.text) for t in _sent(em, "STATUSTEXT")]  # type: ignore[attr-defined]
    assert "Using default takeoff altitude: 1.5 m" in texts
    for _ in range(800):
        em.step()
    assert -em.sim.truth.pos_ned_m[2] == pytest.approx(4.5, abs=0.2)
    assert _cmd(em, mav.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 6), 488.0 + 1.0) == 0
    for _ in range(500):
        em.step()
    assert -em.sim.truth.pos_ned_m[2] == pytest.approx(4.5, abs=0.2)  # not descending
