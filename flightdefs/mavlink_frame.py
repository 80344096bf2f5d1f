"""MAVLink 2 framing shared by the fast wire paths: the header layout and the frame checksum.

Three places frame or check MAVLink 2 without pymavlink's per-message objects: the emulator's
telemetry packer (`sitl_plant/wire_pack.py`), the ground station's preallocated setpoint packer
(`gcs/link/codec.py`, `AttitudeTargetPacker`) and the frame reader (`flightdefs/wire_parse.py`).
They share these pieces so the bytes they write and the checks they make are pymavlink's by one
definition: the checksum is CRC-16/MCRF4XX (MAVLink's x25) from the length byte through the
payload, then the message's CRC_EXTRA byte, computed by the function pymavlink's own `x25crc`
calls (fastcrc's `mcrf4xx` when installed), or by `x25crc` itself otherwise.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as _dialect

MAGIC_V2 = 0xFD
HEADER_LEN_V2 = 10
CHECKSUM_LEN = 2
HEADER_V2 = struct.Struct("<BBBBBBBHB")
"""magic, payload length, incompat, compat flags, seq, sysid, compid, msg id low 16, high 8."""
CHECKSUM = struct.Struct("<H")

_MCRF4XX: Callable[[Any, int], int] | None = getattr(_dialect, "mcrf4xx", None)


def frame_crc(after_magic: bytes | bytearray | memoryview, crc_extra: bytes) -> int:
    """The checksum of a MAVLink 2 frame: `after_magic` runs from the length byte through the
    payload (as sent, truncated), `crc_extra` is the message's CRC_EXTRA as one byte."""
    if _MCRF4XX is not None:
        return _MCRF4XX(crc_extra, _MCRF4XX(after_magic, 0xFFFF))
    crc = _dialect.x25crc(bytes(after_magic))
    crc.accumulate(crc_extra)
    return int(crc.crc)
