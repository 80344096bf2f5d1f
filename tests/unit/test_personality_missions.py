"""The mission protocol (mission, fence, rally) as each autopilot runs it, in-process.

`sitl_plant/mission_protocol.py` alone (timeouts on an explicit vehicle clock) and through the
emulator's personalities (routing to the requester, home as ArduPilot's item 0).
"""

from __future__ import annotations

from typing import Any

import pytest
from personality_helpers import make_emulator, sent
from pymavlink.dialects.v20 import common as mav

from sitl_plant.mission_protocol import (
    ARDUPILOT_MISSION_PROFILE,
    FENCE,
    MISSION,
    PX4_MISSION_PROFILE,
    RALLY,
    MissionStore,
)

_GCS = mav.MAVLink(None, srcSystem=255, srcComponent=190)
_OTHER = mav.MAVLink(None, srcSystem=254, srcComponent=190)


def _from(link: Any, msg: Any) -> Any:
    """`msg` as received from `link`'s system (source ids set, as the parser sets them)."""
    return link.decode(bytearray(msg.pack(link)))


def _item(seq: int, mtype: int, lat_e7: int = 473977420) -> Any:
    cmd = {MISSION: 16, FENCE: 5001, RALLY: 5100}[mtype]  # waypoint, fence vertex, rally point
    return mav.MAVLink_mission_item_int_message(
        1, 1, seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 1,
        4.0 if mtype == FENCE else 0.0, 0, 0, 0, lat_e7 + seq * 100, 85455940, 10.0 + seq, mtype,
    )  # fmt: skip


def _request_type(store: MissionStore) -> str:
    """The message the store asks for upload items with (ArduPilot: the legacy one)."""
    return "MISSION_REQUEST" if store.profile.requests_with_legacy else "MISSION_REQUEST_INT"


def _upload(store: MissionStore, mtype: int, n: int, t_ns: int = 0) -> list[Any]:
    replies = store.handle(_from(_GCS, mav.MAVLink_mission_count_message(1, 1, n, mtype)), t_ns)
    for seq in range(n):
        assert replies[-1].get_type() == _request_type(store) and replies[-1].seq == seq
        replies = store.handle(_from(_GCS, _item(seq, mtype)), t_ns)
    return replies


@pytest.mark.parametrize("mtype", [MISSION, FENCE, RALLY])
def test_upload_is_requested_item_by_item_acknowledged_and_read_back(mtype: int) -> None:
    """mavlink.io mission protocol (PX4 `mavlink_mission.cpp`, ArduPilot
    `MissionItemProtocol.cpp`): MISSION_COUNT -> MISSION_REQUEST_INT per item -> MISSION_ACK
    ACCEPTED, every reply addressed to the uploader; the download returns the items as sent."""
    store = MissionStore(PX4_MISSION_PROFILE)
    replies = store.handle(_from(_GCS, mav.MAVLink_mission_request_list_message(1, 1, mtype)), 0)
    assert replies[0].get_type() == "MISSION_COUNT" and replies[0].count == 0
    ack = _upload(store, mtype, 3)[-1]
    assert ack.get_type() == "MISSION_ACK" and ack.type == mav.MAV_MISSION_ACCEPTED
    assert (ack.target_system, ack.target_component, ack.mission_type) == (255, 190, mtype)
    count = store.handle(_from(_GCS, mav.MAVLink_mission_request_list_message(1, 1, mtype)), 0)
    assert count[0].count == 3
    for seq in range(3):
        req = mav.MAVLink_mission_request_int_message(1, 1, seq, mtype)
        got = store.handle(_from(_GCS, req), 0)[0]
        want = _item(seq, mtype)
        assert got.get_type() == "MISSION_ITEM_INT"
        assert (got.seq, got.command, got.x, got.y, got.z, got.param1, got.mission_type) == (
            seq, want.command, want.x, want.y, want.z, want.param1, mtype,
        )  # fmt: skip
    other = MISSION if mtype != MISSION else FENCE
    count = store.handle(_from(_GCS, mav.MAVLink_mission_request_list_message(1, 1, other)), 0)
    assert count[0].count == 0  # the three lists are separate


