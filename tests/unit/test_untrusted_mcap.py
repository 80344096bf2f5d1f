"""MCAP flight logs from untrusted sources: bounded reading (size, decompression, times), one-line
errors, no traceback, no terminal escapes from the log's texts (docs/reliability.md)."""

from __future__ import annotations

import io
import json
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path
from typing import Any

import pytest
import zstandard
from mcap.writer import Writer

from fuzz.engine import Budget, run_random
from fuzz.mcap_gen import MAGIC, OP_CHUNK, Chunk, Record, join_records, split_records
from gcs.cli import main as gcs_main
from gcs.flightlog import FlightLogWriter, read_log
from gcs.flightlog import schemas as sch
from gcs.flightlog.reader import MAX_CHUNK_BYTES, MAX_LOG_BYTES
from gcs.flightlog.replay import vehicle_frames
from gcs.flightlog.summary import summarize
from gcs.flightlog.synthetic import write_synthetic_flight

BOMB_BYTES = 256 << 20


def _good_log() -> bytes:
    buf = io.BytesIO()
    writer = FlightLogWriter(buf)
    write_synthetic_flight(writer, 0.1, 250.0)
    writer.close()
    return buf.getvalue()


def _bomb_log(claimed: int) -> bytes:
    """A real log whose first chunk is replaced by 256 MiB of zeros (zstd, about 8 KiB, the
    content size in the frame header) while the chunk header claims `claimed` bytes."""
    obj = zstandard.ZstdCompressor().compressobj(size=BOMB_BYTES)
    piece = bytes(16 << 20)
    data = b"".join(obj.compress(piece) for _ in range(BOMB_BYTES // len(piece))) + obj.flush()
    raw = _good_log()
    records = split_records(raw, len(MAGIC))
    k = next(i for i, r in enumerate(records) if r.op == OP_CHUNK)
    chunk = Chunk.parse(records[k].body)
    chunk.usize, chunk.crc, chunk.data = claimed, 0, data
    records[k] = Record(OP_CHUNK, chunk.pack())
    return MAGIC + join_records(records) + MAGIC


def _raw_log(topic: str, payloads: list[bytes]) -> bytes:
    buf = io.BytesIO()
    w = Writer(buf)
    w.start()
    sid = w.register_schema(name="x", encoding="jsonschema", data=b"{}")
    cid = w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
    for i, data in enumerate(payloads):
        t = 10**12 + i * 1_000_000
        w.add_message(cid, log_time=t, data=data, publish_time=t)
    w.finish()
    return buf.getvalue()


def _replay(path: Path, capsys: Any, *extra: str) -> tuple[int, str, str]:
    code = gcs_main(["replay", str(path), *extra])
    out, err = capsys.readouterr()
    return code, out, err


def test_a_chunk_claiming_more_than_the_bound_is_not_decompressed() -> None:
    log = read_log(_bomb_log(claimed=BOMB_BYTES))
    assert log.damaged and f"{MAX_CHUNK_BYTES >> 20} MiB per chunk" in log.warnings[0]


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads Linux's VmHWM")
def test_a_lying_bomb_stops_at_its_claimed_size_in_bounded_memory(tmp_path: Path) -> None:
    """The frame header says 256 MiB, the chunk header 1000 bytes: the reader decompresses at
    most 1001 bytes (python-zstandard's one-shot decompress would allocate the 256 MiB)."""
    path = tmp_path / "bomb.mcap"
    path.write_bytes(_bomb_log(claimed=1000))
    # VmHWM: this process's own peak (ru_maxrss would include the forked pytest's RSS on Linux)
    probe = (
        "import sys; from gcs.flightlog.reader import read_log; "
        "r = read_log(sys.argv[1]); "
        "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]; "
        "print(r.damaged, int(hwm.split()[1]) // 1024)"
    )
    res = subprocess.run(
        [sys.executable, "-c", probe, str(path)],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    damaged, peak_mib = res.stdout.split()
    assert damaged == "True"
    assert int(peak_mib) < BOMB_BYTES >> 21  # far below the 256 MiB the frame expands to
    assert "decompresses to 1001 bytes, header says 1000" in read_log(path).warnings[0]


def test_total_expansion_is_bounded_by_the_file_size() -> None:
    """Many honest-looking chunks may not expand past MAX_EXPANSION x the file size."""

    def s(b: bytes) -> bytes:
        return struct.pack("<I", len(b)) + b

    schema = struct.pack("<H", 99) + s(b"big") + s(b"jsonschema") + s(bytes(60 << 20))
    data = join_records([Record(0x03, schema)])  # a valid 60 MiB Schema record
    comp = zstandard.ZstdCompressor().compress(data)
    chunk = Chunk(0, 0, len(data), zlib.crc32(data), "zstd", comp).pack()
    raw = _good_log()
    records = split_records(raw, len(MAGIC))
    records[1:1] = [Record(OP_CHUNK, chunk)] * 5  # 300 MiB from a ~60 KiB file
    log = read_log(MAGIC + join_records(records) + MAGIC)
    assert log.damaged and "bound (32x the file size)" in log.warnings[0]


def test_a_log_time_past_int64_is_damage_not_a_crash(tmp_path: Path, capsys: Any) -> None:
    path = tmp_path / "t.mcap"
    buf = io.BytesIO()
    w = Writer(buf)
    w.start()
    sid = w.register_schema(name="x", encoding="jsonschema", data=b"{}")
    cid = w.register_channel(topic=sch.TOPIC_STEP, message_encoding="json", schema_id=sid)
    w.add_message(cid, log_time=10**12, data=b"{}", publish_time=0)
    w.add_message(cid, log_time=2**64 - 1, data=b"{}", publish_time=0)
    w.finish()
    path.write_bytes(buf.getvalue())
    code, out, _ = _replay(path, capsys, "--json")
    assert code == 0
    assert any("past 2^63" in w for w in json.loads(out)["summary"]["read_warnings"])


def test_files_past_the_size_bound_and_special_files_are_refused(
    tmp_path: Path, capsys: Any
) -> None:
    big = tmp_path / "big.mcap"
    with big.open("wb") as fh:  # sparse: nothing is written
        fh.truncate(MAX_LOG_BYTES + 1)
    fifo = tmp_path / "fifo.mcap"
    os.mkfifo(fifo)
    for path, says in (
        (big, "larger than the reader's bound"),
        (fifo, "not a regular file"),
        (Path("/dev/zero"), "not a regular file"),
    ):
        code, out, err = _replay(path, capsys)
        assert code == 2 and out == "" and err.count("\n") == 1 and says in err, err


def test_deeply_nested_json_is_skipped_not_fatal(tmp_path: Path, capsys: Any) -> None:
    """One hostile message (nested past the recursion limit) is skipped: the rest of the log is
    still summarised and re-emitted, quietly."""
    path = tmp_path / "deep.mcap"
    path.write_bytes(_raw_log(sch.TOPIC_MAVLINK_RAW, [b"[" * 100_000 + b"]" * 100_000]))
    code, _, err = _replay(path, capsys)
    assert code == 0 and "Traceback" not in err, err
    code, _, err = _replay(path, capsys, "--to", "udpout:127.0.0.1:9", "--speed", "1000")
    assert code == 2 and err.count("\n") == 1 and "no received MAVLink frames" in err, err


def test_summary_skips_a_deeply_nested_message() -> None:
    log = read_log(_raw_log(sch.TOPIC_MAVLINK_RAW, [b"[" * 100_000 + b"]" * 100_000]))
    assert summarize(log)["link"]["rx_frames"] == 0


def test_vehicle_frames_skips_a_deeply_nested_message() -> None:
    log = read_log(_raw_log(sch.TOPIC_MAVLINK_RAW, [b"[" * 100_000 + b"]" * 100_000]))
    assert vehicle_frames(log) == []


def _step(compute_time: str) -> bytes:
    return (
        '{"law":"demo","phase":"offboard","compute_time_s":' + compute_time + ","
        '"state":{"pos_ned_m":[0,0,0]},"reference":{"pos_ned_m":[0,0,1]}}'
    ).encode()


_INF_SYSID = b'{"direction":"in","type":"HEARTBEAT","sysid":Infinity,"compid":1,"seq":0}'


def test_out_of_range_numbers_are_skipped_or_ignored(tmp_path: Path, capsys: Any) -> None:
    """A frame record whose sysid is Infinity is no frame; a logged Infinity compute time is no
    duration: the statistics are those of the finite ones."""
    path = tmp_path / "inf.mcap"
    path.write_bytes(_raw_log(sch.TOPIC_MAVLINK_RAW, [_INF_SYSID]))
    code, _, err = _replay(path, capsys)
    assert code == 0 and "Traceback" not in err, err
    path.write_bytes(_raw_log(sch.TOPIC_STEP, [_step("Infinity"), _step("0.001")]))
    code, out, err = _replay(path, capsys, "--json")
    assert code == 0 and err == "", err
    assert json.loads(out)["summary"]["control_loop"]["compute_time_ms"]["p99"] == 1.0


def test_summary_skips_a_raw_frame_with_an_infinite_sysid() -> None:
    log = read_log(_raw_log(sch.TOPIC_MAVLINK_RAW, [_INF_SYSID]))
    assert summarize(log)["link"]["rx_frames"] == 0


def test_summary_of_an_infinite_compute_time_is_quiet() -> None:
    log = read_log(_raw_log(sch.TOPIC_STEP, [_step("Infinity"), _step("0.001")]))
    assert summarize(log)["control_loop"]["steps"] == 2


def test_texts_from_the_log_cannot_drive_the_terminal(tmp_path: Path, capsys: Any) -> None:
    event = {
        "t": {"sec": 1000, "nsec": 0},
        "level": 4,
        "message": "\x1b]0;owned\x07\x1b[2J failsafe",
    }
    path = tmp_path / "esc.mcap"
    path.write_bytes(_raw_log(sch.TOPIC_EVENTS, [json.dumps(event).encode()]))
    code, out, err = _replay(path, capsys)
    assert code == 0 and "failsafe" in out
    assert all(line.isprintable() for line in out.splitlines() + err.splitlines())
    assert "\\x1b" in out


def test_bounded_seeded_run_finds_nothing(tmp_path: Path) -> None:
    report = run_random("mcap", Budget(count=60), seed=6, crash_dir=tmp_path)
    assert report["fatal"] is None, report["fatal"]
    assert report["ok"] and report["count"] == 60


def test_struct_of_the_seed_chunks_round_trips() -> None:
    """The mutator's record splitting reproduces the writer's file byte for byte."""
    raw = _good_log()
    records = split_records(raw, len(MAGIC))
    assert MAGIC + join_records(records) + MAGIC == raw
    chunk = next(r for r in records if r.op == OP_CHUNK)
    assert Chunk.parse(chunk.body).pack() == chunk.body
    assert struct.unpack_from("<B", raw, len(MAGIC))[0] == 0x01  # Header first
