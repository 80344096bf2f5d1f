"""Routing the emulator's packets among several ground stations on one UDP endpoint.

Modelled on ArduPilot's `libraries/GCS_MAVLink/MAVLink_routing.cpp`: every link (here: every
UDP peer address that has sent us something) is a channel; the systems seen on a channel are
learnt from the packets it sends; a packet with a `target_system` goes only to the channels
where that system was seen (to all when it is 0 or unknown), everything else (heartbeats,
streams, STATUSTEXT) to every channel. So a COMMAND_ACK or a mission reply reaches the
ground station that asked, while a second station (MAVProxy watching, sysid 254) sees the same
telemetry as the one flying (sysid 255). PX4 forwards between its MAVLink instances in the same
spirit (`mavlink_main.cpp` `forward_message`: a targeted message only where the target lives).

Replies without a target field go where the autopilots send them: on the channel the request
came in on. A TIMESYNC answer (tc1 != 0) goes to the peers that sent a request with its ts1
(ArduPilot `GCS_Common.cpp` `handle_timesync`: `mavlink_msg_timesync_send(chan, ...)`; PX4
`mavlink_timesync.cpp`, on the receiving instance); the vehicle's own requests (tc1 = 0) to all.
PARAM_VALUE: the answer to PARAM_REQUEST_READ and the PARAM_REQUEST_LIST download go to the
asker only (ArduPilot `GCS_Param.cpp` queues the reply with the request's channel and streams a
list on the requesting channel; PX4 `mavlink_parameters.cpp` `send_param` on the receiving
instance, `_send_all_index` per instance), the PARAM_VALUE after a PARAM_SET to every channel
(ArduPilot `GCS::send_parameter_value`: `send_to_active_channels`; PX4 answers the setter and
every instance's `send_untransmitted` sends the changed value), as does any PARAM_VALUE no
request is waiting for. Requests are matched by content (ts1; parameter name or index) and
forgotten after REPLY_WAIT_WALL_S of wall-clock time.

Peers are remembered by wall-clock time (`now_wall_s`, `time.monotonic()` seconds): one not
heard from for PEER_IDLE_WALL_S stops getting packets, except the most recent one, which keeps
getting everything (a client that sends once and then only listens still works, as before).
Pure: the caller passes the time and does the sending.
"""

from __future__ import annotations

import struct
from functools import cache

from pymavlink.dialects.v20 import common as mav

PEER_IDLE_WALL_S = 10.0
"""A UDP peer silent this long (wall clock) is dropped, unless it is the most recent one."""
REPLY_WAIT_WALL_S = 5.0
"""A request's reply is routed to its asker if it comes within this long (wall clock)."""

Address = tuple[str, int]

_MAVLINK2, _MAVLINK1 = 0xFD, 0xFE


@cache
def _target_offset(msg_id: int) -> int | None:
    """Byte offset of `target_system` in a message's wire payload, None if it has none."""
    cls = mav.mavlink_map.get(msg_id)
    if cls is None or "target_system" not in cls.ordered_fieldnames:
        return None
    tokens: list[str] = []
    fmt = cls.unpacker.format
    fmt = fmt.decode() if isinstance(fmt, bytes) else fmt
    i = 1  # skip the byte-order character
    while i < len(fmt):
        j = i
        while fmt[j].isdigit():
            j += 1
        tokens.append(fmt[i : j + 1])
        i = j + 1
    index = cls.ordered_fieldnames.index("target_system")
    return struct.calcsize("<" + "".join(tokens[:index]))


def packet_target_system(packet: bytes) -> int:
    """The target_system of one MAVLink 2 packet built by the emulator (0 = broadcast / none).
    MAVLink 2 trims trailing zero bytes of the payload, so a field past the end is 0."""
    if len(packet) < 10 or packet[0] != _MAVLINK2:
        return 0
    length = packet[1]
    msg_id = packet[7] | packet[8] << 8 | packet[9] << 16
    offset = _target_offset(msg_id)
    if offset is None or offset >= length:
        return 0
    return packet[10 + offset]


