"""The emulator's fast framing (sitl_plant/wire_pack.py) writes pymavlink's bytes exactly: every
message of lockstep flights on both personalities, with every telemetry stream the emulator
has switched on, framed both ways with the same sequence numbers."""

from __future__ import annotations

from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mav

from sitl_plant.endpoint import Emulator, EmulatorConfig
from sitl_plant.personality.telemetry import Telemetry
from sitl_plant.wire_pack import FramePacker


def _flown_messages(autopilot: str) -> list[Any]:
    em = Emulator(EmulatorConfig(autopilot=autopilot, lockstep=True, noise=True, seed=3,
                                 ekf_warmup_s=0.0, boot_uptime_s=100.0))  # fmt: skip
    em.outgoing = []
    for msg_id in Telemetry.MESSAGE_BUILDERS:  # every stream the emulator can send, at 50 Hz
        em.inject(mav.MAVLink_command_long_message(1, 1, 511, 0, msg_id, 20_000, 0, 0, 0, 0, 0))
    em.inject(mav.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))  # arm
    em.inject(mav.MAVLink_param_request_list_message(1, 1))
    for i in range(300):
        thrust = 0.7 if i < 150 else 0.3
        em.inject(mav.MAVLink_set_attitude_target_message(
            0, 1, 1, 7, [0.999, 0.01, -0.02, 0.03], 0, 0, 0.1, thrust))  # fmt: skip
    em.inject(mav.MAVLink_statustext_message(6, b"x" * 50))
    return list(em.outgoing)


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_every_frame_is_pymavlinks_own(autopilot: str) -> None:
    msgs = _flown_messages(autopilot)
    names = {m.get_type() for m in msgs}
    assert {"ODOMETRY" if autopilot == "px4" else "LOCAL_POSITION_NED", "SYSTEM_TIME",
            "DEBUG_FLOAT_ARRAY", "HEARTBEAT", "PARAM_VALUE", "COMMAND_ACK"} <= names  # fmt: skip
    ours, theirs = mav.MAVLink(None, 1, 1), mav.MAVLink(None, 1, 1)
    packer = FramePacker(ours)
    theirs.seq = ours.seq = 250  # the wrap of the sequence number too
    for msg in msgs:
        expected = msg.pack(theirs)
        theirs.seq = (theirs.seq + 1) % 256
        assert packer.pack(msg) == expected, msg.get_type()
    assert ours.seq == theirs.seq and ours.total_packets_sent == len(msgs)
