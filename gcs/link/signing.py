"""MAVLink 2 signing on the ground station's link (`gcs fly --signing-key FILE`).

`SigningTransport` wraps any `Transport`: every frame written is signed
(`flightdefs.mavlink_signing.Signer`, link id 0), every frame read is checked by
`flightdefs.mavlink_signing.Verifier` before the link's parser sees it; what fails is dropped and
counted by reason. The link above (gcs/link/connection.py)
is unchanged: it packs unsigned frames, and its observers (the flight log's raw channel) see
outgoing frames as packed, before the 13-byte signature block is added on the wire; incoming
frames are logged as received, signature included.

Accepted unsigned: RADIO_STATUS only (SiK radios inject it and cannot sign; the signing guide
and both autopilots accept it). An unsigned HEARTBEAT is not accepted: it would let anyone on
the link pose as the vehicle (PX4 accepts one on the vehicle side for link discovery).

Timestamps are wall-clock derived (10 us ticks since 2015-01-01 UTC, +1 per frame when two
frames fall in one tick), as the MAVLink signing guide recommends for a system with a real-time
clock; see docs/reliability.md "Signing" for why nothing is persisted.

A wrong key (or a vehicle that does not sign) would otherwise only show as "no heartbeat"
after the whole connect timeout; here, once REJECTED_HEARTBEATS_LIMIT vehicle heartbeats were
refused and no signed frame was ever accepted, `read` raises LinkError (exit 3) naming the cause.
After the first accepted frame, rejected frames are only counted: an unsigned injector must not
be able to end a flight by sending heartbeats.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Collection
from pathlib import Path
from typing import Any

from flightdefs.mavlink_ids import MAV_TYPE_GCS
from flightdefs.mavlink_signing import (
    DEFAULT_ALLOW_UNSIGNED,
    Signer,
    SigningKey,
    SigningKeyError,
    Verifier,
    load_key_file,
)
from gcs.errors import UserError
from gcs.link.transport import LinkError, Transport

REJECTED_HEARTBEATS_LIMIT = 3
"""Vehicle heartbeats refused before the first accepted frame that make `read` give up (the
vehicle sends one a second: about 3 s)."""

_MAGIC_V2 = 0xFD
_IFLAG_SIGNED = 0x01
_HEARTBEAT_ID = 0


class SigningTransport:
    """A `Transport` that signs what it writes and passes on only verified frames.

    `wall_clock_unix_s` is the wall clock (Unix seconds) the signing timestamps come from and
    the Verifier's lower bound for new streams; injected for tests."""

    def __init__(
        self,
        inner: Transport,
        key: SigningKey,
        link_id: int = 0,
        allow_unsigned: Collection[int] = DEFAULT_ALLOW_UNSIGNED,
        wall_clock_unix_s: Callable[[], float] = time.time,
    ) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink2

        self.inner = inner
        self.url = getattr(inner, "url", "")
        self.signer = Signer(key, link_id=link_id)
        self.verifier = Verifier(key, allow_unsigned=allow_unsigned)
        self._wall = wall_clock_unix_s
        self._crc_extra: dict[int, int] = {
            msg_id: cls.crc_extra for msg_id, cls in mavlink2.mavlink_map.items()
        }
        self._parser: Any = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        self._parser.robust_parsing = True
        self.rejected: Counter[str] = Counter()  # reason -> frames dropped
        self.accepted = 0
        self.accepted_signed = 0
        self.rejected_heartbeats: Counter[str] = Counter()  # reason -> vehicle heartbeats

    # ---------------------------------------------------------------- write
    def write(self, data: bytes) -> None:
        """Sign each unsigned MAVLink 2 frame in `data` (the link writes one per call)."""
        self.inner.write(self.sign_frames(data))

    def sign_frames(self, data: bytes) -> bytes:
        out = bytearray()
        pos = 0
        while pos < len(data):
            if data[pos] != _MAGIC_V2 or pos + 12 > len(data):
                raise LinkError("signing: the link wrote something that is not a MAVLink 2 frame")
            length = data[pos + 1]
            signed = bool(data[pos + 2] & _IFLAG_SIGNED)
            end = pos + 12 + length + (13 if signed else 0)
            frame = bytes(data[pos:end])
            if signed:
                out += frame  # already signed (re-emission of a recorded frame): as is
            else:
                msg_id = int.from_bytes(frame[7:10], "little")
                extra = self._crc_extra.get(msg_id)
                if extra is None:
                    raise LinkError(f"signing: unknown message id {msg_id} (no CRC_EXTRA)")
                out += self.signer.sign(frame, extra, self._wall())
            pos = end
        return bytes(out)

    # ---------------------------------------------------------------- read
    def read(self, timeout_s: float) -> bytes:
        """The accepted frames among the bytes that arrive within `timeout_s`."""
        data = self.inner.read(timeout_s)
        if not data:
            return b""
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception:  # robust mode should not raise; a hostile frame must not kill us
            self._reset_parser()
            self.rejected["unparsable"] += 1
            return b""
        out = bytearray()
        now_s = self._wall()
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                self.rejected["bad data"] += 1
                continue
            raw = bytes(msg.get_msgbuf())
            verdict = self.verifier.check(raw, now_s)
            if verdict.accepted:
                self.accepted += 1
                self.accepted_signed += verdict.reason == "signed"
                out += raw
                continue
            self.rejected[verdict.reason] += 1
            if msg.get_msgId() == _HEARTBEAT_ID and getattr(msg, "type", None) != MAV_TYPE_GCS:
                self.rejected_heartbeats[verdict.reason] += 1
                self._give_up_if_never_verified()
        return bytes(out)

    def _reset_parser(self) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink2

        self._parser = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        self._parser.robust_parsing = True

    def _give_up_if_never_verified(self) -> None:
        total = sum(self.rejected_heartbeats.values())
        if self.accepted_signed or total < REJECTED_HEARTBEATS_LIMIT:
            return
        raise LinkError(diagnosis(self.rejected_heartbeats))

    def close(self) -> None:
        self.inner.close()


