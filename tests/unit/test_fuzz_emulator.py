"""Hostile ground-station MAVLink into the emulator endpoint (sitl_plant/endpoint.py, lockstep,
both personalities): no exception inside its guards, and a genuine command still ACKed after.

The bounded seeded runs here are the test-suite slice of `python -m fuzz run emulator-px4` /
`emulator-ardupilot`; long runs and figures: docs/reliability.md ("Fuzzing")."""

from __future__ import annotations

import math
import random
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common

from fuzz.engine import Budget, run_random
from fuzz.link_targets import MAV_CMD_COMPONENT_ARM_DISARM, EmulatorTarget
from sitl_plant.endpoint import Emulator, EmulatorConfig

GCS = common.MAVLink(None, 255, 190)


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_bounded_seeded_run_finds_nothing_new(autopilot: str, tmp_path: Path) -> None:
    """Every 1,500 frames and at the end a genuine arm command must still be ACKed."""
    report = run_random(
        f"emulator-{autopilot}", Budget(count=6_000), seed=21, crash_dir=tmp_path, check_every=1_500
    )
    assert report["fatal"] is None, report["fatal"]
    assert report["count"] >= 6_000 and report["genuine_checks"] >= 4
    assert set(report["known_findings"]) <= {"position-target-ignored-field-warning"}
    assert report["ok"]


def test_arm_after_10k_hostile_frames_is_still_acked() -> None:
    target = EmulatorTarget("px4", seed=3)
    rng = random.Random(9)
    while target.frames < 10_000:
        try:
            target.one_input(rng.randbytes(1024))
        except Exception as exc:  # only the known finding may show up on the way
            assert "_position_target_common" in str(exc), exc
    emu = target.emu
    assert emu.outgoing is not None
    before = emu.stats.handler_errors
    acks = []
    for _ in range(12):  # a pending partial frame may swallow the first few
        emu._receive_chunk(
            bytes(
                GCS.command_long_encode(
                    1, 1, MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
                ).pack(GCS)
            )
        )
        GCS.seq = (GCS.seq + 1) % 256
        acks = [
            m
            for m in emu.outgoing
            if m.get_type() == "COMMAND_ACK" and m.command == MAV_CMD_COMPONENT_ARM_DISARM
        ]
        if acks:
            break
    assert acks, "the genuine arm command was never answered"
    assert emu.stats.handler_errors == before
    assert acks[-1].result != 0 or emu.personality.armed  # ACCEPTED means armed


def test_unknown_and_malformed_frames_are_counted_not_handled() -> None:
    emu = Emulator(EmulatorConfig(lockstep=True))
    emu.outgoing = []
    frame = bytearray(GCS.heartbeat_encode(6, 8, 0, 0, 4, 3).pack(GCS))
    frame[-1] ^= 0xFF  # bad CRC
    emu._receive_chunk(bytes(frame))
    emu._receive_chunk(b"\xfd\x03\x00\x00\x01\xff\xbe\x39\x30\x00abc\x00\x00")  # unknown id
    assert emu.stats.bad_packets == 2 and emu.stats.received_messages == 0


def test_body_ned_target_with_ignored_inf_is_quiet() -> None:
    emu = Emulator(EmulatorConfig(lockstep=True))
    emu.outgoing = []
    ignore_vel_acc = 0b111111000
    msg = common.MAVLink_set_position_target_local_ned_message(
        0,
        1,
        1,
        common.MAV_FRAME_BODY_NED,
        ignore_vel_acc,
        1.0,
        0.0,
        0.0,
        math.inf,
        0.0,
        0.0,
        0.0,
        0.0,
        math.inf,
        0.0,
        0.0,
    )
    emu.inject(msg)
    assert emu.stats.handler_errors == 0
    # The valid part (1 m ahead of the vehicle) is kept as the position setpoint.
    sp = emu.personality._setpoint
    assert sp is not None and sp.position is not None
    here = emu.personality.measurement.pos_ned_m
    yaw = emu.personality.yaw_rad()
    ahead = here + np.array([math.cos(yaw), math.sin(yaw), 0.0])
    assert max(abs(sp.position.pos_ned_m - ahead)) < 1e-9
