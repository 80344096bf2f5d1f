"""Crash-safe MCAP flight-log writer that never blocks the control loop.

The loop thread only appends a tuple to a deque (well under a microsecond per call); a writer
thread does the JSON encoding, the MCAP record building, the compression and the I/O. That
thread closes the current chunk and flushes the stream every `flush_interval_s` of wall time
(default 0.5 s), so a process killed with SIGKILL leaves a file whose every closed chunk is in
the page cache: `gcs.flightlog.read_log` recovers all of it. A clean `close()` writes the MCAP
summary (chunk/message indexes, statistics) and the closing magic, so any MCAP tool opens it.

A write that fails (disk full, file-size limit, I/O error) stops the logging, never the flight:
the file is cut back to the end of the last complete flush (a record boundary, so everything
before it reads back undamaged), a last small chunk with one `/events` warning naming the error
is appended when it fits, and the operator is warned once (`on_error`, by default one line on
stderr). There is no room for the MCAP summary then: indexed readers need it, `gcs replay`
(the tolerant reader) does not.
"""

from __future__ import annotations

import atexit
import base64
import contextlib
import json
import math
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any, Literal

import numpy as np
from mcap.writer import CompressionType, Writer

from flightdefs.mcap_schemas import MAP_FROM_NED_XYZW, frame_header
from gcs import __version__
from gcs.flightlog import schemas as sch
from gcs.flightlog.records import ControllerStepRecord, display_slot, step_to_json, truth_record
from gcs.flightlog.sink import FileSink, cut_to, warning_chunk

Compression = Literal["zstd", "lz4", "none"]
_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}

# Work item tags (first element of each queued tuple).
_STEP, _MAV, _POSE, _REF, _PATH, _EVENT, _PHASE, _META, _FLUSH, _JSON, _TRUTH_POSE = range(11)

DEFAULT_MAX_QUEUE = 250_000
"""Items the loop may queue ahead of the writer thread before calls are dropped (counted)."""

_DRAIN_PERIOD_S = 0.01
METADATA_WAIT_S = 1.0  # wall s metadata() waits for its record to be in the file
_YIELD_EVERY = 4  # release the GIL every so many encoded items so the loop thread is not held
_STATIC_TF_PERIOD_NS = 1_000_000_000
_SAFETY_CHUNK_BYTES = 4 * 1024 * 1024

_dumps = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


def _stamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def _xyz(v: Any) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _quat_xyzw(q_wxyz: Any) -> dict[str, float]:
    return {
        "x": float(q_wxyz[1]),
        "y": float(q_wxyz[2]),
        "z": float(q_wxyz[3]),
        "w": float(q_wxyz[0]),
    }


_IDENTITY_POSE = {
    "position": {"x": 0.0, "y": 0.0, "z": 0.0},
    "orientation": _quat_xyzw([1, 0, 0, 0]),
}


