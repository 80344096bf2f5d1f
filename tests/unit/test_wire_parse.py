"""The lean frame reader (flightdefs/wire_parse.py) against pymavlink's own parser.

Random datagram sequences — valid frames of the ids the flight reads and of others, MAVLink 2
truncated payloads, payloads longer than the dialect's, corrupted checksums, frames cut by the
end of a datagram (continued in the next, as on a TCP stream), garbage between frames,
MAVLink 1 frames, signed frames, unknown incompatibility flags, unknown ids — must give the
very messages pymavlink gives (type, header, buffer, payload, CRC, every field; BAD_DATA with
its reason), in the same order, with the same counters on the parser.
"""

from __future__ import annotations

import itertools
import struct
from typing import Any

import hypothesis.strategies as st
import pytest
from hypothesis import HealthCheck, given, settings
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from flightdefs.wire_parse import FrameReader, RawFrame
from gcs.link.connection import LINK_READ_IDS

OTHER_IDS = (30, 105, 83, 74, 147, 230, 241)  # ATTITUDE, HIGHRES_IMU, ATTITUDE_TARGET, ...
IDS = tuple(sorted(LINK_READ_IDS)) + OTHER_IDS


def _crc(body: bytes, msg_id: int) -> int:
    crc = mavlink2.x25crc(body)
    crc.accumulate(bytes([mavlink2.mavlink_map[msg_id].crc_extra]))
    return int(crc.crc)


def _frame_v2(msg_id: int, payload: bytes, seq: int, sysid: int, compid: int,
              incompat: int = 0, signature: bytes = b"") -> bytes:  # fmt: skip
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), incompat, 0, seq, sysid, compid,
                         msg_id & 0xFFFF, msg_id >> 16)  # fmt: skip
    body = header + payload
    return body + struct.pack("<H", _crc(body[1:], msg_id)) + signature


@st.composite
def payloads(draw: Any, msg_id: int) -> bytes:
    size = mavlink2.mavlink_map[msg_id].unpacker.size
    how = draw(st.sampled_from(["full", "stripped", "short", "long", "zeros"]))
    if how == "zeros":
        return b"\x00" * draw(st.integers(1, size))
    data = draw(st.binary(min_size=size, max_size=size))
    if how == "stripped":
        return data.rstrip(b"\x00") or b"\x00"
    if how == "short":
        return data[: draw(st.integers(1, size))]
    if how == "long":
        return (data + draw(st.binary(min_size=1, max_size=20)))[:255]
    return data


@st.composite
def segments(draw: Any) -> bytes:
    kind = draw(st.sampled_from(["valid"] * 6 + ["badcrc", "garbage", "v1", "signed",
                                                 "incompat", "unknown_id", "cut"]))  # fmt: skip
    seq = draw(st.integers(0, 255))
    sysid = draw(st.sampled_from([1, 1, 1, 2, 255]))
    compid = draw(st.sampled_from([1, 1, 190]))
    msg_id = draw(st.sampled_from(IDS))
    payload = draw(payloads(msg_id))
    if kind == "garbage":
        return draw(st.binary(min_size=1, max_size=12))
    if kind == "v1":
        msg_v1 = 0 if msg_id > 255 else msg_id
        body = struct.pack("<BBBBBB", 0xFE, len(payload), seq, sysid, compid, msg_v1) + payload
        return body + struct.pack("<H", _crc(body[1:], msg_v1))
    if kind == "signed":
        return _frame_v2(msg_id, payload, seq, sysid, compid, 0x01,
                         draw(st.binary(min_size=13, max_size=13)))  # fmt: skip
    if kind == "incompat":
        return _frame_v2(msg_id, payload, seq, sysid, compid, draw(st.integers(2, 255)))
    if kind == "unknown_id":
        header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq, sysid, compid, 0xFFFF,
                             0x7F)  # fmt: skip
        return header + payload + b"\x12\x34"
    frame = _frame_v2(msg_id, payload, seq, sysid, compid)
    if kind == "badcrc":
        k = draw(st.integers(1, len(frame) - 1))
        return frame[:k] + bytes([frame[k] ^ draw(st.integers(1, 255))]) + frame[k + 1 :]
    if kind == "cut":
        return frame[: draw(st.integers(1, len(frame) - 1))]
    return frame


datagrams = st.lists(st.lists(segments(), min_size=1, max_size=6).map(b"".join), min_size=1,
                     max_size=6)  # fmt: skip


def _same(a: Any, b: Any) -> None:
    """pymavlink's message `a` and the reader's `b` are the same object in all but identity."""
    assert type(a) is type(b) and a.get_type() == b.get_type()
    if a.get_type() == "BAD_DATA":
        assert bytes(a.data) == bytes(b.data) and a.reason == b.reason
        return
    assert vars(a.get_header()) == vars(b.get_header())
    assert bytes(a.get_msgbuf()) == bytes(b.get_msgbuf())
    assert type(a.get_msgbuf()) is type(b.get_msgbuf())
    assert a.get_payload() == b.get_payload()  # (None for an unknown id)
    assert a.get_crc() == b.get_crc() and a.get_signed() == b.get_signed()
    assert a.get_link_id() == b.get_link_id()
    assert repr(a.to_dict()) == repr(b.to_dict())  # every field, NaN and bit patterns included
    assert set(vars(a)) == set(vars(b))


