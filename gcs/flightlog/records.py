"""The controller-step record and its exact JSON form.

One `ControllerStepRecord` is logged per control step. Its JSON form keeps every float at repr
precision (Python's shortest round-trip repr), so decoding a logged step gives back bit-identical
floats: `gcs replay --verify` relies on it. JSON has no NaN/Infinity; non-finite floats are
written as `null` and read back as NaN (LawDiagnostics uses NaN for terms a law does not have).
Field names come from the dataclasses themselves, so the JSON keys never drift from the code.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from gcs.laws.base import LawDiagnostics
from gcs.types import AttitudeThrustSetpoint, Setpoint, TorqueThrustSetpoint, VehicleState
from trajectories import FlatOutput

JsonDict = dict[str, Any]


@dataclass(frozen=True, eq=False)
class ControllerStepRecord:
    """Everything one control step saw and did (inputs, outputs, internals, timing)."""

    t_vehicle_s: float
    law: str
    phase: str
    state: VehicleState
    reference: FlatOutput
    raw_setpoint: Setpoint  # the law's output before validation/clamping
    setpoint: Setpoint  # what was sent
    diagnostics: LawDiagnostics
    deadline_lateness_s: float
    compute_time_s: float


SETPOINT_KINDS: dict[str, type[AttitudeThrustSetpoint] | type[TorqueThrustSetpoint]] = {
    "attitude": AttitudeThrustSetpoint,
    "torque": TorqueThrustSetpoint,
}
"""The `kind` tag written with each setpoint (matches ControlLaw.output_kind)."""


def _names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in fields(cls))


STATE_FIELDS = _names(VehicleState)
REFERENCE_FIELDS = _names(FlatOutput)
DIAGNOSTICS_FIELDS = _names(LawDiagnostics)
SETPOINT_FIELDS = {kind: _names(cls) for kind, cls in SETPOINT_KINDS.items()}
STEP_FIELDS = _names(ControllerStepRecord)
_NESTED = {"state", "reference", "raw_setpoint", "setpoint", "diagnostics"}
STEP_SCALAR_FIELDS = tuple(n for n in STEP_FIELDS if n not in _NESTED)


def _num(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _value(v: Any) -> Any:
    """A JSON-ready value: arrays to lists, non-finite floats to None, exact repr floats."""
    if isinstance(v, np.ndarray):
        lst = v.tolist()
        if all(map(math.isfinite, lst)):
            return lst
        return [x if math.isfinite(x) else None for x in lst]
    if isinstance(v, float):  # also np.float64
        return _num(v)
    if isinstance(v, bool | str | int):
        return v
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return _num(float(v))
    raise TypeError(f"cannot log value of type {type(v).__name__}")


def _obj(obj: Any, names: tuple[str, ...]) -> JsonDict:
    return {n: _value(getattr(obj, n)) for n in names}


def setpoint_kind(sp: Setpoint) -> str:
    """The kind tag of a setpoint ("attitude" or "torque")."""
    return "attitude" if isinstance(sp, AttitudeThrustSetpoint) else "torque"


def setpoint_to_json(sp: Setpoint) -> JsonDict:
    """A setpoint as a JSON object with a `kind` tag."""
    kind = setpoint_kind(sp)
    out: JsonDict = {"kind": kind}
    out.update(_obj(sp, SETPOINT_FIELDS[kind]))
    return out


def step_to_json(rec: ControllerStepRecord) -> JsonDict:
    """The JSON object logged on /controller/step."""
    out: JsonDict = {n: _value(getattr(rec, n)) for n in STEP_SCALAR_FIELDS}
    out["state"] = _obj(rec.state, STATE_FIELDS)
    out["reference"] = _obj(rec.reference, REFERENCE_FIELDS)
    out["raw_setpoint"] = setpoint_to_json(rec.raw_setpoint)
    out["setpoint"] = setpoint_to_json(rec.setpoint)
    out["diagnostics"] = _obj(rec.diagnostics, DIAGNOSTICS_FIELDS)
    return out


def json_safe(v: Any) -> Any:
    """pymavlink's decoded values made JSON-safe: NaN/inf -> None, bytes -> list of ints."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, list | tuple):
        return [json_safe(x) for x in v]
    if isinstance(v, bytes | bytearray):
        return list(v)
    if isinstance(v, int | str | bool) or v is None:
        return v
    if isinstance(v, np.generic):
        return json_safe(v.item())
    return str(v)


def mavlink_fields_json(fields: Mapping[str, Any]) -> dict[str, Any]:
    """`{k: json_safe(v)}` with fast paths for what pymavlink decodes to (ints, finite floats,
    strings, lists of floats): this runs for every MAVLink message in and out."""
    isfinite = math.isfinite
    out: dict[str, Any] = {}
    for k, v in fields.items():
        t = type(v)
        if t is int or t is str:
            out[k] = v
        elif t is float:
            out[k] = v if isfinite(v) else None
        elif t is list and all(type(x) is float and isfinite(x) for x in v):
            out[k] = v.copy()
        else:
            out[k] = json_safe(v)
    return out


def stamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def xyz(v: Any) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def quat_xyzw(q_wxyz: Any) -> dict[str, float]:
    return {
        "x": float(q_wxyz[1]),
        "y": float(q_wxyz[2]),
        "z": float(q_wxyz[3]),
        "w": float(q_wxyz[0]),
    }