def _json_safe(v: Any) -> Any:
    """pymavlink's decoded values made JSON-safe: NaN/inf -> None, bytes -> list of ints."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, list | tuple):
        return [_json_safe(x) for x in v]
    if isinstance(v, bytes | bytearray):
        return list(v)
    if isinstance(v, int | str | bool) or v is None:
        return v
    if isinstance(v, np.generic):
        return _json_safe(v.item())
    return str(v)


def _fields_json(fields: Mapping[str, Any]) -> dict[str, Any]:
    """`{k: _json_safe(v)}` with fast paths for what pymavlink decodes to (ints, finite floats,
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
            out[k] = _json_safe(v)
    return out


def _default_on_error(text: str) -> None:
    print(f"gcs: warning: {text}", file=sys.stderr, flush=True)


class FlightLogWriter:
    """Writes one flight to an MCAP file (see docs/logging.md for channels and frames).

    All public methods are cheap and thread-safe to call from the control loop; they never block
    and never raise because of I/O. If the writer thread fails (disk full, ...), `error` says why,
    `on_error` is called once with a one-line warning (default: stderr) and later calls are
    discarded; if the loop outruns it by `max_queue` items, calls are dropped and counted in
    `dropped`.
    """

    def __init__(
        self,
        path: Path | str | IO[bytes],
        *,
        flush_interval_s: float = 0.5,
        compression: Compression = "zstd",
        max_queue: int = DEFAULT_MAX_QUEUE,
        display_rate_hz: float = 50.0,
        on_error: Callable[[str], None] | None = None,
    ) -> None:
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSION)}: {compression!r}")
        if not flush_interval_s > 0:
            raise ValueError(f"flush_interval_s must be positive: {flush_interval_s!r}")
        if isinstance(path, str | Path):
            self.path: Path | None = Path(path)
            self._stream: Any = FileSink(self.path)
            self._owns_stream = True
        else:
            self.path = None
            self._stream = path
            self._owns_stream = False
        self._on_error = on_error if on_error is not None else _default_on_error
        self._flush_interval_s = float(flush_interval_s)
        self._mcap = Writer(
            self._stream,
            chunk_size=_SAFETY_CHUNK_BYTES,
            compression=_COMPRESSION[compression],
        )
        self._mcap.start(profile="", library=f"flatsmc {__version__}")
        self._good_offset = self._tell()  # end of the last complete flush (a record boundary)
        self._max_queue = max_queue
        # The 3D-panel channels (pose, tf, reference point) are decimated on the loop thread:
        # a display does not need the control rate, and they are a fifth of the file otherwise.
        self._display_period_ns = int(1e9 / display_rate_hz) if display_rate_hz > 0 else 0
        self._due_ns: dict[str, int] = {}  # per decimated channel: when the next one is due
        self._queue: deque[tuple[Any, ...]] = deque()
        self._closed = False
        self._close_lock = threading.Lock()
        self._wake = threading.Event()
        self.dropped = 0
        self.error: str | None = None
        self.messages_written = 0
        self.bad_items = 0
        self.first_bad_item: str | None = None
        self.chunks_flushed = 0
        # writer-thread state
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._channel_seq: dict[int, int] = {}
        self._last_static_tf_ns: int | None = None
        self._last_t_ns = 0
        self._handlers: dict[int, Callable[..., None]] = {
            _STEP: self._do_step,
            _MAV: self._do_mavlink,
            _POSE: self._do_pose,
            _REF: self._do_reference,
            _PATH: self._do_path,
            _EVENT: self._do_event,
            _PHASE: self._do_phase,
            _META: self._do_metadata,
            _FLUSH: self._do_flush,
            _JSON: self._do_json,
            _TRUTH_POSE: self._do_truth_pose,
        }
        self._thread = threading.Thread(target=self._run, name="flightlog-writer", daemon=True)
        self._thread.start()
        atexit.register(self.close)

    # -- loop-thread API (cheap: one tuple onto a deque) ---------------------------------------
    def _put(self, item: tuple[Any, ...]) -> bool:
        if self._closed or self.error is not None:
            return False
        if len(self._queue) >= self._max_queue:
            self.dropped += 1
            return False
        self._queue.append(item)
        return True

    def metadata(
        self, name: str, data: Mapping[str, str], *, wait_s: float = METADATA_WAIT_S
    ) -> bool:
        """An MCAP metadata record (mission, vehicle, gains, law, ...); True: in the file (a
        SIGKILL after cannot lose it), waited for up to `wait_s` of wall time behind the queue.
        For setup, not the control loop; False: not written yet (it will be, in order)."""
        done = threading.Event()
        if not self._put((_META, name, {str(k): str(v) for k, v in data.items()}, done)):
            return False
        return done.wait(wait_s)

    def mavlink(self, direction: Literal["in", "out"], t_ns: int, raw: bytes, msg: Any) -> None:
        """One MAVLink frame received ("in") or sent ("out") at GCS time `t_ns`.

        `raw` is the frame's bytes (re-emitted byte for byte by `gcs replay --to`); `msg` is the
        decoded pymavlink message (or None if it could not be decoded). The message object must
        not be modified afterwards (it is encoded later, on the writer thread).
        """
        self._put((_MAV, direction, t_ns, bytes(raw), msg))

    def controller_step(self, t_ns: int, record: ControllerStepRecord) -> None:
        """One control step (frozen record; its arrays must not be modified afterwards)."""
        self._put((_STEP, t_ns, record))

    def _display_due(self, channel: str, t_ns: int) -> bool:
        """Decimation to `display_rate_hz` on a grid (records.display_slot)."""
        keep, self._due_ns[channel] = display_slot(
            self._due_ns.get(channel), t_ns, self._display_period_ns
        )
        return keep

    def vehicle_pose(self, t_ns: int, pos_ned_m: Any, q_ned_frd: Any, truth: bool = False) -> None:
        """Vehicle pose: a /tf transform ned -> base_frd and a /vehicle/pose PoseInFrame (truth:
        the emulator's true pose, /vehicle/truth_pose only), decimated to `display_rate_hz` (the
        controller-step records keep the full-rate state)."""
        if self._display_due("truth_pose" if truth else "pose", t_ns):
            self._put((_TRUTH_POSE if truth else _POSE, t_ns, np.array(pos_ned_m, dtype=float),
                       np.array(q_ned_frd, dtype=float)))  # fmt: skip

    def reference_point(self, t_ns: int, pos_ned_m: Any) -> None:
        """The reference position now, as a sphere in a foxglove.SceneUpdate (decimated)."""
        if self._display_due("reference", t_ns):
            self._put((_REF, t_ns, np.array(pos_ned_m, dtype=float)))

    def ground_step(self, t_ns: int, record: Mapping[str, Any]) -> None:
        """A setpoint of the core's own next to the ground (/controller/ground)."""
        self._put((_JSON, sch.TOPIC_GROUND, "flatsmc.GroundStep", t_ns, dict(record)))

    def truth(self, t_ns: int, state: Any, ref_pos_ned_m: Any, phase: str) -> None:
        """/vehicle/truth: the emulator's true state and the reference at its time (replay)."""
        self._put((_JSON, sch.TOPIC_TRUTH, "flatsmc.TruthState", t_ns,
                   truth_record(state, ref_pos_ned_m, phase)))  # fmt: skip

    def planned_path(self, t_ns: int, points_ned_m: Any) -> None:
        """The whole planned path, as a line strip in a foxglove.SceneUpdate."""
        self._put((_PATH, t_ns, np.array(points_ned_m, dtype=float).reshape(-1, 3)))

    def event(
        self, t_ns: int, level: Literal["debug", "info", "warning", "error"], text: str
    ) -> None:
        """An event or warning (foxglove.Log on /events); say "failsafe" in failsafe texts."""
        self._put((_EVENT, t_ns, level, str(text)))

    def phase(self, t_ns: int, phase: str) -> None:
        """The flight phase changed (e.g. "arming", "takeoff", "track", "land")."""
        self._put((_PHASE, t_ns, str(phase)))

    def flush(self) -> None:
        """Ask the writer thread to close the current chunk and flush the file now (does not wait).

        Not needed for crash safety (that flush happens every `flush_interval_s`); useful at
        phase changes or before a risky operation.
        """
        self._put((_FLUSH,))

    def close(self) -> None:
        """Drain the queue, write the MCAP summary and close the file. Idempotent."""
        with self._close_lock:
            if self._closed:
                return
            self._closed = True
        atexit.unregister(self.close)
        self._wake.set()
        self._thread.join()

    def __enter__(self) -> FlightLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def queued(self) -> int:
        """Items waiting for the writer thread."""
        return len(self._queue)

    # -- writer thread -------------------------------------------------------------------------
    def _run(self) -> None:
        last_flush = time.monotonic()
        try:
            while True:
                stopping = self._closed
                # a queue refilled as fast as it drains must not hold the flush off (a SIGKILL
                # then lost everything since the start): drain until the flush is due
                self._drain(math.inf if stopping else last_flush + self._flush_interval_s)
                now = time.monotonic()
                if now - last_flush >= self._flush_interval_s:
                    self._do_flush()
                    last_flush = now
                if stopping:
                    break
                self._wake.wait(min(_DRAIN_PERIOD_S, self._flush_interval_s))
            if self.dropped or self.bad_items:
                self._do_event(
                    self._last_t_ns,
                    "warning",
                    f"flight log: {self.dropped} calls dropped (writer fell behind), "
                    f"{self.bad_items} unencodable items skipped ({self.first_bad_item})",
                )
            self._mcap.finish()  # type: ignore[no-untyped-call]
            self._stream.flush()
        except Exception as exc:  # never propagate into the flight; report via .error
            self.error = f"{type(exc).__name__}: {exc}"
            self._queue.clear()
            self._write_failed()
        finally:
            if self._owns_stream:
                with contextlib.suppress(Exception):
                    self._stream.close()

    def _tell(self) -> int:
        try:
            return int(self._stream.tell())
        except (OSError, AttributeError, ValueError):
            return -1  # not seekable: nothing to cut back to

    def _write_failed(self) -> None:
        """Cut the file back to the last complete flush, append the warning when it fits, and
        warn the operator once."""
        good = self._good_offset
        where = self.path if self.path is not None else "stream"
        text = (f"flight log {where}: write failed ({self.error}); logging stopped, the "
                "flight goes on")  # fmt: skip
        if good >= 0 and cut_to(self._stream, good):
            text += f"; the log is readable up to byte {good} (gcs replay)"
            sid = self._schemas.get("foxglove.Log", max(self._schemas.values(), default=0) + 1)
            cid = self._channels.get(sch.TOPIC_EVENTS, max(self._channels.values(), default=-1) + 1)
            event = {"timestamp": _stamp(self._last_t_ns), "level": sch.LOG_LEVELS["warning"],
                     "message": text, "name": "flatsmc", "file": "", "line": 0}  # fmt: skip
            chunk = warning_chunk(sid, cid, self._channel_seq.get(cid, 0), self._last_t_ns,
                                  _dumps(event).encode())  # fmt: skip
            try:
                self._stream.write(chunk)
                self._stream.flush()
            except Exception:
                cut_to(self._stream, good)
        with contextlib.suppress(Exception):
            self._on_error(text)

    def _drain(self, until_s: float = math.inf) -> None:
        """Write queued items until the queue is empty or the monotonic clock passes
        `until_s` (checked every _YIELD_EVERY items)."""
        q = self._queue
        handlers = self._handlers
        n = 0
        while q:
            item = q.popleft()
            try:
                handlers[item[0]](*item[1:])
            except (ValueError, TypeError, AttributeError) as exc:
                # one unencodable item (NaN pose, odd message object) must not stop the log
                self.bad_items += 1
                if self.first_bad_item is None:
                    self.first_bad_item = f"{type(exc).__name__}: {exc}"
            n += 1
            if n % _YIELD_EVERY == 0:
                time.sleep(0)  # let a waiting control loop take the GIL
                if time.monotonic() >= until_s:
                    return

    def _channel(self, topic: str, schema_name: str, schema: Callable[[], sch.Schema]) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            sid = self._schemas.get(schema_name)
            if sid is None:
                sid = self._mcap.register_schema(
                    name=schema_name, encoding="jsonschema", data=sch.schema_bytes(schema())
                )
                self._schemas[schema_name] = sid
            cid = self._mcap.register_channel(topic=topic, message_encoding="json", schema_id=sid)
            self._channels[topic] = cid
            self._channel_seq[cid] = 0
        return cid

    def _emit(self, cid: int, t_ns: int, obj: Any) -> None:
        seq = self._channel_seq[cid]
        self._channel_seq[cid] = seq + 1
        self._mcap.add_message(
            channel_id=cid,
            log_time=t_ns,
            data=_dumps(obj).encode(),
            publish_time=t_ns,
            sequence=seq,
        )
        self.messages_written += 1
        self._last_t_ns = t_ns

    def _do_step(self, t_ns: int, rec: ControllerStepRecord) -> None:
        cid = self._channel(sch.TOPIC_STEP, "flatsmc.ControllerStep", sch.controller_step_schema)
        self._emit(cid, t_ns, step_to_json(rec))

    def _do_mavlink(self, direction: str, t_ns: int, raw: bytes, msg: Any) -> None:
        seq, sysid, compid, msgid = frame_header(raw)
        mtype = "UNKNOWN"
        if msg is not None:
            try:
                mtype = str(msg.get_type())
            except Exception:
                msg = None
        cid = self._channel(
            sch.TOPIC_MAVLINK_RAW, "flatsmc.MavlinkRaw", lambda: sch.MAVLINK_RAW_SCHEMA
        )
        self._emit(
            cid,
            t_ns,
            {
                "direction": direction,
                "type": mtype,
                "sysid": sysid,
                "compid": compid,
                "seq": seq,
                "msgid": msgid,
                "frame_b64": base64.b64encode(raw).decode("ascii"),
            },
        )
        if msg is None:
            return
        topic = f"{sch.MAVLINK_DECODED_PREFIX}{direction}/{mtype}"
        dcid = self._channels.get(topic)
        if dcid is None:
            dcid = self._channel(topic, f"mavlink.{mtype}", lambda: sch.mavlink_schema(mtype, msg))
        try:
            fields = _fields_json(msg.to_dict())
        except Exception:
            fields = {"mavpackettype": mtype}
        self._emit(dcid, t_ns, fields)

    def _static_tf(self, t_ns: int) -> None:
        last = self._last_static_tf_ns
        if last is not None and 0 <= t_ns - last < _STATIC_TF_PERIOD_NS:
            return
        self._last_static_tf_ns = t_ns
        cid = self._channel(
            sch.TOPIC_TF, "foxglove.FrameTransform", lambda: sch.FRAME_TRANSFORM_SCHEMA
        )
        self._emit(
            cid,
            t_ns,
            {
                "timestamp": _stamp(t_ns),
                "parent_frame_id": sch.FRAME_MAP,
                "child_frame_id": sch.FRAME_NED,
                "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
                "rotation": MAP_FROM_NED_XYZW,
            },
        )

    def _do_pose(self, t_ns: int, pos: Any, q: Any) -> None:
        self._static_tf(t_ns)
        stamp = _stamp(t_ns)
        position = _xyz(pos)
        orientation = _quat_xyzw(q)
        cid = self._channel(
            sch.TOPIC_TF, "foxglove.FrameTransform", lambda: sch.FRAME_TRANSFORM_SCHEMA
        )
        self._emit(
            cid,
            t_ns,
            {
                "timestamp": stamp,
                "parent_frame_id": sch.FRAME_NED,
                "child_frame_id": sch.FRAME_BODY,
                "translation": position,
                "rotation": orientation,
            },
        )
        pcid = self._channel(
            sch.TOPIC_POSE, "foxglove.PoseInFrame", lambda: sch.POSE_IN_FRAME_SCHEMA
        )
        self._emit(
            pcid,
            t_ns,
            {
                "timestamp": stamp,
                "frame_id": sch.FRAME_NED,
                "pose": {"position": position, "orientation": orientation},
            },
        )

    def _entity(self, t_ns: int, entity_id: str, **primitives: Sequence[Any]) -> dict[str, Any]:
        ent: dict[str, Any] = {
            "timestamp": _stamp(t_ns),
            "frame_id": sch.FRAME_NED,
            "id": entity_id,
            "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": False,
            "metadata": [],
        }
        for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts"):
            ent[kind] = list(primitives.get(kind, []))
        ent["models"] = []
        return {"deletions": [], "entities": [ent]}

    def _do_reference(self, t_ns: int, pos: Any) -> None:
        self._static_tf(t_ns)
        sphere = {
            "pose": {"position": _xyz(pos), "orientation": _IDENTITY_POSE["orientation"]},
            "size": {"x": 0.12, "y": 0.12, "z": 0.12},
            "color": {"r": 1.0, "g": 0.3, "b": 0.1, "a": 0.9},
        }
        cid = self._channel(
            sch.TOPIC_REFERENCE, "foxglove.SceneUpdate", lambda: sch.SCENE_UPDATE_SCHEMA
        )
        self._emit(cid, t_ns, self._entity(t_ns, "reference", spheres=[sphere]))

    def _do_path(self, t_ns: int, points: Any) -> None:
        self._static_tf(t_ns)
        line = {
            "type": 0,  # LINE_STRIP
            "pose": _IDENTITY_POSE,
            "thickness": 0.03,
            "scale_invariant": False,
            "points": [_xyz(p) for p in points],
            "color": {"r": 0.1, "g": 0.6, "b": 1.0, "a": 1.0},
            "colors": [],
            "indices": [],
        }
        cid = self._channel(sch.TOPIC_PATH, "foxglove.SceneUpdate", lambda: sch.SCENE_UPDATE_SCHEMA)
        self._emit(cid, t_ns, self._entity(t_ns, "planned_path", lines=[line]))

    def _do_json(self, topic: str, schema_name: str, t_ns: int, obj: dict[str, Any]) -> None:
        schema = sch.GROUND_STEP_SCHEMA if topic == sch.TOPIC_GROUND else sch.TRUTH_SCHEMA
        self._emit(self._channel(topic, schema_name, lambda: schema), t_ns, obj)

    def _do_truth_pose(self, t_ns: int, pos: Any, q: Any) -> None:
        schema = sch.POSE_IN_FRAME_SCHEMA
        cid = self._channel(sch.TOPIC_TRUTH_POSE, "foxglove.PoseInFrame", lambda: schema)
        self._emit(cid, t_ns, {
            "timestamp": _stamp(t_ns), "frame_id": sch.FRAME_NED,
            "pose": {"position": _xyz(pos), "orientation": _quat_xyzw(q)},
        })  # fmt: skip

    def _do_event(self, t_ns: int, level: str, text: str) -> None:
        cid = self._channel(sch.TOPIC_EVENTS, "foxglove.Log", lambda: sch.LOG_SCHEMA)
        self._emit(
            cid,
            t_ns,
            {
                "timestamp": _stamp(t_ns),
                "level": sch.LOG_LEVELS.get(level, 0),
                "message": text,
                "name": "flatsmc",
                "file": "",
                "line": 0,
            },
        )

    def _do_phase(self, t_ns: int, phase: str) -> None:
        cid = self._channel(sch.TOPIC_PHASE, "flatsmc.Phase", lambda: sch.PHASE_SCHEMA)
        self._emit(cid, t_ns, {"phase": phase})

    def _do_metadata(self, name: str, data: dict[str, str], done: threading.Event) -> None:
        try:
            self._mcap.add_metadata(name, data)  # written through to the file at once
            self._good_offset = self._tell()
        finally:
            done.set()

    def _do_flush(self) -> None:
        self._mcap.flush()  # type: ignore[no-untyped-call]
        self.chunks_flushed += 1
        self._good_offset = self._tell()


def toml_metadata(path: Path | str) -> dict[str, str]:
    """Metadata for a TOML input file: {"path": ..., "toml": text} (what --verify reads back)."""
    p = Path(path)
    return {"path": str(p), "toml": p.read_text(encoding="utf-8")}
