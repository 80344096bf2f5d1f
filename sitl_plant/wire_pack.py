"""MAVLink 2 framing of the emulator's outgoing messages, byte for byte what pymavlink's
`MAVLink.send` writes (unsigned; signing is added later by `sitl_plant.link_signing`), at a
fraction of its cost (issue 18: the per-tick telemetry encoding).

pymavlink packs the payload with the message class's precompiled `struct.Struct` (kept here),
then strips trailing zero bytes one at a time in a Python loop (a DEBUG_FLOAT_ARRAY of 13
values has 180 of them), builds a header object and bytearray copies. Here the strip is
`bytes.rstrip` and the header one precompiled `struct.pack`; header layout and checksum are
the ones the gcs's packer and frame reader use (`flightdefs/mavlink_frame.py`: pymavlink's own
x25 with fastcrc called directly when pymavlink has it),
and each message class's fields are read by one precompiled `operator.attrgetter`.
`tests/unit/test_wire_pack.py` checks every frame of emulator flights against pymavlink's own
bytes.
"""

from __future__ import annotations

from collections.abc import Sequence
from operator import attrgetter
from typing import Any

from flightdefs.mavlink_frame import HEADER_V2, MAGIC_V2, frame_crc


class _Plan:
    """How one message class's fields go into its payload struct (wire order)."""

    __slots__ = ("any_expand", "crc_extra", "expands", "fields", "getter", "msg_id", "unpacker")

    def __init__(self, cls: Any) -> None:
        types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
        # (attribute, expand): arrays of numbers are expanded, char arrays go as raw bytes
        self.fields: list[tuple[str, bool]] = []
        for name, length in zip(cls.ordered_fieldnames, cls.array_lengths, strict=True):
            if types[name] == "char":
                self.fields.append((f"_{name}_raw" if length else name, False))
            else:
                self.fields.append((name, length > 0))
        self.unpacker = cls.unpacker
        self.msg_id = int(cls.id)
        self.crc_extra = bytes([int(cls.crc_extra)])
        names = [attr for attr, _ in self.fields]
        # every field in wire order, as a tuple (attrgetter of one name returns the value)
        self.getter = attrgetter(*names) if len(names) > 1 else (lambda m: (getattr(m, names[0]),))
        self.expands = tuple(expand for _, expand in self.fields)
        self.any_expand = any(self.expands)


class FramePacker:
    """Frames messages as `mav.send(msg)` would (same sequence numbers and counters on `mav`),
    returning the bytes instead of writing them. `mav` must not sign (the emulator signs
    after the link impairment, see sitl_plant/endpoint.py)."""

    def __init__(self, mav: Any) -> None:
        self.mav = mav
        self._plans: dict[type, _Plan] = {}

    def pack(self, msg: Any) -> bytes:
        cls = type(msg)
        plan = self._plans.get(cls)
        if plan is None:
            plan = self._plans[cls] = _Plan(cls)
        got: Sequence[Any] = plan.getter(msg)
        if plan.any_expand:
            values: list[Any] = []
            for value, expand in zip(got, plan.expands, strict=True):
                if expand:
                    values.extend(value)
                else:
                    values.append(value)
            got = values
        # MAVLink 2 drops the payload's trailing zero bytes, keeping at least one
        payload = plan.unpacker.pack(*got).rstrip(b"\0") or b"\0"
        mav = self.mav
        msg_id = plan.msg_id
        header = HEADER_V2.pack(MAGIC_V2, len(payload), 0, 0, mav.seq, mav.srcSystem,
                                mav.srcComponent, msg_id & 0xFFFF, msg_id >> 16)  # fmt: skip
        body: bytes = header + payload
        frame = body + frame_crc(body[1:], plan.crc_extra).to_bytes(2, "little")
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(frame)
        return frame