@pytest.mark.parametrize(
    ("autopilot", "asked_with"), [("ardupilot", "MISSION_REQUEST"), ("px4", "MISSION_REQUEST_INT")]
)
def test_upload_items_are_requested_with_the_autopilots_message(
    autopilot: str, asked_with: str
) -> None:
    """ArduCopter 4.x asks for each upload item with the legacy MISSION_REQUEST (id 40), mission
    type set: ArduPilot `libraries/GCS_MAVLink/MissionItemProtocol.cpp`
    (`queued_request_send` calls `mavlink_msg_mission_request_send`; the first request from
    `init_send_requests`, the next from `handle_mission_item`, the 1 s retry from `update`, all
    through it). PX4 (`src/modules/mavlink/mavlink_mission.cpp`) asks with MISSION_REQUEST_INT.
    Through the emulator: first request, the retry and the next item's request alike."""
    em = make_emulator(autopilot)
    em.inject(mav.MAVLink_mission_count_message(1, 1, 2, FENCE))
    em.step()  # one lockstep period: no retry yet
    for _ in range(300):  # 3 s of vehicle time: past either autopilot's retry
        em.step()
    em.inject(_item(0, FENCE))
    em.inject(_item(1, FENCE))
    asks = [m for m in em.outgoing or [] if m.get_type().startswith("MISSION_REQUEST")]
    assert len(asks) >= 3 and {m.get_type() for m in asks} == {asked_with}
    assert [m.seq for m in asks][:1] == [0] and asks[-1].seq == 1
    assert all(m.mission_type == FENCE and m.target_system == 255 for m in asks)
    acks = sent(em, "MISSION_ACK")
    assert acks and acks[-1].type == mav.MAV_MISSION_ACCEPTED  # type: ignore[attr-defined]


def test_legacy_mission_request_is_answered_with_mission_item_in_degrees() -> None:
    """ArduPilot `MissionItemProtocol::handle_mission_request` (and PX4 in non-int mode)
    answer the deprecated MISSION_REQUEST with MISSION_ITEM, lat/lon as float degrees."""
    store = MissionStore(PX4_MISSION_PROFILE)
    _upload(store, MISSION, 1)
    got = store.handle(_from(_GCS, mav.MAVLink_mission_request_message(1, 1, 0, MISSION)), 0)[0]
    assert got.get_type() == "MISSION_ITEM"
    assert got.x == pytest.approx(47.397742, abs=1e-6)


def test_clear_all_and_count_zero_empty_a_list() -> None:
    """MISSION_CLEAR_ALL -> MISSION_ACK ACCEPTED; MISSION_COUNT 0 is an upload of nothing,
    acknowledged at once (`MissionItemProtocol::handle_mission_count`: "no requests to send")."""
    store = MissionStore(PX4_MISSION_PROFILE)
    _upload(store, FENCE, 4)
    _upload(store, RALLY, 2)
    ack = store.handle(_from(_GCS, mav.MAVLink_mission_clear_all_message(1, 1, FENCE)), 0)[0]
    assert ack.type == mav.MAV_MISSION_ACCEPTED and not store.items(FENCE)
    assert len(store.items(RALLY)) == 2
    ack = store.handle(_from(_GCS, mav.MAVLink_mission_count_message(1, 1, 0, RALLY)), 0)[0]
    assert ack.get_type() == "MISSION_ACK" and ack.type == mav.MAV_MISSION_ACCEPTED
    assert not store.items(RALLY)


def test_px4_repeats_a_request_after_250_ms_and_drops_the_upload_after_5_s_silently() -> None:
    """PX4 `src/modules/mavlink/mavlink_mission.h`: MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT
    250000 us, MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT 5000000 us; on timeout
    `mavlink_mission.cpp` sends "Operation timeout" and no MISSION_ACK."""
    store = MissionStore(PX4_MISSION_PROFILE)
    store.handle(_from(_GCS, mav.MAVLink_mission_count_message(1, 1, 2, MISSION)), 0)
    assert store.on_time(250_000_000) == []  # not yet: strictly more than 250 ms
    again = store.on_time(251_000_000)
    assert [(m.get_type(), m.seq) for m in again] == [("MISSION_REQUEST_INT", 0)]
    store.handle(_from(_GCS, _item(0, MISSION)), 1_000_000_000)
    assert store.on_time(5_900_000_000)[0].seq == 1  # item 1 still requested
    assert store.on_time(6_001_000_000) == []  # 5 s after the last item: given up, no ACK
    assert store.texts == [(mav.MAV_SEVERITY_CRITICAL, "Operation timeout")]
    assert store.upload is None and store.items(MISSION) == []  # nothing half-stored


