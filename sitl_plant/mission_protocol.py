"""The MAVLink mission protocol, vehicle side, for the mission, the geofence and rally points.

What a ground station needs from an autopilot (https://mavlink.io/en/services/mission.html):
MISSION_REQUEST_LIST -> MISSION_COUNT (0 when empty) and MISSION_ITEM_INT for each
MISSION_REQUEST_INT (MISSION_ITEM for the legacy MISSION_REQUEST); an upload is MISSION_COUNT
from the ground, then the vehicle requests every item (PX4 with MISSION_REQUEST_INT, ArduPilot
with MISSION_REQUEST; re-requesting after a silence) and ends with MISSION_ACK;
MISSION_CLEAR_ALL empties a list. Items are stored as sent and read back unchanged. The
vehicle does not fly missions (no AUTO/MISSION mode).

Per autopilot (`MissionProfile`):
- PX4 `src/modules/mavlink/mavlink_mission.{h,cpp}`: an unanswered request is repeated after
  MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT (250 ms); after MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT
  (5 s) without an item the transfer is dropped with the STATUSTEXT "Operation timeout", no ACK.
- ArduPilot `libraries/GCS_MAVLink/MissionItemProtocol.cpp`: asks for each upload item with
  the legacy MISSION_REQUEST (`queued_request_send`: `mavlink_msg_mission_request_send`, with
  the mission type; ground stations answer it with MISSION_ITEM_INT), re-requests after 1 s,
  gives up after `upload_timeout_ms` (8 s) with MISSION_ACK MAV_MISSION_OPERATION_CANCELLED;
  during an upload (`receiving`) every MISSION_REQUEST_LIST and MISSION_REQUEST_INT is DENIED, the
  uploader's own included, and another GCS's MISSION_COUNT too (the uploader may restart); the
  legacy MISSION_REQUEST is answered all the same (`handle_mission_request` has no `receiving`
  check: it converts to MISSION_REQUEST_INT, `get_item`, MISSION_ITEM) and the first one since
  boot gets the STATUSTEXT "got MISSION_REQUEST; use MISSION_REQUEST_INT!" (WARNING); an item
  out of sequence gets MAV_MISSION_INVALID_SEQUENCE, a clear-all during an upload
  MAV_MISSION_ERROR.
  ArduPilot's mission list holds home as item 0 (`AP_Mission::write_home_to_storage` when home
  is set; `read_cmd_from_storage` reads command 0 as the current home whatever was uploaded
  there): once home is set an empty mission downloads as one item; MISSION_CLEAR_ALL
  (`AP_Mission::clear`, total 0) empties it until home is set again (at the next arming).

Lockstep: the retry and give-up timers run on the vehicle clock, which stands still while the
ground station does not tick it; a ground station that uploads without ticking (QGroundControl,
MAVProxy on a lockstep emulator) would then wait forever for a lost request. `repeat_request`
gives the outstanding request again for the emulator's idle path (a wall-clock second without
any message, the same path that sends its idle HEARTBEAT), without touching the timers.

Pure state machine: no clock, no socket. Every call gets the vehicle time (`t_vehicle_ns`,
ns since boot); the replies are returned, addressed to the ground station that asked
(target_system / target_component = the request's source), for the caller to send.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mav

MISSION = int(mav.MAV_MISSION_TYPE_MISSION)
FENCE = int(mav.MAV_MISSION_TYPE_FENCE)
RALLY = int(mav.MAV_MISSION_TYPE_RALLY)
MISSION_TYPES = (MISSION, FENCE, RALLY)

MISSION_MESSAGES = frozenset(
    {
        "MISSION_REQUEST_LIST",
        "MISSION_COUNT",
        "MISSION_REQUEST_INT",
        "MISSION_REQUEST",
        "MISSION_ITEM_INT",
        "MISSION_ITEM",
        "MISSION_CLEAR_ALL",
        "MISSION_ACK",
    }
)
"""Messages `MissionStore.handle` answers."""

_GLOBAL_FRAMES = frozenset(
    int(f)
    for f in (
        mav.MAV_FRAME_GLOBAL,
        mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mav.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        mav.MAV_FRAME_GLOBAL_INT,
        mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    )
)


@dataclass(frozen=True)
class MissionProfile:
    """How one autopilot runs the protocol (timeouts on the vehicle clock, ns)."""

    retry_ns: int
    """An upload's item request is repeated after this long without the item."""
    timeout_ns: int
    """An upload is abandoned after this long without any item."""
    timeout_ack: bool
    """True: abandoning sends MISSION_ACK OPERATION_CANCELLED (ArduPilot); False: a
    STATUSTEXT "Operation timeout" and no ACK (PX4)."""
    max_items: dict[int, int]
    """Capacity per mission type; a larger MISSION_COUNT gets MAV_MISSION_NO_SPACE."""
    home_is_item_0: bool = False
    """ArduPilot: mission item 0 is home once home is set."""
    reads_denied_during_upload: bool = False
    """ArduPilot: MISSION_REQUEST_LIST / MISSION_REQUEST_INT during any upload are DENIED (the
    uploader's too); False: only another GCS's (PX4's one-transfer-at-a-time, as before)."""
    legacy_request_during_upload: bool = False
    """ArduPilot: the legacy MISSION_REQUEST is answered even during an upload."""
    legacy_request_warning: str = ""
    """STATUSTEXT (WARNING) for the first legacy MISSION_REQUEST since boot ("" = none)."""
    requests_with_legacy: bool = False
    """ArduPilot: upload items are requested with MISSION_REQUEST (id 40), not
    MISSION_REQUEST_INT (`MissionItemProtocol::queued_request_send`)."""


