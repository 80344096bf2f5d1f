"""Signing keys, the signature, `Signer` (outgoing) and `Verifier` (incoming); see __init__.

Wire format (MAVLink 2): a signed frame has bit 0x01 of its incompatibility flags set and 13
bytes after the CRC: link id (1 byte), timestamp (6 bytes, little-endian, in 10 us ticks since
2015-01-01T00:00:00Z), signature = the first 6 bytes of SHA-256(secret key (32 bytes) + the
frame from its start marker through the CRC + link id + timestamp).
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path

MAVLINK_SIGNING_EPOCH_UNIX_S = 1_420_070_400  # 2015-01-01T00:00:00Z
TICKS_PER_S = 100_000  # timestamps count 10 us ticks
NEW_STREAM_LIMIT_TICKS = 60 * TICKS_PER_S
"""A stream not seen yet is accepted if at most one minute behind our timestamp (as the C
library's MAVLINK_SIGNING_TIMESTAMP_LIMIT default)."""
MAX_STREAMS = 16  # as the C library's MAVLINK_MAX_SIGNING_STREAMS
MAX_TIMESTAMP = (1 << 48) - 1
RADIO_STATUS = 109
DEFAULT_ALLOW_UNSIGNED = frozenset({RADIO_STATUS})
"""Message ids accepted without a valid signature: RADIO_STATUS, which SiK (3DR) radios inject
and cannot sign; the MAVLink signing guide recommends always accepting it. (PX4's own list,
src/modules/mavlink/mavlink_sign_control.cpp, adds ADSB_VEHICLE and COLLISION, and HEARTBEAT in
newer versions: an autopilot personality passes its own.)"""
MAX_KEY_FILE_BYTES = 4096
MIN_PASSPHRASE_CHARS = 8

_IFLAG_SIGNED = 0x01
_SIGNATURE_LEN = 13
_MAGIC_V2 = 0xFD


class SigningKeyError(ValueError):
    """A key file that cannot be used (one line; never contains the key or its text)."""


@dataclass(frozen=True)
class SigningKey:
    """A 32-byte MAVLink signing secret. Its repr and str show only a short fingerprint."""

    secret: bytes = field(repr=False)

    def __post_init__(self) -> None:
        if len(self.secret) != 32:
            raise SigningKeyError(f"a signing key is 32 bytes, not {len(self.secret)}")

    @property
    def fingerprint(self) -> str:
        """8 hex digits identifying the key (for logs: 'same key on both sides?')."""
        return hashlib.sha256(b"flatsmc signing key id:" + self.secret).hexdigest()[:8]

    def __repr__(self) -> str:
        return f"SigningKey(fingerprint={self.fingerprint})"

    __str__ = __repr__


def parse_key_text(text: str, source: str = "key") -> SigningKey:
    """The key a key file's text describes: 64 hex digits are the secret itself; any other
    single line is a passphrase whose SHA-256 is the secret, as MAVProxy's `signing setup` and
    Mission Planner derive it (so the same passphrase works with them)."""
    lines = [
        ln.strip() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")
    ]
    if len(lines) != 1:
        raise SigningKeyError(
            f"{source}: expected one line (64 hex digits or a passphrase), got {len(lines)}"
        )
    line = lines[0]
    if len(line) == 64 and all(c in "0123456789abcdefABCDEF" for c in line):
        return SigningKey(bytes.fromhex(line))
    if len(line) < MIN_PASSPHRASE_CHARS:
        raise SigningKeyError(
            f"{source}: a passphrase needs at least {MIN_PASSPHRASE_CHARS} characters"
        )
    return SigningKey(hashlib.sha256(line.encode("utf-8")).digest())


def load_key_file(path: Path | str) -> SigningKey:
    """Read a key file: a regular file, owned by this user, readable by nobody else (mode 0600
    or stricter, like an SSH private key), at most 4 KiB of UTF-8 text (see `parse_key_text`)."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise SigningKeyError(f"{path}: cannot open signing key: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise SigningKeyError(f"{path}: signing key is not a regular file")
        if os.name == "posix":
            mode = stat.S_IMODE(info.st_mode)
            if mode & 0o077:
                raise SigningKeyError(
                    f"{path}: signing key has permissions {mode:04o}; others must not read it "
                    f"(chmod 600 {path})"
                )
            if info.st_uid != os.geteuid():
                raise SigningKeyError(f"{path}: signing key belongs to another user")
        data = os.read(fd, MAX_KEY_FILE_BYTES + 1)
    finally:
        os.close(fd)
    if len(data) > MAX_KEY_FILE_BYTES:
        raise SigningKeyError(f"{path}: signing key file is larger than {MAX_KEY_FILE_BYTES} bytes")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise SigningKeyError(f"{path}: signing key file is not UTF-8 text") from None
    return parse_key_text(text, str(path))


def timestamp_from_unix(unix_s: float) -> int:
    """Signing timestamp (10 us ticks since 2015-01-01) of a Unix time in seconds."""
    return max(0, min(MAX_TIMESTAMP, int((unix_s - MAVLINK_SIGNING_EPOCH_UNIX_S) * TICKS_PER_S)))


def frame_signature(
    key: SigningKey, frame_through_crc: bytes, link_id: int, timestamp: int
) -> bytes:
    """The 6-byte signature of a frame (start marker through CRC) for this link id and time."""
    block = bytes((link_id,)) + timestamp.to_bytes(6, "little")
    return hashlib.sha256(key.secret + frame_through_crc + block).digest()[:6]


def _x25crc(data: bytes) -> int:
    crc = 0xFFFF
    for byte in data:
        tmp = (byte ^ crc) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = (crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)
    return crc & 0xFFFF


class Signer:
    """Signs outgoing MAVLink 2 frames on one link with strictly increasing timestamps.

    `timestamp` is the last one used. Pass the value saved by the previous run as
    `last_timestamp` so timestamps keep increasing across restarts even if the wall clock went
    back; `observe` raises it to a timestamp accepted from a peer (the C library's rule: we
    never sign behind what we have seen).
    """

    def __init__(self, key: SigningKey, link_id: int = 0, last_timestamp: int = 0) -> None:
        if not 0 <= link_id <= 255:
            raise ValueError(f"link id {link_id}: must be 0..255")
        self.key = key
        self.link_id = link_id
        self.timestamp = int(last_timestamp)

    def observe(self, timestamp: int) -> None:
        self.timestamp = max(self.timestamp, timestamp)

    def next_timestamp(self, unix_s: float) -> int:
        """The next timestamp: the wall clock's, or one past the last. It stays at the 48-bit
        maximum once there (a receiver then refuses the frames as replays; nothing raises)."""
        ts = max(self.timestamp + 1, timestamp_from_unix(unix_s))
        self.timestamp = min(ts, MAX_TIMESTAMP)
        return self.timestamp

    def sign(self, frame: bytes, crc_extra: int, unix_s: float) -> bytes:
        """`frame` (an unsigned MAVLink 2 frame) with the signed flag, its CRC redone for the new
        header, and the signature block; `crc_extra` is the message's CRC_EXTRA."""
        if len(frame) < 12 or frame[0] != _MAGIC_V2 or len(frame) != 12 + frame[1]:
            raise ValueError("not a complete unsigned MAVLink 2 frame")
        head = bytearray(frame[: 10 + frame[1]])
        head[2] |= _IFLAG_SIGNED
        crc = _x25crc(bytes(head[1:]) + bytes((crc_extra,)))
        body = bytes(head) + crc.to_bytes(2, "little")
        ts = self.next_timestamp(unix_s)
        return (
            body
            + bytes((self.link_id,))
            + ts.to_bytes(6, "little")
            + frame_signature(self.key, body, self.link_id, ts)
        )


@dataclass(frozen=True)
class Verdict:
    accepted: bool
    reason: str  # "signed", "allow-listed", "unsigned", "bad signature", "replay", ...


class Verifier:
    """Checks incoming frames (raw bytes as received, framing and CRC already checked).

    Accepted: a signed frame whose signature verifies and whose timestamp is newer than its
    stream's last (a new stream: at most one minute behind our timestamp); or a frame whose
    message id is in `allow_unsigned`, whatever its signature (as the C library's
    accept_unsigned_callback). A stream's timestamp, and ours, move only on accepted signed
    frames: a frame that fails verification changes nothing.
    """

    def __init__(
        self,
        key: SigningKey,
        allow_unsigned: Collection[int] = DEFAULT_ALLOW_UNSIGNED,
        timestamp: int = 0,
    ) -> None:
        self.key = key
        self.allow_unsigned = frozenset(allow_unsigned)
        self.timestamp = int(timestamp)
        self.streams: dict[tuple[int, int, int], int] = {}  # (link, sysid, compid) -> last

    def check(self, frame: bytes, unix_s: float) -> Verdict:
        """Verdict on one frame; `unix_s` (wall clock) sets our timestamp's lower bound."""
        self.timestamp = max(self.timestamp, timestamp_from_unix(unix_s))
        if len(frame) < 8:
            return Verdict(False, "truncated")
        v2 = frame[0] == _MAGIC_V2
        msg_id = int.from_bytes(frame[7:10], "little") if v2 else frame[5]
        allowed = msg_id in self.allow_unsigned
        if not v2 or not frame[2] & _IFLAG_SIGNED:
            return Verdict(True, "allow-listed") if allowed else Verdict(False, "unsigned")
        end = 12 + frame[1]
        if len(frame) != end + _SIGNATURE_LEN:
            return Verdict(allowed, "allow-listed" if allowed else "truncated signature")
        link_id = frame[end]
        ts = int.from_bytes(frame[end + 1 : end + 7], "little")
        expected = frame_signature(self.key, frame[:end], link_id, ts)
        if not hmac.compare_digest(expected, frame[end + 7 : end + 13]):
            return Verdict(allowed, "allow-listed" if allowed else "bad signature")
        stream = (link_id, frame[5], frame[6])
        last = self.streams.get(stream)
        if last is None:
            if ts + NEW_STREAM_LIMIT_TICKS < self.timestamp:
                return Verdict(False, "new stream too old")
            if len(self.streams) >= MAX_STREAMS:
                return Verdict(False, "too many streams")
        elif ts <= last:
            return Verdict(False, "replay")
        self.streams[stream] = ts  # only now: the signature and the timestamp both passed
        self.timestamp = max(self.timestamp, ts)
        return Verdict(True, "signed")
