"""Processes and sockets the benchmarks start: loopback only, bounded in time, always cleaned up."""

from __future__ import annotations

import contextlib
import os
import selectors
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from benchmarks.harness import Skip

LOOPBACK = "127.0.0.1"


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((LOOPBACK, 0))
        return int(s.getsockname()[1])


def stop(proc: subprocess.Popen[Any], timeout_s: float = 3.0) -> None:
    """Stop a process we started: SIGINT, then SIGTERM, then SIGKILL (its whole group)."""
    if proc.poll() is not None:
        return
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        try:
            proc.wait(timeout=timeout_s)
            return
        except subprocess.TimeoutExpired:
            pass
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=timeout_s)


def script(name: str) -> list[str]:
    """The console script `name` from the running interpreter's environment."""
    here = Path(sys.executable).parent / name
    if here.exists():
        return [str(here)]
    found = shutil.which(name)
    if found is None:
        raise Skip(f"the `{name}` command is not installed")
    return [found]


@contextlib.contextmanager
def spawned(
    argv: Sequence[str],
    *,
    ready: str | None = None,
    ready_timeout_s: float = 20.0,
    stdout: int | None = None,
) -> Iterator[subprocess.Popen[bytes]]:
    """Run `argv` in its own process group; wait for a `ready` substring on its stdout or
    stderr; always stop it on exit."""
    proc = subprocess.Popen(
        list(argv),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE if ready is not None else (stdout or subprocess.DEVNULL),
        stderr=subprocess.STDOUT if ready is not None else subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        if ready is not None:
            _wait_ready(proc, ready, ready_timeout_s)
        yield proc
    finally:
        stop(proc)
        if proc.stdout is not None:
            proc.stdout.close()


def _wait_ready(proc: subprocess.Popen[bytes], ready: str, timeout_s: float) -> None:
    assert proc.stdout is not None
    os.set_blocking(proc.stdout.fileno(), False)
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    seen = b""
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            if ready.encode() in seen:
                return
            if proc.poll() is not None:
                tail = seen.decode(errors="replace").strip().splitlines()[-3:]
                raise RuntimeError(f"{proc.args!r} exited {proc.returncode}: {' | '.join(tail)}")
            for _key, _ in sel.select(timeout=0.1):
                chunk = proc.stdout.read(65536)
                if chunk:
                    seen += chunk
        raise RuntimeError(f"{proc.args!r} not ready within {timeout_s:.0f} s")
    finally:
        sel.close()
        # Keep draining its output in the background so it never blocks on a full pipe.
        _drain_in_background(proc)


def _drain_in_background(proc: subprocess.Popen[bytes]) -> None:
    import threading

    stream = proc.stdout
    if stream is None:
        return
    os.set_blocking(stream.fileno(), True)

    def drain() -> None:
        with contextlib.suppress(Exception):
            while stream.read(65536):
                pass

    threading.Thread(target=drain, name="bench-drain", daemon=True).start()
