"""MAVLink 2 signing on the emulator's link, as each autopilot does it.

Both autopilots run the MAVLink C library's check (`mavlink_signature_check`), which
`flightdefs.mavlink_signing.Verifier` implements; what differs is what they accept without a valid
signature and how a key arrives. Read in the autopilots' sources:

- PX4, `src/modules/mavlink/mavlink_sign_control.cpp` (the version with a CRC'd key record):
  no key stored -> signing off, everything accepted, nothing signed. With a key: outgoing
  frames signed; unsigned (or wrongly signed) frames accepted only for HEARTBEAT and
  RADIO_STATUS (ADSB_VEHICLE and COLLISION too, but only on a link configured for a traffic
  receiver: the emulator's link is not one). Earlier versions listed RADIO_STATUS,
  ADSB_VEHICLE, COLLISION and had a MAV_SIGN_CFG mode (optional / non-USB / always); the
  current one is modelled. SETUP_SIGNING is handled after the parser's signature check, so
  with a key it must be signed with that key; without one, anyone may set it. A blank key
  (32 zero bytes and timestamp 0) turns signing off, and with a key active only if signed.
- ArduPilot, `libraries/GCS_MAVLink/GCS_Signing.cpp`: no key -> everything accepted. With a
  key, `accept_unsigned_callback` accepts any frame on channel 0 (USB, "assumed to be a secure
  channel"; in SITL, SERIAL0 = tcp:5760) and elsewhere only RADIO_STATUS and RADIO (166).
  `handle_setup_signing` stores the key from any SETUP_SIGNING that got through that check
  (so on a UDP telemetry link it must be signed once a key is set) and `load_signing_key`
  starts signing one minute past the stored timestamp; an all-zero key with timestamp 0
  turns signing off. The emulator's link is ArduPilot's channel 0 when it listens on tcpin:
  (as SITL's 5760), otherwise a telemetry channel (udpin:/udpout:).

The key lives only in memory (a restarted emulator starts with the `--signing-key` it was
given, or none): like a SITL with its parameter storage wiped. Outgoing timestamps are the wall
clock's (10 us ticks since 2015), strictly increasing, or the SETUP_SIGNING initial timestamp
if later; incoming ones are checked against the wall clock (`wall_clock_unix_s`), not the
vehicle clock, which in lockstep is not time at all.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from flightdefs.mavlink_signing import (
    MAX_TIMESTAMP,
    NEW_STREAM_LIMIT_TICKS,
    Signer,
    SigningKey,
    Verifier,
)

HEARTBEAT = 0
RADIO_STATUS = 109
RADIO = 166  # ardupilotmega dialect
SETUP_SIGNING = 256
_IFLAG_SIGNED = 0x01


@dataclass(frozen=True)
class SigningRules:
    """One autopilot's acceptance rules (see the module docstring for the sources)."""

    allow_unsigned: frozenset[int]
    secure_link_accepts_all: bool  # ArduPilot: channel 0 accepts anything
    start_offset_ticks: int  # added to the SETUP_SIGNING initial timestamp (ArduPilot: 1 min)


RULES: dict[str, SigningRules] = {
    "px4": SigningRules(frozenset({HEARTBEAT, RADIO_STATUS}), False, 0),
    "ardupilot": SigningRules(frozenset({RADIO_STATUS, RADIO}), True, NEW_STREAM_LIMIT_TICKS),
}


class EmulatorSigning:
    """The signing state of the emulator's one link: key (or none), verifier, signer, counts.

    `secure_link`: the link is ArduPilot's channel 0 (ignored for PX4). `link_id` goes into our
    signatures (PX4: the mavlink instance, ArduPilot: the channel number)."""

    def __init__(
        self,
        autopilot: str,
        key: SigningKey | None,
        secure_link: bool = False,
        wall_clock_unix_s: Callable[[], float] = time.time,
    ) -> None:
        self.autopilot = autopilot
        self.rules = RULES[autopilot]
        self.secure_link = secure_link and self.rules.secure_link_accepts_all
        self.link_id = 0 if (autopilot == "px4" or self.secure_link) else 1
        self._wall = wall_clock_unix_s
        self.signer: Signer | None = None
        self.verifier: Verifier | None = None
        self.rejected: Counter[str] = Counter()  # reason -> frames dropped
        self.key_changes = 0
        self.verified = 0  # frames whose signature verified (a udpin peer is adopted on one)
        if key is not None:
            self._activate(key, 0)

    @property
    def active(self) -> bool:
        return self.signer is not None

    @property
    def key_fingerprint(self) -> str | None:
        return None if self.signer is None else self.signer.key.fingerprint

    def _activate(self, key: SigningKey, initial_timestamp: int) -> None:
        self.signer = Signer(key, self.link_id, last_timestamp=initial_timestamp)
        self.verifier = Verifier(
            key, allow_unsigned=self.rules.allow_unsigned, timestamp=initial_timestamp
        )

    def accept(self, frame: bytes) -> bool:
        """Whether a received frame (framing and CRC already checked) reaches the vehicle."""
        if self.verifier is None:
            return True
        verdict = self.verifier.check(frame, self._wall())
        if verdict.reason == "signed":
            self.verified += 1
            return True
        if verdict.accepted or self.secure_link:
            return True
        self.rejected[verdict.reason] += 1
        return False

    def handle_setup_signing(self, msg: Any) -> str:
        """Apply an accepted SETUP_SIGNING as the autopilot does; returns what happened
        ("key set", "signing off", "refused: ...")."""
        secret = bytes(msg.secret_key)
        blank = int(msg.initial_timestamp) == 0 and not any(secret)
        initial = int(msg.initial_timestamp) & MAX_TIMESTAMP  # the 48 bits a frame carries
        if blank:
            frame = bytes(msg.get_msgbuf())
            signed = len(frame) > 2 and frame[0] == 0xFD and bool(frame[2] & _IFLAG_SIGNED)
            if self.autopilot == "px4" and self.active and not signed:
                return "refused: a blank key must come signed"  # PX4 BLANK_KEY_REJECTED
            self.disable()
            self.key_changes += 1
            return "signing off"
        if len(secret) != 32:
            return "refused: the key is not 32 bytes"
        start = min(initial + self.rules.start_offset_ticks, MAX_TIMESTAMP)
        self._activate(SigningKey(secret), start)
        self.key_changes += 1
        return "key set"

    def disable(self) -> None:
        """Forget the key (signing off), as a blank-key SETUP_SIGNING would."""
        self.signer = None
        self.verifier = None

    def sign(self, packet: bytes, crc_extra: int) -> bytes:
        """`packet` signed (signing on), else unchanged."""
        if self.signer is None or not packet or packet[0] != 0xFD:
            return packet
        return self.signer.sign(packet, crc_extra, self._wall())
