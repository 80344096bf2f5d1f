"""The real MAVSDK (4.x) `mission_raw` plugin uploads, downloads and clears the mission, the
geofence and the rally points of the emulator over real UDP (issue 13 item 4).

MAVSDK runs on the wall clock (its mission transfer times out after a few seconds), so the
emulator runs free in real time. Before the mission protocol existed every call here timed out.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw  # noqa: E402

from sitl_plant.endpoint import LENIENT_SETTINGS, Emulator, EmulatorConfig  # noqa: E402

pytestmark = pytest.mark.integration

GLOBAL_REL_ALT_INT = 6
NAV_WAYPOINT, FENCE_POLYGON_INCLUSION, NAV_RALLY_POINT = 16, 5001, 5100


@pytest.fixture
def mission_raw(request: pytest.FixtureRequest) -> Iterator[tuple[Emulator, Any]]:
    em = Emulator(
        EmulatorConfig(listen="udpin:127.0.0.1:0", autopilot=request.param, **LENIENT_SETTINGS)
    )
    url = em.start()
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    sdk.add_any_connection(f"udpout://127.0.0.1:{url.rsplit(':', 1)[1]}")
    try:
        system = sdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK did not discover the emulator"
        yield em, MissionRaw(system)
    finally:
        sdk.destroy()
        em.stop()


def _items(command: int, mission_type: int, n: int, param1: float = 0.0) -> list[Any]:
    return [
        MissionItem(
            seq=i, frame=GLOBAL_REL_ALT_INT, command=command, current=int(i == 0),
            autocontinue=1, param1=param1, param2=0.0, param3=0.0, param4=float("nan"),
            x=473977420 + 150 * i, y=85455940 + 90 * (i % 2), z=10.0 + i,
            mission_type=mission_type,
        )
        for i in range(n)
    ]  # fmt: skip


def _key(item: Any) -> tuple[int, int, int, float, int]:
    return (item.command, item.x, item.y, round(item.z, 3), item.mission_type)


@pytest.mark.parametrize("mission_raw", ["px4", "ardupilot"], indirect=True)
def test_mavsdk_uploads_downloads_and_clears_all_three_lists(
    mission_raw: tuple[Emulator, Any],
) -> None:
    em, plugin = mission_raw
    ardupilot = em.config.autopilot == "ardupilot"
    mission = _items(NAV_WAYPOINT, 0, 4)
    fence = _items(FENCE_POLYGON_INCLUSION, 1, 4, param1=4.0)
    rally = _items(NAV_RALLY_POINT, 2, 2)
    plugin.upload_mission(mission)
    plugin.upload_geofence(fence)
    plugin.upload_rally_points(rally)
    got = plugin.download_mission()
    # ArduPilot reads item 0 back as home (AP_Mission::read_cmd_from_storage), PX4 as sent.
    first = 1 if ardupilot else 0
    assert [_key(i) for i in got[first:]] == [_key(i) for i in mission[first:]]
    assert len(got) == len(mission)
    assert [_key(i) for i in plugin.download_geofence()] == [_key(i) for i in fence]
    assert [_key(i) for i in plugin.download_rallypoints()] == [_key(i) for i in rally]
    plugin.clear_mission()
    cleared = plugin.download_mission()
    if ardupilot:
        # MAVSDK clears an ArduPilot mission by uploading one placeholder item 0 (MAVSDK knows
        # item 0 is home there); it reads back as home, as on ArduPilot.
        assert [(i.x, i.y) for i in cleared] == [(473977420, 85455940)]
    else:
        assert cleared == []
    assert len(plugin.download_geofence()) == 4  # clear_mission clears the mission only
    assert em.stats.handler_errors == 0
