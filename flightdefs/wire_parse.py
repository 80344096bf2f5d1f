"""One parse per read (a datagram or a stream chunk): a MAVLink 2 frame reader for the
messages a receiver actually reads, with pymavlink's own parser behind it for everything else
(issue 18, the lean wire path).

pymavlink's `MAVLink.parse_buffer` feeds the datagram into its byte buffer, re-slices the buffer
per frame, copies the CRC input into a new bytearray, and for each frame walks a generic decode
(signing checks, field re-ordering loops, string stripping) before it builds the message. Here
a datagram is split with the header's own length, the checksum is pymavlink's x25
(`flightdefs/mavlink_frame.py`, fastcrc where installed) over a memoryview plus CRC_EXTRA, and the
payload is zero-extended (MAVLink 2 trailing-zero truncation) and unpacked with the message
class's precompiled `struct.Struct`, the fields put in declared order by a table made once per
class. The message built is the same pymavlink object with the same header, buffer, payload
and CRC attributes that `MAVLink.decode` gives (`tests/unit/test_wire_parse.py` checks that
against pymavlink on random frames).

What stays pymavlink's, byte for byte: a frame that does not start with the MAVLink 2 magic
(MAVLink 1, garbage: the rest of the datagram goes to pymavlink, which skips garbage as one
BAD_DATA), a frame cut short by the end of a read (pymavlink buffers it; the next read gives
pymavlink just the bytes that finish it, by pymavlink's own `expected_length`, and the rest
takes the fast path again, so a byte stream — tcp:, serial — is read as fast as datagrams),
signed frames and any other incompatibility flag, message ids the dialect does not
know, a checksum that does not match (pymavlink's BAD_DATA, with its reason) and every id not
in `fast_ids` unless `raw_others` is set. pymavlink splits a frame exactly where this reader
does (the length byte, +13 with the signed flag), so handing it one frame at a time gives what
it would have given for the whole datagram.

`raw_others`: frames of ids outside `fast_ids` (known to the dialect, unsigned, checksum
correct) come back as `RawFrame` (header fields + the frame's bytes) and are not decoded at all:
a receiver that logs them decodes them elsewhere (the flight log's writer thread).

No I/O and no clock; the caller owns the pymavlink `MAVLink` object whose buffer and counters
(total_packets_received, total_bytes_received, total_receive_errors) stay as pymavlink keeps
them.
"""

from __future__ import annotations

import operator
import struct
from collections.abc import Iterable
from typing import Any, NamedTuple

from flightdefs.mavlink_frame import CHECKSUM_LEN, HEADER_LEN_V2, HEADER_V2, MAGIC_V2, frame_crc

SIGNATURE_LEN = 13
IFLAG_SIGNED = 0x01
_MAGICS = (MAGIC_V2, 0xFE)  # a frame pymavlink can hold partly: MAVLink 2 or 1


class RawFrame(NamedTuple):
    """A valid MAVLink 2 frame (checksum checked) that was not decoded: header + bytes."""

    msg_id: int
    seq: int
    src_system: int
    src_component: int
    frame: bytes


class _Plan:
    """How one message class is decoded: its struct, CRC_EXTRA, and the declared-order table
    made once (per field: an index into the unpacked tuple, or a slice for a number array; the
    fields that unpack to bytes, which pymavlink strips of trailing NULs)."""

    __slots__ = ("cls", "crc_extra", "getter", "parts", "size", "strip", "unpacker")

    def __init__(self, cls: Any) -> None:
        self.cls = cls
        self.unpacker: struct.Struct = cls.unpacker
        self.size = int(cls.unpacker.size)
        self.crc_extra = bytes([int(cls.crc_extra)])
        lengths = [int(n) for n in cls.lengths]
        zero = self.unpacker.unpack(bytes(self.size))
        parts: list[int | slice] = []
        for order in cls.orders:
            tip = sum(lengths[:order])
            # as pymavlink's decode: one item, or a char array (one bytes item), or a list
            if lengths[order] == 1 or isinstance(zero[tip], bytes):
                parts.append(tip)
            else:
                parts.append(slice(tip, tip + lengths[order]))
        self.parts = tuple(parts)
        self.strip = tuple(k for k, p in enumerate(parts) if isinstance(p, int)
                           and isinstance(zero[p], bytes))  # fmt: skip
        # no arrays: declared order is a permutation of the struct's items
        self.getter: Any = None
        if all(isinstance(p, int) for p in parts) and len(parts) > 1:
            self.getter = operator.itemgetter(*parts)

    def values(self, payload: bytes) -> list[Any]:
        """The constructor arguments pymavlink's decode would pass, from a full-size payload."""
        t = self.unpacker.unpack(payload)
        if self.getter is not None:
            out = list(self.getter(t))
        else:
            out = [t[p] if isinstance(p, int) else list(t[p]) for p in self.parts]
        for k in self.strip:
            out[k] = out[k].rstrip(b"\x00")
        return out


