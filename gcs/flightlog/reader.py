"""Tolerant MCAP reader: recovers everything before the first damaged record.

The `mcap` library's indexed reader needs the summary at the end of the file, which a killed
writer never wrote. This scanner walks the record stream from the start instead: magic, then
records of (opcode u8, length u64, body), chunks decompressed and checked against their CRC.
It stops at the first record that is truncated, has an unknown opcode, a bad length, a CRC
mismatch or fails to decompress/parse, keeps everything before it, and says how much it
recovered in `warnings`. It never raises on bad file content.

Logs may come from anyone, so reading one is bounded (docs/reliability.md, "Untrusted files"):
only a regular file of at most `MAX_LOG_BYTES`; a chunk may claim at most `MAX_CHUNK_BYTES`
uncompressed and is decompressed with its claim as a hard limit (a zstd frame's own content
size is not trusted: python-zstandard would allocate whatever it says); all chunks together
may expand to at most `MAX_EXPANSION` times the file size (or `MIN_EXPANSION_BUDGET`), so a
small file cannot claim gigabytes; message log times must fit the int64 nanoseconds every
flatsmc timestamp is. Past a bound the scan stops as at damage, keeping what came before.
"""

from __future__ import annotations

import json
import os
import stat
import struct
import zlib
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, NamedTuple

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_METADATA = 0x0C
OP_DATA_END = 0x0F
_KNOWN_OPS = frozenset(range(0x01, 0x10))

MAX_LOG_BYTES = 2 << 30
"""2 GiB: about 2.5 h of a 250 Hz flight (230 kB/s, zstd). The reader holds the whole log and
its decompressed payloads (about 3.5x the file) in memory."""
MAX_CHUNK_BYTES = 64 << 20
"""64 MiB uncompressed per chunk; flatsmc writes 4 MiB chunks, other MCAP writers 1-8 MiB."""
MAX_EXPANSION = 32
"""Chunks may decompress to 32x the file size in total (flatsmc logs: 3.4x)..."""
MIN_EXPANSION_BUDGET = 256 << 20
"""... or to 256 MiB, whichever is more (small logs)."""
_MAX_LOG_TIME_NS = 2**63 - 1

_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")


class LogMessage(NamedTuple):
    """One message as stored: topic, log time (GCS ns), per-channel sequence, payload bytes."""

    topic: str
    log_time_ns: int
    sequence: int
    data: bytes


@dataclass(frozen=True)
class ChannelInfo:
    id: int
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes


class DamageError(Exception):
    """Internal: a record is damaged (message says how)."""


@dataclass
class LogReadResult:
    """What could be read from a log; `messages` are in file order (= write order)."""

    source: str
    messages: list[LogMessage] = field(default_factory=list)
    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    message_counts: dict[str, int] = field(default_factory=dict)  # per topic, even if filtered
    warnings: list[str] = field(default_factory=list)
    readable: bool = True  # False: not an MCAP file at all (nothing recovered)
    complete: bool = False  # the data section, summary and footer were all intact
    damaged: bool = False  # the scan stopped at a damaged or truncated record
    bytes_total: int = 0
    bytes_good: int = 0  # bytes of intact records from the start of the file
    t_start_ns: int | None = None
    t_end_ns: int | None = None

    @property
    def duration_s(self) -> float:
        if self.t_start_ns is None or self.t_end_ns is None:
            return 0.0
        return (self.t_end_ns - self.t_start_ns) * 1e-9

    @property
    def total_messages(self) -> int:
        return sum(self.message_counts.values())

    def topics(self) -> list[str]:
        return sorted({c.topic for c in self.channels.values()})

    def iter_json(self, topic: str) -> Iterator[tuple[int, Any]]:
        """(log time ns, decoded JSON) of one topic's messages; undecodable ones are skipped."""
        for m in self.messages:
            if m.topic == topic:
                try:
                    yield m.log_time_ns, json.loads(m.data)
                except (ValueError, RecursionError):  # RecursionError: nested too deeply
                    continue

    def iter_prefix(self, prefix: str) -> Iterator[LogMessage]:
        return (m for m in self.messages if m.topic.startswith(prefix))


