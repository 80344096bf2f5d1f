"""Structure-aware MAVLink frames: valid framing and CRC, hostile contents.

Random bytes almost never pass a MAVLink CRC, so they test the framing layer only. These frames
are built field by field from the dialect's own message definitions (wire order, types, array
lengths and CRC_EXTRA from pymavlink's generated classes) and framed exactly as the protocol
says (MAVLink 1 and 2, signed and unsigned), so the receiver parses them and hands them to the
code that acts on them. What is hostile is what the fields hold and how frames arrive:

- floats: NaN (quiet and with payloads), +-inf, +-FLT_MAX, denormals, huge and tiny values, or
  plausible values (unit quaternions, small numbers) that get past the first checks;
- integers: type boundaries, out-of-range enum values, wrong target system/component ids;
- strings: no NUL terminator, invalid UTF-8, control characters and terminal escapes;
- time fields: zero, plausible, far future (UINT64_MAX), random;
- framing: MAVLink 1 and 2, signed (with a key the receiver does not have), zero-trimmed and
  truncated v2 payloads, over-long payloads, unknown incompatibility flags, unknown message ids,
  sequence jumps and repeats, bad CRCs, garbage and stray start markers between frames, frames
  split across two reads.

`FrameFactory.chunk` makes one transport read's worth (a UDP datagram, a TCP read).
`FrameFactory.genuine` packs a legitimate message from the legitimate sender, to check that it
is still parsed and acted on after the hostile ones.
"""

from __future__ import annotations

import hashlib
import math
import re
import struct
from dataclasses import dataclass, field
from typing import Any

from fuzz.choices import Choices, f32_from_bits

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
IFLAG_SIGNED = 0x01
SIGNATURE_LEN = 13
MAX_FRAME_LEN = 10 + 255 + 2 + SIGNATURE_LEN  # the longest MAVLink 2 frame, 280 bytes

FLT_MAX = 3.4028234663852886e38
_SPECIAL_F32 = (
    math.nan,
    -math.nan,
    f32_from_bits(0x7FC00001),  # quiet NaN with a payload
    f32_from_bits(0xFF800001),  # signalling NaN bit pattern
    math.inf,
    -math.inf,
    0.0,
    -0.0,
    FLT_MAX,
    -FLT_MAX,
    f32_from_bits(1),  # smallest denormal
    1.1754943508222875e-38,  # FLT_MIN
    1e30,
    -1e30,
    1e7,
    1.0,
    -1.0,
    0.5,
    2.0,
    7.0,
    21196.0,  # MAV_CMD_COMPONENT_ARM_DISARM force magic
    -1.0e-7,
)
_SPECIAL_F64 = (*_SPECIAL_F32, 1.7976931348623157e308, -1.7976931348623157e308, 5e-324)
_INT_RANGES = {
    "b": (-(2**7), 2**7 - 1),
    "B": (0, 2**8 - 1),
    "h": (-(2**15), 2**15 - 1),
    "H": (0, 2**16 - 1),
    "i": (-(2**31), 2**31 - 1),
    "I": (0, 2**32 - 1),
    "q": (-(2**63), 2**63 - 1),
    "Q": (0, 2**64 - 1),
}
_TIME_FIELDS = frozenset(
    {"time_usec", "time_boot_ms", "time_unix_usec", "tc1", "ts1", "timestamp", "time_ms"}
)
_HOSTILE_TEXTS = (
    b"",
    b"Armed by GCS",
    b"\x1b[2J\x1b[31mterminal escape\x1b[0m",
    b"line one\nline two\r\x00hidden",
    b"\xff\xfe\xfd invalid utf-8 \xc3\x28",
    b"%s%n%x{0}{__class__}",
    b"A" * 60,  # longer than any char field: cut to the field, no NUL terminator
)
_TOKEN = re.compile(r"(\d*)([a-zA-Z])")


@dataclass(frozen=True)
class Endpoint:
    """A MAVLink system/component id pair."""

    sysid: int
    compid: int


@dataclass(frozen=True)
class FieldSpec:
    """One payload field in wire order: struct code and count (array length; bytes for 's')."""

    name: str
    code: str
    count: int
    enum: str | None


