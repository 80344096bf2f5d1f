"""`gcs replay --to URL`: re-emit the recorded vehicle-side MAVLink stream, byte for byte.

The received ("in") frames of /mavlink/raw are sent in their logged order at their logged
times, scaled by `speed`, to any pymavlink connection URL (udpout:HOST:PORT, tcp:HOST:PORT,
a serial device, ...), so QGroundControl, MAVProxy or Foxglove can watch the flight again.
Timing: sleep until ~1 ms before each frame's due time, then spin, so frames leave within a
fraction of a millisecond of schedule on an idle machine.
"""

from __future__ import annotations

import base64
import binascii
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gcs.errors import UserError
from gcs.flightlog import schemas as sch
from gcs.flightlog.reader import LogReadResult

_SPIN_S = 1e-3


@dataclass(frozen=True)
class ReemitResult:
    frames: int
    log_span_s: float
    wall_s: float
    max_late_ms: float

    def to_json(self) -> dict[str, Any]:
        return {
            "frames": self.frames,
            "log_span_s": self.log_span_s,
            "wall_s": self.wall_s,
            "max_late_ms": self.max_late_ms,
        }


def vehicle_frames(log: LogReadResult) -> list[tuple[int, bytes]]:
    """(log time ns, raw frame) of every received frame, in logged order."""
    out: list[tuple[int, bytes]] = []
    for m in log.messages:
        if m.topic != sch.TOPIC_MAVLINK_RAW:
            continue
        try:
            d = json.loads(m.data)
            if d.get("direction") == "in":
                out.append((m.log_time_ns, base64.b64decode(d["frame_b64"], validate=True)))
        except (ValueError, KeyError, TypeError, AttributeError, binascii.Error):
            continue
    return out


def reemit(
    log: LogReadResult,
    url: str,
    speed: float = 1.0,
    *,
    progress: Callable[[int, int], None] | None = None,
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
    t_log0 = frames[0][0]
    max_late = 0.0
    try:
        # The first write can take tens of ms (socket and pymavlink warm-up): start the schedule
        # once the first frame has left, so it does not delay every later frame.
        conn.write(frames[0][1])
        t_wall0 = time.perf_counter()
        for i, (t_ns, raw) in enumerate(frames[1:], start=1):
            due = t_wall0 + (t_ns - t_log0) * 1e-9 / speed
            remaining = due - time.perf_counter()
            if remaining > _SPIN_S:
                time.sleep(remaining - _SPIN_S)
            while time.perf_counter() < due:
                time.sleep(0)  # spin, but let other threads of this process run
            max_late = max(max_late, time.perf_counter() - due)
            conn.write(raw)
            if progress is not None and i % 250 == 0:
                progress(i, len(frames))
        wall = time.perf_counter() - t_wall0
    except OSError as exc:
        raise UserError(f"--to {url}: send failed: {exc}") from None
    finally:
        conn.close()
    return ReemitResult(len(frames), (frames[-1][0] - t_log0) * 1e-9, wall, max_late * 1e3)
