"""Several ground stations on one `sitl-plant` UDP endpoint, at once, in lockstep (issue 13).

GCS A (sysid 255) arms and flies on attitude setpoints (each one a lockstep tick); GCS B
(sysid 254, e.g. MAVProxy watching) on the same `udpin` port sees the heartbeats and the
telemetry streams while A flies, and runs its own command and mission exchanges. Replies with
a target (COMMAND_ACK, MISSION_COUNT, MISSION_ACK) go only to the station that asked, streams
to both, as ArduPilot routes (`libraries/GCS_MAVLink/MAVLink_routing.cpp`: a targeted message
only on the channels where the target system was seen; PX4 `mavlink_main.cpp`
`forward_message` likewise); see `sitl_plant/routing.py`.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import common as mav

from sitl_plant.endpoint import LENIENT_SETTINGS, Emulator, EmulatorConfig
from sitl_plant.testing import PlantClient

pytestmark = pytest.mark.integration


@pytest.fixture(params=["px4", "ardupilot"])
def two_gcs(request: pytest.FixtureRequest) -> Iterator[tuple[Emulator, PlantClient, PlantClient]]:
    em = Emulator(
        EmulatorConfig(
            listen="udpin:127.0.0.1:0", autopilot=request.param, lockstep=True,
            lockstep_rate_hz=100, **LENIENT_SETTINGS,
        )
    )  # fmt: skip
    url = em.start()
    a = PlantClient(url, source_system=255)
    b = PlantClient(url, source_system=254)
    try:
        for gcs in (a, b):  # each station announces itself (its first datagram)
            gcs.heartbeat()
            assert gcs.recv("HEARTBEAT") is not None
        yield em, a, b
    finally:
        a.close()
        b.close()
        em.stop()


def _targets(gcs: PlantClient, msg_type: str) -> set[int]:
    return {m.target_system for m in gcs.received if m.get_type() == msg_type}


def test_second_station_watches_while_the_first_flies(
    two_gcs: tuple[Emulator, PlantClient, PlantClient],
) -> None:
    em, a, b = two_gcs
    ardupilot = em.config.autopilot == "ardupilot"
    # One ATTITUDE per lockstep tick (100 Hz): A waits for each step's before the next setpoint.
    assert a.set_interval(mav.MAVLINK_MSG_ID_ATTITUDE, 100.0).result == mav.MAV_RESULT_ACCEPTED
    if ardupilot:
        assert a.command(mav.MAV_CMD_DO_SET_MODE, 1, 4).result == mav.MAV_RESULT_ACCEPTED  # GUIDED
    else:
        a.attitude_target(thrust=0.0)  # an offboard setpoint first, then OFFBOARD (main 6)
        assert a.command(mav.MAV_CMD_DO_SET_MODE, 1, 6).result == mav.MAV_RESULT_ACCEPTED
    assert a.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mav.MAV_RESULT_ACCEPTED
    b.drain()
    # B asks for the fence list and a message interval while A is mid-flight.
    b.mav.mission_request_list_send(1, 1, mav.MAV_MISSION_TYPE_FENCE)
    assert b.recv("MISSION_COUNT") is not None
    assert b.set_interval(mav.MAVLINK_MSG_ID_SYS_STATUS, 5.0).result == mav.MAV_RESULT_ACCEPTED
    last_ms = 0
    for _ in range(150):  # 1.5 s of vehicle time, one tick per setpoint
        a.attitude_target(thrust=0.7)
        att = a.recv("ATTITUDE", 2.0, condition=lambda m, t=last_ms: m.time_boot_ms > t)
        assert att is not None, "no ATTITUDE for the step"
        last_ms = att.time_boot_ms
        b.drain()  # B reads as it goes, as a watching GCS does
    assert em.sim.truth.pos_ned_m[2] < -0.3  # A really flew
    a.drain()
    b.recv("SYS_STATUS", 2.0)
    b.drain()
    # A's setpoint ticks moved time; B saw the same streams: every step's ATTITUDE, the armed
    # heartbeat (1 Hz) and the SYS_STATUS it asked for itself.
    b_att = [m.time_boot_ms for m in b.received if m.get_type() == "ATTITUDE"]
    a_att = [m.time_boot_ms for m in a.received if m.get_type() == "ATTITUDE"]
    assert len(b_att) >= 150 and set(a_att) <= set(b_att)
    armed = mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert [m for m in b.received if m.get_type() == "HEARTBEAT" and m.base_mode & armed]
    assert [m for m in b.received if m.get_type() == "SYS_STATUS"]
    # Targeted replies reached only their requester.
    assert _targets(a, "COMMAND_ACK") == {255}
    assert _targets(b, "COMMAND_ACK") == {254}
    assert not [m for m in a.received if m.get_type() == "MISSION_COUNT"]
    assert _targets(b, "MISSION_COUNT") == {254}
    assert em.stats.handler_errors == 0


def test_mission_upload_from_one_station_is_acknowledged_to_it_only(
    two_gcs: tuple[Emulator, PlantClient, PlantClient],
) -> None:
    """A uploads two rally points with pymavlink; B, asking for the list during the upload, is
    DENIED (ArduPilot `MissionItemProtocol.cpp`; PX4 refuses a second transfer as busy); after
    it B downloads what A stored."""
    em, a, b = two_gcs
    rally = mav.MAV_MISSION_TYPE_RALLY
    # ArduPilot asks with the legacy MISSION_REQUEST (MissionItemProtocol.cpp), PX4 with _INT
    asked_with = "MISSION_REQUEST" if em.config.autopilot == "ardupilot" else "MISSION_REQUEST_INT"
    a.mav.mission_count_send(1, 1, 2, rally)
    req = a.recv(asked_with)
    assert req is not None and req.seq == 0 and req.target_system == 255
    b.mav.mission_request_list_send(1, 1, rally)
    denied = b.recv("MISSION_ACK")
    assert denied is not None and denied.type == mav.MAV_MISSION_DENIED
    for seq in range(2):
        a.mav.mission_item_int_send(
            1, 1, seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_NAV_RALLY_POINT,
            0, 1, 0, 0, 0, 0, 473977420 + seq, 85455940, 15.0, rally,
        )  # fmt: skip
        if seq == 0:
            assert a.recv(asked_with, condition=lambda m: m.seq == 1) is not None
    ack = a.recv("MISSION_ACK")
    assert ack is not None and ack.type == mav.MAV_MISSION_ACCEPTED and ack.mission_type == rally
    b.mav.mission_request_list_send(1, 1, rally)
    count = b.recv("MISSION_COUNT")
    assert count is not None and count.count == 2 and count.target_system == 254
    b.drain()
    assert not [m for m in b.received if m.get_type() == asked_with]
    assert _targets(b, "MISSION_ACK") == {254}
    a.drain()
    assert _targets(a, "MISSION_ACK") == {255}
    assert not [m for m in a.received if m.get_type() == "MISSION_COUNT"]


def test_timesync_and_param_replies_go_where_the_autopilots_send_them(
    two_gcs: tuple[Emulator, PlantClient, PlantClient],
) -> None:
    """Untargeted replies (sitl_plant/routing.py): B's TIMESYNC answer and B's PARAM_VALUE
    for a read reach B only (ArduPilot `GCS_Common.cpp` `handle_timesync` and `GCS_Param.cpp`
    answer on the asking channel; PX4 `mavlink_timesync.cpp`, `mavlink_parameters.cpp` on the
    receiving instance); the PARAM_VALUE after A's PARAM_SET reaches both (ArduPilot
    `GCS::send_parameter_value` to all active channels; PX4 `send_untransmitted` on every
    instance)."""
    em, a, b = two_gcs
    name = "MPC_THR_HOVER" if em.config.autopilot == "px4" else "MOT_THST_HOVER"
    b.tick()  # vehicle time past 0 (the lenient clock starts there): an answer has tc1 > 0
    b.mav.timesync_send(0, 123456789)
    assert b.recv("TIMESYNC", condition=lambda m: m.ts1 == 123456789 and m.tc1 != 0)
    b.mav.param_request_read_send(1, 1, name.encode(), -1)
    assert b.recv("PARAM_VALUE") is not None
    b.heartbeat()  # a datagram of B's after the read: its answer went out before
    assert b.recv("HEARTBEAT") is not None
    a.drain()
    assert not [m for m in a.received if m.get_type() == "PARAM_VALUE"]
    assert not [m for m in a.received if m.get_type() == "TIMESYNC" and m.ts1 == 123456789]
    value = 0.45
    a.mav.param_set_send(1, 1, name.encode(), value, mav.MAV_PARAM_TYPE_REAL32)
    for gcs in (a, b):
        echo = gcs.recv("PARAM_VALUE", condition=lambda m: abs(m.param_value - value) < 1e-6)
        assert echo is not None
