"""JSON Schemas of every JSON channel, and the channel (topic) names.

Our own channels' schemas are generated from the dataclasses (field names and types), so they
cannot drift from the records. Foxglove's well-known schemas (foxglove.FrameTransform,
foxglove.PoseInFrame, foxglove.SceneUpdate, foxglove.Log) are written with their published field
names, restricted to the parts we emit. MAVLink message schemas are generated per message type
from pymavlink's field tables.
"""

from __future__ import annotations

import json
from dataclasses import fields
from typing import Any

# the channels both logs write (re-exported: the gcs side reads them as schemas.*)
from flightdefs.mcap_schemas import FRAME_BODY as FRAME_BODY
from flightdefs.mcap_schemas import FRAME_MAP as FRAME_MAP
from flightdefs.mcap_schemas import FRAME_NED as FRAME_NED
from flightdefs.mcap_schemas import FRAME_TRANSFORM_SCHEMA as FRAME_TRANSFORM_SCHEMA
from flightdefs.mcap_schemas import MAVLINK_RAW_SCHEMA as MAVLINK_RAW_SCHEMA
from flightdefs.mcap_schemas import POSE as POSE
from flightdefs.mcap_schemas import POSE_IN_FRAME_SCHEMA as POSE_IN_FRAME_SCHEMA
from flightdefs.mcap_schemas import QUAT as QUAT
from flightdefs.mcap_schemas import TIME as TIME
from flightdefs.mcap_schemas import TOPIC_MAVLINK_RAW as TOPIC_MAVLINK_RAW
from flightdefs.mcap_schemas import TOPIC_POSE as TOPIC_POSE
from flightdefs.mcap_schemas import TOPIC_TF as TOPIC_TF
from flightdefs.mcap_schemas import VEC3 as VEC3
from flightdefs.mcap_schemas import Schema as Schema
from gcs.flightlog.records import SETPOINT_KINDS, ControllerStepRecord
from gcs.laws.base import LawDiagnostics
from gcs.types import VehicleState
from trajectories import FlatOutput

# Topics ------------------------------------------------------------------------------------
TOPIC_STEP = "/controller/step"
TOPIC_PHASE = "/phase"
TOPIC_EVENTS = "/events"
TOPIC_REFERENCE = "/reference/point"
TOPIC_PATH = "/plan/path"
TOPIC_GROUND = "/controller/ground"  # the core's own setpoints next to the ground
TOPIC_TRUTH = "/vehicle/truth"  # the emulator's true state (SIM_TRUTH) while tracking
TOPIC_TRUTH_POSE = "/vehicle/truth_pose"  # the same as a foxglove.PoseInFrame (3D panel)
MAVLINK_DECODED_PREFIX = "/mavlink/"  # + "in/<TYPE>" or "out/<TYPE>"


NULLABLE_NUMBER: Schema = {"type": ["number", "null"]}
NUMBER_ARRAY: Schema = {"type": "array", "items": NULLABLE_NUMBER}


def _dataclass_schema(cls: type, title: str) -> Schema:
    props: dict[str, Schema] = {}
    for f in fields(cls):
        ann = str(f.type)
        if "FloatArray" in ann:
            props[f.name] = NUMBER_ARRAY
        elif ann == "float":
            props[f.name] = NULLABLE_NUMBER
        elif ann == "str":
            props[f.name] = {"type": "string"}
        elif ann == "bool":
            props[f.name] = {"type": "boolean"}
        else:
            raise TypeError(f"{cls.__name__}.{f.name}: no schema for {ann}")
    return {
        "title": title,
        "type": "object",
        "properties": props,
        "required": sorted(props),
    }


def setpoint_schema() -> Schema:
    variants = []
    for kind, cls in SETPOINT_KINDS.items():
        s = _dataclass_schema(cls, cls.__name__)
        s["properties"]["kind"] = {"const": kind}
        s["required"] = sorted([*s["required"], "kind"])
        variants.append(s)
    return {"oneOf": variants}


def controller_step_schema() -> Schema:
    nested: dict[str, Schema] = {
        "state": _dataclass_schema(VehicleState, "VehicleState"),
        "reference": _dataclass_schema(FlatOutput, "FlatOutput"),
        "raw_setpoint": setpoint_schema(),
        "setpoint": setpoint_schema(),
        "diagnostics": _dataclass_schema(LawDiagnostics, "LawDiagnostics"),
    }
    props: dict[str, Schema] = {}
    for f in fields(ControllerStepRecord):
        if f.name in nested:
            props[f.name] = nested[f.name]
        elif str(f.type) == "str":
            props[f.name] = {"type": "string"}
        else:
            props[f.name] = NULLABLE_NUMBER
    return {
        "title": "flatsmc.ControllerStep",
        "description": "One control step: state estimate, reference flat output, setpoint "
        "before/after validation, errors, sliding surfaces, v terms, loop timing (SI, NED).",
        "type": "object",
        "properties": props,
        "required": sorted(props),
    }


_NUM3: Schema = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
_NUMBER: Schema = {"type": "number"}


def _phase_record(title: str, description: str, fields: Schema, also_required: list[str]) -> Schema:
    """A flatsmc record of a flight phase on the vehicle clock: `t_vehicle_s` and `phase`
    (both required) first, then `fields` (the ground-step and truth channels)."""
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": {"t_vehicle_s": _NUMBER, "phase": {"type": "string"}, **fields},
        "required": ["t_vehicle_s", "phase", *also_required],
    }