_IDENTITY_POSE = {
    "position": {"x": 0.0, "y": 0.0, "z": 0.0},
    "orientation": quat_xyzw([1, 0, 0, 0]),
}


def scene_entity(t_ns: int, frame_id: str, entity_id: str, **primitives: Sequence[Any]) -> JsonDict:
    """A foxglove.SceneUpdate with one entity in `frame_id` holding `primitives`."""
    ent: JsonDict = {
        "timestamp": stamp(t_ns),
        "frame_id": frame_id,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [],
    }
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts"):
        ent[kind] = list(primitives.get(kind, []))
    ent["models"] = []
    return {"deletions": [], "entities": [ent]}


def reference_sphere(pos: Any) -> JsonDict:
    """The reference point's sphere (foxglove SpherePrimitive)."""
    return {
        "pose": {"position": xyz(pos), "orientation": _IDENTITY_POSE["orientation"]},
        "size": {"x": 0.12, "y": 0.12, "z": 0.12},
        "color": {"r": 1.0, "g": 0.3, "b": 0.1, "a": 0.9},
    }


def path_line(points: Any) -> JsonDict:
    """The planned path as a foxglove LinePrimitive (LINE_STRIP)."""
    return {
        "type": 0,  # LINE_STRIP
        "pose": _IDENTITY_POSE,
        "thickness": 0.03,
        "scale_invariant": False,
        "points": [xyz(p) for p in points],
        "color": {"r": 0.1, "g": 0.6, "b": 1.0, "a": 1.0},
        "colors": [],
        "indices": [],
    }


class RecordFormatError(ValueError):
    """A logged JSON object does not have the expected shape."""


def _decode(v: Any) -> Any:
    if v is None:
        return math.nan
    if isinstance(v, list):
        return np.array([math.nan if x is None else x for x in v], dtype=float)
    if isinstance(v, int) and not isinstance(v, bool):
        return float(v)
    return v


def _build(cls: type, names: tuple[str, ...], d: Any) -> Any:
    if not isinstance(d, dict):
        raise RecordFormatError(f"{cls.__name__}: expected an object, got {type(d).__name__}")
    try:
        return cls(**{n: _decode(d[n]) for n in names if n in d})
    except TypeError as exc:
        raise RecordFormatError(f"{cls.__name__}: {exc}") from None


def setpoint_from_json(d: Any) -> Setpoint:
    """Inverse of `setpoint_to_json`."""
    kind = d.get("kind") if isinstance(d, dict) else None
    if kind not in SETPOINT_KINDS:
        raise RecordFormatError(f"setpoint: unknown kind {kind!r}")
    sp: Setpoint = _build(SETPOINT_KINDS[kind], SETPOINT_FIELDS[kind], d)
    return sp


def step_from_json(d: Any) -> ControllerStepRecord:
    """Inverse of `step_to_json` (floats bit-identical; null -> NaN)."""
    if not isinstance(d, dict):
        raise RecordFormatError("controller step: expected an object")
    try:
        scalars = {n: d[n] for n in STEP_SCALAR_FIELDS}
    except KeyError as exc:
        raise RecordFormatError(f"controller step: missing {exc}") from None
    for n in ("t_vehicle_s", "deadline_lateness_s", "compute_time_s"):
        scalars[n] = _decode(scalars[n])
    return ControllerStepRecord(
        state=_build(VehicleState, STATE_FIELDS, d.get("state")),
        reference=_build(FlatOutput, REFERENCE_FIELDS, d.get("reference")),
        raw_setpoint=setpoint_from_json(d.get("raw_setpoint")),
        setpoint=setpoint_from_json(d.get("setpoint")),
        diagnostics=_build(LawDiagnostics, DIAGNOSTICS_FIELDS, d.get("diagnostics")),
        **scalars,
    )


def display_slot(due_ns: int | None, t_ns: int, period_ns: int) -> tuple[bool, int]:
    """Decimation on a grid (link-clock ns): whether a sample at `t_ns` is kept, and when the
    next is due. The slot after a kept one is one period after the slot, not after the sample,
    so samples jittered around twice the display rate still give the display rate; a clock
    that jumped back restarts the grid."""
    if period_ns <= 0:
        return True, t_ns
    if due_ns is not None and 0 < due_ns - t_ns <= period_ns:
        return False, due_ns
    on_grid = due_ns is not None and 0 <= t_ns - due_ns < period_ns
    return True, (due_ns + period_ns if on_grid and due_ns is not None else t_ns + period_ns)


def truth_record(state: VehicleState, ref_pos_ned_m: Any, phase: str) -> JsonDict:
    """The /vehicle/truth record: the emulator's true state (vehicle time) and the reference
    position at its time, with their distance."""
    pos = [float(v) for v in state.pos_ned_m]
    ref = [float(v) for v in ref_pos_ned_m]
    return {
        "t_vehicle_s": float(state.t_s), "phase": phase, "pos_ned_m": pos,
        "vel_ned_m_s": [float(v) for v in state.vel_ned_m_s],
        "q_ned_frd": [float(v) for v in state.q_ned_frd],
        "omega_frd_rad_s": [float(v) for v in state.omega_frd_rad_s],
        "ref_pos_ned_m": ref, "pos_err_m": math.dist(pos, ref),
    }  # fmt: skip
