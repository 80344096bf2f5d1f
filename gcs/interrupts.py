"""Ctrl-C while flying: counted, not raised, so the loop can hand the vehicle over cleanly.

Both `gcs fly` backends install the same counter around their loop: the first Ctrl-C becomes a
USER_INTERRUPT abort (stop streaming, HOLD), the third raises KeyboardInterrupt at once.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType, TracebackType
from typing import Any

PRESSES_TO_RAISE = 3


class InterruptCounter:
    """A SIGINT handler that counts presses while installed (main thread only; elsewhere a
    no-op, since Python delivers signals to the main thread)."""

    def __init__(self) -> None:
        self.count = 0
        self._previous: Any = None
        self._installed = False

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.count += 1
        if self.count >= PRESSES_TO_RAISE:
            raise KeyboardInterrupt

    def __enter__(self) -> InterruptCounter:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handler)
            self._installed = True
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._installed:
            signal.signal(signal.SIGINT, self._previous)
            self._installed = False