_REPLY_IDS = frozenset({mav.MAVLINK_MSG_ID_TIMESYNC, mav.MAVLINK_MSG_ID_PARAM_VALUE})


def _first_msg_id(datagram: bytes) -> int | None:
    """The message id of the datagram's first frame as `_frames` reads it (None: no frame)."""
    if len(datagram) >= 12 and datagram[0] == _MAVLINK2:
        return datagram[7] | datagram[8] << 8 | datagram[9] << 16
    if len(datagram) >= 8 and datagram[0] == _MAVLINK1:
        return datagram[5]
    return None


def _frames(datagram: bytes) -> list[tuple[int, int, bytes]]:
    """(sysid, msg id, payload zero-padded to the message's length) of each MAVLink frame in a
    datagram, up to the first byte that does not start one."""
    out: list[tuple[int, int, bytes]] = []
    i = 0
    while i + 8 <= len(datagram):
        if datagram[i] == _MAVLINK2 and i + 12 <= len(datagram):
            length = datagram[i + 1]
            signed = datagram[i + 2] & 1
            msg_id = datagram[i + 7] | datagram[i + 8] << 8 | datagram[i + 9] << 16
            sysid, start, end = datagram[i + 5], i + 10, i + 10 + length
            i = end + 2 + (13 if signed else 0)
        elif datagram[i] == _MAVLINK1:
            length = datagram[i + 1]
            sysid, msg_id, start, end = datagram[i + 3], datagram[i + 5], i + 6, i + 6 + length
            i = end + 2
        else:
            break
        if i > len(datagram):
            break
        cls = mav.mavlink_map.get(msg_id)
        full = cls.unpacker.size if cls is not None else 0
        out.append((sysid, msg_id, datagram[start:end].ljust(full, b"\0")))
    return out


def _param_name(raw: bytes) -> str:
    return raw.split(b"\0", 1)[0].decode("ascii", "replace")


def datagram_source_system(datagram: bytes) -> int | None:
    """The sysid of the first MAVLink packet in a datagram (None if it does not start one)."""
    if len(datagram) >= 6 and datagram[0] == _MAVLINK2:
        return datagram[5]
    if len(datagram) >= 4 and datagram[0] == _MAVLINK1:
        return datagram[3]
    return None


