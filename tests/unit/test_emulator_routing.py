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


def _gcs_packet(sysid: int, msg: object) -> bytes:
    link = mav.MAVLink(None, srcSystem=sysid, srcComponent=190)
    return bytes(msg.pack(link))  # type: ignore[attr-defined]


def _param_value(name: str, index: int, count: int = 3) -> bytes:
    return _packet(mav.MAVLink_param_value_message(name.encode(), 1.0, 9, count, index))


def test_a_timesync_answer_goes_to_the_station_that_asked() -> None:
    """ArduPilot `libraries/GCS_MAVLink/GCS_Common.cpp` `handle_timesync` answers on the
    channel the request came in on (`mavlink_msg_timesync_send(chan, ...)`), PX4
    `mavlink_timesync.cpp` on the receiving instance; the vehicle's own request (tc1 = 0) goes
    out on every channel, and an answer nobody asked for to all."""
    peers = PeerTable()
    peers.heard(A, _from(255), 0.0)
    peers.heard(B, _from(254), 0.0)
    peers.heard(B, _gcs_packet(254, mav.MAVLink_timesync_message(0, 777)), 0.1)
    assert peers.destinations(_packet(mav.MAVLink_timesync_message(5, 777)), 0.1) == [B]
    assert peers.destinations(_packet(mav.MAVLink_timesync_message(5, 777)), 0.2) == [A, B]
    assert peers.destinations(_packet(mav.MAVLink_timesync_message(0, 778)), 0.2) == [A, B]


def test_param_reads_and_lists_go_to_the_asker_and_a_set_echo_to_all() -> None:
    """ArduPilot `libraries/GCS_MAVLink/GCS_Param.cpp` (a read's reply queued with its channel;
    a list streamed on the requesting channel; after PARAM_SET `GCS::send_parameter_value`
    to all active channels) and PX4 `src/modules/mavlink/mavlink_parameters.cpp` (`send_param`
    on the receiving instance; a set's value also from every instance's `send_untransmitted`):
    B's read and B's download reach B only, A's set reaches both."""
    peers = PeerTable()
    peers.heard(A, _from(255), 0.0)
    peers.heard(B, _from(254), 0.0)
    read = mav.MAVLink_param_request_read_message(1, 1, b"MPC_THR_HOVER", -1)
    peers.heard(B, _gcs_packet(254, read), 0.1)
    assert peers.destinations(_param_value("MPC_THR_HOVER", 1), 0.1) == [B]
    by_index = mav.MAVLink_param_request_read_message(1, 1, b"", 2)
    peers.heard(B, _gcs_packet(254, by_index), 0.1)
    assert peers.destinations(_param_value("COM_OF_LOSS_T", 2), 0.1) == [B]
    peers.heard(B, _gcs_packet(254, mav.MAVLink_param_request_list_message(1, 1)), 0.2)
    assert [peers.destinations(_param_value(n, i), 0.2) for i, n in enumerate("XYZ")] == [[B]] * 3
    assert peers.destinations(_param_value("X", 0), 0.3) == [A, B]  # the download is over
    set_msg = mav.MAVLink_param_set_message(1, 1, b"MPC_THR_HOVER", 0.4, 9)
    peers.heard(A, _gcs_packet(255, set_msg), 0.4)
    assert peers.destinations(_param_value("MPC_THR_HOVER", 1), 0.4) == [A, B]
    late = mav.MAVLink_param_request_read_message(1, 1, b"SIM_MASS_PCT", -1)
    peers.heard(B, _gcs_packet(254, late), 0.5)
    assert peers.destinations(_param_value("SIM_MASS_PCT", 0), 10.0) == [A, B]  # too late