GROUND_STEP_SCHEMA = _phase_record(
    "flatsmc.GroundStep",
    "A setpoint the flight core sent itself next to the ground (lift-off ramp, touchdown "
    "spool-down, idle): level on the reference heading (SI, NED, vehicle time).",
    {
        "stage": {"type": "string"},
        "thrust_norm": _NUMBER,
        "yaw_rad": _NUMBER,
        "pos_ned_m": _NUM3,
        "vel_ned_m_s": _NUM3,
        "landed": {"type": ["boolean", "null"]},
    },
    ["thrust_norm", "yaw_rad"],
)
TRUTH_SCHEMA = _phase_record(
    "flatsmc.TruthState",
    "The emulator's true state (DEBUG_FLOAT_ARRAY SIM_TRUTH) and the reference position at its "
    "time, logged while tracking (SI, NED, vehicle time).",
    {
        "pos_ned_m": _NUM3,
        "vel_ned_m_s": _NUM3,
        "q_ned_frd": {"type": "array", "items": _NUMBER},
        "omega_frd_rad_s": _NUM3,
        "ref_pos_ned_m": _NUM3,
        "pos_err_m": _NUMBER,
    },
    ["pos_ned_m", "ref_pos_ned_m", "pos_err_m"],
)
PHASE_SCHEMA: Schema = {
    "title": "flatsmc.Phase",
    "type": "object",
    "properties": {"phase": {"type": "string"}},
    "required": ["phase"],
}

# Foxglove well-known schemas (JSON encoding; the shared ones in flightdefs.mcap_schemas) ------
_COLOR: Schema = {
    "type": "object",
    "properties": {c: {"type": "number"} for c in "rgba"},
    "required": list("rgba"),
}

_SPHERE: Schema = {
    "type": "object",
    "properties": {"pose": POSE, "size": VEC3, "color": _COLOR},
    "required": ["pose", "size", "color"],
}
_LINE: Schema = {
    "type": "object",
    "properties": {
        "type": {"type": "integer", "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"},
        "pose": POSE,
        "thickness": {"type": "number"},
        "scale_invariant": {"type": "boolean"},
        "points": {"type": "array", "items": VEC3},
        "color": _COLOR,
        "colors": {"type": "array", "items": _COLOR},
        "indices": {"type": "array", "items": {"type": "integer"}},
    },
    "required": ["type", "pose", "thickness", "scale_invariant", "points", "color"],
}
_EMPTY_ARRAY: Schema = {"type": "array"}
_ENTITY: Schema = {
    "type": "object",
    "properties": {
        "timestamp": TIME,
        "frame_id": {"type": "string"},
        "id": {"type": "string"},
        "lifetime": TIME,
        "frame_locked": {"type": "boolean"},
        "metadata": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {"key": {"type": "string"}, "value": {"type": "string"}},
            },
        },
        "arrows": _EMPTY_ARRAY,
        "cubes": _EMPTY_ARRAY,
        "spheres": {"type": "array", "items": _SPHERE},
        "cylinders": _EMPTY_ARRAY,
        "lines": {"type": "array", "items": _LINE},
        "triangles": _EMPTY_ARRAY,
        "texts": _EMPTY_ARRAY,
        "models": _EMPTY_ARRAY,
    },
    "required": ["timestamp", "frame_id", "id", "lifetime", "frame_locked"],
}
# Foxglove's published schemas as data: their dict layout repeats on purpose (one schema per message
# type; tests/integration/test_flight_log_roundtrip.py validates every logged message).
SCENE_UPDATE_SCHEMA: Schema = {
    "title": "foxglove.SceneUpdate",
    "type": "object",
    "properties": {
        "deletions": {"type": "array"},
        "entities": {"type": "array", "items": _ENTITY},
    },
    "required": ["deletions", "entities"],
}

LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4}
"""foxglove.Log level enum values (UNKNOWN 0, ..., FATAL 5)."""

LOG_SCHEMA: Schema = {
    "title": "foxglove.Log",
    "type": "object",
    "properties": {
        "timestamp": TIME,
        "level": {"type": "integer", "minimum": 0, "maximum": 5},
        "message": {"type": "string"},
        "name": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer", "minimum": 0},
    },
    "required": ["timestamp", "level", "message", "name", "file", "line"],
}


# MAVLink decoded messages --------------------------------------------------------------------
def _mav_field(ftype: str, array_len: int) -> Schema:
    if ftype == "char":
        return {"type": "string"}
    # int8_t ... uint64_t and uint8_t_mavlink_version are integers; float/double numbers
    base: Schema = {"type": "integer"} if "int" in ftype else NULLABLE_NUMBER
    if array_len:
        return {"type": "array", "items": base}
    return base


def mavlink_schema(msg_type: str, msg: Any) -> Schema:
    """JSON Schema of one decoded MAVLink message type (from pymavlink's field tables)."""
    props: dict[str, Schema] = {"mavpackettype": {"const": msg_type}}
    names = list(getattr(msg, "fieldnames", []))
    types = dict(zip(names, getattr(msg, "fieldtypes", []), strict=False))
    # array_lengths follow the wire order (ordered_fieldnames), fieldtypes the declaration order
    lengths = dict(
        zip(getattr(msg, "ordered_fieldnames", []), getattr(msg, "array_lengths", []), strict=False)
    )
    for name in names:
        field = _mav_field(types.get(name, "float"), lengths.get(name, 0))
        props[name] = {"anyOf": [field, {"type": "null"}]}
    return {
        "title": f"mavlink.{msg_type}",
        "type": "object",
        "properties": props,
        "required": ["mavpackettype"],
    }


MAVLINK_UNKNOWN_SCHEMA: Schema = {"title": "mavlink.UNKNOWN", "type": "object"}


def schema_bytes(schema: Schema) -> bytes:
    return json.dumps(schema, separators=(",", ":"), sort_keys=True).encode()