class PeerTable:
    """UDP peers, the systems seen on each, and where an outgoing packet goes."""

    def __init__(self) -> None:
        self._last_heard_wall_s: dict[Address, float] = {}
        self._systems: dict[Address, set[int]] = {}
        self._latest: Address | None = None
        # requests waiting for their reply: key -> [(asker, wall s)], oldest first
        self._timesync_asks: dict[int, list[tuple[Address, float]]] = {}
        self._param_reads: dict[str | int, list[tuple[Address, float]]] = {}
        self._param_sets: dict[str, list[float]] = {}
        self._param_lists: dict[Address, float] = {}

    def heard(self, addr: Address, datagram: bytes, now_wall_s: float) -> None:
        """A datagram arrived from `addr`: remember the peer and the system that sent it."""
        for old in [a for a, t in self._last_heard_wall_s.items() if a != addr]:
            if now_wall_s - self._last_heard_wall_s[old] > PEER_IDLE_WALL_S:
                del self._last_heard_wall_s[old]
                self._systems.pop(old, None)
        self._last_heard_wall_s[addr] = now_wall_s
        self._latest = addr
        sysid = datagram_source_system(datagram)
        if sysid is not None:
            self._systems.setdefault(addr, set()).add(sysid)
        for _sys, msg_id, payload in _frames(datagram):
            self._learn_request(addr, msg_id, payload, now_wall_s)
        if len(self._timesync_asks) + len(self._param_reads) + len(self._param_sets) > 256:
            self._forget_stale(now_wall_s)  # requests whose replies were lost

    def _forget_stale(self, now_s: float) -> None:
        for ts1 in [k for k, asks in self._timesync_asks.items() if not _fresh(asks, now_s)]:
            del self._timesync_asks[ts1]
        for key in [k for k, asks in self._param_reads.items() if not _fresh(asks, now_s)]:
            del self._param_reads[key]
        for name in [n for n, ts in self._param_sets.items()
                     if all(now_s - t > REPLY_WAIT_WALL_S for t in ts)]:  # fmt: skip
            del self._param_sets[name]

    def _learn_request(self, addr: Address, msg_id: int, payload: bytes, now_s: float) -> None:
        """Remember a request whose untargeted reply goes back to `addr` only."""
        if msg_id == mav.MAVLINK_MSG_ID_TIMESYNC:
            tc1, ts1 = struct.unpack_from("<qq", payload)
            if tc1 == 0:
                self._timesync_asks.setdefault(ts1, []).append((addr, now_s))
        elif msg_id == mav.MAVLINK_MSG_ID_PARAM_REQUEST_READ:
            (index,) = struct.unpack_from("<h", payload)  # param_index first on the wire
            key: str | int = index if index >= 0 else _param_name(payload[4:20])
            self._param_reads.setdefault(key, []).append((addr, now_s))
        elif msg_id == mav.MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
            self._param_lists[addr] = now_s
        elif msg_id == mav.MAVLINK_MSG_ID_PARAM_SET:
            self._param_sets.setdefault(_param_name(payload[6:22]), []).append(now_s)

    def _reply_destinations(self, packet: bytes, now_s: float) -> list[Address] | None:
        """The asker(s) of an untargeted reply (TIMESYNC, PARAM_VALUE); None: every peer."""
        if _first_msg_id(packet) not in _REPLY_IDS:
            return None  # the telemetry of every tick: no frame walk (issue 18)
        frames = _frames(packet)
        if not frames:
            return None
        _sys, msg_id, payload = frames[0]
        if msg_id == mav.MAVLINK_MSG_ID_TIMESYNC:
            tc1, ts1 = struct.unpack_from("<qq", payload)
            asks = _fresh(self._timesync_asks.pop(ts1, []), now_s) if tc1 else []
            return list(dict.fromkeys(a for a, _ in asks)) or None
        if msg_id != mav.MAVLINK_MSG_ID_PARAM_VALUE:
            return None
        _value, count, index = struct.unpack_from("<fHH", payload)
        name = _param_name(payload[8:24])
        sets = [t for t in self._param_sets.pop(name, []) if now_s - t <= REPLY_WAIT_WALL_S]
        if sets:  # a PARAM_SET's echo: every channel
            if sets[1:]:
                self._param_sets[name] = sets[1:]
            return None
        for key in (index, name):
            asks = _fresh(self._param_reads.get(key, []), now_s)
            if asks:
                self._param_reads[key] = asks[1:]
                return [asks[0][0]]
        listing = [a for a, t in self._param_lists.items() if now_s - t <= REPLY_WAIT_WALL_S]
        if not listing:
            return None
        if index >= count - 1:  # the download's last value
            self._param_lists.clear()
        return listing

    def destinations(self, packet: bytes, now_wall_s: float) -> list[Address]:
        """The peers one outgoing packet goes to."""
        live = [
            a
            for a, t in self._last_heard_wall_s.items()
            if now_wall_s - t <= PEER_IDLE_WALL_S or a == self._latest
        ]
        replies = self._reply_destinations(packet, now_wall_s)
        if replies is not None:
            return [a for a in replies if a in live] or live
        target = packet_target_system(packet)
        if target:
            routed = [a for a in live if target in self._systems.get(a, ())]
            if routed:
                return routed
        return live

    @property
    def peers(self) -> list[Address]:
        """Every peer heard from, oldest first."""
        return list(self._last_heard_wall_s)


def _fresh(asks: list[tuple[Address, float]], now_s: float) -> list[tuple[Address, float]]:
    return [(a, t) for a, t in asks if now_s - t <= REPLY_WAIT_WALL_S]
