"""Crash-safe MCAP flight-log writer that never blocks the control loop.

The loop thread only appends a tuple to a list (well under a microsecond per call) and hands the
list over once per control cycle (`handoff`: one deque append, one wake-up of the writer, so
the writer works while the loop waits for its next state instead of taking the GIL from it in
the middle of a cycle); a writer thread does the decoding of the MAVLink frames the loop did not
decode (`mavlink(..., msg=None)`, `mavlink_built`), the JSON encoding, the MCAP record
building, the compression and the I/O (without `batched=True` each call is its own hand-over:
callers on other threads, the MAVSDK backend's). The writer thread closes the current chunk
and flushes the stream every `flush_interval_s` of wall time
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
import queue
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any, Literal

import numpy as np
from mcap.writer import CompressionType, Writer

from flightdefs.mcap_schemas import MAP_FROM_NED_XYZW, frame_header
from gcs import __version__
from gcs.flightlog import schemas as sch
from gcs.flightlog.records import (
    ControllerStepRecord,
    display_slot,
    mavlink_fields_json,
    path_line,
    quat_xyzw,
    reference_sphere,
    scene_entity,
    stamp,
    step_to_json,
    truth_record,
    xyz,
)
from gcs.flightlog.sink import FileSink, cut_to, warning_chunk

Compression = Literal["zstd", "lz4", "none"]
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}  # fmt: skip

# Work item tags (first element of each queued tuple; a queued list is a batch of them).
(_STEP, _MAV, _POSE, _REF, _PATH, _EVENT, _PHASE, _META, _FLUSH, _JSON, _TRUTH_POSE,
 _BUILT) = range(12)  # fmt: skip

DEFAULT_MAX_QUEUE = 250_000
"""Items the loop may queue ahead of the writer thread before calls are dropped (counted)."""

_DRAIN_PERIOD_S = 0.01
METADATA_WAIT_S = 1.0  # wall s metadata() waits for its record to be in the file
_YIELD_EVERY = 4  # release the GIL every so many encoded items so the loop thread is not held
_YIELD_S = 0.0  # wall s of that release (0: a bare release, the waiting thread may miss it)
_STATIC_TF_PERIOD_NS = 1_000_000_000
_SAFETY_CHUNK_BYTES = 4 * 1024 * 1024

_get_ident = threading.get_ident
_dumps = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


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
        batched: bool = False,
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
        self._queue: deque[Any] = deque()  # items, or lists of items (batches)
        self._batch: list[tuple[Any, ...]] = []
        self._owner: int | None = None  # batched: the thread whose puts go onto `_batch`
        # the batched backlog in items, two counters each written by one thread only
        self._items_handed = 0  # owner thread: items handed over in batches
        self._items_written = 0  # writer thread: items of batches written
        self.batched = batched  # set by the loop's owner (gcs/flight/pymavlink_port.py)
        self._decoder: Any = None  # writer thread: pymavlink parser of frames passed undecoded
        self._closed = False
        self._close_lock = threading.Lock()
        self._wake: queue.SimpleQueue[None] = queue.SimpleQueue()  # a token wakes the writer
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
            _BUILT: self._do_built,
        }
        self._thread = threading.Thread(target=self._run, name="flightlog-writer", daemon=True)
        self._thread.start()
        atexit.register(self.close)

    # -- loop-thread API (cheap: one tuple onto a list or deque) -------------------------------
    @property
    def batched(self) -> bool:
        """Batched: the owning thread's calls go onto a list handed over once a cycle."""
        return self._owner is not None

    @batched.setter
    def batched(self, on: bool) -> None:
        # the thread that turns batching on owns the batch (the control loop); the hand-over
        # list is not locked, so another thread's calls go straight to the deque instead
        self._owner = threading.get_ident() if on else None

    def _put(self, item: tuple[Any, ...]) -> bool:
        """Queue one item (batched, from the owning thread: onto this cycle's list).
        `max_queue` bounds the items waiting for the writer thread: queued one by one, or in
        batches handed over and not yet written plus this cycle's list."""
        if self._closed or self.error is not None:
            return False
        if self._owner == _get_ident():  # (None when not batched)
            batch = self._batch
            if self._items_handed - self._items_written + len(batch) >= self._max_queue:
                self.dropped += 1
                return False
            batch.append(item)
            return True
        if len(self._queue) >= self._max_queue:
            self.dropped += 1
            return False
        self._queue.append(item)
        if self._owner is not None:
            self._wake.put(None)  # another thread's item does not wait for the loop's hand-over
        return True

    def handoff(self) -> None:
        """Batched: hand this cycle's items to the writer thread in one piece and wake it (the
        loop calls it once per cycle, before it waits for the vehicle). A no-op on any thread
        but the owner (its list is the owner's alone)."""
        if self._owner == _get_ident():
            self._handoff()

    def _handoff(self) -> None:
        batch = self._batch
        if batch:
            self._batch = []
            self._items_handed += len(batch)
            self._queue.append(batch)
            self._wake.put(None)  # (C-level: a third of an Event.set on the loop thread)

    def metadata(
        self, name: str, data: Mapping[str, str], *, wait_s: float = METADATA_WAIT_S
    ) -> bool:
        """An MCAP metadata record (mission, vehicle, gains, law, ...); True: in the file (a
        SIGKILL after cannot lose it), waited for up to `wait_s` of wall time behind the queue.
        For setup, not the control loop; False: not written yet (it will be, in order)."""
        done = threading.Event()
        if not self._put((_META, name, {str(k): str(v) for k, v in data.items()}, done)):
            return False
        self.handoff()
        return done.wait(wait_s)

    def mavlink(self, direction: Literal["in", "out"], t_ns: int, raw: bytes, msg: Any) -> None:
        """One MAVLink frame received ("in") or sent ("out") at GCS time `t_ns`.

        `raw` is the frame's bytes (re-emitted byte for byte by `gcs replay --to`); `msg` is the
        decoded pymavlink message, or None: the writer thread decodes `raw` itself (pymavlink's
        decode; a frame it cannot decode is logged raw, as UNKNOWN). The message object must
        not be modified afterwards (it is encoded later, on the writer thread).
        """
        self._put((_MAV, direction, t_ns, bytes(raw), msg))

    def mavlink_built(self, direction: Literal["in", "out"], t_ns: int, raw: bytes,
                      build: Callable[..., Any], args: tuple[Any, ...]) -> None:  # fmt: skip
        """A frame whose decoded form the writer thread makes as `build(*args)` (an encoder
        that packed `raw` without a message object: the log keeps the message as the encode
        call had it, as when the message object itself is passed)."""
        self._put((_BUILT, direction, t_ns, raw, build, args))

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
        self.handoff()

    def close(self) -> None:
        """Drain the queue, write the MCAP summary and close the file. Idempotent."""
        with self._close_lock:
            if self._closed:
                return
            self._handoff()  # whichever thread closes: nothing more is added after this
            self._closed = True
        atexit.unregister(self.close)
        self._wake.put(None)
        self._thread.join()

    def __enter__(self) -> FlightLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def queued(self) -> int:
        """Hand-overs (items or batches) waiting for the writer thread, plus this cycle's."""
        return len(self._queue) + len(self._batch)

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
                with contextlib.suppress(queue.Empty):
                    if not self._queue:  # a backlog left at the flush goes on at once
                        self._wake.get(timeout=min(_DRAIN_PERIOD_S, self._flush_interval_s))
                    while True:  # one pass serves every hand-over so far: no empty passes
                        self._wake.get_nowait()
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
            event = {"timestamp": stamp(self._last_t_ns), "level": sch.LOG_LEVELS["warning"],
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
        n = 0
        while q:
            entry = q.popleft()
            if type(entry) is list:
                for k, item in enumerate(entry):
                    self._handle(item)
                    self._items_written += 1
                    n += 1
                    if n % _YIELD_EVERY == 0:
                        time.sleep(_YIELD_S)  # let a waiting control loop take the GIL
                        if time.monotonic() >= until_s:
                            if k + 1 < len(entry):
                                q.appendleft(entry[k + 1 :])  # the rest first, next time
                            return
                continue
            self._handle(entry)
            n += 1
            if n % _YIELD_EVERY == 0:
                time.sleep(_YIELD_S)  # let a waiting control loop take the GIL
                if time.monotonic() >= until_s:
                    return

    def _handle(self, item: tuple[Any, ...]) -> None:
        try:
            self._handlers[item[0]](*item[1:])
        except (ValueError, TypeError, AttributeError) as exc:
            # one unencodable item (NaN pose, odd message object) must not stop the log
            self.bad_items += 1
            if self.first_bad_item is None:
                self.first_bad_item = f"{type(exc).__name__}: {exc}"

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

    def _decode(self, raw: bytes) -> Any:
        """A frame the loop passed undecoded, decoded here as pymavlink decodes it (None: it is
        not one valid message)."""
        dec = self._decoder
        if dec is None:
            from pymavlink.dialects.v20 import ardupilotmega as mavlink2

            dec = self._decoder = mavlink2.MAVLink(None)
        try:
            return dec.decode(bytearray(raw))
        except Exception:
            return None

    def _do_built(self, direction: str, t_ns: int, raw: bytes, build: Callable[..., Any],
                  args: tuple[Any, ...]) -> None:  # fmt: skip
        self._do_mavlink(direction, t_ns, raw, build(*args))

    def _do_mavlink(self, direction: str, t_ns: int, raw: bytes, msg: Any) -> None:
        seq, sysid, compid, msgid = frame_header(raw)
        mtype = "UNKNOWN"
        if msg is None:
            msg = self._decode(raw)
        if msg is not None:
            try:
                mtype = str(msg.get_type())
            except Exception:
                msg = None
        cid = self._channel(
            sch.TOPIC_MAVLINK_RAW, "flatsmc.MavlinkRaw", lambda: sch.MAVLINK_RAW_SCHEMA
        )
        self._emit(cid, t_ns, {
            "direction": direction, "type": mtype, "sysid": sysid, "compid": compid, "seq": seq,
            "msgid": msgid, "frame_b64": base64.b64encode(raw).decode("ascii"),
        })  # fmt: skip
        if msg is None:
            return
        topic = f"{sch.MAVLINK_DECODED_PREFIX}{direction}/{mtype}"
        dcid = self._channels.get(topic)
        if dcid is None:
            dcid = self._channel(topic, f"mavlink.{mtype}", lambda: sch.mavlink_schema(mtype, msg))
        try:
            fields = mavlink_fields_json(msg.to_dict())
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
        self._emit(cid, t_ns, {
            "timestamp": stamp(t_ns), "parent_frame_id": sch.FRAME_MAP,
            "child_frame_id": sch.FRAME_NED, "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
            "rotation": MAP_FROM_NED_XYZW,
        })  # fmt: skip

    def _do_pose(self, t_ns: int, pos: Any, q: Any) -> None:
        self._static_tf(t_ns)
        stamp_ = stamp(t_ns)
        position = xyz(pos)
        orientation = quat_xyzw(q)
        cid = self._channel(
            sch.TOPIC_TF, "foxglove.FrameTransform", lambda: sch.FRAME_TRANSFORM_SCHEMA
        )
        self._emit(cid, t_ns, {
            "timestamp": stamp_, "parent_frame_id": sch.FRAME_NED,
            "child_frame_id": sch.FRAME_BODY, "translation": position, "rotation": orientation,
        })  # fmt: skip
        pcid = self._channel(
            sch.TOPIC_POSE, "foxglove.PoseInFrame", lambda: sch.POSE_IN_FRAME_SCHEMA
        )
        self._emit(pcid, t_ns, {
            "timestamp": stamp_, "frame_id": sch.FRAME_NED,
            "pose": {"position": position, "orientation": orientation},
        })  # fmt: skip

    def _do_reference(self, t_ns: int, pos: Any) -> None:
        self._static_tf(t_ns)
        cid = self._channel(
            sch.TOPIC_REFERENCE, "foxglove.SceneUpdate", lambda: sch.SCENE_UPDATE_SCHEMA
        )
        self._emit(
            cid,
            t_ns,
            scene_entity(t_ns, sch.FRAME_NED, "reference", spheres=[reference_sphere(pos)]),
        )

    def _do_path(self, t_ns: int, points: Any) -> None:
        self._static_tf(t_ns)
        cid = self._channel(sch.TOPIC_PATH, "foxglove.SceneUpdate", lambda: sch.SCENE_UPDATE_SCHEMA)
        self._emit(
            cid, t_ns, scene_entity(t_ns, sch.FRAME_NED, "planned_path", lines=[path_line(points)])
        )

    def _do_json(self, topic: str, schema_name: str, t_ns: int, obj: dict[str, Any]) -> None:
        schema = sch.GROUND_STEP_SCHEMA if topic == sch.TOPIC_GROUND else sch.TRUTH_SCHEMA
        self._emit(self._channel(topic, schema_name, lambda: schema), t_ns, obj)

    def _do_truth_pose(self, t_ns: int, pos: Any, q: Any) -> None:
        schema = sch.POSE_IN_FRAME_SCHEMA
        cid = self._channel(sch.TOPIC_TRUTH_POSE, "foxglove.PoseInFrame", lambda: schema)
        self._emit(cid, t_ns, {
            "timestamp": stamp(t_ns), "frame_id": sch.FRAME_NED,
            "pose": {"position": xyz(pos), "orientation": quat_xyzw(q)},
        })  # fmt: skip

    def _do_event(self, t_ns: int, level: str, text: str) -> None:
        cid = self._channel(sch.TOPIC_EVENTS, "foxglove.Log", lambda: sch.LOG_SCHEMA)
        self._emit(cid, t_ns, {
            "timestamp": stamp(t_ns), "level": sch.LOG_LEVELS.get(level, 0), "message": text,
            "name": "flatsmc", "file": "", "line": 0,
        })  # fmt: skip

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