PX4_MISSION_PROFILE = MissionProfile(
    retry_ns=250_000_000,
    timeout_ns=5_000_000_000,
    timeout_ack=False,
    # dataman: DM_KEY_WAYPOINTS_OFFBOARD_*_MAX 500, DM_KEY_FENCE_POINTS_MAX 64,
    # DM_KEY_SAFE_POINTS_MAX 8 (PX4's defaults on a board with an SD card).
    max_items={MISSION: 500, FENCE: 64, RALLY: 8},
)
ARDUPILOT_MISSION_PROFILE = MissionProfile(
    retry_ns=1_000_000_000,
    timeout_ns=8_000_000_000,
    timeout_ack=True,
    # Storage dependent on a real board; SITL's order of magnitude (an emulator choice).
    max_items={MISSION: 700, FENCE: 84, RALLY: 10},
    home_is_item_0=True,
    reads_denied_during_upload=True,
    legacy_request_during_upload=True,
    legacy_request_warning="got MISSION_REQUEST; use MISSION_REQUEST_INT!",
    requests_with_legacy=True,
)


@dataclass(frozen=True)
class MissionItem:
    """One stored item, as MISSION_ITEM_INT carries it (x, y degE7 in global frames)."""

    frame: int
    command: int
    current: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float

    @classmethod
    def from_message(cls, msg: Any) -> MissionItem:
        """From MISSION_ITEM_INT, or from legacy MISSION_ITEM (float degrees -> degE7)."""
        x, y = msg.x, msg.y
        if msg.get_type() == "MISSION_ITEM":
            scale = 1e7 if int(msg.frame) in _GLOBAL_FRAMES else 1e4
            x, y = _scaled(x, scale), _scaled(y, scale)
        params = (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4))
        return cls(
            int(msg.frame), int(msg.command), int(msg.current), int(msg.autocontinue),
            params, int(x), int(y), float(msg.z),
        )  # fmt: skip


def _scaled(value: float, scale: float) -> int:
    return round(value * scale) if math.isfinite(value) else 0


@dataclass
class _Upload:
    mission_type: int
    count: int
    partner: tuple[int, int]  # (sysid, compid) of the uploading ground station
    items: list[MissionItem] = field(default_factory=list)
    last_item_ns: int = 0  # vehicle time of the last item (or of the MISSION_COUNT)
    last_request_ns: int = 0  # vehicle time the current request was (re)sent