class FrameReader:
    """Splits datagrams into frames and decodes those of `fast_ids` itself (see the module
    docstring); `mav` is the pymavlink `MAVLink` parser everything else goes to."""

    def __init__(self, mav: Any, fast_ids: Iterable[int], raw_others: bool = False) -> None:
        import importlib

        self.mav = mav
        dialect = importlib.import_module(type(mav).__module__)
        self._dialect = dialect
        self._header_cls = dialect.MAVLink_header
        self._map: dict[int, Any] = dialect.mavlink_map
        self._plans: dict[int, _Plan] = {}
        self.fast_ids = frozenset(int(i) for i in fast_ids)
        self.raw_others = raw_others
        self.fast_frames = 0  # frames decoded here
        self.raw_frames = 0  # frames handed out as RawFrame
        self.fallback_bytes = 0  # bytes handed to pymavlink

    def _plan(self, msg_id: int) -> _Plan:
        plan = self._plans.get(msg_id)
        if plan is None:
            plan = self._plans[msg_id] = _Plan(self._map[msg_id])
        return plan

    def _fallback(self, chunk: bytes | memoryview, out: list[Any]) -> None:
        self.fallback_bytes += len(chunk)
        got = self.mav.parse_buffer(bytes(chunk))
        if got:
            out.extend(got)

    def parse(self, data: bytes) -> list[Any]:
        """The frames of one read: pymavlink messages (BAD_DATA included, as pymavlink makes
        them) and, with `raw_others`, `RawFrame`s; in the order they are on the wire."""
        out: list[Any] = []
        mav = self.mav
        n = len(data)
        view = memoryview(data)
        i = 0
        if len(mav.buf) - mav.buf_index > 0:  # pymavlink holds a partial frame: it continues
            i = self._complete(view, out)
        while i < n:
            if data[i] != MAGIC_V2 or n - i < HEADER_LEN_V2 + CHECKSUM_LEN:
                self._fallback(view[i:], out)
                return out
            _, plen, incompat, compat, seq, sysid, compid, id_lo, id_hi = HEADER_V2.unpack_from(
                data, i
            )
            flen = HEADER_LEN_V2 + plen + CHECKSUM_LEN
            if incompat & IFLAG_SIGNED:
                flen += SIGNATURE_LEN
            end = i + flen
            if end > n:
                self._fallback(view[i:], out)  # cut short: pymavlink keeps it buffered
                return out
            msg_id = id_lo | (id_hi << 16)
            fast = msg_id in self.fast_ids
            if incompat or msg_id not in self._map or not (fast or self.raw_others):
                self._fallback(view[i:end], out)
                i = end
                continue
            plan = self._plan(msg_id)
            wire_crc = data[end - 2] | (data[end - 1] << 8)
            if frame_crc(view[i + 1 : end - CHECKSUM_LEN], plan.crc_extra) != wire_crc:
                self._fallback(view[i:end], out)  # pymavlink's BAD_DATA and its reason
                i = end
                continue
            frame = data[i:end]
            mav.total_bytes_received += flen
            mav.total_packets_received += 1
            if fast:
                out.append(self._decode(plan, frame, plen, incompat, compat, seq, sysid,
                                        compid, msg_id, wire_crc))  # fmt: skip
                self.fast_frames += 1
            else:
                out.append(RawFrame(msg_id, seq, sysid, compid, frame))
                self.raw_frames += 1
            i = end
        return out

    def _complete(self, view: memoryview, out: list[Any]) -> int:
        """Feed pymavlink only the bytes that finish the frame it holds (3 first, so it knows
        the frame's length, when it holds fewer); returns where the fast path resumes. Not a
        frame start in its buffer (garbage kept by a non-robust parser): all of it goes."""
        mav = self.mav
        n = len(view)
        i = 0
        while i < n:
            held = len(mav.buf) - mav.buf_index
            if held <= 0:
                break
            if mav.buf[mav.buf_index] not in _MAGICS:
                self._fallback(view[i:], out)
                return n
            # pymavlink's own length of the frame it holds (the length byte, +13 signed)
            need = 3 - held if held < 3 else int(mav.expected_length) - held
            if need <= 0:
                self._fallback(view[i:], out)
                return n
            try:
                self._fallback(view[i : i + need], out)
            except Exception:
                # a non-robust parser raised: it would have held the rest of the read as well
                rest = view[i + need :]
                mav.buf.extend(rest)
                mav.total_bytes_received += len(rest)
                self.fallback_bytes += len(rest)
                raise
            i += need
        return min(i, n)

    def _decode(self, plan: _Plan, frame: bytes, plen: int, incompat: int, compat: int,
                seq: int, sysid: int, compid: int, msg_id: int, crc: int) -> Any:  # fmt: skip
        """The message `MAVLink.decode` builds for this (unsigned, checked) frame."""
        payload = frame[HEADER_LEN_V2 : HEADER_LEN_V2 + plen]
        size = plan.size
        if plen < size:
            payload = payload + bytes(size - plen)  # MAVLink 2 trailing-zero truncation
        elif plen > size:
            payload = payload[:size]  # extension fields this dialect does not have
        try:
            m = plan.cls(*plan.values(payload))
        except Exception:
            # pymavlink reports "Unable to instantiate" as BAD_DATA: let it say so
            out: list[Any] = []
            self.mav.total_bytes_received -= len(frame)
            self.mav.total_packets_received -= 1
            self._fallback(frame, out)
            return out[0]
        msgbuf = bytearray(frame)
        m._signed = False
        m._msgbuf = msgbuf
        m._payload = msgbuf[6:-2]
        m._crc = crc
        m._header = self._header_cls(msg_id, incompat, compat, plen, seq, sysid, compid)
        return m