def test_ardupilot_repeats_after_1_s_and_cancels_after_8_s_with_an_ack() -> None:
    """ArduPilot `MissionItemProtocol::update`: resend after 1000 ms, give up after
    upload_timeout_ms (8 s) with MISSION_ACK MAV_MISSION_OPERATION_CANCELLED to the uploader."""
    store = MissionStore(ARDUPILOT_MISSION_PROFILE)
    store.handle(_from(_GCS, mav.MAVLink_mission_count_message(1, 1, 1, RALLY)), 0)
    assert store.on_time(900_000_000) == []
    assert store.on_time(1_001_000_000)[0].get_type() == "MISSION_REQUEST"
    ack = store.on_time(8_001_000_000)[0]
    assert ack.get_type() == "MISSION_ACK"
    assert ack.type == mav.MAV_MISSION_OPERATION_CANCELLED and ack.target_system == 255


def test_second_gcs_is_denied_during_an_upload_and_out_of_sequence_items_refused() -> None:
    """ArduPilot `MissionItemProtocol.cpp`: during an upload another system's MISSION_COUNT,
    list request or item request is DENIED; an item out of sequence gets INVALID_SEQUENCE
    (the transfer goes on); the uploader itself may restart."""
    store = MissionStore(ARDUPILOT_MISSION_PROFILE)
    store.handle(_from(_GCS, mav.MAVLink_mission_count_message(1, 1, 2, FENCE)), 0)
    for msg in (
        mav.MAVLink_mission_count_message(1, 1, 1, FENCE),
        mav.MAVLink_mission_request_list_message(1, 1, MISSION),
    ):
        ack = store.handle(_from(_OTHER, msg), 0)[0]
        assert ack.type == mav.MAV_MISSION_DENIED and ack.target_system == 254
    ack = store.handle(_from(_GCS, _item(1, FENCE)), 0)[0]
    assert ack.type == mav.MAV_MISSION_INVALID_SEQUENCE
    restart = store.handle(_from(_GCS, mav.MAVLink_mission_count_message(1, 1, 1, FENCE)), 0)
    assert restart[0].get_type() == "MISSION_REQUEST" and restart[0].seq == 0
    assert store.handle(_from(_GCS, _item(0, FENCE)), 0)[0].type == mav.MAV_MISSION_ACCEPTED


def test_ardupilot_denies_reads_during_an_upload_but_answers_the_legacy_request() -> None:
    """ArduPilot `libraries/GCS_MAVLink/MissionItemProtocol.cpp`: while `receiving`,
    `handle_mission_request_list` and `handle_mission_request_int` send MAV_MISSION_DENIED to
    whoever asks, the uploader included; `handle_mission_request` (legacy MISSION_REQUEST, the
    dispatch in `GCS_Common.cpp` `handle_mission_request`) has no such check: it converts to
    MISSION_REQUEST_INT, reads the stored item with `get_item` and answers MISSION_ITEM, and the
    first one sends "got MISSION_REQUEST; use MISSION_REQUEST_INT!" (WARNING), once."""
    store = MissionStore(ARDUPILOT_MISSION_PROFILE)
    _upload(store, RALLY, 1)
    store.handle(_from(_GCS, mav.MAVLink_mission_count_message(1, 1, 2, RALLY)), 0)
    for msg in (
        mav.MAVLink_mission_request_list_message(1, 1, RALLY),
        mav.MAVLink_mission_request_int_message(1, 1, 0, RALLY),
    ):
        ack = store.handle(_from(_GCS, msg), 0)[0]
        assert ack.get_type() == "MISSION_ACK" and ack.type == mav.MAV_MISSION_DENIED
    legacy = mav.MAVLink_mission_request_message(1, 1, 0, RALLY)
    for _ in range(2):
        item = store.handle(_from(_GCS, legacy), 0)[0]
        assert item.get_type() == "MISSION_ITEM" and item.target_system == 255
        assert item.x == pytest.approx(47.397742, abs=1e-6)  # the stored point, not the upload
    warning = "got MISSION_REQUEST; use MISSION_REQUEST_INT!"
    assert store.texts == [(mav.MAV_SEVERITY_WARNING, warning)]
    assert store.upload is not None  # the upload goes on
    bad = store.handle(_from(_GCS, mav.MAVLink_mission_request_message(1, 1, 5, RALLY)), 0)[0]
    assert bad.get_type() == "MISSION_ACK" and bad.type == mav.MAV_MISSION_INVALID_SEQUENCE