def _string(buf: bytes, p: int, end: int) -> tuple[str, int]:
    if p + 4 > end:
        raise DamageError("string length past the end of its record")
    (n,) = _U32.unpack_from(buf, p)
    p += 4
    if p + n > end:
        raise DamageError("string past the end of its record")
    return buf[p : p + n].decode("utf-8"), p + n


def _string_map(buf: bytes, p: int, end: int) -> tuple[dict[str, str], int]:
    if p + 4 > end:
        raise DamageError("map length past the end of its record")
    (n,) = _U32.unpack_from(buf, p)
    p += 4
    stop = p + n
    if stop > end:
        raise DamageError("map past the end of its record")
    out: dict[str, str] = {}
    while p < stop:
        k, p = _string(buf, p, stop)
        v, p = _string(buf, p, stop)
        out[k] = v
    return out, p


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    """At most size + 1 bytes of the chunk's data (one more than claimed shows a lie)."""
    if compression == "":
        return data
    if compression == "zstd":
        import io

        import zstandard

        reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data))
        return bytes(reader.read(size + 1))
    if compression == "lz4":
        import lz4.frame

        return bytes(lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1))
    raise DamageError(f"unsupported chunk compression {compression[:40]!r}")


class _Scanner:
    def __init__(self, result: LogReadResult, topics: Collection[str] | None) -> None:
        self.r = result
        self.topics = None if topics is None else frozenset(topics)
        self.schemas: dict[int, tuple[str, str, bytes]] = {}
        self.wanted: dict[int, str] = {}  # channel id -> topic, for channels whose data we keep
        self.counts: dict[int, int] = {}
        # bytes all chunks may still decompress to
        self.expansion_left = max(MIN_EXPANSION_BUDGET, MAX_EXPANSION * result.bytes_total)

    def schema(self, buf: bytes, p: int, end: int) -> None:
        (sid,) = _U16.unpack_from(buf, p)
        name, p = _string(buf, p + 2, end)
        enc, p = _string(buf, p, end)
        (n,) = _U32.unpack_from(buf, p)
        if p + 4 + n > end:
            raise DamageError("schema data past the end of its record")
        self.schemas[sid] = (name, enc, buf[p + 4 : p + 4 + n])

    def channel(self, buf: bytes, p: int, end: int) -> None:
        cid, sid = struct.unpack_from("<HH", buf, p)
        topic, p = _string(buf, p + 4, end)
        enc, p = _string(buf, p, end)
        _string_map(buf, p, end)
        sname, senc, sdata = self.schemas.get(sid, ("", "", b""))
        self.r.channels[cid] = ChannelInfo(cid, topic, enc, sname, senc, sdata)
        self.counts.setdefault(cid, 0)
        if self.topics is None or topic in self.topics:
            self.wanted[cid] = topic

    def records(
        self,
        buf: bytes,
        p: int,
        end: int,
        *,
        in_chunk: bool,
        accepted: Callable[[int, int], bool] | None = None,
    ) -> None:
        """Parse the records in buf[p:end]; `accepted(opcode, end offset)` after each one
        (return True to stop early). Raises DamageError at the first damaged record."""
        r = self.r
        msgs = r.messages
        wanted = self.wanted
        counts = self.counts
        rec_unpack = _REC.unpack_from
        msg_unpack = _MSG.unpack_from
        new_msg = tuple.__new__
        t_lo = r.t_start_ns
        t_hi = r.t_end_ns
        try:
            while p < end:
                if p + 9 > end:
                    raise DamageError("truncated record header")
                op, length = rec_unpack(buf, p)
                body = p + 9
                stop = body + length
                if op == OP_MESSAGE and stop <= end and length >= 22:
                    cid, seq, log_time, _pub = msg_unpack(buf, body)
                    if cid not in counts:
                        raise DamageError(f"message on unknown channel {cid}")
                    if log_time > _MAX_LOG_TIME_NS:
                        raise DamageError(f"message log time {log_time} ns is past 2^63")
                    counts[cid] += 1
                    if t_lo is None or log_time < t_lo:
                        t_lo = log_time
                    if t_hi is None or log_time > t_hi:
                        t_hi = log_time
                    topic = wanted.get(cid)
                    if topic is not None:
                        msgs.append(
                            new_msg(LogMessage, (topic, log_time, seq, buf[body + 22 : stop]))
                        )
                elif op not in _KNOWN_OPS:
                    raise DamageError(f"unknown record opcode 0x{op:02x}")
                elif stop > end:
                    raise DamageError(
                        f"record 0x{op:02x} of {length} bytes runs past the end of the "
                        + ("chunk" if in_chunk else "file")
                    )
                elif op == OP_MESSAGE:
                    raise DamageError("message record too short")
                elif op == OP_SCHEMA:
                    self.schema(buf, body, stop)
                elif op == OP_CHANNEL:
                    self.channel(buf, body, stop)
                elif in_chunk:
                    raise DamageError(f"record 0x{op:02x} is not allowed inside a chunk")
                elif op == OP_CHUNK:
                    r.t_start_ns, r.t_end_ns = t_lo, t_hi
                    self.chunk(buf, body, stop)
                    t_lo, t_hi = r.t_start_ns, r.t_end_ns
                elif op == OP_METADATA:
                    name, q = _string(buf, body, stop)
                    data, _ = _string_map(buf, q, stop)
                    r.metadata[name] = data
                p = stop
                if accepted is not None and accepted(op, p):
                    return
        finally:
            r.t_start_ns, r.t_end_ns = t_lo, t_hi

    def chunk(self, buf: bytes, p: int, end: int) -> None:
        if p + 28 > end:
            raise DamageError("chunk header truncated")
        _t0, _t1, usize, crc = struct.unpack_from("<QQQI", buf, p)
        compression, q = _string(buf, p + 28, end)
        if q + 8 > end:
            raise DamageError("chunk data length truncated")
        (n,) = _U64.unpack_from(buf, q)
        if q + 8 + n > end:
            raise DamageError("chunk data past the end of its record")
        if usize > MAX_CHUNK_BYTES:
            raise DamageError(
                f"chunk claims {usize} bytes uncompressed (the reader's bound is "
                f"{MAX_CHUNK_BYTES >> 20} MiB per chunk)"
            )
        if usize > self.expansion_left:
            raise DamageError(
                f"chunks decompress past the reader's bound ({MAX_EXPANSION}x the file size)"
            )
        self.expansion_left -= usize
        try:
            data = _decompress(compression, buf[q + 8 : q + 8 + n], usize)
        except DamageError:
            raise
        except Exception as exc:
            raise DamageError(f"chunk does not decompress ({compression}): {exc}") from None
        if len(data) != usize:
            raise DamageError(f"chunk decompresses to {len(data)} bytes, header says {usize}")
        if crc != 0 and zlib.crc32(data) != crc:
            raise DamageError("chunk CRC mismatch")
        # A chunk is accepted whole or not at all (its CRC covers it); parse it fully first.
        mark = len(self.r.messages)
        counts_before = dict(self.counts)
        span_before = (self.r.t_start_ns, self.r.t_end_ns)
        try:
            self.records(data, 0, len(data), in_chunk=True)
        except (DamageError, struct.error, UnicodeDecodeError) as exc:
            del self.r.messages[mark:]
            self.counts.clear()
            self.counts.update(counts_before)
            self.r.t_start_ns, self.r.t_end_ns = span_before
            raise DamageError(f"bad record inside a chunk: {exc}") from None


