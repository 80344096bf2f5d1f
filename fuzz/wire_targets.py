"""The lean frame reader (flightdefs/wire_parse.py) under fuzz, against pymavlink itself.

Each fuzz input is cut into the factory's hostile reads (fuzz/mavlink_frames.py: genuine and
mutated frames, bad checksums, truncations, signed and unknown frames, garbage) and each read
goes to pymavlink's `parse_buffer` and to a `FrameReader` over its own pymavlink parser. Any
difference — a message, its header, buffer or fields, BAD_DATA and its reason, the parser's
counters or its buffered partial frame — is a Finding.
"""

from __future__ import annotations

from typing import Any

from fuzz.link_targets import GCS, GCS_FOCUS, VEHICLE, CheckResult, Finding, feed_chunks
from fuzz.mavlink_frames import FrameFactory, LinkProfile


def _key(m: Any) -> tuple[Any, ...]:
    """What must agree between pymavlink's message and the reader's."""
    if m.get_type() == "BAD_DATA":
        return ("BAD_DATA", bytes(m.data), m.reason)
    h = m.get_header()
    return (m.get_type(), tuple(sorted(vars(h).items())), bytes(m.get_msgbuf()),
            m.get_payload(), m.get_crc(), m.get_signed(), repr(m.to_dict()))  # fmt: skip


class WireParseTarget:
    """pymavlink and the lean reader fed the same hostile reads must agree on every frame."""

    def __init__(self) -> None:
        from pymavlink.dialects.v20 import ardupilotmega

        from flightdefs.wire_parse import FrameReader
        from gcs.link.connection import LINK_READ_IDS

        self.profile = LinkProfile(receiver=GCS, sender=VEHICLE, focus=GCS_FOCUS)
        self.factory = FrameFactory(ardupilotmega, self.profile)
        self._ref: Any = ardupilotmega.MAVLink(None)
        mine: Any = ardupilotmega.MAVLink(None)
        self._ref.robust_parsing = mine.robust_parsing = True
        self.reader = FrameReader(mine, LINK_READ_IDS)
        self._mav: Any = ardupilotmega.MAVLink(None, 1, 1)
        self.frames = 0

    def _feed(self, chunk: bytes) -> None:
        expected = [_key(m) for m in self._ref.parse_buffer(chunk) or []]
        got = [_key(m) for m in self.reader.parse(chunk)]
        if got != expected:
            raise Finding(f"reader and pymavlink differ: {got[:3]} vs {expected[:3]}")
        ref, mine = self._ref, self.reader.mav
        counters = ("total_packets_received", "total_receive_errors", "total_bytes_received")
        if any(getattr(ref, c) != getattr(mine, c) for c in counters):
            raise Finding("reader and pymavlink parser counters differ")
        if bytes(ref.buf[ref.buf_index :]) != bytes(mine.buf[mine.buf_index :]):
            raise Finding("reader and pymavlink hold different partial frames")

    def one_input(self, data: bytes) -> int:
        frames = feed_chunks(self.factory, data, self._feed)
        self.frames += frames
        return frames

    def genuine_check(self) -> CheckResult:
        """A genuine ODOMETRY after the hostile traffic is decoded by the reader itself (not
        handed to pymavlink), once pymavlink's buffer of a cut frame has drained."""
        zeros = [0.0] * 21
        odo = self._mav.odometry_encode(1, 1, 1, 0.5, 0.25, -1.0, [1.0, 0.0, 0.0, 0.0],
                                        0.0, 0.0, 0.0, 0.0, 0.0, 0.0, zeros, zeros)  # fmt: skip
        raw = bytes(odo.pack(self._mav))
        for tries in range(1, 40):
            before = self.reader.fast_frames
            self._feed(raw)
            if self.reader.fast_frames == before + 1:
                return CheckResult(tries)
        raise Finding("a genuine ODOMETRY was never decoded by the reader")
