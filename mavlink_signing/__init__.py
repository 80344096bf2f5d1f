"""MAVLink 2 message signing: keys, signing outgoing frames, verifying incoming ones.

Shared by the ground station and the emulator (both get `--signing-key FILE`), so it lives
below both packages and imports neither. Pure except `load_key_file`: no clock (times are
passed in, Unix seconds on the caller's wall clock), no sockets, explicit state.

The rule this module implements is the MAVLink C library's (`mavlink_signature_check` in the
generated `mavlink_helpers.h`, which PX4 and ArduPilot run): a signed frame is accepted only if
its signature verifies, then only if its timestamp is newer than the last one accepted on its
stream (link id, system id, component id), or, for a stream not seen yet, not more than one
minute behind our own timestamp. The stream's timestamp is recorded only after both checks
pass. pymavlink (`MAVLink.check_signature`) records it *before* comparing the signature, so a
single forged frame with a far-future timestamp makes it reject every genuine frame of that
stream afterwards; `Verifier` does not (tests/unit/test_signing.py shows both).
"""

from mavlink_signing.signing import (
    DEFAULT_ALLOW_UNSIGNED,
    MAVLINK_SIGNING_EPOCH_UNIX_S,
    NEW_STREAM_LIMIT_TICKS,
    Signer,
    SigningKey,
    SigningKeyError,
    Verdict,
    Verifier,
    frame_signature,
    load_key_file,
    parse_key_text,
    timestamp_from_unix,
)

__all__ = [
    "DEFAULT_ALLOW_UNSIGNED",
    "MAVLINK_SIGNING_EPOCH_UNIX_S",
    "NEW_STREAM_LIMIT_TICKS",
    "Signer",
    "SigningKey",
    "SigningKeyError",
    "Verdict",
    "Verifier",
    "frame_signature",
    "load_key_file",
    "parse_key_text",
    "timestamp_from_unix",
]