@dataclass(frozen=True)
class MessageSpec:
    msg_id: int
    name: str
    crc_extra: int
    fields: tuple[FieldSpec, ...]
    size: int  # full payload length in bytes


def message_specs(dialect: Any) -> dict[str, MessageSpec]:
    """Every message of a pymavlink dialect module, by name, in wire order."""
    out: dict[str, MessageSpec] = {}
    for msg_id, cls in sorted(dialect.mavlink_map.items()):
        fmt = cls.unpacker.format
        fmt = fmt.decode() if isinstance(fmt, bytes) else fmt
        tokens = _TOKEN.findall(fmt.lstrip("<"))
        fields = tuple(
            FieldSpec(name, code, int(count or 1), cls.fieldenums_by_name.get(name))
            for name, (count, code) in zip(cls.ordered_fieldnames, tokens, strict=True)
        )
        out[cls.msgname] = MessageSpec(
            msg_id, cls.msgname, int(cls.crc_extra), fields, cls.unpacker.size
        )
    return out


@dataclass
class LinkProfile:
    """The receiver under test and the legitimate peer it listens to.

    `focus`: message names the receiver acts on (drawn half of the time, the rest uniformly from
    the dialect). `param_names`: parameter ids worth naming in PARAM_* messages. `commands`:
    MAV_CMD ids worth sending. `genuine_clock_us`: the legitimate peer's clock, which plausible
    hostile timestamps stay close to (never more than 1 s ahead).
    """

    receiver: Endpoint
    sender: Endpoint
    focus: tuple[str, ...]
    param_names: tuple[str, ...] = ()
    commands: tuple[int, ...] = ()
    genuine_clock_us: int = 10_000_000
    extra_ids: tuple[Endpoint, ...] = field(default_factory=tuple)


