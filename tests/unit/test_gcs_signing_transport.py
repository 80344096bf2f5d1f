"""gcs/link/signing.py's SigningTransport over an in-memory byte pipe: what the link writes goes
out signed, what comes in reaches the link only if it verifies, and the give-up rule."""

from __future__ import annotations

from collections import deque

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from flightdefs.mavlink_signing import Signer, SigningKey, Verifier
from gcs.link import LinkError, MavlinkLink
from gcs.link.signing import REJECTED_HEARTBEATS_LIMIT, SigningTransport

KEY = SigningKey(bytes(range(32)))
NOW_S = 1_760_000_000.0


class Pipe:
    """The inner transport: records writes, hands out queued reads."""

    def __init__(self) -> None:
        self.written: list[bytes] = []
        self.incoming: deque[bytes] = deque()
        self.closed = False

    def write(self, data: bytes) -> None:
        self.written.append(data)

    def read(self, timeout_s: float) -> bytes:
        return self.incoming.popleft() if self.incoming else b""

    def close(self) -> None:
        self.closed = True


def _vehicle_frame(msg: mav2.MAVLink_message, key: SigningKey | None, seq: int = 0) -> bytes:
    packer = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    packer.seq = seq
    raw = bytes(msg.pack(packer))
    return raw if key is None else Signer(key, link_id=0).sign(raw, msg.crc_extra, NOW_S + seq)


def _heartbeat() -> mav2.MAVLink_heartbeat_message:
    return mav2.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)


def _transport(pipe: Pipe) -> SigningTransport:
    return SigningTransport(pipe, KEY, wall_clock_unix_s=lambda: NOW_S)


def test_every_frame_the_link_writes_is_signed_and_verifies() -> None:
    pipe = Pipe()
    link = MavlinkLink(_transport(pipe))
    link.send_heartbeat()
    link.send(link.mav.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0))
    verifier = Verifier(KEY)
    assert [verifier.check(f, NOW_S).reason for f in pipe.written] == ["signed", "signed"]
    stamps = [int.from_bytes(f[-12:-6], "little") for f in pipe.written]
    assert stamps[1] == stamps[0] + 1  # the same wall-clock tick: strictly increasing


def test_two_frames_in_one_write_are_each_signed_a_signed_one_passes_as_is() -> None:
    pipe = Pipe()
    transport = _transport(pipe)
    unsigned = _vehicle_frame(_heartbeat(), None)
    already = _vehicle_frame(_heartbeat(), KEY, seq=1)
    transport.write(unsigned + already + unsigned)
    out = pipe.written[0]
    parser = mav2.MAVLink(None)
    parser.robust_parsing = True
    frames = [bytes(m.get_msgbuf()) for m in parser.parse_buffer(out) or []]
    assert len(frames) == 3 and frames[1] == already
    assert all(len(f) == len(unsigned) + 13 for f in frames)
    with pytest.raises(LinkError, match="not a MAVLink 2 frame"):
        transport.write(b"\xfe\x09garbage")


def test_only_verified_frames_reach_the_link() -> None:
    pipe = Pipe()
    transport = _transport(pipe)
    link = MavlinkLink(transport)
    radio = mav2.MAVLink_radio_status_message(200, 190, 80, 60, 50, 0, 0)
    pipe.incoming.extend(
        [
            _vehicle_frame(_heartbeat(), SigningKey(b"\x07" * 32), seq=0),  # wrong key
            _vehicle_frame(_heartbeat(), None, seq=1),  # unsigned
            _vehicle_frame(radio, None, seq=2),  # unsigned, allow-listed
            _vehicle_frame(_heartbeat(), KEY, seq=3),  # genuine
        ]
    )
    got = [m.get_type() for _ in range(4) for m in link.poll(0.0)]
    assert got == ["RADIO_STATUS", "HEARTBEAT"]
    assert transport.rejected == {"bad signature": 1, "unsigned": 1}
    assert transport.accepted_signed == 1


def test_refused_heartbeats_end_the_connect_only_before_anything_verified() -> None:
    pipe = Pipe()
    transport = _transport(pipe)
    wrong = SigningKey(b"\x07" * 32)
    for seq in range(REJECTED_HEARTBEATS_LIMIT - 1):
        pipe.incoming.append(_vehicle_frame(_heartbeat(), wrong, seq))
        assert transport.read(0.0) == b""
    pipe.incoming.append(_vehicle_frame(_heartbeat(), wrong, 9))
    with pytest.raises(LinkError, match=r"check the signing key .*3 bad signature"):
        transport.read(0.0)

    pipe = Pipe()
    transport = _transport(pipe)
    pipe.incoming.append(_vehicle_frame(_heartbeat(), KEY, 0))
    assert transport.read(0.0)
    for seq in range(1, 10):  # an unsigned injector mid-flight: counted, nothing ends
        pipe.incoming.append(_vehicle_frame(_heartbeat(), None, seq))
        assert transport.read(0.0) == b""
    assert transport.rejected_heartbeats == {"unsigned": 9}
