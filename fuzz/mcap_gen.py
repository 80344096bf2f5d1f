"""Structure-aware MCAP: real flight logs (the project's own writer) damaged record by record.

The mutator splits a log into its records (opcode, length, body) and chunks into the records
they hold, damages them, and reassembles the file, re-compressing a chunk and fixing its size
and CRC when the damage should reach the records inside it. Damage: truncation, dropped,
duplicated and swapped records, wrong opcodes and lengths, chunk headers that lie (sizes,
CRCs, compression names), decompression bombs (a few KiB that claim or expand to hundreds of
MiB), messages on unknown channels, hostile JSON payloads (deep nesting, NaN/Infinity tokens,
huge numbers, wrong types), invalid UTF-8 in strings and oversized metadata.
"""

from __future__ import annotations

import io
import json
import struct
import zlib
from dataclasses import dataclass
from typing import Any

from fuzz.choices import Choices

MAGIC = b"\x89MCAP0\r\n"
OP_MESSAGE, OP_CHUNK, OP_CHANNEL, OP_SCHEMA, OP_METADATA = 0x05, 0x06, 0x04, 0x03, 0x0C
BOMB_BYTES = 512 * 2**20  # what a bomb chunk expands to


@dataclass
class Record:
    op: int
    body: bytes


def split_records(buf: bytes, start: int = 0) -> list[Record]:
    """The records of an intact record stream (the seeds are intact)."""
    out: list[Record] = []
    p = start
    while p + 9 <= len(buf):
        op, n = struct.unpack_from("<BQ", buf, p)
        out.append(Record(op, buf[p + 9 : p + 9 + n]))
        p += 9 + n
    return out


def join_records(records: list[Record]) -> bytes:
    return b"".join(struct.pack("<BQ", r.op, len(r.body)) + r.body for r in records)


@dataclass
class Chunk:
    t0: int
    t1: int
    usize: int
    crc: int
    compression: str
    data: bytes

    @classmethod
    def parse(cls, body: bytes) -> Chunk:
        t0, t1, usize, crc, n = struct.unpack_from("<QQQII", body, 0)
        compression = body[32 : 32 + n].decode("utf-8", "surrogateescape")
        (m,) = struct.unpack_from("<Q", body, 32 + n)
        return cls(t0, t1, usize, crc, compression, body[40 + n : 40 + n + m])

    def pack(self) -> bytes:
        c = self.compression.encode("utf-8", "surrogateescape")
        return (
            struct.pack(
                "<QQQII", self.t0, self.t1, min(max(self.usize, 0), 2**64 - 1), self.crc, len(c)
            )
            + c
            + struct.pack("<Q", len(self.data))
            + self.data
        )


def decompress(compression: str, data: bytes, limit: int = 64 << 20) -> bytes:
    """The chunk's records (ValueError past `limit`: a bomb an earlier mutation put there)."""
    if compression == "zstd":
        import zstandard

        out = bytes(zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data)).read(limit + 1))
    elif compression == "lz4":
        import lz4.frame

        out = bytes(lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=limit + 1))
    else:
        out = data
    if len(out) > limit:
        raise ValueError("larger than the limit")
    return out


def compress(compression: str, data: bytes) -> bytes:
    if compression == "zstd":
        import zstandard

        return bytes(zstandard.ZstdCompressor().compress(data))
    if compression == "lz4":
        import lz4.frame

        return bytes(lz4.frame.compress(data))
    return data


def _seed_logs() -> list[bytes]:
    from gcs.flightlog import FlightLogWriter
    from gcs.flightlog.synthetic import write_synthetic_flight

    out = []
    for compression in ("zstd", "none", "lz4"):
        buf = io.BytesIO()
        writer = FlightLogWriter(buf, compression=compression)
        for part in range(2):
            write_synthetic_flight(writer, 0.08, 250.0, t0_ns=10**12 + part * 80_000_000)
            writer.flush()
        writer.close()
        out.append(buf.getvalue())
    return out