def test_ardupilot_personality_sends_the_legacy_request_warning_as_statustext() -> None:
    """The same through the emulator: MISSION_ITEM to the asker, the WARNING once on the link;
    PX4 answers MISSION_REQUEST with MISSION_ITEM and no text."""
    em = make_emulator("ardupilot")
    for _ in range(2):
        em.inject(mav.MAVLink_mission_request_message(1, 1, 0, MISSION))  # home, item 0
    assert len(sent(em, "MISSION_ITEM")) == 2
    texts = [m.text for m in sent(em, "STATUSTEXT")]  # type: ignore[attr-defined]
    assert texts.count("got MISSION_REQUEST; use MISSION_REQUEST_INT!") == 1
    px4 = make_emulator("px4")
    _upload(px4.personality.missions, MISSION, 1)
    px4.inject(mav.MAVLink_mission_request_message(1, 1, 0, MISSION))
    assert sent(px4, "MISSION_ITEM") and not px4.personality.missions.texts
    assert not [m for m in sent(px4, "STATUSTEXT") if "MISSION_REQUEST" in m.text]  # type: ignore[attr-defined]


def test_the_outstanding_request_is_repeated_on_demand_without_moving_the_timers() -> None:
    """`MissionStore.repeat_request` (the emulator's lockstep idle path): the current request
    again, nothing without an upload; the vehicle-clock retry and give-up are unchanged."""
    store = MissionStore(PX4_MISSION_PROFILE)
    assert store.repeat_request() == []
    store.handle(_from(_GCS, mav.MAVLink_mission_count_message(1, 1, 2, MISSION)), 0)
    store.handle(_from(_GCS, _item(0, MISSION)), 0)
    again = store.repeat_request()
    assert [(m.get_type(), m.seq, m.target_system) for m in again] == [
        ("MISSION_REQUEST_INT", 1, 255)
    ]
    assert store.on_time(251_000_000)[0].seq == 1  # the retry still falls due on time


def test_too_many_items_get_no_space() -> None:
    """`MissionItemProtocol::handle_mission_count`: count > max_items -> MAV_MISSION_NO_SPACE."""
    store = MissionStore(PX4_MISSION_PROFILE)
    big = PX4_MISSION_PROFILE.max_items[RALLY] + 1
    ack = store.handle(_from(_GCS, mav.MAVLink_mission_count_message(1, 1, big, RALLY)), 0)[0]
    assert ack.type == mav.MAV_MISSION_NO_SPACE and store.upload is None


def test_ardupilot_mission_holds_home_as_item_0() -> None:
    """ArduPilot `AP_Mission`: home is command 0 once home is set (`write_home_to_storage`),
    read back as the current home whatever was uploaded there (`read_cmd_from_storage`);
    `clear()` empties the list. PX4 keeps no home in its mission (count 0 when empty)."""
    em = make_emulator("ardupilot")
    em.inject(mav.MAVLink_mission_request_list_message(1, 1, MISSION))
    assert sent(em, "MISSION_COUNT")[-1].count == 1  # type: ignore[attr-defined]
    em.inject(mav.MAVLink_mission_request_int_message(1, 1, 0, MISSION))
    home = sent(em, "MISSION_ITEM_INT")[-1]
    assert home.x == 473977420 and home.y == 85455940  # type: ignore[attr-defined]
    em.inject(mav.MAVLink_mission_clear_all_message(1, 1, MISSION))
    em.inject(mav.MAVLink_mission_request_list_message(1, 1, MISSION))
    assert sent(em, "MISSION_COUNT")[-1].count == 0  # type: ignore[attr-defined]
    px4 = make_emulator("px4")
    px4.inject(mav.MAVLink_mission_request_list_message(1, 1, MISSION))
    assert sent(px4, "MISSION_COUNT")[-1].count == 0  # type: ignore[attr-defined]


def test_autopilot_version_advertises_the_mission_types_implemented() -> None:
    """AUTOPILOT_VERSION capabilities: MISSION_INT, MISSION_FENCE and MISSION_RALLY (all three
    implemented), and no MAV_PROTOCOL_CAPABILITY_FTP (MAVLink FTP is not)."""
    for autopilot in ("px4", "ardupilot"):
        caps = make_emulator(autopilot).personality.capabilities()
        for cap in (
            mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
            mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
            mav.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY,
        ):
            assert caps & cap
        assert not caps & mav.MAV_PROTOCOL_CAPABILITY_FTP
