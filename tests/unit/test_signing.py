"""MAVLink 2 signing (flightdefs.mavlink_signing): interoperable with pymavlink, our acceptance rule
(the C library's: signature first, then the stream's timestamp, recorded only after both), replay
protection, key files. The far-future forgery test shows pymavlink's rule next to ours."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common

from flightdefs.mavlink_signing import (
    NEW_STREAM_LIMIT_TICKS,
    Signer,
    SigningKey,
    SigningKeyError,
    Verifier,
    load_key_file,
    parse_key_text,
    timestamp_from_unix,
)

KEY = SigningKey(bytes(range(32)))
NOW_S = 1_750_000_000.0  # a wall-clock instant (Unix seconds)
HB = common.MAVLink_heartbeat_message
CRC_EXTRA_HEARTBEAT = HB.crc_extra


def _unsigned_heartbeat(sysid: int = 1, compid: int = 1, seq: int = 0) -> bytes:
    mav = common.MAVLink(None, sysid, compid)
    mav.seq = seq
    return bytes(HB(2, 12, 0, 0, 4, 3).pack(mav))


def _signed(signer: Signer, unix_s: float = NOW_S, sysid: int = 1, seq: int = 0) -> bytes:
    return signer.sign(_unsigned_heartbeat(sysid, seq=seq), CRC_EXTRA_HEARTBEAT, unix_s)


def _pymavlink_receiver(key: SigningKey) -> common.MAVLink:
    mav = common.MAVLink(None, 255, 190)
    mav.robust_parsing = True
    mav.signing.secret_key = key.secret
    return mav


def _accepted_by_pymavlink(mav: common.MAVLink, frame: bytes) -> bool:
    msgs = mav.parse_buffer(frame) or []
    return any(m.get_type() == "HEARTBEAT" for m in msgs)


def test_our_signatures_verify_in_pymavlink_and_theirs_in_ours() -> None:
    signer = Signer(KEY, link_id=3)
    assert _accepted_by_pymavlink(_pymavlink_receiver(KEY), _signed(signer))
    sender = common.MAVLink(None, 1, 1)
    sender.signing.secret_key = KEY.secret
    sender.signing.sign_outgoing = True
    sender.signing.link_id = 7
    sender.signing.timestamp = timestamp_from_unix(NOW_S)
    theirs = bytes(HB(2, 12, 0, 0, 4, 3).pack(sender))
    assert Verifier(KEY).check(theirs, NOW_S).reason == "signed"


def test_unsigned_wrong_key_and_tampered_frames_are_rejected() -> None:
    verifier = Verifier(KEY)
    assert verifier.check(_unsigned_heartbeat(), NOW_S).reason == "unsigned"
    other = Signer(SigningKey(b"\x01" * 32))
    assert verifier.check(_signed(other), NOW_S).reason == "bad signature"
    frame = bytearray(_signed(Signer(KEY)))
    frame[10] ^= 0x01  # one payload bit
    assert verifier.check(bytes(frame), NOW_S).reason == "bad signature"
    assert not verifier.streams  # nothing that failed changed any state


def test_allow_listed_ids_pass_unsigned() -> None:
    mav = common.MAVLink(None, 51, 68)  # a SiK radio's ids
    radio = bytes(common.MAVLink_radio_status_message(200, 190, 80, 60, 50, 0, 0).pack(mav))
    verifier = Verifier(KEY)
    assert verifier.check(radio, NOW_S).accepted
    assert not Verifier(KEY, allow_unsigned=()).check(radio, NOW_S).accepted


def test_replays_and_old_timestamps_are_rejected() -> None:
    signer = Signer(KEY)
    verifier = Verifier(KEY)
    first = _signed(signer)
    assert verifier.check(first, NOW_S).accepted
    assert verifier.check(first, NOW_S).reason == "replay"
    second = _signed(signer, seq=1)
    older = Signer(KEY, last_timestamp=0)  # a stale sender on the same stream
    stale = older.sign(_unsigned_heartbeat(seq=2), CRC_EXTRA_HEARTBEAT, NOW_S - 10)
    assert verifier.check(second, NOW_S).accepted
    assert verifier.check(stale, NOW_S).reason == "replay"


def test_a_new_stream_may_be_at_most_a_minute_behind() -> None:
    verifier = Verifier(KEY)
    late = Signer(KEY, link_id=1).sign(_unsigned_heartbeat(), CRC_EXTRA_HEARTBEAT, NOW_S - 61)
    assert verifier.check(late, NOW_S).reason == "new stream too old"
    ok = Signer(KEY, link_id=2).sign(_unsigned_heartbeat(), CRC_EXTRA_HEARTBEAT, NOW_S - 59)
    assert verifier.check(ok, NOW_S).accepted
    assert NEW_STREAM_LIMIT_TICKS == 60 * 100_000


def test_one_forged_far_future_frame_blocks_pymavlink_but_not_us() -> None:
    """pymavlink's check_signature stores the stream timestamp before comparing signatures."""
    signer = Signer(KEY, link_id=0)
    genuine_1 = _signed(signer, NOW_S, seq=0)
    forged = bytearray(_signed(Signer(KEY, link_id=0), NOW_S, seq=1))
    end = 12 + forged[1]
    forged[end + 1 : end + 7] = ((1 << 48) - 2).to_bytes(6, "little")  # far future, same stream
    genuine_2 = _signed(signer, NOW_S + 0.02, seq=2)

    theirs = _pymavlink_receiver(KEY)
    ours = Verifier(KEY)
    assert _accepted_by_pymavlink(theirs, genuine_1) and ours.check(genuine_1, NOW_S).accepted
    assert not _accepted_by_pymavlink(theirs, bytes(forged))
    assert ours.check(bytes(forged), NOW_S).reason == "bad signature"
    assert not _accepted_by_pymavlink(theirs, genuine_2)  # pymavlink: blocked for good
    assert ours.check(genuine_2, NOW_S).accepted  # ours: the forgery changed nothing


