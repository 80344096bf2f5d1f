"""Ctrl-C, SIGTERM and SIGHUP while flying: counted, not raised, so the loop can hand the vehicle
over cleanly and finish its log; outside the flight loop they end the command like Ctrl-C.

Inside the loop both `gcs fly` backends install the same counter: the first signal becomes a
USER_INTERRUPT abort (stop streaming, HOLD), the third raises KeyboardInterrupt at once. A
`kill` (SIGTERM) or a closed terminal (SIGHUP) is handled exactly like a Ctrl-C (SIGINT), so a
flight stopped by a service manager or a dropped ssh session still hands the vehicle over and
writes its MCAP summary. SIGHUP inherited as ignored (`nohup gcs fly ...`) stays ignored.

Outside the loop (`terminations_raise`, installed by `gcs.cli.main` for every command), SIGTERM
and SIGHUP raise `Terminated`, a KeyboardInterrupt: every `finally` runs (the log is closed, the
emulator stopped) and the command exits with 128 + the signal number, as a shell reports it.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType, TracebackType
from typing import Any

PRESSES_TO_RAISE = 3
FLIGHT_SIGNALS: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
TERMINATION_SIGNALS: tuple[int, ...] = (signal.SIGTERM, signal.SIGHUP)
_SIGNAL_TEXT: dict[int, str] = {
    signal.SIGINT: "Ctrl-C",
    signal.SIGTERM: "SIGTERM",
    signal.SIGHUP: "SIGHUP",
}


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP outside the flight loop: ends the command like Ctrl-C does."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def _installable(signum: int) -> bool:
    """SIGHUP inherited as ignored is nohup's request: leave it ignored."""
    return not (signum == signal.SIGHUP and signal.getsignal(signum) == signal.SIG_IGN)


class InterruptCounter:
    """A SIGINT/SIGTERM/SIGHUP handler that counts signals while installed (main thread only;
    elsewhere a no-op, since Python delivers signals to the main thread). `what` names the
    first one ("Ctrl-C", "SIGTERM", "SIGHUP") for the abort's detail."""

    def __init__(self) -> None:
        self.count = 0
        self.what = ""
        self._previous: dict[int, Any] = {}

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.count += 1
        if not self.what:
            self.what = _SIGNAL_TEXT.get(signum, signal.Signals(signum).name)
        if self.count >= PRESSES_TO_RAISE:
            raise KeyboardInterrupt

    def __enter__(self) -> InterruptCounter:
        if threading.current_thread() is threading.main_thread():
            for signum in FLIGHT_SIGNALS:
                if _installable(signum):
                    self._previous[signum] = signal.signal(signum, self._handler)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        for signum, previous in self._previous.items():
            signal.signal(signum, previous)
        self._previous.clear()


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    raise Terminated(signum)


@contextlib.contextmanager
def terminations_raise() -> Iterator[None]:
    """While active (main thread only), SIGTERM and SIGHUP raise `Terminated`; the previous
    handlers come back afterwards."""
    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for signum in TERMINATION_SIGNALS:
            if _installable(signum):
                previous[signum] = signal.signal(signum, _raise_terminated)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
