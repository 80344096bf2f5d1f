"""MAVLink 2 signing over real loopback sockets: the emulator (in-process, its real UDP/TCP
endpoint) against pymavlink clients and the ground station's `SigningTransport`.

What each autopilot accepts unsigned and how SETUP_SIGNING sets a key are pinned in
tests/unit/test_emulator_signing_rules.py (PX4 mavlink_sign_control.cpp, ArduPilot
GCS_Signing.cpp); here: the wiring, SETUP_SIGNING sent by pymavlink, the far-future forgery,
replays and restarts.
"""

from __future__ import annotations

import contextlib
import os
import socket
import time
from collections.abc import Iterator
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav2

from flightdefs.mavlink_signing import Signer, SigningKey, timestamp_from_unix
from gcs.link import LinkError, MavlinkLink, UdpTransport
from gcs.link.signing import SigningTransport
from sitl_plant.endpoint import LENIENT_SETTINGS, Emulator, EmulatorConfig

KEY = SigningKey(bytes.fromhex("5a" * 32))
OTHER = SigningKey(bytes.fromhex("a5" * 32))
MAV_CMD_REQUEST_MESSAGE = 512
AUTOPILOT_VERSION = 148


@contextlib.contextmanager
def emulator(
    autopilot: str = "px4", key: SigningKey | None = KEY, listen: str = "udpin:127.0.0.1:0"
) -> Iterator[tuple[Emulator, int]]:
    emu = Emulator(
        EmulatorConfig(listen=listen, autopilot=autopilot, **LENIENT_SETTINGS), signing_key=key
    )
    url = emu.start()
    try:
        yield emu, int(url.rpartition(":")[2])
    finally:
        emu.stop()


def client(port: int, key: SigningKey | None, scheme: str = "udpout", link_id: int = 0) -> Any:
    """A pymavlink GCS (MAVLink 2: mavutil picks the wire version from MAVLINK20)."""
    os.environ["MAVLINK20"] = "1"
    mavutil.set_dialect("ardupilotmega")
    conn = mavutil.mavlink_connection(
        f"{scheme}:127.0.0.1:{port}", source_system=255, source_component=190
    )
    if key is not None:
        conn.setup_signing(key.secret, sign_outgoing=True, link_id=link_id)
    return conn


def request_acked(conn: Any, timeout_s: float = 2.0) -> bool:
    """A REQUEST_MESSAGE (AUTOPILOT_VERSION) and whether its COMMAND_ACK came back."""
    conn.mav.heartbeat_send(6, 8, 0, 0, 4)
    conn.mav.command_long_send(1, 1, MAV_CMD_REQUEST_MESSAGE, 0, AUTOPILOT_VERSION,
                               0, 0, 0, 0, 0, 0)  # fmt: skip
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
        if msg is not None and msg.command == MAV_CMD_REQUEST_MESSAGE:
            return True
    return False


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_signed_commands_act_unsigned_ones_do_not(autopilot: str) -> None:
    with emulator(autopilot) as (emu, port):
        signed = client(port, KEY)
        unsigned = client(port, None)
        wrong = client(port, OTHER, link_id=1)
        try:
            assert request_acked(signed)
            assert not request_acked(unsigned, 1.0)
            assert not request_acked(wrong, 1.0)
            # each sent a heartbeat and a command; PX4 takes any heartbeat (its allow-list)
            refused_each = 1 if autopilot == "px4" else 2
            assert emu.signing.rejected == {"unsigned": refused_each, "bad signature": refused_each}
            # the refused senders did not take the downlink over: the signed client is served
            assert request_acked(signed)
            hb = signed.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
            assert hb is not None  # pymavlink with the key accepts only verified frames
        finally:
            for c in (signed, unsigned, wrong):
                c.close()


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_setup_signing_from_pymavlink_on_a_udp_link(autopilot: str) -> None:
    """No key yet: SETUP_SIGNING (unsigned) sets it, as both autopilots do. With a key set, on
    a UDP link an unsigned SETUP_SIGNING is refused (it is not on either allow-list); one signed
    with the current key changes it."""
    with emulator(autopilot, key=None) as (emu, port):
        setter = client(port, None)
        try:
            assert request_acked(setter)  # no key: unsigned is fine
            setter.mav.setup_signing_send(1, 1, list(KEY.secret), timestamp_from_unix(time.time()))
            _wait(lambda: emu.signing.active)
            assert emu.signing.key_fingerprint == KEY.fingerprint
            assert not request_acked(setter, 1.0)  # unsigned is refused from now on
            setter.mav.setup_signing_send(1, 1, list(OTHER.secret), 1)  # unsigned: refused
            signed = client(port, KEY)
            try:
                assert request_acked(signed)
                assert emu.signing.key_fingerprint == KEY.fingerprint
                signed.mav.setup_signing_send(1, 1, list(OTHER.secret), 1)  # signed: accepted
                _wait(lambda: emu.signing.key_fingerprint == OTHER.fingerprint)
            finally:
                signed.close()
        finally:
            setter.close()


def test_ardupilot_takes_an_unsigned_setup_signing_on_channel_0() -> None:
    """GCS_Signing.cpp accepts anything on MAVLINK_COMM_0 (USB; SITL's tcp:5760 SERIAL0, which
    the emulator listening on tcpin: stands for): the key can be replaced there unsigned."""
    with emulator("ardupilot", listen="tcpin:127.0.0.1:0") as (emu, port):
        conn = client(port, None, scheme="tcp")
        try:
            assert request_acked(conn)  # unsigned, but on channel 0
            conn.mav.setup_signing_send(1, 1, list(OTHER.secret), 1)
            _wait(lambda: emu.signing.key_fingerprint == OTHER.fingerprint)
        finally:
            conn.close()


