"""`sitl_plant/routing.py`: where an outgoing packet goes among several UDP ground stations."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mav

from sitl_plant.routing import PEER_IDLE_WALL_S, PeerTable, packet_target_system

_VEHICLE = mav.MAVLink(None, srcSystem=1, srcComponent=1)
A, B = ("127.0.0.1", 40001), ("127.0.0.1", 40002)


def _from(sysid: int) -> bytes:
    link = mav.MAVLink(None, srcSystem=sysid, srcComponent=190)
    return bytes(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(link))


def _packet(msg: object) -> bytes:
    return bytes(msg.pack(_VEHICLE))  # type: ignore[attr-defined]


def test_targeted_packets_go_to_their_system_and_streams_to_all() -> None:
    """ArduPilot `MAVLink_routing.cpp`: a message with target_system goes where that system
    was seen; one without (HEARTBEAT, ATTITUDE) to every channel; an unknown target to all."""
    peers = PeerTable()
    peers.heard(A, _from(255), 0.0)
    peers.heard(B, _from(254), 0.1)
    ack_254 = _packet(mav.MAVLink_command_ack_message(400, 0, 0, 0, 254, 190))
    assert packet_target_system(ack_254) == 254
    assert peers.destinations(ack_254, 0.2) == [B]
    hb = _packet(mav.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))
    assert peers.destinations(hb, 0.2) == [A, B]
    unknown = _packet(mav.MAVLink_mission_count_message(7, 0, 0, 0))
    assert peers.destinations(unknown, 0.2) == [A, B]
    # MAVLink 2 trims trailing zero bytes: a target_system 0 at the end is simply absent.
    assert packet_target_system(_packet(mav.MAVLink_command_ack_message(400, 0, 0, 0, 0, 0))) == 0


def test_a_silent_peer_is_dropped_but_the_latest_one_always_kept() -> None:
    """Peers expire after PEER_IDLE_WALL_S (wall clock) of silence, except the most recent
    sender, so one client that sends once and then only listens keeps its telemetry."""
    peers = PeerTable()
    hb = _packet(mav.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))
    peers.heard(A, _from(255), 0.0)
    assert peers.destinations(hb, 10 * PEER_IDLE_WALL_S) == [A]
    peers.heard(B, _from(254), 1.0)
    assert peers.destinations(hb, 1.0 + PEER_IDLE_WALL_S) == [B]  # A silent too long
    peers.heard(A, _from(255), 100.0)  # A is back (and B, silent, is forgotten)
    assert peers.peers == [A]