def _fmt_bytes(n: int) -> str:
    return f"{n / 1e6:.2f} MB" if n >= 1_000_000 else f"{n} bytes"


def _source_bytes(source: Path | str | bytes | IO[bytes]) -> tuple[str, bytes, str | None]:
    """(name, bytes, why they are refused or None) of any source `read_log` takes."""
    if isinstance(source, bytes | bytearray | memoryview):
        name, raw = "<bytes>", bytes(source)
    elif isinstance(source, str | Path):
        raw, refused = _read_file(Path(source))
        if refused is not None:
            return str(source), b"", refused
        name = str(source)
    else:
        name, raw = str(getattr(source, "name", "<stream>")), source.read(MAX_LOG_BYTES + 1)
    if len(raw) > MAX_LOG_BYTES:
        return name, b"", f"larger than the reader's bound of {_fmt_bytes(MAX_LOG_BYTES)}"
    return name, raw, None


def _read_file(path: Path) -> tuple[bytes, str | None]:
    """The file's bytes, or why it is refused: not a regular file (a FIFO or /dev/zero would
    be read forever), or larger than MAX_LOG_BYTES. OSError (missing, no permission) raises."""
    # non-blocking: opening a FIFO for reading would otherwise wait for a writer
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode):
        os.close(fd)
        return b"", "not a regular file"
    with os.fdopen(fd, "rb") as fh:
        if info.st_size > MAX_LOG_BYTES:
            return b"", (
                f"{_fmt_bytes(info.st_size)}, larger than the reader's bound of "
                f"{_fmt_bytes(MAX_LOG_BYTES)}"
            )
        return fh.read(MAX_LOG_BYTES + 1), None


