"""Truncated, corrupted and foreign files: the reader recovers what precedes the damage and says
so; nothing escapes as an exception; `gcs replay` prints a warning, never a traceback."""

from __future__ import annotations

import argparse
import io
import random
from pathlib import Path

import pytest

from gcs.commands import replay
from gcs.errors import UserError
from gcs.flightlog import FlightLogWriter, LogReadResult, read_log
from gcs.flightlog.synthetic import write_synthetic_flight


@pytest.fixture(scope="module")
def good() -> bytes:
    buf = io.BytesIO()
    writer = FlightLogWriter(buf)
    for part in range(4):
        write_synthetic_flight(writer, 0.25, 250.0, t0_ns=10**12 + part * 250_000_000)
        writer.flush()  # one chunk per part
    writer.close()
    return buf.getvalue()


def _is_prefix(part: LogReadResult, full: LogReadResult) -> bool:
    return part.messages == full.messages[: len(part.messages)]


def test_truncation_at_random_offsets_recovers_a_prefix(good: bytes) -> None:
    full = read_log(good)
    assert full.complete
    rng = random.Random(1)
    offsets = sorted(rng.randrange(0, len(good)) for _ in range(40))
    previous = 0
    for cut in offsets:
        part = read_log(good[:cut])
        assert not part.complete
        assert _is_prefix(part, full), cut
        assert len(part.messages) >= previous  # more file never means fewer messages
        previous = len(part.messages)
        if part.readable:  # cut in the data: "recovered ..."; in the summary: "summary/footer"
            assert part.damaged == ("damaged or truncated at byte" in part.warnings[0])
            assert part.damaged or len(part.messages) == len(full.messages)


def test_truncation_after_the_last_chunk_keeps_every_message(good: bytes) -> None:
    full = read_log(good)
    part = read_log(good[:-1])  # only the closing magic is incomplete
    assert part.messages == full.messages and not part.complete
    assert "summary/footer" in part.warnings[0]


def test_chunk_boundaries_are_recovered_exactly(good: bytes) -> None:
    full = read_log(good)
    probe = read_log(good[: len(good) // 2])
    # cutting exactly at the end of the last good record loses nothing more
    again = read_log(good[: probe.bytes_good])
    assert again.messages == probe.messages
    assert 0 < len(probe.messages) < len(full.messages)


def test_flipped_bytes_recover_a_prefix_and_never_raise(good: bytes) -> None:
    full = read_log(good)
    rng = random.Random(2)
    damaged_reports = 0
    for _ in range(60):
        data = bytearray(good)
        at = rng.randrange(8, len(data))
        data[at] ^= 1 << rng.randrange(8)
        part = read_log(bytes(data))
        assert _is_prefix(part, full), at
        damaged_reports += part.damaged
        if part.damaged:
            assert "recovered" in part.warnings[0]
    assert damaged_reports > 30  # most flips land in chunks, whose CRC catches them


@pytest.mark.parametrize("content", [b"", b"\x89MCAP", b"not a log at all" * 10])
def test_foreign_or_empty_files_are_unreadable_not_exceptions(content: bytes) -> None:
    res = read_log(content)
    assert not res.readable and res.messages == [] and "not an MCAP file" in res.warnings[0]


def test_header_only_file_reads_as_empty_with_a_warning() -> None:
    buf = io.BytesIO()
    FlightLogWriter(buf)  # never closed, nothing flushed but magic + header
    res = read_log(buf.getvalue())
    assert res.readable and res.messages == [] and res.damaged


def _args(log: Path, **kw: object) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    replay.add_arguments(p)
    ns = p.parse_args([str(log)])
    for k, v in kw.items():
        setattr(ns, k, v)
    return ns


def test_replay_cli_warns_on_a_truncated_log(
    good: bytes, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "cut.mcap"
    path.write_bytes(good[: len(good) * 2 // 3])
    assert replay.run(_args(path)) == 0
    out, err = capsys.readouterr()
    assert "warning:" in err and "recovered" in err and "Traceback" not in err
    assert "DAMAGED/TRUNCATED" in out


def test_replay_cli_rejects_garbage_with_a_one_line_error(tmp_path: Path) -> None:
    path = tmp_path / "junk.mcap"
    path.write_bytes(b"junk" * 100)
    with pytest.raises(UserError, match="not an MCAP file"):
        replay.run(_args(path))
    with pytest.raises(UserError, match="cannot read"):
        replay.run(_args(tmp_path / "missing.mcap"))
