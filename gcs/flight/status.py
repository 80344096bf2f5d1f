"""The live status line of `gcs fly` (stderr, one carriage-returned line, 5 Hz on the wall
clock), the same for every vehicle port."""

from __future__ import annotations

import math
import time
from typing import Any, TextIO

import numpy as np

from gcs.flight.config import STATUS_PERIOD_WALL_S

MAX_WIDTH = 160


def status_line(
    phase: str,
    t_track_s: float,
    pos_err_m: float,
    sliding_surface: Any,
    rate_hz: float,
    mode_name: str,
    received: int,
    lost: int,
    note: str = "",
) -> str:
    """One status line (without the leading carriage return), at most MAX_WIDTH - 1 wide.
    `note` (what the preflight waits for, a lowered link budget) replaces the tracking figures
    while the preflight waits, and is appended otherwise."""
    if phase == "preflight" and note:
        line = f"{phase:<9} {note} mode={mode_name} rx={received} lost={lost}"
        return line[: MAX_WIDTH - 1]
    s = "-"
    if sliding_surface is not None:
        sv = np.asarray(sliding_surface)[:3]
        s = " ".join(f"{v:+.2f}" for v in sv)
    line = (
        f"{phase:<9} t={t_track_s:6.2f}s err={pos_err_m:5.3f}m s=[{s}] rate={rate_hz:5.1f}Hz "
        f"mode={mode_name:<12} rx={received} lost={lost}"
    )
    if note:
        line += f" {note}"
    return line[: MAX_WIDTH - 1]


class StatusLine:
    """Writes `status_line`s to `out`, at most every STATUS_PERIOD_WALL_S (wall clock)."""

    def __init__(self, out: TextIO, enabled: bool) -> None:
        self.out = out
        self.enabled = enabled
        self._last_wall_s = -math.inf
        self._written = False

    def due(self) -> bool:
        if not self.enabled:
            return False
        now = time.monotonic()
        if now - self._last_wall_s < STATUS_PERIOD_WALL_S:
            return False
        self._last_wall_s = now
        return True

    def write(self, line: str) -> None:
        self.out.write("\r" + line)
        self.out.flush()
        self._written = True

    def close(self) -> None:
        """End the line (so the summary starts on its own line)."""
        if self.enabled:
            self.out.write("\n")
