"""The lean wire path around the reader (issue 18): the link's read ids, the preallocated
SET_ATTITUDE_TARGET frame, and the flight log's off-thread decoding and batches.

What a user relies on: the bytes on the wire are pymavlink's, the MCAP log holds the same
records whether the loop decoded a frame or the writer did, frames nobody reads are still
counted and logged, and nothing queued is lost at close.
"""

from __future__ import annotations

import json
import math
import random
import struct
import sys
import types
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.flightlog import FlightLogWriter, read_log
from gcs.link.codec import AttitudeTargetPacker, attitude_target_args, encode_attitude_target
from gcs.link.connection import LINK_READ_IDS, DeferredMessage, MavlinkLink
from gcs.link.transport import FakeClock, MockTransport


def _unit_q(rng: random.Random) -> list[float]:
    q = [rng.gauss(0.0, 1.0) for _ in range(4)]
    n = math.sqrt(sum(c * c for c in q))
    return [c / n for c in q]


def test_the_packed_setpoint_is_pymavlinks_frame_byte_for_byte() -> None:
    """Random valid setpoints (PX4 yaw-rate-only, ArduPilot all rates, none; thrust 0 to 1,
    every sequence number): the preallocated frame equals pymavlink's encode + pack."""
    rng = random.Random(18)
    ref = mavlink2.MAVLink(None, 255, 190)
    mine = mavlink2.MAVLink(None, 255, 190)
    packer = AttitudeTargetPacker(mine)
    for k in range(600):
        rates = None if k % 3 == 0 else [rng.uniform(-30.0, 30.0) for _ in range(3)]
        thrust = rng.choice([0.0, 1.0, rng.random()])
        t_ms = rng.randrange(0, 2**34)  # wraps at 32 bits, as the validated encode does
        args = attitude_target_args(1, rng.choice([0, 1]), t_ms, _unit_q(rng), rates, thrust,
                                    yaw_rate_only=k % 2 == 0)  # fmt: skip
        expected = bytes(encode_attitude_target(ref, args[1], args[2], t_ms, args[4],
                                                rates, thrust, k % 2 == 0).pack(ref))  # fmt: skip
        ref.seq = (ref.seq + 1) % 256
        assert packer.pack(mine, args) == expected
        mine.seq = (mine.seq + 1) % 256


