"""What QGroundControl does on connecting, against the emulator over real UDP, real time.

The sequence of QGC's `InitialConnectStateMachine` (mavlink/qgroundcontrol
`src/Vehicle/InitialConnectStateMachine.cc`): wait for the HEARTBEAT; request AUTOPILOT_VERSION
(MAV_CMD_REQUEST_MESSAGE 148) and the component information (397); download every parameter
(PARAM_REQUEST_LIST, then PARAM_REQUEST_READ for the indices it missed); download the mission,
the geofence and the rally points; then the message-interval requests of its telemetry set up,
and commands that QGC re-sends with `confirmation` + 1 when no ACK comes.

Each request must be answered within the timeout QGC gives it (its source):
- commands: `Vehicle.h` `_mavCommandAckTimeoutMSecs` = 3000 ms (`_mavCommandMaxRetryCount` 3);
- parameters: `ParameterManager.cc` `_initialRequestTimeoutTimer` 5000 ms to the first
  PARAM_VALUE, `_waitingParamTimeoutTimer` 3000 ms between values before it re-requests;
- mission/fence/rally: `PlanManager.h` `_ackTimeoutMilliseconds` = 1500 ms for MISSION_COUNT
  and every item (5 retries, `_maxRetryCount`).
The emulator answers in milliseconds; the timeouts here are QGC's deadlines, not speed goals.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mav

from sitl_plant.endpoint import Emulator, EmulatorConfig
from sitl_plant.testing import PlantClient

pytestmark = pytest.mark.integration

QGC_COMMAND_ACK_S = 3.0
QGC_PARAM_FIRST_S = 5.0
QGC_PARAM_GAP_S = 3.0
QGC_MISSION_ACK_S = 1.5


@pytest.fixture(params=["px4", "ardupilot"])
def qgc(request: pytest.FixtureRequest) -> Iterator[tuple[Emulator, PlantClient]]:
    # The emulator's defaults (uptime, estimator warm-up, configured hover): a real connect.
    em = Emulator(EmulatorConfig(listen="udpin:127.0.0.1:0", autopilot=request.param))
    url = em.start()
    gcs = PlantClient(url, source_system=255)
    try:
        yield em, gcs
    finally:
        gcs.close()
        em.stop()


def _answered(
    gcs: PlantClient, send: Callable[[], None], msg_type: str, deadline_s: float,
    condition: Callable[[Any], bool] | None = None,
) -> Any:  # fmt: skip
    """Send a request; the first `msg_type` meeting `condition` must come within `deadline_s`."""
    t0 = time.monotonic()
    send()
    reply = gcs.recv(msg_type, deadline_s, condition=condition)
    assert reply is not None, f"no {msg_type} within QGC's {deadline_s} s"
    assert time.monotonic() - t0 <= deadline_s
    return reply


def _command(gcs: PlantClient, command: int, *params: float, confirmation: int = 0) -> Any:
    p = list(params) + [0.0] * (7 - len(params))
    return _answered(
        gcs,
        lambda: gcs.mav.command_long_send(1, 1, command, confirmation, *p),
        "COMMAND_ACK",
        QGC_COMMAND_ACK_S,
        lambda m: m.command == command,
    )


def _download_parameters(gcs: PlantClient) -> dict[int, str]:
    """PARAM_REQUEST_LIST, each PARAM_VALUE within QGC's gaps; then, as if three were lost on
    the way, PARAM_REQUEST_READ by index for each, answered within the gap timeout."""
    first = _answered(
        gcs, lambda: gcs.mav.param_request_list_send(1, 1), "PARAM_VALUE", QGC_PARAM_FIRST_S
    )
    total = int(first.param_count)
    got = {int(first.param_index): str(first.param_id)}
    while len(got) < total:
        pv = gcs.recv("PARAM_VALUE", QGC_PARAM_GAP_S)
        assert pv is not None, f"parameter stream stalled at {len(got)}/{total}"
        got[int(pv.param_index)] = str(pv.param_id)
    for index in (0, total // 2, total - 1):  # pretend these were lost
        pv = _answered(
            gcs,
            lambda i=index: gcs.mav.param_request_read_send(1, 1, b"", i),
            "PARAM_VALUE",
            QGC_PARAM_GAP_S,
            lambda m, i=index: m.param_index == i,
        )
        assert str(pv.param_id) == got[index]
    return got


def _download_plan(gcs: PlantClient, mission_type: int) -> list[Any]:
    count = _answered(
        gcs,
        lambda: gcs.mav.mission_request_list_send(1, 1, mission_type),
        "MISSION_COUNT",
        QGC_MISSION_ACK_S,
        lambda m: m.mission_type == mission_type,
    )
    items = [
        _answered(
            gcs,
            lambda s=seq: gcs.mav.mission_request_int_send(1, 1, s, mission_type),
            "MISSION_ITEM_INT",
            QGC_MISSION_ACK_S,
            lambda m, s=seq: m.seq == s and m.mission_type == mission_type,
        )
        for seq in range(count.count)
    ]
    gcs.mav.mission_ack_send(1, 1, mav.MAV_MISSION_ACCEPTED, mission_type)
    return items


def test_qgroundcontrol_connect_sequence_is_answered_within_its_timeouts(
    qgc: tuple[Emulator, PlantClient],
) -> None:
    em, gcs = qgc
    ardupilot = em.config.autopilot == "ardupilot"
    _answered(gcs, gcs.heartbeat, "HEARTBEAT", QGC_COMMAND_ACK_S, lambda m: m.get_srcSystem() == 1)
    # AUTOPILOT_VERSION, then the component information QGC asks for (not provided: refused,
    # but answered, so QGC moves on at once).
    ack = _command(gcs, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    version = gcs.seen("AUTOPILOT_VERSION", timeout_s=QGC_COMMAND_ACK_S)
    assert version is not None and version.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    ack = _command(gcs, mav.MAV_CMD_REQUEST_MESSAGE, 397)  # COMPONENT_INFORMATION
    assert ack.result != mav.MAV_RESULT_ACCEPTED
    params = _download_parameters(gcs)
    assert len(params) == len(em.personality.params)
    # Plan: ArduPilot's mission holds home as item 0 once home is set (AP_Mission).
    mission = _download_plan(gcs, mav.MAV_MISSION_TYPE_MISSION)
    assert len(mission) == (1 if ardupilot and em.personality.home_set else 0)
    assert _download_plan(gcs, mav.MAV_MISSION_TYPE_FENCE) == []
    assert _download_plan(gcs, mav.MAV_MISSION_TYPE_RALLY) == []
    # Telemetry set-up: message intervals, each its own COMMAND_ACK.
    for msg_id in (
        mav.MAVLINK_MSG_ID_ATTITUDE,
        mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        mav.MAVLINK_MSG_ID_SYS_STATUS,
    ):
        ack = _command(gcs, mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 100_000)
        assert ack.result == mav.MAV_RESULT_ACCEPTED
    # A command QGC re-sends because it thinks the first went missing: the retry (confirmation
    # 1) is answered like the first (neither autopilot treats confirmation specially).
    for confirmation in (0, 1):
        ack = _command(
            gcs, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
            confirmation=confirmation,
        )  # fmt: skip
        assert ack.result == mav.MAV_RESULT_ACCEPTED
    assert em.stats.handler_errors == 0


def test_ftp_parameter_download_is_refused_over_udp_before_any_client_timeout(
    qgc: tuple[Emulator, PlantClient],
) -> None:
    """QGC (ArduPilot) and MAVProxy first try `@PARAM/param.pck` over MAVLink FTP; the NAK
    (opcode 129, FileNotFound) comes back within the command timeout, so they fall back to
    PARAM_REQUEST_LIST at once (`sitl_plant/ftp.py`)."""
    _em, gcs = qgc
    header = bytes([1, 0, 0, 4, 31, 0, 0, 0, 0, 0, 0, 0])  # seq 1, OpenFileRO, size 31
    payload = list((header + b"@PARAM/param.pck?withdefaults=1").ljust(251, b"\x00"))
    nak = _answered(
        gcs,
        lambda: gcs.mav.file_transfer_protocol_send(0, 1, 1, payload),
        "FILE_TRANSFER_PROTOCOL",
        QGC_COMMAND_ACK_S,
    )
    assert (nak.payload[3], nak.payload[5], nak.payload[12]) == (129, 4, 10)
    _download_parameters(gcs)
