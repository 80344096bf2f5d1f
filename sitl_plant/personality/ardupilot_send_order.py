"""The order in which ArduPilot sends the stream messages due at one instant.

ArduPilot's `GCS_MAVLINK::update_send` (`libraries/GCS_MAVLink/GCS_Common.cpp`) sends, per pass:
first the "specially handled" deferred messages (HEARTBEAT among them: `deferred_message`),
then messages pushed by code, then one deferred-message *bucket* at a time. A bucket holds
every stream message of one interval (`set_ap_message_interval`: a message joins the bucket of
exactly its interval, else takes the first free bucket; an emptied bucket is freed,
`remove_message_from_bucket`), and a bucket is sent lowest `ap_message` id first
(`next_deferred_bucket_message_to_send`: `bucket_message_ids_to_send.first_set()`). Of several
due buckets the one with the least time left goes first, the lower index of equals
(`find_next_bucket_to_send`: strict `<`).

So two streams asked at one rate go out in `ap_message` order whatever the order they were
asked in: ATTITUDE_QUATERNION (MSG_ATTITUDE_QUATERNION = 2) before LOCAL_POSITION_NED
(MSG_LOCAL_POSITION = 49), SYSTEM_TIME (MSG_SYSTEM_TIME = 25) between them. At different rates
they are in different buckets, each on its own phase in ArduPilot (a bucket's `last_sent_ms`
starts when it is allocated); the emulator's due times are on one grid from its start, so when
two buckets are due at one instant the lower bucket index goes first (ArduPilot's tie rule),
whatever the `ap_message` ids.

Two emulator rules on top (neither exists in ArduPilot):
- the emulator's own extension (DEBUG_FLOAT_ARRAY, the truth stream) has no `ap_message`: it
  goes after everything ArduPilot itself sends at that instant;
- lockstep: the end-of-tick marker (the SYSTEM_TIME stream a lockstep ground station asks for,
  `sitl_plant/endpoint.py`) goes last of its instant, so a tick's burst ends with it.

Not modelled: ArduPilot's bucket count limit (past it a message joins the closest interval's
bucket), its millisecond intervals and the stream slow-down under load.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mav

AP_MESSAGE_IDS: dict[int, int] = {
    mav.MAVLINK_MSG_ID_HEARTBEAT: 0,
    mav.MAVLINK_MSG_ID_ATTITUDE: 1,
    mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 2,
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 3,  # MSG_LOCATION
    mav.MAVLINK_MSG_ID_SYS_STATUS: 4,
    mav.MAVLINK_MSG_ID_GPS_RAW_INT: 21,  # MSG_GPS_RAW
    mav.MAVLINK_MSG_ID_SYSTEM_TIME: 25,
    mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 49,  # MSG_LOCAL_POSITION
    mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 62,  # MSG_ORIGIN
    mav.MAVLINK_MSG_ID_HOME_POSITION: 63,  # MSG_HOME
    mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 65,
    mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION: 66,
}
"""MAVLink id -> `ap_message` number (`libraries/GCS_MAVLink/ap_message.h`, the enum's order),
for the messages the emulator streams; ids not listed (HIGHRES_IMU, ATTITUDE_TARGET) sort
after these, by MAVLink id."""
UNNUMBERED_BASE = 1000
SPECIAL_DEFERRED = frozenset({mav.MAVLINK_MSG_ID_HEARTBEAT})
"""Sent by `deferred_message`, ahead of every bucket, never in one."""


class ArduPilotSendOrder:
    """ArduPilot's bucket assignment, kept as the streams are set, and the send order it gives.

    Pure bookkeeping: `set_interval` / `remove` follow SET_MESSAGE_INTERVAL (and
    REQUEST_DATA_STREAM), `order` sorts the message ids of one instant.
    """

    def __init__(self, extensions: frozenset[int] = frozenset()) -> None:
        self.extensions = extensions  # the emulator's own messages (no ap_message)
        self._slots: list[int] = []  # interval (ns) per bucket, 0 = free
        self._members: list[set[int]] = []
        self._bucket_of: dict[int, int] = {}

    def set_interval(self, msg_id: int, interval_ns: int) -> None:
        """A stream at `interval_ns` (> 0): join that interval's bucket, else the first free."""
        if msg_id in SPECIAL_DEFERRED:
            return
        slot = self._bucket_of.get(msg_id)
        if slot is not None:
            if self._slots[slot] == interval_ns:
                return
            self.remove(msg_id)
        for i, interval in enumerate(self._slots):
            if interval == interval_ns:
                self._join(msg_id, i)
                return
        free = next((i for i, interval in enumerate(self._slots) if interval == 0), None)
        if free is None:
            self._slots.append(interval_ns)
            self._members.append(set())
            free = len(self._slots) - 1
        self._slots[free] = interval_ns
        self._join(msg_id, free)

    def remove(self, msg_id: int) -> None:
        """The stream stopped: out of its bucket, which is freed when empty."""
        slot = self._bucket_of.pop(msg_id, None)
        if slot is None:
            return
        members = self._members[slot]
        members.discard(msg_id)
        if not members:
            self._slots[slot] = 0

    def _join(self, msg_id: int, slot: int) -> None:
        self._members[slot].add(msg_id)
        self._bucket_of[msg_id] = slot

    def sort_key(self, msg_id: int, marker_id: int | None) -> tuple[int, int, int]:
        """(stage, bucket, rank): HEARTBEAT, the buckets in index order (each lowest
        `ap_message` first), the emulator's extensions, then the lockstep marker."""
        if msg_id == marker_id:
            return (3, 0, 0)
        if msg_id in self.extensions:
            return (2, 0, msg_id)
        if msg_id in SPECIAL_DEFERRED:
            return (0, 0, AP_MESSAGE_IDS[msg_id])
        rank = AP_MESSAGE_IDS.get(msg_id, UNNUMBERED_BASE + msg_id)
        return (1, self._bucket_of.get(msg_id, len(self._slots)), rank)

    def order(self, msg_ids: list[int], marker_id: int | None = None) -> list[int]:
        """`msg_ids` in the order ArduPilot would send them if all were due at one instant."""
        return sorted(msg_ids, key=lambda i: self.sort_key(i, marker_id))
