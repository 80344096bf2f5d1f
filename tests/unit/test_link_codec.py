"""Setpoint validation happens before anything reaches the wire."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.link import (
    FakeClock,
    MavlinkLink,
    MockTransport,
    SetpointError,
    encode_actuator_control_target,
    encode_attitude_target,
)

MAV = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
UNIT_Q = [1.0, 0.0, 0.0, 0.0]


def test_pymavlink_itself_packs_garbage() -> None:
    # why the validation is ours: pymavlink happily packs NaN and a zero quaternion
    msg = MAV.set_attitude_target_encode(0, 1, 1, 0, [0, 0, 0, 0], 0, 0, 0, math.nan)
    assert msg.pack(MAV)


@pytest.mark.parametrize(
    ("q", "rates", "thrust", "match"),
    [
        ([math.nan, 0, 0, 0], None, 0.5, "not finite"),
        ([0, 0, 0, 0], None, 0.5, "unit"),
        ([1.01, 0, 0, 0], None, 0.5, "unit"),
        (UNIT_Q, None, 7.0, "outside"),
        (UNIT_Q, None, -0.1, "outside"),
        (UNIT_Q, None, math.nan, "outside"),
        (UNIT_Q, [0, math.inf, 0], 0.5, "not finite"),
        (UNIT_Q, [0, 0, 100.0], 0.5, "out of range"),
        ([1, 0, 0], None, 0.5, "4 components"),
    ],
)
def test_bad_attitude_setpoints_are_rejected(
    q: list[float], rates: list[float] | None, thrust: float, match: str
) -> None:
    with pytest.raises(SetpointError, match=match):
        encode_attitude_target(MAV, 1, 1, 0, q, rates, thrust)


def test_nothing_goes_on_the_wire_when_rejected() -> None:
    transport = MockTransport(clock=FakeClock())
    link = MavlinkLink(transport, clock=transport.clock)
    with pytest.raises(SetpointError):
        link.send(encode_attitude_target(link.mav, 1, 1, 0, UNIT_Q, None, 1.5))
    assert transport.raw_sent == []


def test_good_attitude_setpoint_roundtrips() -> None:
    q = [math.cos(0.1), math.sin(0.1), 0.0, 0.0]
    msg = encode_attitude_target(MAV, 1, 1, 1234, q, [0.1, -0.2, 0.3], 0.62)
    parser = mavlink2.MAVLink(None)
    (decoded,) = parser.parse_buffer(msg.pack(MAV))
    assert decoded.type_mask == 0  # attitude + all three rates + thrust
    assert decoded.q == pytest.approx(q, abs=1e-6)
    assert decoded.thrust == pytest.approx(0.62)
    assert decoded.body_yaw_rate == pytest.approx(0.3)
    without_rates = encode_attitude_target(MAV, 1, 1, 0, UNIT_Q, None, 0.5)
    assert without_rates.type_mask == 7  # rates: all or none


def test_quaternion_within_tolerance_is_accepted() -> None:
    encode_attitude_target(MAV, 1, 1, 0, [1.0005, 0, 0, 0], None, 0.5)


@pytest.mark.parametrize(
    "controls", [[0, 0, 0, 1.2], [1.5, 0, 0, 0.5], [0, math.nan, 0, 0.5], [0, 0, 0.5]]
)
def test_bad_actuator_controls_are_rejected(controls: list[float]) -> None:
    with pytest.raises(SetpointError):
        encode_actuator_control_target(MAV, 1, 1, 0, controls)


def test_actuator_controls_group_0() -> None:
    msg = encode_actuator_control_target(MAV, 1, 1, 5, [0.1, -0.2, 0.0, 0.5])
    assert msg.group_mlx == 0 and list(msg.controls[:4]) == pytest.approx([0.1, -0.2, 0, 0.5])


def test_yaw_rate_only_masks_roll_and_pitch_rates() -> None:
    # PX4: with an attitude only the yaw rate is read (as a world-z feed-forward)
    msg = encode_attitude_target(MAV, 1, 1, 0, UNIT_Q, [0.3, -0.2, 0.7], 0.5, yaw_rate_only=True)
    assert msg.type_mask == 3  # IGNORE_ROLL_RATE | IGNORE_PITCH_RATE, yaw rate kept
    assert (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate) == (0.0, 0.0, 0.7)
    full = encode_attitude_target(MAV, 1, 1, 0, UNIT_Q, [0.3, -0.2, 0.7], 0.5)
    assert full.type_mask == 0 and full.body_roll_rate == pytest.approx(0.3)
