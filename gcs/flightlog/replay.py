"""`gcs replay --to URL`: re-emit the recorded vehicle-side MAVLink stream, byte for byte.

The received ("in") frames of /mavlink/raw are sent in their logged order at their logged
times, scaled by `speed`, to any pymavlink connection URL (udpout:HOST:PORT, tcp:HOST:PORT,
a serial device, ...), so QGroundControl, MAVProxy or Foxglove can watch the flight again.

The schedule (`emit_schedule`) takes its clock and its sleeper as arguments, so tests drive it
with a fake clock and check the release times exactly; the real sleeper sleeps until ~1 ms
before each frame's due time, then spins, so frames leave within a fraction of a millisecond of
schedule on an idle machine (measured by the `logging.reemit_timing_error_ms` benchmark row).
"""

from __future__ import annotations

import base64
import binascii
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from gcs.errors import UserError
from gcs.flightlog import schemas as sch
from gcs.flightlog.reader import LogReadResult

_SPIN_NS = 1_000_000

Clock = Callable[[], int]
"""Monotonic time in integer nanoseconds."""

SleepUntil = Callable[[int], None]
"""Block until the clock reads at least the given time (ns)."""


def sleep_then_spin(deadline_ns: int, clock: Clock = time.monotonic_ns) -> None:
    """Sleep until ~1 ms before `deadline_ns` on `clock`, then spin (yielding) until it passes."""
    remaining = deadline_ns - clock()
    if remaining > _SPIN_NS:
        time.sleep((remaining - _SPIN_NS) * 1e-9)
    while clock() < deadline_ns:
        time.sleep(0)  # spin, but let other threads of this process run


@dataclass(frozen=True)
class ReemitResult:
    frames: int
    log_span_s: float
    wall_s: float
    max_late_ms: float

    def to_json(self) -> dict[str, Any]:
        return asdict(self)  # every field, in order


def is_vehicle_side_log(log: LogReadResult) -> bool:
    """True for a `sitl-plant --log` file (it records the emulator's `personality`)."""
    return "personality" in log.metadata


def vehicle_frames(log: LogReadResult) -> list[tuple[int, bytes]]:
    """(log time ns, raw frame) of every frame the vehicle sent, in logged order: the frames a
    ground station received ("in") in a gcs log, the frames sent ("out") in a vehicle-side log."""
    vehicle_direction = "out" if is_vehicle_side_log(log) else "in"
    out: list[tuple[int, bytes]] = []
    for m in log.messages:
        if m.topic != sch.TOPIC_MAVLINK_RAW:
            continue
        try:
            d = json.loads(m.data)
            if d.get("direction") == vehicle_direction:
                out.append((m.log_time_ns, base64.b64decode(d["frame_b64"], validate=True)))
        except (ValueError, KeyError, TypeError, AttributeError, binascii.Error, RecursionError):
            continue  # not a frame record (RecursionError: a hostile, deeply nested message)
    return out


def due_offset_ns(t_ns: int, t_log0_ns: int, speed: float) -> int:
    """When a frame logged at `t_ns` is due, in ns after the first frame left (scaled)."""
    return round((t_ns - t_log0_ns) / speed)


def emit_schedule(
    frames: Sequence[tuple[int, bytes]],
    send: Callable[[bytes], object],
    speed: float = 1.0,
    *,
    clock: Clock = time.monotonic_ns,
    sleep_until: SleepUntil | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ReemitResult:
    """Send `frames` (log time ns, bytes) in order, each at its log offset / `speed`.

    The first write can take tens of ms (socket and pymavlink warm-up), so the schedule starts
    once the first frame has left and does not delay every later frame. A frame that is already
    late is sent at once (never dropped, never reordered); the worst lateness is reported.
    """
    if not speed > 0:
        raise UserError(f"--speed {speed}: must be positive")
    if not frames:
        raise UserError("no received MAVLink frames to re-emit")
    wait: SleepUntil = (
        sleep_until if sleep_until is not None else (lambda t: sleep_then_spin(t, clock))
    )
    t_log0 = frames[0][0]
    send(frames[0][1])
    t_wall0 = clock()
    max_late_ns = 0
    for i, (t_ns, raw) in enumerate(frames[1:], start=1):
        due = t_wall0 + due_offset_ns(t_ns, t_log0, speed)
        if clock() < due:
            wait(due)
        max_late_ns = max(max_late_ns, clock() - due)
        send(raw)
        if progress is not None and i % 250 == 0:
            progress(i, len(frames))
    wall_ns = clock() - t_wall0
    return ReemitResult(
        len(frames), (frames[-1][0] - t_log0) * 1e-9, wall_ns * 1e-9, max_late_ns * 1e-6
    )


def reemit(
    log: LogReadResult,
    url: str,
    speed: float = 1.0,
    *,
    progress: Callable[[int, int], None] | None = None,
    clock: Clock = time.monotonic_ns,
    sleep_until: SleepUntil | None = None,
) -> ReemitResult:
    """Send the vehicle's frames to `url` with the original order and (scaled) timing."""
    if not speed > 0:
        raise UserError(f"--speed {speed}: must be positive")
    frames = vehicle_frames(log)
    if not frames:
        raise UserError(f"{log.source}: no received MAVLink frames to re-emit")
    from pymavlink import mavutil

    try:
        conn = mavutil.mavlink_connection(url, source_system=1, source_component=1)
    except Exception as exc:
        raise UserError(f"--to {url}: cannot open: {exc}") from None
    try:
        return emit_schedule(
            frames, conn.write, speed, clock=clock, sleep_until=sleep_until, progress=progress
        )
    except OSError as exc:
        raise UserError(f"--to {url}: send failed: {exc}") from None
    finally:
        conn.close()