def diagnosis(rejected_heartbeats: Counter[str]) -> str:
    """One line: why no vehicle heartbeat was accepted, from the reasons they were refused."""
    total = sum(rejected_heartbeats.values())
    reasons = ", ".join(f"{n} {why}" for why, n in rejected_heartbeats.most_common())
    if rejected_heartbeats.get("unsigned", 0) == total:
        hint = "the vehicle does not sign: give it the key first (docs/reliability.md, Signing)"
    else:
        hint = "check the signing key (the same key on both sides?)"
    return f"no signed heartbeat from the vehicle: {hint} ({total} heartbeats refused: {reasons})"


def explain(exc: UserError, transport: Transport, last_heartbeat: Any = None) -> UserError:
    """`exc` with the signing cause when it is the likely one: a signing link that never
    verified a frame and never heard the vehicle (a vehicle that did not adopt us: the
    emulator's ArduPilot personality accepts no wrongly signed heartbeat on a UDP link), or a
    link without a key whose vehicle signs (PX4 accepts our unsigned heartbeat, then ignores
    every command: "no COMMAND_ACK", or a parameter the preflight could not read). The error
    keeps its class (its exit code)."""
    if not isinstance(transport, SigningTransport):
        frame = bytes(last_heartbeat.get_msgbuf()) if last_heartbeat is not None else b""
        if len(frame) > 2 and frame[0] == _MAGIC_V2 and frame[2] & _IFLAG_SIGNED:
            return type(exc)(f"{exc} (the vehicle signs its messages: fly with --signing-key)")
        return exc
    if transport.accepted_signed or "no vehicle heartbeat" not in str(exc):
        return exc
    return LinkError(
        "no signed heartbeat from the vehicle: check the signing key, and that the vehicle "
        f"has it ({exc}; {sum(transport.rejected.values())} frames refused)"
    )


def load_signing_key(path: str | Path) -> SigningKey:
    """`--signing-key FILE` (format and 0600 rule: flightdefs.mavlink_signing.load_key_file);
    UserError (exit 2) with one line naming the file, never the key, when it cannot be used."""
    try:
        return load_key_file(path)
    except SigningKeyError as exc:
        raise UserError(f"--signing-key {exc}") from None


def open_signed(inner: Transport, key: SigningKey | None) -> Transport:
    """`inner` itself without a key, else wrapped in a `SigningTransport`."""
    return inner if key is None else SigningTransport(inner, key)