class FrameFactory:
    """Builds hostile frames and chunks for one receiver (see the module docstring)."""

    def __init__(self, dialect: Any, profile: LinkProfile, signing_key: bytes = b"\x42" * 32):
        self.dialect = dialect
        self.profile = profile
        self.specs = message_specs(dialect)
        self._names = tuple(sorted(self.specs))
        self._focus = tuple(n for n in profile.focus if n in self.specs)
        self._known_ids = frozenset(s.msg_id for s in self.specs.values())
        self._enums: dict[str, tuple[int, ...]] = {
            name: tuple(sorted(int(v) for v in entries)) for name, entries in dialect.enums.items()
        }
        self._key = signing_key
        self._seq: dict[tuple[int, int], int] = {}
        self._tail = b""  # the rest of a frame split across two chunks
        self._sign_ts = 1
        self._packer: Any = dialect.MAVLink(
            None, srcSystem=profile.sender.sysid, srcComponent=profile.sender.compid
        )
        self.frames_made = 0

    # ------------------------------------------------------------------ genuine frames
    def genuine(self, msg: Any) -> bytes:
        """`msg` packed as the legitimate sender sends it (MAVLink 2, consecutive seq)."""
        raw = bytes(msg.pack(self._packer))
        self._packer.seq = (self._packer.seq + 1) % 256
        return raw

    # ------------------------------------------------------------------ hostile frames
    def chunk(self, ch: Choices) -> tuple[bytes, int]:
        """One read's worth of hostile input and the number of frames started in it."""
        parts = [self._tail]
        self._tail = b""
        frames = 0
        for _ in range(1 + ch.below(6)):
            if ch.chance(12):
                parts.append(self._garbage(ch))
                continue
            parts.append(self.frame(ch))
            frames += 1
        data = b"".join(parts)
        if frames and ch.chance(8) and len(data) > 1:
            cut = 1 + ch.below(len(data) - 1)
            data, self._tail = data[:cut], data[cut:]
        self.frames_made += frames
        return data, frames

    def frame(self, ch: Choices) -> bytes:
        """One well-framed message with hostile fields (a few with deliberately bad CRCs)."""
        if ch.chance(4):
            return self._unknown_frame(ch)
        if self._focus and ch.chance(55):
            spec = self.specs[ch.pick(self._focus)]
        else:
            spec = self.specs[ch.pick(self._names)]
        payload = self.payload(ch, spec)
        src = self._source(ch)
        v1 = spec.msg_id < 256 and ch.chance(10)
        return self._framed(ch, spec.msg_id, spec.crc_extra, payload, src, v1=v1)

    def payload(self, ch: Choices, spec: MessageSpec) -> bytes:
        """The full (untrimmed) payload of `spec` with a hostile value in every field."""
        out = bytearray()
        for f in spec.fields:
            if f.code == "s":
                out += self._text(ch, f)
            elif f.code == "c":
                out += ch.raw(1)
            else:
                values = [self._number(ch, f, spec.name) for _ in range(f.count)]
                if f.name == "q" and f.count == 4 and ch.chance(50):
                    values = self._quaternion(ch)
                out += struct.pack(f"<{f.count}{f.code}", *values)
        return bytes(out)

    def _source(self, ch: Choices) -> Endpoint:
        p = self.profile
        options = (p.sender, p.sender, p.sender, p.receiver, *p.extra_ids)
        if ch.chance(15):
            return Endpoint(ch.below(256), ch.below(256))
        return ch.pick(options)

    def _next_seq(self, ch: Choices, src: Endpoint) -> int:
        key = (src.sysid, src.compid)
        seq = (self._seq.get(key, -1) + 1) % 256
        if ch.chance(8):
            seq = ch.below(256)  # a jump (lost frames) or a repeat
        self._seq[key] = seq
        return seq

    def _framed(
        self, ch: Choices, msg_id: int, crc_extra: int, payload: bytes, src: Endpoint, *, v1: bool
    ) -> bytes:
        seq = self._next_seq(ch, src)
        body = payload
        if not v1:
            trimmed = body.rstrip(b"\0") or body[:1]
            body = trimmed  # MAVLink 2 zero-trimming, as every sender does
            if ch.chance(10) and len(body) > 1:
                body = body[: ch.below(len(body))]  # truncated: the receiver zero-fills
            elif ch.chance(5):
                body = body + ch.raw(ch.below(16))  # longer than the message
        body = body[:255]
        if v1:
            header = bytes((MAGIC_V1, len(body), seq, src.sysid, src.compid, msg_id & 0xFF))
            signed = False
        else:
            signed = ch.chance(10)
            incompat = IFLAG_SIGNED if signed else 0
            if ch.chance(3):
                incompat |= ch.below(256) & ~IFLAG_SIGNED  # unknown flag: must be refused
            compat = ch.below(256) if ch.chance(5) else 0
            header = bytes((MAGIC_V2, len(body), incompat, compat, seq, src.sysid, src.compid))
            header += msg_id.to_bytes(3, "little")
        crc = x25crc(header[1:] + body + bytes((crc_extra,)))
        if ch.chance(2):
            crc ^= 1 + ch.below(0xFFFF)  # line noise
        frame = header + body + struct.pack("<H", crc)
        if signed:
            frame += self._signature(ch, frame)
        return frame

    def _signature(self, ch: Choices, frame: bytes) -> bytes:
        link_id = ch.below(256)
        if ch.chance(20):
            ts = (1 << 48) - 1 - ch.below(1000)  # far future
        else:
            self._sign_ts += 1 + ch.below(1000)
            ts = self._sign_ts
        block = bytes((link_id,)) + ts.to_bytes(6, "little")
        digest = hashlib.sha256(self._key + frame + block).digest()[:6]
        if ch.chance(30):
            digest = ch.raw(6)  # a forged signature
        return block + digest

    def _unknown_frame(self, ch: Choices) -> bytes:
        msg_id = ch.below(1 << 24) if ch.chance(50) else ch.below(512)
        while msg_id in self._known_ids:
            msg_id = (msg_id + 7919) % (1 << 24)
        payload = ch.raw(1 + ch.below(64))
        v1 = msg_id < 256 and ch.chance(20)
        return self._framed(ch, msg_id, ch.below(256), payload, self._source(ch), v1=v1)

    def _garbage(self, ch: Choices) -> bytes:
        kind = ch.below(4)
        if kind == 0:
            return ch.raw(1 + ch.below(48))  # line noise
        if kind == 1:  # a stray start marker and a header that promises more than follows
            return bytes((ch.pick((MAGIC_V1, MAGIC_V2)),)) + ch.raw(ch.below(12))
        if kind == 2:
            return self.frame(ch)[: 1 + ch.below(20)]  # a frame cut short
        return bytes(ch.below(8))  # NUL padding

    # ------------------------------------------------------------------ field values
    def _number(self, ch: Choices, f: FieldSpec, msg_name: str) -> float | int:
        if f.code in "fd":
            return self._float(ch, f.code)
        lo, hi = _INT_RANGES[f.code]
        p = self.profile
        if f.name == "target_system" and not ch.chance(20):
            return ch.pick((p.receiver.sysid, p.receiver.sysid, 0))
        if f.name == "target_component" and not ch.chance(20):
            return ch.pick((p.receiver.compid, p.receiver.compid, 0))
        if f.name == "command" and p.commands and ch.chance(70):
            return ch.pick(p.commands)
        if f.name in _TIME_FIELDS and ch.chance(60):
            return self._time(ch, lo, hi)
        if f.enum is not None and ch.chance(60):
            known = self._enums.get(f.enum, ())
            if known and ch.chance(75):
                return max(lo, min(hi, ch.pick(known)))
            return min(hi, (known[-1] + 1) if known else hi)  # one past the last defined value
        return self._int(ch, lo, hi)

    def _int(self, ch: Choices, lo: int, hi: int) -> int:
        kind = ch.below(5)
        if kind == 0:
            return ch.pick((lo, hi, 0, 1, hi - 1, max(lo, -1)))
        if kind == 1:
            return min(hi, ch.below(16))
        nbytes = (hi - lo).bit_length() // 8 + 1
        return lo + ch.uint(nbytes) % (hi - lo + 1)

    def _time(self, ch: Choices, lo: int, hi: int) -> int:
        now_us = self.profile.genuine_clock_us
        kind = ch.below(4)
        if kind == 0:  # plausible: within 10 s behind and 1 s ahead of the genuine clock
            v = now_us - 10_000_000 + ch.below(11_000_000)
        elif kind == 1:
            v = ch.pick((0, hi, hi - 1, 2**63 - 1, 2**32 - 1))  # far future, wraps
        elif kind == 2:
            v = (now_us - 10_000_000 + ch.below(11_000_000)) // 1000  # ms on a us field
        else:
            v = lo + ch.uint(8) % (hi - lo + 1)
        return max(lo, min(hi, v))

    def _float(self, ch: Choices, code: str) -> float:
        kind = ch.below(5)
        if kind == 0:
            return ch.pick(_SPECIAL_F32 if code == "f" else _SPECIAL_F64)
        if kind == 1:
            return ch.f32_bits() if code == "f" else ch.f64_bits()
        if kind == 2:  # plausible physical value
            return (ch.unit_interval() - 0.5) * 20.0
        if kind == 3:  # an id or mode number carried in a float (COMMAND_LONG params)
            return float(ch.below(600))
        return ch.unit_interval()

    def _quaternion(self, ch: Choices) -> list[float]:
        q = [(ch.unit_interval() - 0.5) for _ in range(4)]
        n = math.sqrt(sum(x * x for x in q)) or 1.0
        return [struct.unpack("<f", struct.pack("<f", x / n))[0] for x in q]

    def _text(self, ch: Choices, f: FieldSpec) -> bytes:
        names = self.profile.param_names
        kind = ch.below(4)
        if kind == 0 and names:
            raw = ch.pick(names).encode()
        elif kind == 1:
            raw = ch.pick(_HOSTILE_TEXTS)
        else:
            raw = ch.raw(ch.below(f.count + 1))
        return raw[: f.count].ljust(f.count, b"\0")


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        tmp = (byte ^ (byte << 4)) & 0xFF
        table.append(((tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _crc_table()


def x25crc(data: bytes) -> int:
    """CRC-16/MCRF4XX as MAVLink uses it (X.25 polynomial, seed 0xFFFF, no final XOR)."""
    crc = 0xFFFF
    table = _CRC_TABLE
    for byte in data:
        crc = (crc >> 8) ^ table[(byte ^ crc) & 0xFF]
    return crc
