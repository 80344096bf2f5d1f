"""A full disk while logging (issue 14): the loop's calls neither raise nor block, the operator
is warned once, and what was written stays readable: the file is cut back to its last complete
flush and ends with one warning event naming the failure.

The disk is a size-limited file object injected into the writer: it accepts bytes up to its
capacity, then (like a real file system) a short write and ENOSPC. The same path through a real
file and a real file-size limit (RLIMIT_FSIZE) is flown in
tests/integration/test_fault_matrix.py::test_full_disk_while_flying.
"""

from __future__ import annotations

import errno
import io
import time
from pathlib import Path

import pytest

from gcs.flightlog import FlightLogWriter, read_log
from gcs.flightlog.synthetic import synthetic_steps, write_metadata, write_step


class FullDisk(io.BytesIO):
    """A BytesIO that holds at most `capacity` bytes: the write that crosses it keeps what fits
    and raises ENOSPC (as write(2) reports a short count, then the error)."""

    def __init__(self, capacity: int) -> None:
        super().__init__()
        self.capacity = capacity
        self.failures = 0

    def write(self, data: bytes | bytearray | memoryview, /) -> int:  # type: ignore[override]
        room = self.capacity - self.tell()
        if len(data) <= room:
            return super().write(data)
        if room > 0:
            super().write(bytes(data)[:room])
        self.failures += 1
        raise OSError(errno.ENOSPC, "No space left on device")

    def close(self) -> None:
        pass  # keep the bytes for the test


def log_until_full(capacity: int, flush_every: int = 250) -> tuple[FullDisk, FlightLogWriter,
                                                                   list[str], int]:  # fmt: skip
    disk = FullDisk(capacity)
    warnings: list[str] = []
    writer = FlightLogWriter(disk, on_error=warnings.append)
    write_metadata(writer)
    steps = 0
    for k, step in enumerate(synthetic_steps(20.0, 250.0)):
        write_step(writer, step)  # never raises, whatever the disk does
        steps += 1
        if k % flush_every == flush_every - 1:
            writer.flush()
            time.sleep(0.02)  # a paced loop gives the writer thread its turn
        if writer.error is not None:
            break
    for step in synthetic_steps(1.0, 250.0, t0_ns=10**13):
        write_step(writer, step)  # after the failure: discarded, still no exception
    writer.close()
    return disk, writer, warnings, steps


def test_a_full_disk_stops_the_log_not_the_loop_and_warns_once() -> None:
    disk, writer, warnings, steps = log_until_full(capacity=300_000)
    assert writer.error is not None and "No space left on device" in writer.error
    assert disk.failures >= 1
    assert len(warnings) == 1 and "write failed" in warnings[0] and "flight goes on" in warnings[0]
    log = read_log(disk.getvalue())
    # cut back to a record boundary: every byte left is an intact record; only the Data End,
    # summary and footer are missing (no room: indexed readers need them, gcs replay does not)
    assert log.readable and log.bytes_good == log.bytes_total and not log.complete
    assert "without a Data End record" in log.warnings[0]
    records = list(log.iter_json("/controller/step"))
    assert 0 < len(records) < steps
    seqs = [m.sequence for m in log.messages if m.topic == "/controller/step"]
    assert seqs == list(range(len(seqs)))  # a prefix, no gaps
    assert {"vehicle", "mission", "gains"} <= set(log.metadata)
    last = list(log.iter_json("/events"))[-1][1]
    assert last["level"] == 3 and "No space left on device" in last["message"]  # warning


def test_the_warning_is_dropped_when_not_even_it_fits_and_the_file_stays_clean() -> None:
    # small chunks fill the disk with less room left than the warning chunk needs (~1.5 kB)
    disk, writer, warnings, _ = log_until_full(capacity=9_000, flush_every=5)
    assert writer.error is not None and len(warnings) == 1
    log = read_log(disk.getvalue())
    assert log.readable and log.bytes_good == log.bytes_total > 0 and log.messages
    assert not any(t == "/events" for t in log.topics())  # it did not fit: nothing half-written


def test_a_real_file_is_written_unbuffered_and_cut_back_the_same_way(tmp_path: Path) -> None:
    """The path-owned sink: every flush is in the file at once (no user-space buffer)."""
    path = tmp_path / "f.mcap"
    writer = FlightLogWriter(path, on_error=pytest.fail)
    write_metadata(writer)
    for step in synthetic_steps(0.2, 250.0):
        write_step(writer, step)
    writer.flush()
    deadline = time.monotonic() + 5.0
    while writer.chunks_flushed == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    flushed = read_log(path)  # while the writer is still open
    assert flushed.readable and len(list(flushed.iter_json("/controller/step"))) == 50
    writer.close()
    assert read_log(path).complete
