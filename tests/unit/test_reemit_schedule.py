"""The `gcs replay --to` schedule, driven by a fake clock: every frame leaves at exactly its
recorded offset / speed, in the recorded order, byte for byte (no wall clock, no sockets)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pytest

from gcs.errors import UserError
from gcs.flightlog import FlightLogWriter, read_log
from gcs.flightlog.replay import emit_schedule, vehicle_frames
from gcs.flightlog.synthetic import write_synthetic_flight

T0_NS = 1_700_000_000_123_456_789  # an arbitrary absolute log start time


@dataclass
class FakeClock:
    """Integer-ns clock that only moves when slept on or when a send takes time."""

    now_ns: int = 5_000_000_000
    send_cost_ns: int = 0
    sleeps: list[int] = field(default_factory=list)
    sent: list[tuple[int, bytes]] = field(default_factory=list)

    def clock(self) -> int:
        return self.now_ns

    def sleep_until(self, deadline_ns: int) -> None:
        assert deadline_ns > self.now_ns, "asked to sleep until a time already passed"
        self.sleeps.append(deadline_ns)
        self.now_ns = deadline_ns

    def send(self, raw: bytes) -> None:
        self.sent.append((self.now_ns, raw))
        self.now_ns += self.send_cost_ns


def _frames(offsets_ns: list[int]) -> list[tuple[int, bytes]]:
    return [(T0_NS + off, f"frame-{i}".encode()) for i, off in enumerate(offsets_ns)]


# several frames per instant (same log time), irregular gaps, a long pause
OFFSETS_NS = [0, 0, 4_000_000, 4_000_000, 4_000_000, 8_000_001, 20_000_000, 1_020_000_000]


@pytest.mark.parametrize("speed", [1.0, 2.0, 0.5, 4.0])
def test_each_frame_leaves_at_its_recorded_offset_over_speed(speed: float) -> None:
    frames = _frames(OFFSETS_NS)
    fake = FakeClock()
    start = fake.now_ns
    res = emit_schedule(frames, fake.send, speed, clock=fake.clock, sleep_until=fake.sleep_until)
    assert [raw for _t, raw in fake.sent] == [raw for _t, raw in frames]
    # to the nanosecond (8_000_001 ns / 2 rounds to the nearest ns)
    assert [t - start for t, _raw in fake.sent] == [round(off / speed) for off in OFFSETS_NS]
    assert res.frames == len(frames)
    assert res.log_span_s == pytest.approx(1.02)
    assert res.wall_s == pytest.approx(1.02 / speed)
    assert res.max_late_ms == 0.0
    # it sleeps only for frames that are not due yet: never for same-instant frames
    assert len(fake.sleeps) == len(set(OFFSETS_NS)) - 1


def test_speed_one_reproduces_the_log_times_of_a_real_log(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    with FlightLogWriter(path) as writer:
        write_synthetic_flight(writer, 1.0, 50.0)
    frames = vehicle_frames(read_log(path))
    assert len(frames) > 50
    fake = FakeClock()
    start = fake.now_ns
    emit_schedule(frames, fake.send, 1.0, clock=fake.clock, sleep_until=fake.sleep_until)
    t_log0 = frames[0][0]
    assert [(t - start, raw) for t, raw in fake.sent] == [(t - t_log0, raw) for t, raw in frames]


def test_late_frames_go_at_once_in_order_and_the_lateness_is_reported() -> None:
    # each send takes 3 ms but same-instant frames are only 0 ms apart: the 2nd..5th run late
    frames = _frames(OFFSETS_NS)
    fake = FakeClock(send_cost_ns=3_000_000)
    res = emit_schedule(frames, fake.send, 1.0, clock=fake.clock, sleep_until=fake.sleep_until)
    assert [raw for _t, raw in fake.sent] == [raw for _t, raw in frames]
    times = [t for t, _raw in fake.sent]
    assert times == sorted(times)
    start = fake.sent[0][0] + 3_000_000  # the schedule starts once the first frame has left
    released = [t - start for t in times[1:]]
    # frame 1 due at 0 leaves at 0; frames 2-4 (due 4 ms) leave at 4, 7, 10 ms; frame 5
    # (due 8 ms) at 13 ms; later ones are on time again
    assert released == [0, 4_000_000, 7_000_000, 10_000_000, 13_000_000, 20_000_000, 1_020_000_000]
    assert res.max_late_ms == pytest.approx(6.0)  # frame 4: due 4 ms, left at 10 ms


def test_bad_speed_and_empty_stream_are_user_errors() -> None:
    fake = FakeClock()
    with pytest.raises(UserError, match="--speed"):
        emit_schedule(_frames([0, 1]), fake.send, 0.0, clock=fake.clock)
    with pytest.raises(UserError, match="no received MAVLink frames"):
        emit_schedule([], fake.send, 1.0, clock=fake.clock)
    assert fake.sent == []
