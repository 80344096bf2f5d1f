"""The vehicle side's MCAP log (`sitl-plant --log FILE.mcap`): the wire and the truth.

What the emulator knows and a GCS cannot: the true state. The file holds

- `/mavlink/raw` (`flatsmc.MavlinkRaw`): every MAVLink frame received from / sent to the link,
  byte for byte, with the same JSON layout as the GCS flight log (`docs/logging.md`);
- `/truth/state` (`flatsmc.TruthState`): position, velocity, q_ned_frd, body rates, rotor
  thrusts, wind, landed, armed, mode, on a fixed vehicle-time grid;
- `/tf` (`foxglove.FrameTransform`: `map -> ned` once a vehicle second, `ned -> base_frd`) and
  `/vehicle/pose` (`foxglove.PoseInFrame`) of the *true* pose, same frames as the GCS log;
- metadata records (vehicle TOML text, personality, command line, emulator settings).

Log time is vehicle time (ns since boot), so a lockstep log is deterministic. Writing is
synchronous and cheap (a JSON dump and an in-memory chunk append per message); the chunk is
compressed and flushed to the file at least every `flush_interval_s` of wall time and, for
lockstep runs, every `flush_every_steps` steps, so a SIGKILL loses at most that much. No fsync:
a killed process leaves its written data in the page cache. Imports nothing from `gcs`.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import math
import shlex
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType, Writer
from pymavlink.dialects.v20 import common as mavlink

from flightdefs.mcap_schemas import (
    FRAME_BODY,
    FRAME_MAP,
    FRAME_NED,
    FRAME_TRANSFORM_SCHEMA,
    MAP_FROM_NED_XYZW,
    MAVLINK_RAW_SCHEMA,
    POSE_IN_FRAME_SCHEMA,
    TOPIC_MAVLINK_RAW,
    TOPIC_POSE,
    TOPIC_TF,
    frame_header,
    stamp,
)
from flightdefs.paths import resolve_vehicle_path
from sitl_plant.physics import RigidBodyState

TOPIC_TRUTH = "/truth/state"
_STATIC_TF_PERIOD_NS = 1_000_000_000
_SAFETY_CHUNK_BYTES = 1 << 20
_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}

_NUM: dict[str, Any] = {"type": ["number", "null"]}


def _vec(n: int) -> dict[str, Any]:
    return {"type": "array", "items": _NUM, "minItems": n, "maxItems": n}


TRUTH_STATE_SCHEMA: dict[str, Any] = {
    "title": "flatsmc.TruthState",
    "description": "The emulator's true vehicle state (NED world, FRD body, SI units).",
    "type": "object",
    "properties": {
        "t_ns": {"type": "integer", "description": "vehicle time since boot (ns)"},
        "pos_ned_m": _vec(3),
        "vel_ned_m_s": _vec(3),
        "q_ned_frd": {**_vec(4), "description": "[w, x, y, z], rotates FRD into NED"},
        "omega_frd_rad_s": _vec(3),
        "motor_thrust_n": {**_vec(4), "description": "rotor thrusts, motor order 1..4"},
        "wind_ned_m_s": _vec(3),
        "landed": {"type": "boolean"},
        "armed": {"type": "boolean"},
        "mode": {"type": "string"},
        "custom_mode": {"type": "integer"},
    },
}
TRUTH_STATE_SCHEMA["required"] = list(TRUTH_STATE_SCHEMA["properties"])


def _floats(values: Any) -> list[float | None]:
    """Strict JSON: non-finite values become null (as in the GCS log)."""
    return [v if math.isfinite(v) else None for v in (float(x) for x in values)]


class TruthLog:
    """Writes one emulator run to an MCAP file. Call from the endpoint's (only) thread."""

    def __init__(
        self,
        path: Path | str | IO[bytes],
        *,
        truth_rate_hz: float = 50.0,
        flush_interval_s: float = 0.25,
        flush_every_steps: int = 100,
        compression: str = "zstd",
    ) -> None:
        if compression not in _COMPRESSION:
            raise ValueError(f"log compression {compression!r}: expected zstd, lz4 or none")
        if not (math.isfinite(truth_rate_hz) and truth_rate_hz > 0.0):
            raise ValueError(f"log truth rate {truth_rate_hz!r} Hz: must be > 0")
        if isinstance(path, str | Path):
            self._stream: IO[bytes] = Path(path).open("wb")  # noqa: SIM115 (closed by close())
            self._owns_stream = True
        else:
            self._stream = path
            self._owns_stream = False
        self._mcap = Writer(
            self._stream,
            chunk_size=_SAFETY_CHUNK_BYTES,
            compression=_COMPRESSION[compression],
        )
        self._mcap.start(profile="", library="flatsmc sitl-plant")
        self.truth_period_ns = max(1, round(1e9 / truth_rate_hz))
        self.next_truth_ns = 0
        self._grid0_ns: int | None = None  # the first sample: the grid counts from there
        self._flush_interval_s = flush_interval_s
        self._flush_every_steps = max(1, flush_every_steps)
        self._last_flush_wall = time.monotonic()
        self._last_flush_step = 0
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self._last_static_tf_ns: int | None = None
        self._closed = False
        self.messages_written = 0
        self.frames = {"in": 0, "out": 0}

    # ------------------------------------------------------------------ records
    def _channel(self, topic: str, schema: dict[str, Any]) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            name = str(schema["title"])
            sid = self._schemas.get(name)
            if sid is None:
                sid = self._mcap.register_schema(
                    name=name, encoding="jsonschema", data=json.dumps(schema).encode()
                )
                self._schemas[name] = sid
            cid = self._mcap.register_channel(topic=topic, message_encoding="json", schema_id=sid)
            self._channels[topic] = cid
            self._seq[cid] = 0
        return cid

    def _emit(self, cid: int, t_ns: int, obj: dict[str, Any]) -> None:
        self._emit_text(cid, t_ns, json.dumps(obj, separators=(",", ":"), allow_nan=False).encode())

    def _emit_text(self, cid: int, t_ns: int, data: bytes) -> None:
        seq = self._seq[cid]
        self._seq[cid] = seq + 1
        self._mcap.add_message(cid, log_time=t_ns, data=data, publish_time=t_ns, sequence=seq)
        self.messages_written += 1

    def metadata(self, name: str, data: dict[str, str]) -> None:
        """An MCAP metadata record (a `str -> str` map)."""
        self._mcap.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def frame(self, direction: str, t_ns: int, raw: bytes) -> None:
        """One MAVLink frame received ("in") or sent ("out") at vehicle time `t_ns`."""
        if self._closed:
            return
        seq, sysid, compid, msgid = frame_header(raw)
        cls = mavlink.mavlink_map.get(msgid)
        mtype = cls.msgname if cls is not None else "UNKNOWN"
        self.frames[direction] += 1
        # Every value is an int or plain ASCII, so the JSON is built directly (this runs for
        # every frame; same text as json.dumps with compact separators).
        b64 = base64.b64encode(raw).decode("ascii")
        text = (
            f'{{"direction":"{direction}","type":"{mtype}","sysid":{sysid},"compid":{compid},'
            f'"seq":{seq},"msgid":{msgid},"frame_b64":"{b64}"}}'
        )
        self._emit_text(self._channel(TOPIC_MAVLINK_RAW, MAVLINK_RAW_SCHEMA), t_ns, text.encode())

    def truth_due(self, t_ns: int) -> bool:
        """True when the truth sample of the grid point at or before `t_ns` is still owed."""
        return t_ns >= self.next_truth_ns

    def truth(
        self, t_ns: int, state: RigidBodyState, wind_ned_m_s: Any, *, landed: bool,
        armed: bool, mode: str, custom_mode: int,
    ) -> None:  # fmt: skip
        """One truth sample at `t_ns` (then the next is due one period later on the grid)."""
        if self._closed:
            return
        if self._grid0_ns is None:
            self._grid0_ns = t_ns
        since = t_ns - self._grid0_ns
        self.next_truth_ns = (
            self._grid0_ns + (since // self.truth_period_ns + 1) * self.truth_period_ns
        )
        pos, q = _floats(state.pos_ned_m), _floats(state.q_ned_frd)
        self._emit(
            self._channel(TOPIC_TRUTH, TRUTH_STATE_SCHEMA),
            t_ns,
            {
                "t_ns": t_ns,
                "pos_ned_m": pos,
                "vel_ned_m_s": _floats(state.vel_ned_m_s),
                "q_ned_frd": q,
                "omega_frd_rad_s": _floats(state.omega_frd_rad_s),
                "motor_thrust_n": _floats(state.motor_thrust_n),
                "wind_ned_m_s": _floats(wind_ned_m_s),
                "landed": bool(landed),
                "armed": bool(armed),
                "mode": str(mode),
                "custom_mode": int(custom_mode),
            },
        )
        if None in pos or None in q:
            return  # a non-finite pose has no place in the 3D panel
        self._pose(t_ns, pos, q)

    def _pose(self, t_ns: int, pos: list[Any], q: list[Any]) -> None:
        tf = self._channel(TOPIC_TF, FRAME_TRANSFORM_SCHEMA)
        time_stamp = stamp(t_ns)
        last = self._last_static_tf_ns
        if last is None or not 0 <= t_ns - last < _STATIC_TF_PERIOD_NS:
            self._last_static_tf_ns = t_ns
            zero = {"x": 0.0, "y": 0.0, "z": 0.0}
            self._emit(tf, t_ns, {"timestamp": time_stamp, "parent_frame_id": FRAME_MAP,
                                  "child_frame_id": FRAME_NED, "translation": zero,
                                  "rotation": MAP_FROM_NED_XYZW})  # fmt: skip
        position = {"x": pos[0], "y": pos[1], "z": pos[2]}
        orientation = {"x": q[1], "y": q[2], "z": q[3], "w": q[0]}
        self._emit(tf, t_ns, {"timestamp": time_stamp, "parent_frame_id": FRAME_NED,
                              "child_frame_id": FRAME_BODY, "translation": position,
                              "rotation": orientation})  # fmt: skip
        self._emit(
            self._channel(TOPIC_POSE, POSE_IN_FRAME_SCHEMA),
            t_ns,
            {
                "timestamp": time_stamp,
                "frame_id": FRAME_NED,
                "pose": {"position": position, "orientation": orientation},
            },
        )

    # ------------------------------------------------------------------ durability
    def maybe_flush(self, steps: int = 0) -> None:
        """Flush if `flush_interval_s` of wall time or `flush_every_steps` steps have passed."""
        if self._closed:
            return
        due_steps = steps - self._last_flush_step >= self._flush_every_steps
        if due_steps or time.monotonic() - self._last_flush_wall >= self._flush_interval_s:
            self.flush(steps)

    def flush(self, steps: int | None = None) -> None:
        """Close the open chunk and hand everything to the OS (survives a SIGKILL, no fsync)."""
        if self._closed:
            return
        self._mcap.flush()  # type: ignore[no-untyped-call]
        self._last_flush_wall = time.monotonic()
        if steps is not None:
            self._last_flush_step = steps

    def close(self) -> None:
        """Write the MCAP summary and footer (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._mcap.finish()  # type: ignore[no-untyped-call]
        self._stream.flush()
        if self._owns_stream:
            self._stream.close()


def emulator_metadata(
    config: Any, sim_params: Mapping[str, float], noise: Any | None
) -> dict[str, dict[str, str]]:
    """The metadata records of a run: `vehicle` ({path, toml} like the GCS log), `personality`,
    `command_line` ({argv}), `emulator` (every EmulatorConfig field as JSON), `sim_params` (the
    SIM_ values in force at start-up: perturbation, wind, noise, impairment) and `noise`."""
    path = resolve_vehicle_path(config.vehicle)
    try:
        toml_text = path.read_text(encoding="utf-8")
    except OSError as exc:  # loaded a moment ago, so unlikely
        toml_text = f"# unreadable: {exc}"
    fields = dataclasses.asdict(config)
    return {
        "vehicle": {"path": str(path), "toml": toml_text},
        "personality": {
            "autopilot": str(config.autopilot),
            "sysid": str(config.sysid),
            "compid": str(config.compid),
            "model": str(config.model),
            "clock": "lockstep" if config.lockstep else f"real time x{config.speed:g}",
        },
        "command_line": {"argv": shlex.join(sys.argv)},
        "emulator": {k: json.dumps(v) for k, v in fields.items()},
        "sim_params": {k: repr(float(v)) for k, v in sorted(sim_params.items())},
        "noise": (
            {k: repr(v) for k, v in dataclasses.asdict(noise).items()}
            if noise is not None
            else {"enabled": "false"}
        ),
    }