def test_the_packer_refuses_a_dialect_whose_layout_it_does_not_pack(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A dialect with SET_ATTITUDE_TARGET's thrust_body extension (float[3]) packs a longer
    payload: the packer must say so, not send a frame with the wrong layout."""
    dialect = types.ModuleType("flatsmc_test_dialect")

    class Extended(mavlink2.MAVLink_set_attitude_target_message):  # type: ignore[misc]
        unpacker = struct.Struct("<I4fffffBBB3f")

    class Mav(mavlink2.MAVLink):  # type: ignore[misc]
        pass

    Mav.__module__ = dialect.__name__
    dialect.MAVLink_set_attitude_target_message = Extended  # type: ignore[attr-defined]
    dialect.x25crc = mavlink2.x25crc  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, dialect.__name__, dialect)
    with pytest.raises(ValueError, match=r"flatsmc_test_dialect: SET_ATTITUDE_TARGET struct"):
        AttitudeTargetPacker(Mav(None, 255, 190))


def test_the_packer_refuses_a_mav_that_signs_itself() -> None:
    """The packer writes unsigned frames; signing is the transport's (gcs/link/signing.py)."""
    mav = mavlink2.MAVLink(None, 255, 190)
    mav.signing.secret_key = bytes(32)
    mav.signing.sign_outgoing = True
    with pytest.raises(ValueError, match="signs outgoing frames"):
        AttitudeTargetPacker(mav)


def _vehicle_frames() -> tuple[bytes, bytes]:
    tx = mavlink2.MAVLink(None, 1, 1)
    hb = bytes(tx.heartbeat_encode(2, 12, 1, 0, 4).pack(tx))
    tx.seq += 1
    imu = bytes(tx.highres_imu_encode(5, *([0.5] * 12), 7, 0).pack(tx))  # an id nobody reads
    return hb, imu


def test_frames_of_ids_nobody_reads_are_counted_and_logged_not_decoded() -> None:
    hb, imu = _vehicle_frames()
    mock = MockTransport(clock=FakeClock())
    link = MavlinkLink(mock, clock=mock.clock)
    seen: list[tuple[str, bytes, Any]] = []
    link.observers.append(lambda d, t, raw, msg: seen.append((d, raw, msg)))
    link.set_read_ids(LINK_READ_IDS)
    dispatched: list[str] = []
    link.handlers.append(lambda m: dispatched.append(m.get_type()))
    mock.push_bytes(hb + imu)
    got = link.poll(0.0)
    assert [m.get_type() for m in got] == ["HEARTBEAT"] and dispatched == ["HEARTBEAT"]
    assert link.received == 2 and link.lost == 0  # both frames in the sequence account
    assert [(raw, msg is None) for _, raw, msg in seen] == [(hb, False), (imu, True)]
    link.set_read_ids(None)  # everything decoded again
    mock.push_bytes(imu)
    assert [m.get_type() for m in link.poll(0.0)] == ["HIGHRES_IMU"]


def test_the_log_holds_the_same_records_whoever_decodes(tmp_path: Path) -> None:
    """A frame logged with its message, the same frame logged raw (the writer decodes it), and
    a setpoint logged as DeferredMessage arguments (batched) read back identically."""
    hb, imu = _vehicle_frames()
    parser = mavlink2.MAVLink(None)
    hb_msg, imu_msg = parser.decode(bytearray(hb)), parser.decode(bytearray(imu))
    gcs = mavlink2.MAVLink(None, 255, 190)
    args = attitude_target_args(1, 1, 1234, [1.0, 0.0, 0.0, 0.0], [0.1, 0.2, 0.3], 0.123456789)
    sat = gcs.set_attitude_target_encode(*args)
    raw_sat = AttitudeTargetPacker(gcs).pack(gcs, args)
    deferred = DeferredMessage(type(sat), args)
    logs = []
    for batched in (False, True):
        path = tmp_path / f"b{batched}.mcap"
        with FlightLogWriter(path, batched=batched) as w:
            if batched:
                w.mavlink("in", 10, hb, None)
                w.mavlink("in", 11, imu, None)
                w.mavlink_built("out", 12, raw_sat, deferred.build, deferred.args)
                w.handoff()
                w.mavlink("in", 13, b"\xfd\x01garbage", None)  # in the batch at close
            else:
                w.mavlink("in", 10, hb, hb_msg)
                w.mavlink("in", 11, imu, imu_msg)
                w.mavlink("out", 12, raw_sat, sat)
                w.mavlink("in", 13, b"\xfd\x01garbage", None)
        logs.append([(m.topic, m.log_time_ns, m.data) for m in read_log(path).messages])
    assert logs[0] == logs[1]
    topics = {t for t, _, _ in logs[0]}
    assert {"/mavlink/in/HEARTBEAT", "/mavlink/in/HIGHRES_IMU",
            "/mavlink/out/SET_ATTITUDE_TARGET"} <= topics  # fmt: skip
    out = next(d for t, _, d in logs[0] if t == "/mavlink/out/SET_ATTITUDE_TARGET")
    assert json.loads(out)["thrust"] == 0.123456789  # the encode's float, not the wire's f32


def test_request_message_decodes_an_id_outside_the_read_ids_while_it_waits() -> None:
    def vehicle(msg: Any) -> list[Any]:
        if msg.get_type() == "COMMAND_LONG":
            return [mavlink2.MAVLink_highres_imu_message(5, *([0.5] * 12), 7, 0)]
        return []

    mock = MockTransport(vehicle, clock=FakeClock())
    link = MavlinkLink(mock, clock=mock.clock)
    link.set_read_ids(LINK_READ_IDS)
    got = link.request_message(105, timeout_s=0.2, retries=0)
    assert got is not None and got.get_type() == "HIGHRES_IMU"
    assert link.read_ids == LINK_READ_IDS