def _bombs() -> dict[str, bytes]:
    """Chunk data that expands to BOMB_BYTES (zstd with and without the size in its header)."""
    import zstandard

    out = {}
    for name, size in (("zstd", BOMB_BYTES), ("zstd-nosize", -1)):
        obj = zstandard.ZstdCompressor().compressobj(size=size)
        piece = bytes(16 * 2**20)
        out[name] = b"".join(obj.compress(piece) for _ in range(BOMB_BYTES // len(piece)))
        out[name] += obj.flush()
    return out


class McapMutator:
    """Makes one damaged log per call from real seeds."""

    def __init__(self) -> None:
        self.seeds = _seed_logs()
        self._bombs: dict[str, bytes] | None = None

    def bombs(self) -> dict[str, bytes]:
        if self._bombs is None:
            self._bombs = _bombs()
        return self._bombs

    def make(self, ch: Choices) -> bytes:
        seed = ch.pick(self.seeds)
        records = split_records(seed, len(MAGIC))
        for _ in range(1 + ch.below(3)):
            self._mutate(ch, records)
        raw = MAGIC + join_records(records) + (MAGIC if ch.chance(80) else b"")
        if ch.chance(12):
            raw = raw[: ch.below(len(raw) + 1)]
        if ch.chance(3):
            raw = raw[:9] + ch.raw(ch.below(64)) + raw[9:]  # garbage after the magic
        return raw

    def _mutate(self, ch: Choices, records: list[Record]) -> None:
        op = ch.below(10)
        i = ch.below(len(records))
        rec = records[i]
        if op == 0:
            del records[i]
        elif op == 1:
            records.insert(ch.below(len(records) + 1), Record(rec.op, rec.body))
        elif op == 2:
            j = ch.below(len(records))
            records[i], records[j] = records[j], records[i]
        elif op == 3:
            records[i] = Record(ch.below(256), rec.body)
        elif op == 4:
            records.insert(
                i,
                Record(
                    ch.pick((OP_MESSAGE, OP_CHANNEL, OP_SCHEMA, 0x10, 0xFF)), ch.raw(ch.below(64))
                ),
            )
        elif op == 5:
            records[i] = Record(OP_METADATA, _metadata(ch))
        else:
            chunks = [k for k, r in enumerate(records) if r.op == OP_CHUNK]
            if chunks:
                k = ch.pick(chunks)
                try:
                    chunk = Chunk.parse(records[k].body)
                except (struct.error, ValueError):  # an earlier mutation made it up
                    return
                records[k] = Record(OP_CHUNK, self._chunk(ch, chunk))

    def _chunk(self, ch: Choices, chunk: Chunk) -> bytes:
        kind = ch.below(8)
        if kind == 0:  # the header lies about the size
            chunk.usize = ch.pick((0, 1, chunk.usize - 1, chunk.usize + 1, 2**40, 2**64 - 1))
        elif kind == 1:
            chunk.crc = ch.uint(4)
        elif kind == 2:
            chunk.compression = ch.pick(("lz4", "zstd", "", "brotli", "zstd\x00", "\udcff"))
        elif kind == 3:  # a bomb, honest or lying about its size
            name = ch.pick(("zstd", "zstd-nosize"))
            chunk.compression, chunk.data = "zstd", self.bombs()[name]
            chunk.usize = BOMB_BYTES if ch.chance(50) else 1000
            chunk.crc = 0
        else:  # damage inside, then a consistent chunk around it
            try:
                inner = split_records(decompress(chunk.compression, chunk.data))
            except Exception:  # a bomb or a compression name an earlier mutation made up
                return chunk.pack()
            for _ in range(1 + ch.below(4)):
                _mutate_inner(ch, inner)
            data = join_records(inner)
            chunk.usize, chunk.crc = len(data), zlib.crc32(data)
            chunk.data = compress(chunk.compression, data)
        return chunk.pack()


def _mutate_inner(ch: Choices, inner: list[Record]) -> None:
    if not inner:
        return
    messages = [k for k, r in enumerate(inner) if r.op == OP_MESSAGE and len(r.body) >= 22]
    k = ch.pick(messages) if messages and ch.chance(80) else ch.below(len(inner))
    rec = inner[k]
    if rec.op == OP_MESSAGE and len(rec.body) >= 22:
        head, payload = bytearray(rec.body[:22]), rec.body[22:]
        what = ch.below(6)
        if what == 0:
            struct.pack_into("<H", head, 0, ch.uint(2))  # unknown channel
        elif what == 1:
            struct.pack_into("<Q", head, 6, ch.pick((0, 2**64 - 1, ch.uint(8))))  # log time
        else:
            payload = hostile_json(ch, payload)
        inner[k] = Record(OP_MESSAGE, bytes(head) + payload)
    elif rec.op in (OP_CHANNEL, OP_SCHEMA) and len(rec.body) > 8:
        body = bytearray(rec.body)
        at = 4 + ch.below(len(body) - 4)
        body[at] = ch.pick((0xFF, 0xC3, 0x00, 0x80))  # bad UTF-8 / wrong length bytes
        inner[k] = Record(rec.op, bytes(body))
    else:
        del inner[k]


def hostile_json(ch: Choices, payload: bytes) -> bytes:
    """The payload with a hostile value at a random place, or hostile JSON text."""
    kind = ch.below(7)
    if kind == 0:
        depth = 1 + ch.below(200_000)
        return b"[" * depth + b"]" * depth
    if kind == 1:
        return ch.pick(
            (
                b"NaN",
                b"Infinity",
                b"-Infinity",
                b"1e999",
                b"-1e999",
                b"null",
                b"[]",
                b'"text"',
                b"{}",
                b"\xff\xfe{",
                b"",
            )
        )
    try:
        doc = json.loads(payload)
    except (ValueError, RecursionError):  # an earlier mutation's garbage or deep nesting
        return ch.raw(ch.below(64))
    if not isinstance(doc, dict) or not doc:
        return payload
    node: Any = doc
    key: Any = ch.pick(sorted(doc))
    while isinstance(node[key], dict | list) and node[key] and ch.chance(60):
        node = node[key]
        key = ch.pick(sorted(node)) if isinstance(node, dict) else ch.below(len(node))
    value: Any = ch.pick((None, "x", [], {}, -1, 2**70, True, [1, 2], {"a": None}, "\x1b[2J"))
    if isinstance(node, dict) and ch.chance(20):
        del node[key]
    else:
        node[key] = value
    text = json.dumps(doc, separators=(",", ":"))
    if ch.chance(25):  # tokens Python's json reads but strict JSON does not have
        text = text.replace("null", ch.pick(("NaN", "Infinity", "1e999")), 1)
    return text.encode()


def _metadata(ch: Choices) -> bytes:
    def s(b: bytes) -> bytes:
        return struct.pack("<I", len(b)) + b

    name = ch.pick((b"vehicle", b"law", b"gains", b"\xff\xfe", b"x" * 1000))
    entries = b""
    for _ in range(ch.below(4)):
        entries += s(ch.pick((b"name", b"toml", b"\xc3\x28"))) + s(ch.raw(ch.below(200)))
    if ch.chance(10):
        entries += s(b"big") + s(b"y" * (2**20))
    return s(name) + struct.pack("<I", len(entries)) + entries
