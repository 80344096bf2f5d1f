"""The emulator's signing rules per autopilot (sitl_plant/link_signing.py), pure: no socket.

Sources pinned here:
- PX4 `src/modules/mavlink/mavlink_sign_control.cpp` (`unsigned_messages`: HEARTBEAT,
  RADIO_STATUS; `accept_unsigned`: everything while no key is stored; `check_for_signing`: a
  blank key disables signing).
- ArduPilot `libraries/GCS_MAVLink/GCS_Signing.cpp` (`accept_list`: RADIO_STATUS, RADIO;
  `accept_unsigned_callback`: anything on MAVLINK_COMM_0; `load_signing_key`: signing starts
  one minute past the stored timestamp; all-zero key with timestamp 0 disables signing).
"""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from flightdefs.mavlink_signing import Signer, SigningKey, Verifier, timestamp_from_unix
from sitl_plant.link_signing import EmulatorSigning

KEY = SigningKey(bytes(range(32)))
OTHER = SigningKey(bytes(range(1, 33)))
NOW_S = 1_760_000_000.0


def _wall() -> float:
    return NOW_S


def _pack(msg: mav2.MAVLink_message, key: SigningKey | None = None) -> bytes:
    packer = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
    raw = bytes(msg.pack(packer))
    return raw if key is None else Signer(key).sign(raw, msg.crc_extra, NOW_S)


HEARTBEAT = mav2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
RADIO_STATUS = mav2.MAVLink_radio_status_message(200, 190, 80, 60, 50, 0, 0)
RADIO = mav2.MAVLink_radio_message(200, 190, 80, 60, 50, 0, 0)
DISARM = mav2.MAVLink_command_long_message(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)
ADSB = mav2.MAVLink_adsb_vehicle_message(
    1, 0, 0, 0, 1000, 0, 0, 0, b"X", 0, 1, 0, 0
)  # fmt: skip

# (autopilot, message, accepted unsigned on a UDP link with a key set)
CASES = [
    ("px4", HEARTBEAT, True),
    ("px4", RADIO_STATUS, True),
    ("px4", ADSB, False),  # only on a traffic-receiver link
    ("px4", DISARM, False),
    ("ardupilot", HEARTBEAT, False),
    ("ardupilot", RADIO_STATUS, True),
    ("ardupilot", RADIO, True),
    ("ardupilot", DISARM, False),
]


@pytest.mark.parametrize(("autopilot", "msg", "accepted"), CASES)
def test_what_each_autopilot_accepts_unsigned(
    autopilot: str, msg: mav2.MAVLink_message, accepted: bool
) -> None:
    signing = EmulatorSigning(autopilot, KEY, wall_clock_unix_s=_wall)
    assert signing.accept(_pack(msg)) is accepted
    assert signing.accept(_pack(msg, OTHER)) is accepted  # wrongly signed: the same rule
    assert signing.accept(_pack(msg, KEY))  # signed with the key: always


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_without_a_key_everything_is_accepted_and_nothing_signed(autopilot: str) -> None:
    signing = EmulatorSigning(autopilot, None, wall_clock_unix_s=_wall)
    assert signing.accept(_pack(DISARM)) and signing.accept(_pack(DISARM, OTHER))
    raw = _pack(HEARTBEAT)
    assert signing.sign(raw, HEARTBEAT.crc_extra) == raw


def test_ardupilot_channel_0_accepts_unsigned_px4_has_no_such_link() -> None:
    """GCS_Signing.cpp: 'always accept channel 0, assumed to be secure channel' (USB; SITL's
    SERIAL0 on tcp:5760, which is what an emulator listening on tcpin: stands for)."""
    ardupilot = EmulatorSigning("ardupilot", KEY, secure_link=True, wall_clock_unix_s=_wall)
    assert ardupilot.accept(_pack(DISARM))
    px4 = EmulatorSigning("px4", KEY, secure_link=True, wall_clock_unix_s=_wall)
    assert not px4.accept(_pack(DISARM))


def _setup_msg(secret: bytes, initial: int, sign_with: SigningKey | None = None) -> object:
    """A decoded SETUP_SIGNING as the endpoint hands it over (msgbuf = the received frame)."""
    msg = mav2.MAVLink_setup_signing_message(1, 1, list(secret), initial)
    raw = _pack(msg, sign_with)
    parser = mav2.MAVLink(None)
    parser.robust_parsing = True
    (decoded,) = parser.parse_buffer(raw)
    return decoded


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_setup_signing_sets_the_key_and_the_downlink_is_signed_with_it(autopilot: str) -> None:
    signing = EmulatorSigning(autopilot, None, wall_clock_unix_s=_wall)
    initial = timestamp_from_unix(NOW_S)
    assert signing.handle_setup_signing(_setup_msg(KEY.secret, initial)) == "key set"
    frame = signing.sign(_pack(HEARTBEAT), HEARTBEAT.crc_extra)
    assert Verifier(KEY).check(frame, NOW_S).reason == "signed"
    ts = int.from_bytes(frame[-12:-6], "little")
    # ArduPilot load_signing_key: one minute past the stored timestamp; PX4: the timestamp
    offset = 60 * 100_000 if autopilot == "ardupilot" else 0
    assert ts == initial + offset + 1
    assert not signing.accept(_pack(DISARM)) and signing.accept(_pack(DISARM, KEY))


def test_a_blank_key_turns_signing_off() -> None:
    for autopilot in ("px4", "ardupilot"):
        signing = EmulatorSigning(autopilot, KEY, wall_clock_unix_s=_wall)
        assert signing.handle_setup_signing(_setup_msg(bytes(32), 0, KEY)) == "signing off"
        assert not signing.active and signing.accept(_pack(DISARM))
        # a zero key with a non-zero timestamp is a key (both autopilots test both fields)
        assert signing.handle_setup_signing(_setup_msg(bytes(32), 5, None)) == "key set"
        assert signing.active


def test_a_timestamp_past_48_bits_neither_raises_nor_wraps_back() -> None:
    """Found by the emulator fuzz target: SETUP_SIGNING's initial_timestamp is a uint64, the
    wire carries 48 bits; signing at the 48-bit maximum must not raise."""
    signing = EmulatorSigning("ardupilot", None, wall_clock_unix_s=_wall)
    assert signing.handle_setup_signing(_setup_msg(KEY.secret, (1 << 64) - 1)) == "key set"
    first = signing.sign(_pack(HEARTBEAT), HEARTBEAT.crc_extra)
    second = signing.sign(_pack(HEARTBEAT), HEARTBEAT.crc_extra)
    assert first[-12:-6] == second[-12:-6] == b"\xff" * 6  # held at the maximum
