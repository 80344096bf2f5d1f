"""Ctrl-C while flying is counted (the loop turns it into a clean abort); the third raises."""

import os
import signal

import pytest

from gcs.interrupts import InterruptCounter


def test_presses_are_counted_the_third_raises_and_the_old_handler_returns() -> None:
    before = signal.getsignal(signal.SIGINT)
    counter = InterruptCounter()
    with counter:
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGINT)
        assert counter.count == 2
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
    assert counter.count == 3
    assert signal.getsignal(signal.SIGINT) is before
