"""Ctrl-C, SIGTERM and SIGHUP while flying are counted (the loop turns them into a clean abort);
the third raises; outside the loop SIGTERM/SIGHUP end a command like Ctrl-C (gcs/interrupts.py)."""

import os
import signal

import pytest

from gcs.interrupts import InterruptCounter, Terminated, terminations_raise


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


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_count_like_ctrl_c_and_name_themselves(signum: int) -> None:
    counter = InterruptCounter()
    with counter:
        os.kill(os.getpid(), signum)
        os.kill(os.getpid(), signal.SIGINT)
    assert counter.count == 2
    assert counter.what == signal.Signals(signum).name  # the first one is the abort's detail


def test_a_nohup_sighup_stays_ignored() -> None:
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        with InterruptCounter() as counter:
            assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGHUP)
        assert counter.count == 0
        with terminations_raise():
            assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, previous)


def test_outside_the_loop_sigterm_raises_terminated_with_the_shell_exit_code() -> None:
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Terminated) as info, terminations_raise():
        os.kill(os.getpid(), signal.SIGTERM)
    assert isinstance(info.value, KeyboardInterrupt)  # every `finally` and cleanup runs
    assert info.value.exit_code == 128 + signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is before
