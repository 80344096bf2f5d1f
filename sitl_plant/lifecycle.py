"""Process lifecycle: a child that dies with its parent, and stop signals that end a process
cleanly (logs finished) instead of killing it.

A forked helper (the lockstep emulator of `gcs fly --lockstep`) must not outlive the process
that started it: re-parented to PID 1 it would hold its UDP port forever. Two mechanisms, both
armed in the child (`die_with_parent`), because neither covers every case alone:

- Linux `prctl(PR_SET_PDEATHSIG, SIGTERM)`: the kernel signals the child when the parent
  *thread* that forked it exits (SIGKILL included). Not on macOS, and tied to that thread.
- a watch pipe: the parent keeps the write end, the child a thread blocked reading the other
  end. The read returns EOF when every write end is closed, i.e. when the parent has exited
  however it died (or closed it in `stop()`). Portable; defeated only if the parent forks
  further children that keep a copy of the write end, which is why prctl comes first.

Either way the child gets a stop request (`on_stop`, which must be cheap and thread-safe: set
an event); if it has not exited `grace_s` wall seconds later, it is ended with `os._exit`, so a
wedged child cannot linger either.

Stop signals (`install_stop_signals`): SIGTERM, SIGINT and SIGHUP become a stop request. SIGINT
is installed even when inherited as ignored (a shell starts background jobs with SIGINT ignored,
and `kill -INT $!` must still stop them cleanly); SIGHUP is left alone when inherited as ignored
(that is `nohup` asking the process to survive a hang-up).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from types import FrameType

PR_SET_PDEATHSIG = 1  # linux/prctl.h
DEFAULT_GRACE_S = 5.0  # wall: a stop request not honoured this long ends the process hard
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)


def set_parent_death_signal(signum: int = signal.SIGTERM) -> bool:
    """Ask the kernel to send `signum` to this process when its parent thread exits (Linux
    only). Returns whether it is armed."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return int(libc.prctl(PR_SET_PDEATHSIG, int(signum), 0, 0, 0)) == 0
    except (OSError, AttributeError):  # pragma: no cover - no prctl in this libc
        return False


def hard_exit_after(grace_s: float, code: int = 3) -> None:
    """End this process with `os._exit(code)` after `grace_s` wall seconds unless it has exited
    by then (a daemon thread: it does not keep the process alive)."""

    def _deadline() -> None:
        time.sleep(grace_s)
        os._exit(code)

    threading.Thread(target=_deadline, name="stop-deadline", daemon=True).start()


def die_with_parent(
    parent_pid: int,
    watch_fd: int | None,
    on_stop: Callable[[str], None],
    grace_s: float = DEFAULT_GRACE_S,
) -> bool:
    """Arm both mechanisms in a freshly forked child; returns whether prctl is armed.

    `parent_pid` is the parent as seen before the fork (if it is already gone, the child stops
    at once: the kernel's death signal would have been missed); `watch_fd` is the read end of
    the watch pipe (None: prctl only). `on_stop(reason)` is called at most once per mechanism.
    """
    armed = set_parent_death_signal(signal.SIGTERM)
    if os.getppid() != parent_pid:
        on_stop("parent gone before the child started")
        hard_exit_after(grace_s)
    if watch_fd is not None:

        def _watch() -> None:
            while True:
                try:
                    data = os.read(watch_fd, 1)
                except InterruptedError:  # pragma: no cover - PEP 475 retries
                    continue
                except OSError:
                    data = b""
                if not data:
                    break
            on_stop("parent exited (watch pipe closed)")
            hard_exit_after(grace_s)

        threading.Thread(target=_watch, name="parent-watch", daemon=True).start()
    return armed


def pool_worker_dies_with(parent_pid: int) -> None:
    """A process-pool initializer: the worker is killed (SIGKILL: it holds nothing to finish)
    when the pool's owner dies, and takes SIGTERM/SIGHUP with their default action instead of
    handlers inherited through fork."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    set_parent_death_signal(signal.SIGKILL)
    if os.getppid() != parent_pid:
        os._exit(3)


class StopSignals:
    """Turns SIGTERM / SIGINT / SIGHUP into a stop request while installed (main thread only).

    The first signal calls `on_stop(name)`; the third raises KeyboardInterrupt (a process that
    will not stop can still be interrupted by hand). `received` names the first signal.
    """

    PRESSES_TO_RAISE = 3

    def __init__(self, on_stop: Callable[[str], None]) -> None:
        self._on_stop = on_stop
        self._previous: dict[int, object] = {}
        self.received: str | None = None
        self.count = 0

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.count += 1
        if self.received is None:
            self.received = signal.Signals(signum).name
            self._on_stop(self.received)
        if self.count >= self.PRESSES_TO_RAISE:
            raise KeyboardInterrupt

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is not threading.main_thread():
            return self
        for signum in STOP_SIGNALS:
            current = signal.getsignal(signum)
            if signum == signal.SIGHUP and current == signal.SIG_IGN:
                continue  # nohup: the user asked to survive a hang-up
            self._previous[signum] = current
            signal.signal(signum, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for signum, previous in self._previous.items():
            with contextlib.suppress(TypeError, ValueError):
                signal.signal(signum, previous)  # type: ignore[arg-type]
        self._previous.clear()
