"""The batched log writer (the lean wire path, issue 18): `max_queue` bounds items, not
hand-overs; only the thread that turned batching on fills the cycle's list (another thread's
calls go straight to the writer); a batch cut at a flush goes on in order."""

from __future__ import annotations

import io
import json
import threading
import time

from gcs.flightlog import FlightLogWriter, read_log

T0_NS = 1_000_000_000_000


class GatedStream(io.BytesIO):
    """An in-memory file whose writes and flushes wait while `gate` is clear (a stalled disk)."""

    def __init__(self) -> None:
        super().__init__()
        self.gate = threading.Event()
        self.gate.set()

    def write(self, data: bytes) -> int:  # type: ignore[override]
        self.gate.wait()
        return super().write(data)

    def flush(self) -> None:
        self.gate.wait()
        super().flush()


def _event_texts(raw: bytes) -> list[str]:
    log = read_log(raw, topics={"/events"})
    return [json.loads(m.data)["message"] for m in log.messages if m.topic == "/events"]


def test_a_batched_writer_drops_by_items_not_by_hand_overs() -> None:
    """Before, max_queue counted batches: with 3 items a batch it let 3x max_queue items wait."""
    stream = GatedStream()
    writer = FlightLogWriter(stream, max_queue=10, batched=True)
    stream.gate.clear()  # the writer thread stalls on its first write: nothing gets written
    writer.flush()  # one item handed over (the writer stalls in it)
    for i in range(30):
        writer.event(T0_NS + i, "info", f"e{i}")
        if i % 3 == 2:
            writer.handoff()
    assert writer.dropped == 21  # 1 flush + 9 events wait; the rest is dropped, counted
    stream.gate.set()
    writer.close()
    texts = _event_texts(stream.getvalue())
    assert texts[:9] == [f"e{i}" for i in range(9)]
    assert "21 calls dropped" in texts[-1]


def test_another_threads_calls_reach_the_file_without_the_owners_hand_over() -> None:
    stream = io.BytesIO()
    writer = FlightLogWriter(stream, batched=True)
    writer.event(T0_NS, "info", "owner, not handed over")
    before = writer.messages_written
    other = threading.Thread(target=writer.event, args=(T0_NS + 1, "info", "from another thread"))
    other.start()
    other.join()
    deadline = time.monotonic() + 5.0  # wall
    while writer.messages_written == before and time.monotonic() < deadline:
        time.sleep(0.005)
    assert writer.messages_written == before + 1  # the other thread's call, alone
    assert writer.queued == 1  # the owner's list is untouched until its own hand-over
    writer.close()
    assert _event_texts(stream.getvalue()) == ["from another thread", "owner, not handed over"]


def test_a_batch_cut_at_each_flush_is_written_in_order() -> None:
    """A flush due at every pass cuts each batch after every _YIELD_EVERY (4) items: the rest
    goes first next time (batch sizes around the cut: 8 ends on a cut, 5 and 9 just past)."""
    stream = io.BytesIO()
    writer = FlightLogWriter(stream, flush_interval_s=1e-9, batched=True)
    n = 0
    for size in (8, 5, 4, 9, 1, 12):
        for _ in range(size):
            writer.event(T0_NS + n, "info", f"e{n}")
            n += 1
        writer.handoff()
    deadline = time.monotonic() + 10.0  # wall; written before close (which drains uncut)
    while writer.messages_written < n and time.monotonic() < deadline:
        time.sleep(0.005)
    writer.close()
    assert writer.error is None and writer.dropped == 0
    assert writer.chunks_flushed >= n // 4  # the cuts did happen
    assert _event_texts(stream.getvalue()) == [f"e{i}" for i in range(n)]