def _wait(cond: Any, timeout_s: float = 3.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, "condition not reached"
        time.sleep(0.01)


def _signed_request(signer: Signer, seq: int, unix_s: float) -> bytes:
    packer = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
    packer.seq = seq
    msg = mav2.MAVLink_command_long_message(1, 1, MAV_CMD_REQUEST_MESSAGE, 0, AUTOPILOT_VERSION,
                                            0, 0, 0, 0, 0, 0)  # fmt: skip
    return signer.sign(bytes(msg.pack(packer)), msg.crc_extra, unix_s)


def _acks(sock: socket.socket, wait_s: float) -> int:
    """COMMAND_ACKs for REQUEST_MESSAGE read from `sock` within `wait_s` (wall)."""
    parser = mav2.MAVLink(None)
    parser.robust_parsing = True
    n = 0
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        sock.settimeout(max(0.01, deadline - time.monotonic()))
        try:
            data = sock.recv(65536)
        except TimeoutError:
            break
        for m in parser.parse_buffer(data) or []:
            n += m.get_type() == "COMMAND_ACK" and m.command == MAV_CMD_REQUEST_MESSAGE
    return n


def test_a_far_future_forgery_blocks_pymavlink_but_not_the_emulator() -> None:
    """One frame with a valid-looking header, a far-future timestamp and a bad signature on the
    GCS's stream, between two genuine commands. pymavlink (`MAVLink.check_signature` stores the
    stream's timestamp before comparing signatures) then refuses the second genuine command;
    the emulator (flightdefs.mavlink_signing.Verifier) acts on it."""
    now = time.time()
    signer = Signer(KEY)
    genuine_1 = _signed_request(signer, 0, now)
    forged = bytearray(_signed_request(Signer(KEY), 1, now))
    end = 12 + forged[1]
    forged[end + 1 : end + 7] = ((1 << 48) - 2).to_bytes(6, "little")
    genuine_2 = _signed_request(signer, 2, now + 0.01)

    theirs = mav2.MAVLink(None)
    theirs.robust_parsing = True
    theirs.signing.secret_key = KEY.secret
    got = [theirs.parse_buffer(f) or [] for f in (genuine_1, bytes(forged), genuine_2)]
    parsed = [[m.get_type() for m in msgs] for msgs in got]
    assert parsed[0] == ["COMMAND_LONG"]
    assert "COMMAND_LONG" not in parsed[1] and "COMMAND_LONG" not in parsed[2]  # blocked

    with emulator("px4") as (emu, port), socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.connect(("127.0.0.1", port))
        s.send(genuine_1)
        assert _acks(s, 1.0) == 1
        s.send(bytes(forged))
        s.send(genuine_2)
        assert _acks(s, 1.0) == 1  # the genuine command after the forgery still acts
        assert emu.signing.rejected == {"bad signature": 1}


def test_a_replayed_command_is_refused() -> None:
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    with emulator("ardupilot") as (emu, port), udp as s:
        s.connect(("127.0.0.1", port))
        frame = _signed_request(Signer(KEY), 0, time.time())
        s.send(frame)
        assert _acks(s, 1.0) == 1
        s.send(frame)
        assert _acks(s, 0.5) == 0
        assert emu.signing.rejected["replay"] == 1


def test_timestamps_increase_across_a_gcs_restart_and_a_vehicle_restart(
    free_udp_port: int,
) -> None:
    """Both sides derive timestamps from the wall clock, so a restarted side signs past what
    its peer recorded for it: nothing restarted is taken for a replay."""
    listen = f"udpin:127.0.0.1:{free_udp_port}"
    with emulator("px4", listen=listen) as (emu, port):
        last = 0
        for _ in range(2):  # the same GCS stream (link 0, 255/190), restarted
            gcs = SigningTransport(UdpTransport("udpout", "127.0.0.1", port), KEY)
            link = MavlinkLink(gcs)
            try:
                link.wait_heartbeat(3.0)
                assert gcs.signer.timestamp > last
                assert link.command_long(MAV_CMD_REQUEST_MESSAGE, [AUTOPILOT_VERSION]).accepted
                last = gcs.signer.timestamp
            finally:
                link.close()
        assert emu.signing.rejected["replay"] == 0
    gcs = SigningTransport(UdpTransport("udpout", "127.0.0.1", port), KEY)
    link = MavlinkLink(gcs)
    try:
        for _ in range(2):  # the vehicle restarted on the same port, the GCS kept running
            with emulator("px4", listen=listen):
                seen = gcs.accepted_signed
                link.wait_heartbeat(3.0)
                assert link.command_long(MAV_CMD_REQUEST_MESSAGE, [AUTOPILOT_VERSION]).accepted
                assert gcs.accepted_signed > seen
        assert gcs.rejected["replay"] == 0
    finally:
        link.close()


@pytest.mark.parametrize(("key", "says"), [(None, "the vehicle does not sign"),
                                            (OTHER, "check the signing key")])  # fmt: skip
def test_the_gcs_says_why_no_signed_heartbeat_came(key: SigningKey | None, says: str) -> None:
    with emulator("px4", key=key) as (_, port):
        link = MavlinkLink(SigningTransport(UdpTransport("udpout", "127.0.0.1", port), KEY))
        try:
            with pytest.raises(LinkError, match=f"no signed heartbeat from the vehicle: {says}"):
                link.wait_heartbeat(10.0)
        finally:
            link.close()
