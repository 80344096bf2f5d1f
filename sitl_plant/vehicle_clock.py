"""Mapping from the wall clock to the vehicle clock in free-running (real-time) mode.

The vehicle clock itself is the simulator's integer nanosecond counter; this only decides how
far it should have advanced at a given wall time, scaled by `speed`.
"""

from __future__ import annotations

import time


class RealtimeClock:
    """Vehicle-time target for free running: `t0 + speed * (wall - wall0)`."""

    def __init__(self, speed: float, vehicle_t0_ns: int, wall_t0_ns: int | None = None) -> None:
        if not speed > 0.0:
            raise ValueError(f"speed must be > 0, got {speed!r}")
        self.speed = speed
        self._vehicle_t0_ns = vehicle_t0_ns
        self._wall_t0_ns = time.monotonic_ns() if wall_t0_ns is None else wall_t0_ns

    def target_ns(self, wall_ns: int | None = None) -> int:
        now = time.monotonic_ns() if wall_ns is None else wall_ns
        return self._vehicle_t0_ns + int((now - self._wall_t0_ns) * self.speed)

    def wall_ns_for(self, vehicle_ns: int) -> int:
        """Wall time at which the vehicle clock reaches `vehicle_ns`."""
        return self._wall_t0_ns + int((vehicle_ns - self._vehicle_t0_ns) / self.speed)

    def rebase(self, vehicle_ns: int, wall_ns: int | None = None) -> None:
        """Restart the mapping (after the loop fell behind and skipped ahead)."""
        self._vehicle_t0_ns = vehicle_ns
        self._wall_t0_ns = time.monotonic_ns() if wall_ns is None else wall_ns