def test_signer_timestamps_increase_across_clock_steps_and_restarts() -> None:
    signer = Signer(KEY)
    a = signer.next_timestamp(NOW_S)
    b = signer.next_timestamp(NOW_S - 3600)  # the wall clock stepped back an hour
    assert b == a + 1
    restarted = Signer(KEY, last_timestamp=signer.timestamp)  # the caller saved it
    assert restarted.next_timestamp(NOW_S - 7200) > b
    restarted.observe(b + 10_000)  # a peer is ahead: never sign behind it
    assert restarted.next_timestamp(NOW_S) == b + 10_001


def test_key_text_hex_or_passphrase() -> None:
    assert parse_key_text("00" * 32 + "\n").secret == bytes(32)
    phrase = "correct horse battery"
    assert (
        parse_key_text(f"# comment\n{phrase}\n").secret == hashlib.sha256(phrase.encode()).digest()
    )
    with pytest.raises(SigningKeyError, match="at least 8"):
        parse_key_text("short")
    with pytest.raises(SigningKeyError, match="one line"):
        parse_key_text("one passphrase\nand another")


def test_key_files_must_be_private_and_are_never_shown(tmp_path: Path) -> None:
    secret_text = "a1" * 32
    path = tmp_path / "key"
    path.write_text(secret_text + "\n")
    os.chmod(path, 0o644)
    with pytest.raises(SigningKeyError, match=r"permissions 0644.*chmod 600") as info:
        load_key_file(path)
    assert secret_text not in str(info.value)
    os.chmod(path, 0o600)
    key = load_key_file(path)
    assert key.secret == bytes.fromhex(secret_text)
    shown = f"{key} {key!r} {[key]}"
    assert secret_text not in shown and key.secret.hex() not in shown and key.fingerprint in shown
    for bad, says in (
        (tmp_path, "not a regular file"),
        (Path("/dev/zero"), "not a regular file"),
        (tmp_path / "missing", "cannot open"),
    ):
        with pytest.raises(SigningKeyError, match=says):
            load_key_file(bad)
    big = tmp_path / "big"
    big.write_text("x" * 5000)
    os.chmod(big, 0o600)
    with pytest.raises(SigningKeyError, match="larger than"):
        load_key_file(big)