def read_log(
    source: Path | str | bytes | IO[bytes], *, topics: Collection[str] | None = None
) -> LogReadResult:
    """Read a flight log, recovering everything before any damage.

    `topics` limits which messages' payloads are kept (counts cover all topics). Never raises
    for bad content: an unreadable source gives `readable=False` and a warning; an unopenable
    path raises OSError (the CLI turns that into a one-line error).
    """
    name, raw, refused = _source_bytes(source)
    result = LogReadResult(source=name, bytes_total=len(raw))
    if refused is None and (len(raw) < len(MAGIC) or raw[: len(MAGIC)] != MAGIC):
        refused = "not an MCAP file (bad or missing magic bytes)"
    if refused is not None:
        result.readable = False
        result.damaged = True
        result.warnings.append(f"{name}: {refused}")
        return result
    scanner = _Scanner(result, topics)
    p = len(MAGIC)
    result.bytes_good = p
    data_end = False
    footer = False
    problem: str | None = None
    try:
        # Data section: every record up to Data End. Summary records after it are skipped.
        if len(raw) >= p + 9 and raw[p] != OP_HEADER:
            raise DamageError("first record is not a Header")
        state = {"data_end": False}

        def accepted(op: int, stop: int) -> bool:
            result.bytes_good = stop
            if op == OP_DATA_END:
                state["data_end"] = True
                return True
            return False

        scanner.records(raw, p, len(raw), in_chunk=False, accepted=accepted)
        p = result.bytes_good
        data_end = state["data_end"]
        if data_end:
            footer = _check_summary(raw, p)
        else:
            problem = "file ends without a Data End record"
    except (DamageError, struct.error, UnicodeDecodeError) as exc:
        problem = str(exc)
    except Exception as exc:  # belt and braces: never a traceback for bad content
        problem = f"unexpected {type(exc).__name__}: {exc}"
    result.message_counts = {}
    for cid, count in scanner.counts.items():
        ch = result.channels[cid]
        result.message_counts[ch.topic] = result.message_counts.get(ch.topic, 0) + count
    if problem is not None:
        result.damaged = True
        lost = len(raw) - result.bytes_good
        span = (
            f"log time {result.duration_s:.2f} s"
            if result.t_start_ns is not None
            else "no messages"
        )
        result.warnings.append(
            f"{name}: damaged or truncated at byte {result.bytes_good} of {len(raw)} "
            f"({problem}); recovered {result.total_messages} messages, {span}; "
            f"{_fmt_bytes(lost)} after that point ignored"
        )
    elif not footer:
        result.warnings.append(
            f"{name}: all {result.total_messages} messages recovered, but the summary/footer "
            "after them is damaged or missing (indexed MCAP tools may refuse this file)"
        )
    result.complete = problem is None and footer
    return result


def _check_summary(raw: bytes, p: int) -> bool:
    """True if the rest of the file is a well-formed run of records ending Footer + magic."""
    n = len(raw)
    if n - p < len(MAGIC) + 29 or raw[-len(MAGIC) :] != MAGIC:
        return False
    while p < n - len(MAGIC):
        if p + 9 > n:
            return False
        op, length = _REC.unpack_from(raw, p)
        if op not in _KNOWN_OPS:
            return False
        stop = p + 9 + length
        if op == OP_FOOTER:
            return bool(stop == n - len(MAGIC))
        if stop > n:
            return False
        p = stop
    return False
