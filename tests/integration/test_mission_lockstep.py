"""A mission upload from a ground station that does not tick a lockstep emulator (QGroundControl,
MAVProxy): a lost item is recovered because the vehicle repeats its request (issue 13).

The autopilots repeat an unanswered item request on their own clock: PX4 after 250 ms
(`src/modules/mavlink/mavlink_mission.h` MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT), ArduPilot after
1 s (`libraries/GCS_MAVLink/MissionItemProtocol.cpp` `update`). In lockstep the vehicle clock
stands still while nobody ticks, so the emulator repeats the outstanding request on its idle
path instead (one wall-clock second without any message, as its idle HEARTBEAT); a ground
station that ticks keeps the vehicle-clock retry (tests/unit/test_personality_missions.py).
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import common as mav

from sitl_plant.endpoint import LENIENT_SETTINGS, Emulator, EmulatorConfig
from sitl_plant.testing import PlantClient

pytestmark = pytest.mark.integration


@pytest.fixture(params=["px4", "ardupilot"])
def station(request: pytest.FixtureRequest) -> Iterator[tuple[Emulator, PlantClient]]:
    em = Emulator(
        EmulatorConfig(
            listen="udpin:127.0.0.1:0", autopilot=request.param, lockstep=True,
            **LENIENT_SETTINGS,
        )
    )  # fmt: skip
    url = em.start()
    gcs = PlantClient(url, source_system=255)
    try:
        gcs.heartbeat()
        assert gcs.recv("HEARTBEAT") is not None
        yield em, gcs
    finally:
        gcs.close()
        em.stop()


def test_a_lost_item_is_requested_again_without_ticks(
    station: tuple[Emulator, PlantClient],
) -> None:
    em, gcs = station
    t_before_ns = em.t_ns
    rally = mav.MAV_MISSION_TYPE_RALLY
    # ArduPilot asks with the legacy MISSION_REQUEST (MissionItemProtocol.cpp), PX4 with _INT
    asked_with = "MISSION_REQUEST" if em.config.autopilot == "ardupilot" else "MISSION_REQUEST_INT"
    gcs.mav.mission_count_send(1, 1, 2, rally)
    first = gcs.recv(asked_with)
    assert first is not None and first.seq == 0
    # the item never goes out (lost): the request comes again, within a few wall seconds
    again = gcs.recv(asked_with, timeout_s=4.0)
    assert again is not None and again.seq == 0 and again.target_system == 255
    for seq in range(2):
        gcs.mav.mission_item_int_send(
            1, 1, seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_NAV_RALLY_POINT,
            0, 1, 0, 0, 0, 0, 473977420 + seq, 85455940, 15.0, rally,
        )  # fmt: skip
        if seq == 0:
            assert gcs.recv(asked_with, condition=lambda m: m.seq == 1) is not None
    ack = gcs.recv("MISSION_ACK")
    assert ack is not None and ack.type == mav.MAV_MISSION_ACCEPTED
    assert em.t_ns == t_before_ns  # no tick: vehicle time stood still throughout
    gcs.mav.mission_request_list_send(1, 1, rally)
    count = gcs.recv("MISSION_COUNT")
    assert count is not None and count.count == 2