def _parsers() -> tuple[Any, Any]:
    ref = mavlink2.MAVLink(None)
    mine = mavlink2.MAVLink(None)
    ref.robust_parsing = mine.robust_parsing = True
    return ref, mine


def _counters(mav: Any) -> tuple[int, int, int]:
    return mav.total_packets_received, mav.total_receive_errors, mav.total_bytes_received


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(datagrams)
def test_the_reader_gives_what_pymavlink_gives(dgrams: list[bytes]) -> None:
    ref, mine = _parsers()
    reader = FrameReader(mine, LINK_READ_IDS)
    for data in dgrams:
        expected = ref.parse_buffer(data) or []
        got = reader.parse(data)
        assert len(got) == len(expected), (expected, got)
        for a, b in zip(expected, got, strict=True):
            _same(a, b)
        assert _counters(mine) == _counters(ref)
        assert bytes(mine.buf[mine.buf_index :]) == bytes(ref.buf[ref.buf_index :])


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(datagrams)
def test_undecoded_frames_are_pymavlinks_valid_frames_of_other_ids(dgrams: list[bytes]) -> None:
    """With raw_others, a frame outside the fast ids comes back as its bytes and header, and
    only where pymavlink would have decoded a valid message of that id."""
    ref, mine = _parsers()
    reader = FrameReader(mine, LINK_READ_IDS, raw_others=True)
    for data in dgrams:
        expected = ref.parse_buffer(data) or []
        got = reader.parse(data)
        assert len(got) == len(expected)
        for a, b in zip(expected, got, strict=True):
            if type(b) is RawFrame:
                assert a.get_type() != "BAD_DATA" and b.msg_id not in LINK_READ_IDS
                assert not a.get_signed() and a.get_msgId() == b.msg_id
                assert bytes(a.get_msgbuf()) == b.frame
                h = a.get_header()
                assert (h.seq, h.srcSystem, h.srcComponent) == (b.seq, b.src_system,
                                                                b.src_component)  # fmt: skip
            else:
                _same(a, b)


def test_a_flight_burst_is_decoded_by_the_reader_not_by_pymavlink() -> None:
    """The frames the flight reads (a PX4 burst: ODOMETRY, SYSTEM_TIME, a STATUSTEXT with its
    text cut at the NULs, a HEARTBEAT), all in one datagram, never reach pymavlink's parser."""
    tx = mavlink2.MAVLink(None, 1, 1)
    zeros = [0.0] * 21
    odometry = tx.odometry_encode(123, 1, 12, 1.0, 2.0, -3.0, [1.0, 0.0, 0.0, 0.0], 0.1, 0.2,
                                  0.3, 0.0, 0.0, 0.0, zeros, zeros, 0, 0, 0)  # fmt: skip
    burst = b"".join(
        bytes(m.pack(tx))
        for m in (
            odometry,
            tx.system_time_encode(0, 5000),
            tx.statustext_encode(6, b"takeoff", 0, 0),
            tx.heartbeat_encode(2, 12, 1, 6 << 16, 4),
        )
    )
    ref, mine = _parsers()
    reader = FrameReader(mine, LINK_READ_IDS)
    got = reader.parse(burst)
    assert [m.get_type() for m in got] == ["ODOMETRY", "SYSTEM_TIME", "STATUSTEXT", "HEARTBEAT"]
    assert reader.fast_frames == 4 and reader.fallback_bytes == 0
    assert got[2].text == "takeoff" and got[0].q == [1.0, 0.0, 0.0, 0.0]
    for a, b in zip(ref.parse_buffer(burst) or [], got, strict=True):
        _same(a, b)


@st.composite
def chunked_streams(draw: Any) -> tuple[bytes, list[int]]:
    """A byte stream (segments as in `datagrams`) and random cut points: a tcp: or serial
    read cuts frames anywhere, a header included."""
    stream = b"".join(draw(st.lists(segments(), min_size=1, max_size=24)))
    cuts = sorted(draw(st.lists(st.integers(1, max(1, len(stream) - 1)), max_size=12)))
    return stream, cuts


def _chunks(stream: bytes, cuts: list[int]) -> list[bytes]:
    edges = [0, *cuts, len(stream)]
    return [stream[a:b] for a, b in itertools.pairwise(edges) if b > a]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(chunked_streams())
def test_a_stream_cut_anywhere_reads_as_pymavlink_reads_it(case: tuple[bytes, list[int]]) -> None:
    """The reader finishes a frame pymavlink holds with just the bytes it needs, then goes on
    by itself: messages, counters and pymavlink's buffer stay pymavlink's on every chunking."""
    ref, mine = _parsers()
    reader = FrameReader(mine, LINK_READ_IDS)
    for data in _chunks(*case):
        expected = ref.parse_buffer(data) or []
        got = reader.parse(data)
        assert len(got) == len(expected), (expected, got)
        for a, b in zip(expected, got, strict=True):
            _same(a, b)
        assert _counters(mine) == _counters(ref)
        assert bytes(mine.buf[mine.buf_index :]) == bytes(ref.buf[ref.buf_index :])


