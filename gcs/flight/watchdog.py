"""The control-loop watchdog: a hung control thread is caught on the wall clock and the stream
stopped within a stated bound, and nothing computed before the hang goes out after it.

Why a thread: the flight loop is one thread, so when it hangs (a blocking call, a debugger, a
stuck log write) nothing in it can notice. With the pymavlink port nothing is sent while it
hangs, so the autopilot sees the stream stop at once (PX4's COM_OF_LOSS_T, ArduPilot's
GUID_TIMEOUT take over); with the MAVSDK port MAVSDK's own thread keeps re-sending the last
setpoint at 20 Hz, which hides the hang from the autopilot for as long as it lasts. So the
watchdog thread, fed by the loop every tick, calls `on_hung` once when it has not been fed for
`timeout_wall_s` (the port's `stop_stream`: MAVSDK's `Offboard.stop`, which switches PX4 to HOLD
and ends the re-sending) and marks itself `tripped`; the loop checks `tripped` before every
setpoint it sends and aborts instead (the setpoint was computed on a state from before the hang).

Clock: wall (time.monotonic), the only one that moves while the loop is stuck. Not armed in
lockstep: there the vehicle's clock stops with the loop, so a hang makes nothing stale (and a
host pausing the process must not change a deterministic flight).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

WATCHDOG_WALL_S = 0.5  # wall: as long as a state may age (--stale-after's default)
POLL_FRACTION = 0.1  # the thread looks this often (a fraction of the timeout)


class LoopWatchdog:
    """Fed by the control loop; trips once when not fed for `timeout_wall_s` while armed."""

    def __init__(self, timeout_wall_s: float, on_hung: Callable[[float], None],
                 clock: Callable[[], float] = time.monotonic) -> None:  # fmt: skip
        if not timeout_wall_s > 0.0:
            raise ValueError(f"watchdog timeout {timeout_wall_s!r} s: must be > 0")
        self.timeout_wall_s = timeout_wall_s
        self._on_hung = on_hung
        self._clock = clock
        self._lock = threading.Lock()
        self._fed_wall_s = clock()
        self._armed = False
        self.tripped_after_s: float | None = None  # how long the loop had been silent
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def tripped(self) -> bool:
        return self.tripped_after_s is not None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="loop-watchdog", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)

    def feed(self, streaming: bool) -> None:
        """The loop is alive; `streaming`: setpoints are going out (the watchdog is armed)."""
        with self._lock:
            self._fed_wall_s = self._clock()
            self._armed = streaming

    def check(self) -> bool:
        """One look (the thread's step; tests call it directly): trips when armed and not fed
        for the timeout, calling `on_hung` once. Returns `tripped`."""
        with self._lock:
            if self.tripped_after_s is not None or not self._armed:
                return self.tripped_after_s is not None
            silent_s = self._clock() - self._fed_wall_s
            if silent_s < self.timeout_wall_s:
                return False
            self.tripped_after_s = silent_s
        self._on_hung(silent_s)
        return True

    def _run(self) -> None:
        period = self.timeout_wall_s * POLL_FRACTION
        while not self._stop.wait(period):
            if self.check():
                return
