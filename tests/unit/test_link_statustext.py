"""Chunked STATUSTEXT reassembly (MAVLink 2 `id` / `chunk_seq`), as PX4 and ArduPilot send long
texts (PX4 `mavlink_messages.cpp` STATUSTEXT stream, ArduPilot `GCS_Common.cpp`
`send_statustext`): over real pymavlink-encoded frames, the way the tracker sees them."""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.link.statustext import LOST_CHUNK_MARK, MAX_AGE, StatustextAssembler
from gcs.link.telemetry import VehicleStatus

PX4_REFUSAL = "Arming denied: Resolve system health failures first"  # 51 characters


def frames(text: str, text_id: int, severity: int = 3) -> list[Any]:
    """`text` as the autopilots chunk it, encoded and parsed back by pymavlink."""
    raw = text.encode()
    chunks = [raw[i : i + 50] for i in range(0, len(raw), 50)] or [b""]
    if len(chunks[-1]) == 50:
        chunks.append(b"")  # a text of a multiple of 50: an empty chunk ends it
    mav = mavlink2.MAVLink(None)
    out = []
    for seq, chunk in enumerate(chunks):
        msg = mavlink2.MAVLink_statustext_message(severity, chunk, text_id, seq)
        out.append(mav.parse_buffer(msg.pack(mav))[0])
    return out


def feed(status: VehicleStatus, msgs: list[Any]) -> list[tuple[str, int]]:
    out: list[tuple[str, int]] = []
    for m in msgs:
        out.extend(status.handle(m))
    return out


def test_px4s_51_character_refusal_reads_whole_not_t() -> None:
    status = VehicleStatus()
    assert feed(status, frames(PX4_REFUSAL, 7)) == [(PX4_REFUSAL, 3)]
    assert status.statustexts == [PX4_REFUSAL]


def test_a_text_of_exactly_50_and_100_characters_ends_with_an_empty_chunk() -> None:
    for n in (50, 100):
        text = "x" * n
        status = VehicleStatus()
        msgs = frames(text, 3)
        assert len(msgs) == n // 50 + 1
        assert feed(status, msgs[:-1]) == []  # not finished before the empty chunk
        assert feed(status, msgs[-1:]) == [(text, 3)]


def test_single_texts_pass_through_and_interleave_with_chunked_ones() -> None:
    status = VehicleStatus()
    long_msgs = frames(PX4_REFUSAL, 9)
    short = frames("Takeoff detected", 0, severity=6)
    got = feed(status, [long_msgs[0], *short, long_msgs[1]])
    assert got == [("Takeoff detected", 6), (PX4_REFUSAL, 3)]


def test_a_lost_chunk_never_swallows_the_next_texts() -> None:
    asm = StatustextAssembler()
    first = "a" * 50
    assert asm.add(first, 4, 1, 0) == []  # its last chunk is lost
    got = [asm.add(f"text {i}", 6, 0, 0) for i in range(MAX_AGE + 1)]
    assert [g[-1] for g in got] == [(f"text {i}", 6) for i in range(MAX_AGE + 1)]
    assert got[-1][0] == (first + LOST_CHUNK_MARK, 4)  # given up, marked, after MAX_AGE others


def test_chunks_out_of_order_are_reassembled() -> None:
    asm = StatustextAssembler()
    assert asm.add("tail", 2, 5, 1) == []
    assert asm.add("h" * 50, 2, 5, 0) == [("h" * 50 + "tail", 2)]
