"""sitl_plant/lifecycle.py: a forked child learns that its parent died (watch pipe, prctl) and
stop signals become a stop request. Real forks and real signals, no sockets."""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest

from sitl_plant.lifecycle import StopSignals, die_with_parent, set_parent_death_signal


def _fork_grandchild_reporting_parent_death(watch: bool) -> tuple[int, int]:
    """Fork a middle process that forks a grandchild arming `die_with_parent`, then SIGKILL the
    middle one. Returns (read end of the grandchild's report pipe, grandchild pid)."""
    report_r, report_w = os.pipe()
    middle = os.fork()
    if middle == 0:  # middle process
        os.close(report_r)
        watch_r, watch_w = os.pipe()
        me = os.getpid()
        grandchild = os.fork()
        if grandchild == 0:  # grandchild
            os.close(watch_w)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)  # only the watch pipe may tell
            reasons: list[str] = []
            die_with_parent(me, watch_r if watch else None, reasons.append, grace_s=2.0)
            os.write(report_w, b"armed\n")
            deadline = time.monotonic() + 10.0
            while not reasons and time.monotonic() < deadline:
                time.sleep(0.01)
            os.write(report_w, (reasons[0] if reasons else "nothing").encode() + b"\n")
            time.sleep(30.0)  # hangs on purpose: the grace deadline must end it
            os._exit(0)
        os.close(watch_r)
        os.write(report_w, f"{grandchild}\n".encode())
        time.sleep(30.0)
        os._exit(0)
    os.close(report_w)
    with os.fdopen(os.dup(report_r), "rb", buffering=0) as fh:
        grandchild = int(fh.readline())
        assert fh.readline() == b"armed\n"
    os.kill(middle, signal.SIGKILL)
    os.waitpid(middle, 0)
    return report_r, grandchild


@pytest.mark.skipif(sys.platform == "win32", reason="fork")
def test_the_watch_pipe_reports_the_parent_death_and_the_grace_deadline_ends_a_hung_child() -> None:
    report_r, grandchild = _fork_grandchild_reporting_parent_death(watch=True)
    with os.fdopen(report_r, "rb", buffering=0) as fh:
        assert fh.readline().strip() == b"parent exited (watch pipe closed)"
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        try:
            os.kill(grandchild, 0)
        except ProcessLookupError:
            return
        proc = Path(f"/proc/{grandchild}/stat")
        stat = proc.read_text() if proc.exists() else ""
        if stat and stat.rpartition(")")[2].split()[0] == "Z":
            return
        time.sleep(0.05)
    os.kill(grandchild, signal.SIGKILL)
    raise AssertionError("the hung child outlived its grace deadline")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl is Linux only")
def test_prctl_parent_death_signal_is_armed() -> None:
    pid = os.fork()
    if pid == 0:
        os._exit(0 if set_parent_death_signal(signal.SIGTERM) else 1)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0


def test_stop_signals_request_a_stop_once_and_restore_the_handlers() -> None:
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)}
    asked: list[str] = []
    with StopSignals(asked.append) as stop:
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGINT)
        assert asked == ["SIGTERM"] and stop.received == "SIGTERM" and stop.count == 2
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGHUP)  # the third: a process that will not stop
    assert {s: signal.getsignal(s) for s in before} == before


def test_stop_signals_override_an_ignored_sigint_but_not_an_ignored_sighup() -> None:
    old_int = signal.signal(signal.SIGINT, signal.SIG_IGN)  # a shell's background job
    old_hup = signal.signal(signal.SIGHUP, signal.SIG_IGN)  # nohup
    try:
        asked: list[str] = []
        with StopSignals(asked.append):
            os.kill(os.getpid(), signal.SIGHUP)
            assert asked == []
            os.kill(os.getpid(), signal.SIGINT)
            assert asked == ["SIGINT"]
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, old_int)
        signal.signal(signal.SIGHUP, old_hup)
