"""Where an emulator's serving loop runs: the caller's thread, a daemon thread or a forked child.

`ServingLoop` is the lifecycle half of `sitl_plant.endpoint.Emulator`: `start()` (thread),
`start_process()` (child process that dies with its parent, sitl_plant/lifecycle.py),
`request_stop()` (safe from a signal handler), `stop()` (joins, closes the link, re-raises what
the loop died of). The subclass provides `bind()`, `run()` and `_close_link()`.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from typing import Any, Self

from sitl_plant.lifecycle import die_with_parent

STOP_POLL_WALL_S = 0.02
"""How often (host monotonic seconds) the serving loop reads its stop event at most."""


class ServingLoop:
    """Start, stop and supervise a blocking `run()` (see the module docstring)."""

    def __init__(self) -> None:
        self._thread: threading.Thread | None = None
        self._process: Any = None  # multiprocessing.Process when serving in a child
        self._stop: Any = threading.Event()  # a multiprocessing.Event in a child process
        self._stop_reason: str | None = None  # set by request_stop (signal handlers)
        self._watch_fd: int | None = None  # write end of the child's watch pipe
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._next_stop_poll_wall_s = 0.0  # host monotonic clock (`_stopping`)

    def bind(self) -> str:
        """Open the link (once); returns its URL."""
        raise NotImplementedError

    def run(self) -> None:
        """Serve until stopped (blocking); `_stopping()` says when to end."""
        raise NotImplementedError

    def _close_link(self) -> None:
        """Close what `bind()` opened."""
        raise NotImplementedError

    def start(self) -> str:
        """Bind, then serve in a daemon thread; returns the bound URL."""
        url = self.bind()
        self._thread = threading.Thread(target=self._serve, name="sitl-plant", daemon=True)
        self._thread.start()
        return url

    def start_process(self) -> str:
        """Bind, then serve in a forked child process; returns the bound URL.

        The child has its own interpreter lock, so a GCS in this process does not contend
        with the physics for it (`gcs fly` with the embedded emulator). The parent's `sim`,
        `personality` and `stats` stay frozen at the fork: use `start()` when the caller needs
        the truth state. Linux/macOS only (fork); falls back to `start()`.

        The child dies with this process (sitl_plant/lifecycle.py: the kernel's parent-death
        signal where there is one, and a watch pipe), however this process ends: SIGKILL,
        SIGTERM, SIGHUP or Ctrl-C. It ignores SIGINT and SIGHUP itself (a terminal sends them to
        the whole process group; the GCS decides how a flight ends and its vehicle keeps
        flying meanwhile) and treats SIGTERM as `stop()`: its log is finished either way.
        """
        url = self.bind()
        try:
            ctx = multiprocessing.get_context("fork")
        except ValueError:  # pragma: no cover - no fork on this platform
            return self.start()
        self._stop = ctx.Event()
        watch_r, watch_w = os.pipe()
        parent_pid = os.getpid()
        self._process = ctx.Process(
            target=self._serve_child, args=(parent_pid, watch_r, watch_w), name="sitl-plant",
            daemon=True,
        )  # fmt: skip
        try:
            self._process.start()
        finally:
            os.close(watch_r)
        self._watch_fd = watch_w
        return url

    @property
    def pid(self) -> int | None:
        """The serving child's process id (None unless started with `start_process`)."""
        return None if self._process is None else int(self._process.pid)

    def request_stop(self, reason: str = "") -> None:
        """Ask the serving loop to end at its next poll (at most 50 ms wall), which finishes
        the log. Safe from a signal handler or any thread (it only sets an attribute)."""
        self._stop_reason = reason or "stop requested"

    def _stopping(self) -> bool:
        """Stop requested? The cross-process event (a lock round trip in a child) is read at
        most every STOP_POLL_WALL_S of the host monotonic clock (a lockstep tick: 1-3 ms)."""
        if self._stop_reason is not None:
            return True
        now_wall_s = time.monotonic()
        if now_wall_s < self._next_stop_poll_wall_s:
            return False
        self._next_stop_poll_wall_s = now_wall_s + STOP_POLL_WALL_S
        return bool(self._stop.is_set())

    def _serve_child(self, parent_pid: int, watch_r: int, watch_w: int) -> None:
        os.close(watch_w)  # only the parent may hold the write end (its exit closes it)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, lambda signum, frame: self.request_stop("SIGTERM"))
        die_with_parent(parent_pid, watch_r, self.request_stop)
        self._serve()
        if self._error is not None:  # pragma: no cover - reported by the exit code
            raise SystemExit(1)

    def _serve(self) -> None:
        try:
            self.run()
        except BaseException as exc:  # surfaced by stop()
            self._error = exc

    def stop(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)
        if self._process is not None:
            proc, self._process = self._process, None
            proc.join(timeout_s)
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout_s)
            if proc.exitcode not in (0, None):
                self._error = RuntimeError(f"emulator process exited with {proc.exitcode}")
        if self._watch_fd is not None:
            fd, self._watch_fd = self._watch_fd, None
            os.close(fd)
        self._close_link()
        if self._error is not None:
            err, self._error = self._error, None
            raise RuntimeError(f"emulator loop failed: {err!r}") from err

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