def _fast_stream(rng_seed: int, n_frames: int) -> tuple[bytes, int]:
    """HEARTBEAT and ODOMETRY frames (ids the flight reads); the longest frame's length."""
    import random

    rng = random.Random(rng_seed)
    tx = mavlink2.MAVLink(None, 1, 1)
    zeros = [0.0] * 21
    frames = []
    for k in range(n_frames):
        if k % 2:
            m = tx.heartbeat_encode(2, 12, 1, 0, 4)
        else:
            m = tx.odometry_encode(k, 1, 12, rng.random(), 2.0, -3.0, [1.0, 0.0, 0.0, 0.0], 0.1,
                                   0.2, 0.3, 0.0, 0.0, 0.0, zeros, zeros, 0, 0, 0)  # fmt: skip
        frames.append(bytes(m.pack(tx)))
        tx.seq = (tx.seq + 1) % 256
    return b"".join(frames), max(map(len, frames))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32), st.lists(st.integers(0, 200), min_size=1, max_size=20))
def test_after_a_cut_frame_the_fast_path_runs_again(seed: int, extra: list[int]) -> None:
    """Before, one frame cut by a read sent every later read to pymavlink (`fast_frames`
    stopped). Now a cut costs at most the one frame it splits (pymavlink finishes it); every
    other frame is the reader's, whatever the chunk sizes (here two frames' length or more)."""
    stream, longest = _fast_stream(seed, 60)
    cuts, at = [], 0
    for e in extra:
        at += 2 * longest + e
        if at >= len(stream):
            break
        cuts.append(at)
    ref, mine = _parsers()
    reader = FrameReader(mine, LINK_READ_IDS)
    chunks = _chunks(stream, cuts)
    got = [m for data in chunks for m in reader.parse(data)]
    expected = ref.parse_buffer(stream) or []
    assert [bytes(m.get_msgbuf()) for m in got] == [bytes(m.get_msgbuf()) for m in expected]
    assert _counters(mine) == _counters(ref)
    assert reader.fast_frames >= 60 - len(cuts) > 0
    assert reader.fallback_bytes < len(cuts) * longest + 1


def test_truncated_and_over_long_payloads_take_the_fast_path() -> None:
    """MAVLink 2 trailing-zero truncation and a payload longer than the dialect's (extension
    fields it does not have) are decoded by the reader, never handed to pymavlink."""
    sysid, compid = 1, 1
    hb_size = mavlink2.MAVLink_heartbeat_message.unpacker.size
    full = struct.pack("<IBBBBB", 6 << 16, 2, 12, 1, 4, 3)
    assert len(full) == hb_size
    truncated = _frame_v2(0, struct.pack("<IBBBBB", 0, 2, 12, 0, 0, 0).rstrip(b"\x00"), 1,
                          sysid, compid)  # fmt: skip
    over_long = _frame_v2(0, full + b"\x07\x08\x09", 2, sysid, compid)
    minimal = _frame_v2(0, b"\x00", 3, sysid, compid)  # all zeros: one byte kept
    stream = truncated + over_long + minimal
    ref, mine = _parsers()
    reader = FrameReader(mine, LINK_READ_IDS)
    got = reader.parse(stream)
    assert reader.fallback_bytes == 0 and reader.fast_frames == 3
    expected = ref.parse_buffer(stream) or []
    assert len(got) == len(expected) == 3
    for a, b in zip(expected, got, strict=True):
        _same(a, b)
    assert got[0].type == 2 and got[0].custom_mode == 0 and got[1].custom_mode == 6 << 16


def test_a_non_robust_parser_raising_on_the_finished_frame_keeps_the_rest_buffered() -> None:
    """pymavlink (robust_parsing off) raises on a bad checksum with the rest of the read in
    its buffer; finishing a held frame with just its bytes must leave the same buffer."""
    tx = mavlink2.MAVLink(None, 1, 1)
    hb = bytes(tx.heartbeat_encode(2, 12, 1, 0, 4).pack(tx))
    bad = hb[:-1] + bytes([hb[-1] ^ 0xFF])
    first, second = bad[:5], bad[5:] + hb
    ref, mine = mavlink2.MAVLink(None), mavlink2.MAVLink(None)
    reader = FrameReader(mine, LINK_READ_IDS)
    assert reader.parse(first) == [] and (ref.parse_buffer(first) or []) == []
    with pytest.raises(mavlink2.MAVError):
        ref.parse_buffer(second)
    with pytest.raises(mavlink2.MAVError):
        reader.parse(second)
    assert bytes(mine.buf[mine.buf_index :]) == bytes(ref.buf[ref.buf_index :]) == hb
    assert _counters(mine) == _counters(ref)
