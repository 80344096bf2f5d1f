"""The loop watchdog (gcs/flight/watchdog.py) on an injected wall clock, and its thread."""

from __future__ import annotations

import threading
import time

import pytest

from gcs.flight.watchdog import LoopWatchdog


class Wall:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_trips_once_only_when_armed_and_silent_for_the_timeout() -> None:
    wall, calls = Wall(), []
    wd = LoopWatchdog(0.5, calls.append, clock=wall)
    wall.t += 5.0
    assert not wd.check()  # not streaming: not armed
    wd.feed(streaming=True)
    wall.t += 0.49
    assert not wd.check()
    wd.feed(streaming=True)  # fed: the silence starts again
    wall.t += 0.49
    assert not wd.check() and calls == []
    wall.t += 0.02
    assert wd.check() and wd.tripped and calls == [pytest.approx(0.51)]
    wall.t += 1.0
    wd.feed(streaming=True)
    assert wd.check() and len(calls) == 1  # latched: once


def test_the_thread_trips_while_the_feeding_thread_is_blocked() -> None:
    tripped = threading.Event()
    wd = LoopWatchdog(0.1, lambda s: tripped.set())
    wd.start()
    try:
        wd.feed(streaming=True)
        t0 = time.monotonic()
        assert tripped.wait(2.0)  # nobody feeds: the "loop" is blocked
        assert 0.1 <= time.monotonic() - t0 < 1.0
        assert wd.tripped_after_s is not None and wd.tripped_after_s >= 0.1
    finally:
        wd.stop()


def test_a_bad_timeout_is_refused() -> None:
    with pytest.raises(ValueError, match="watchdog timeout"):
        LoopWatchdog(0.0, lambda s: None)