class MissionStore:
    """Stored mission/fence/rally lists and the one upload in progress."""

    def __init__(self, profile: MissionProfile, sysid: int = 1, compid: int = 1) -> None:
        self.profile = profile
        self.sysid = sysid
        self.compid = compid
        self.lists: dict[int, list[MissionItem]] = {t: [] for t in MISSION_TYPES}
        self.upload: _Upload | None = None
        self._home: MissionItem | None = None  # ArduPilot: what item 0 reads back as
        self._legacy_warned: set[int] = set()  # mission types warned about MISSION_REQUEST
        self.texts: list[tuple[int, str]] = []
        """STATUSTEXTs (severity, text) to send; the caller drains it."""

    # ---------------------------------------------------------------- home (ArduPilot)
    def set_home(self, lat_e7: int, lon_e7: int, alt_amsl_m: float) -> None:
        """Home moved: ArduPilot writes it as mission item 0 (`AP_Mission` command 0)."""
        if not self.profile.home_is_item_0:
            return
        home = MissionItem(
            int(mav.MAV_FRAME_GLOBAL), int(mav.MAV_CMD_NAV_WAYPOINT), 0, 1,
            (0.0, 0.0, 0.0, 0.0), lat_e7, lon_e7, float(alt_amsl_m),
        )  # fmt: skip
        self._home = home
        if not self.lists[MISSION]:
            self.lists[MISSION].append(home)

    def items(self, mission_type: int) -> list[MissionItem]:
        """The list of one type as a download reads it (a copy)."""
        items = list(self.lists.get(mission_type, []))
        if mission_type == MISSION and items and self._home is not None:
            items[0] = self._home  # `AP_Mission::read_cmd_from_storage`: command 0 is home
        return items

    # ---------------------------------------------------------------- messages
    def handle(self, msg: Any, t_vehicle_ns: int) -> list[Any]:
        """Answer one mission-protocol message from a ground station; returns the replies."""
        name = msg.get_type()
        if getattr(msg, "target_component", 0) not in (0, self.compid):
            return []
        partner = (int(msg.get_srcSystem()), int(msg.get_srcComponent()))
        mtype = int(getattr(msg, "mission_type", MISSION))
        if mtype not in MISSION_TYPES and not (name == "MISSION_CLEAR_ALL" and mtype == 255):
            return [self._ack(partner, mav.MAV_MISSION_UNSUPPORTED, mtype)]
        if name == "MISSION_REQUEST_LIST":
            return self._request_list(partner, mtype)
        if name in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._request_item(partner, mtype, int(msg.seq), name == "MISSION_REQUEST")
        if name == "MISSION_COUNT":
            return self._count(partner, mtype, int(msg.count), t_vehicle_ns)
        if name in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._item(partner, mtype, msg, t_vehicle_ns)
        if name == "MISSION_CLEAR_ALL":
            return self._clear(partner, mtype)
        return []  # MISSION_ACK ends a download: nothing to do, the lists are stateless

    def on_time(self, t_vehicle_ns: int) -> list[Any]:
        """Vehicle clock tick: repeat an unanswered item request, or abandon the upload."""
        up = self.upload
        if up is None:
            return []
        if t_vehicle_ns - up.last_item_ns > self.profile.timeout_ns:
            self.upload = None
            if self.profile.timeout_ack:
                return [self._ack(up.partner, mav.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)]
            self.texts.append((int(mav.MAV_SEVERITY_CRITICAL), "Operation timeout"))
            return []
        if t_vehicle_ns - up.last_request_ns > self.profile.retry_ns:
            up.last_request_ns = t_vehicle_ns
            return [self._request(up)]
        return []

    def repeat_request(self) -> list[Any]:
        """The outstanding item request of an upload, again (lockstep idle: see the module
        docstring); nothing without an upload. The vehicle-clock timers are left as they are."""
        return [] if self.upload is None else [self._request(self.upload)]

    # ---------------------------------------------------------------- protocol steps
    def _busy_for(self, partner: tuple[int, int]) -> bool:
        """A read (list or MISSION_REQUEST_INT) from `partner` is refused: an upload runs."""
        up = self.upload
        if up is None:
            return False
        return self.profile.reads_denied_during_upload or up.partner != partner

    def _request_list(self, partner: tuple[int, int], mtype: int) -> list[Any]:
        if self._busy_for(partner):
            return [self._ack(partner, mav.MAV_MISSION_DENIED, mtype)]
        count = len(self.lists[mtype])
        return [mav.MAVLink_mission_count_message(partner[0], partner[1], count, mtype)]

    def _request_item(
        self, partner: tuple[int, int], mtype: int, seq: int, legacy: bool
    ) -> list[Any]:
        items = self.items(mtype)
        profile = self.profile
        if self._busy_for(partner) and not (legacy and profile.legacy_request_during_upload):
            return [self._ack(partner, mav.MAV_MISSION_DENIED, mtype)]
        if not 0 <= seq < len(items):
            return [self._ack(partner, mav.MAV_MISSION_INVALID_SEQUENCE, mtype)]
        it = items[seq]
        warn = profile.legacy_request_warning
        if legacy and warn and mtype not in self._legacy_warned:
            self._legacy_warned.add(mtype)  # one flag per protocol object (mission type)
            self.texts.append((int(mav.MAV_SEVERITY_WARNING), warn))
        if legacy:
            scale = 1e-7 if it.frame in _GLOBAL_FRAMES else 1e-4
            return [
                mav.MAVLink_mission_item_message(
                    partner[0], partner[1], seq, it.frame, it.command, it.current,
                    it.autocontinue, *it.params, it.x * scale, it.y * scale, it.z, mtype,
                )
            ]  # fmt: skip
        return [
            mav.MAVLink_mission_item_int_message(
                partner[0], partner[1], seq, it.frame, it.command, it.current, it.autocontinue,
                *it.params, it.x, it.y, it.z, mtype,
            )
        ]  # fmt: skip

    def _count(self, partner: tuple[int, int], mtype: int, count: int, t_ns: int) -> list[Any]:
        up = self.upload
        if up is not None and up.partner != partner:
            return [self._ack(partner, mav.MAV_MISSION_DENIED, mtype)]
        self.upload = None  # the same GCS may restart its upload
        if count > self.profile.max_items[mtype]:
            return [self._ack(partner, mav.MAV_MISSION_NO_SPACE, mtype)]
        if count == 0:
            self._store(mtype, [])
            return [self._ack(partner, mav.MAV_MISSION_ACCEPTED, mtype)]
        self.upload = _Upload(mtype, count, partner, [], t_ns, t_ns)
        return [self._request(self.upload)]

    def _item(self, partner: tuple[int, int], mtype: int, msg: Any, t_ns: int) -> list[Any]:
        up = self.upload
        if up is None or up.partner != partner or up.mission_type != mtype:
            return [self._ack(partner, mav.MAV_MISSION_DENIED, mtype)]
        seq = int(msg.seq)
        if seq == len(up.items) - 1:
            return []  # a repeat of the item just stored (its request crossed it): ignore
        if seq != len(up.items):
            return [self._ack(partner, mav.MAV_MISSION_INVALID_SEQUENCE, mtype)]
        up.items.append(MissionItem.from_message(msg))
        up.last_item_ns = up.last_request_ns = t_ns
        if len(up.items) < up.count:
            return [self._request(up)]
        self.upload = None
        self._store(mtype, up.items)
        return [self._ack(partner, mav.MAV_MISSION_ACCEPTED, mtype)]

    def _clear(self, partner: tuple[int, int], mtype: int) -> list[Any]:
        if self.upload is not None:
            return [self._ack(partner, mav.MAV_MISSION_ERROR, mtype)]
        for t in MISSION_TYPES if mtype == 255 else (mtype,):
            self._store(t, [])
        return [self._ack(partner, mav.MAV_MISSION_ACCEPTED, mtype)]

    def _store(self, mtype: int, items: list[MissionItem]) -> None:
        self.lists[mtype] = list(items)

    def _request(self, up: _Upload) -> Any:
        """The request for the upload's next item, in the autopilot's message."""
        if self.profile.requests_with_legacy:
            make: Any = mav.MAVLink_mission_request_message
        else:
            make = mav.MAVLink_mission_request_int_message
        return make(up.partner[0], up.partner[1], len(up.items), up.mission_type)

    def _ack(self, partner: tuple[int, int], result: int, mtype: int) -> Any:
        return mav.MAVLink_mission_ack_message(partner[0], partner[1], int(result), mtype)
