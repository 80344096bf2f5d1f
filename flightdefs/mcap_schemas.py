"""What the ground station's log and the emulator's log agree on, so one reader reads both.

Topic and frame names, the NED-in-map transform, the JSON Schemas of the channels both write
(`flatsmc.MavlinkRaw`, Foxglove's `FrameTransform` and `PoseInFrame` with their published field
names, restricted to the parts we emit) and the MAVLink frame header both decode for
`/mavlink/raw`. The layout of each record is documented in docs/logging.md.
"""

from __future__ import annotations

import math
from typing import Any

Schema = dict[str, Any]

# Topics both logs write -----------------------------------------------------------------------
TOPIC_MAVLINK_RAW = "/mavlink/raw"
TOPIC_TF = "/tf"
TOPIC_POSE = "/vehicle/pose"

# Frames: Foxglove's 3D panel is z-up, so a fixed transform maps our NED world frame into an ENU
# frame "map"; everything else is published in NED.
FRAME_MAP = "map"
FRAME_NED = "ned"
FRAME_BODY = "base_frd"
_HALF_SQRT2 = math.sqrt(0.5)
MAP_FROM_NED_XYZW = {"x": _HALF_SQRT2, "y": _HALF_SQRT2, "z": 0.0, "w": 0.0}
"""Orientation of NED in the ENU "map" frame: 180 deg about (1, 1, 0)/sqrt(2) (x <-> y, z flips)."""

MAVLINK_RAW_SCHEMA: Schema = {
    "title": "flatsmc.MavlinkRaw",
    "description": "One MAVLink frame exactly as sent or received (base64), with its header.",
    "type": "object",
    "properties": {
        "direction": {"enum": ["in", "out"]},
        "type": {"type": "string"},
        "sysid": {"type": "integer"},
        "compid": {"type": "integer"},
        "seq": {"type": "integer"},
        "msgid": {"type": "integer"},
        "frame_b64": {"type": "string", "contentEncoding": "base64"},
    },
    "required": ["direction", "type", "sysid", "compid", "seq", "msgid", "frame_b64"],
}

# Foxglove well-known schemas (JSON encoding) -------------------------------------------------
TIME: Schema = {
    "type": "object",
    "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer"}},
    "required": ["sec", "nsec"],
}
VEC3: Schema = {
    "type": "object",
    "properties": {a: {"type": "number"} for a in "xyz"},
    "required": list("xyz"),
}
QUAT: Schema = {
    "type": "object",
    "properties": {a: {"type": "number"} for a in "xyzw"},
    "required": list("xyzw"),
}
POSE: Schema = {
    "type": "object",
    "properties": {"position": VEC3, "orientation": QUAT},
    "required": ["position", "orientation"],
}

# Foxglove's published schemas as data: their dict layout repeats on purpose (one schema per message
# type; tests/integration/test_flight_log_roundtrip.py validates every logged message).
FRAME_TRANSFORM_SCHEMA: Schema = {
    "title": "foxglove.FrameTransform",
    "type": "object",
    "properties": {
        "timestamp": TIME,
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": VEC3,
        "rotation": QUAT,
    },
    "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
}

POSE_IN_FRAME_SCHEMA: Schema = {
    "title": "foxglove.PoseInFrame",
    "type": "object",
    "properties": {"timestamp": TIME, "frame_id": {"type": "string"}, "pose": POSE},
    "required": ["timestamp", "frame_id", "pose"],
}


def stamp(t_ns: int) -> dict[str, int]:
    """A foxglove Time ({sec, nsec}) from integer nanoseconds (>= 0)."""
    sec, nsec = divmod(max(int(t_ns), 0), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def frame_header(raw: bytes) -> tuple[int, int, int, int]:
    """(seq, sysid, compid, msgid) of a MAVLink 1 or 2 frame; -1s if it is neither."""
    if len(raw) >= 10 and raw[0] == 0xFD:
        return raw[4], raw[5], raw[6], raw[7] | (raw[8] << 8) | (raw[9] << 16)
    if len(raw) >= 6 and raw[0] == 0xFE:
        return raw[2], raw[3], raw[4], raw[5]
    return -1, -1, -1, -1
