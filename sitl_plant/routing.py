"""Routing the emulator's packets among several ground stations on one UDP endpoint.

Modelled on ArduPilot's `libraries/GCS_MAVLink/MAVLink_routing.cpp`: every link (here: every
UDP peer address that has sent us something) is a channel; the systems seen on a channel are
learnt from the packets it sends; a packet with a `target_system` goes only to the channels
where that system was seen (to all when it is 0 or unknown), everything else (heartbeats,
streams, STATUSTEXT) to every channel. So a COMMAND_ACK or a mission reply reaches the
ground station that asked, while a second station (MAVProxy watching, sysid 254) sees the same
telemetry as the one flying (sysid 255). PX4 forwards between its MAVLink instances in the same
spirit (`mavlink_main.cpp` `forward_message`: a targeted message only where the target lives).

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

    def destinations(self, packet: bytes, now_wall_s: float) -> list[Address]:
        """The peers one outgoing packet goes to."""
        live = [
            a
            for a, t in self._last_heard_wall_s.items()
            if now_wall_s - t <= PEER_IDLE_WALL_S or a == self._latest
        ]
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
