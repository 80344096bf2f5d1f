"""A process logging a real-time 250 Hz flight is killed with SIGKILL at random moments; the
reader recovers every step up to at most one second before the kill, with no gaps."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gcs.flightlog import read_log

pytestmark = pytest.mark.integration

CHILD = r"""
import sys, time
from gcs.flightlog import FlightLogWriter
from gcs.flightlog.synthetic import synthetic_steps, write_metadata, write_step

writer = FlightLogWriter(sys.argv[1])
write_metadata(writer)
period_ns = 4_000_000
t_next = time.monotonic_ns()
for k, step in enumerate(synthetic_steps(60.0, 250.0, clock=time.monotonic_ns)):
    write_step(writer, step)
    if k == 0:
        print("ready", flush=True)
    t_next += period_ns
    delay = t_next - time.monotonic_ns()
    if delay > 0:
        time.sleep(delay / 1e9)
"""


def test_sigkill_loses_at_most_the_last_second(tmp_path: Path) -> None:
    rng = random.Random(6)
    for trial in range(3):
        path = tmp_path / f"killed{trial}.mcap"
        child = subprocess.Popen(
            [sys.executable, "-c", CHILD, str(path)],
            stdout=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        try:
            assert child.stdout is not None
            assert child.stdout.readline().strip() == "ready"
            time.sleep(rng.uniform(0.3, 2.0))  # a random moment of the flight, not a timing check
            kill_ns = time.monotonic_ns()
            child.send_signal(signal.SIGKILL)
            child.wait(timeout=10)
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()
            if child.stdout is not None:
                child.stdout.close()
        assert child.returncode == -signal.SIGKILL
        log = read_log(path)
        assert log.readable and not log.complete
        steps = [m for m in log.messages if m.topic == "/controller/step"]
        assert steps, f"trial {trial}: nothing recovered"
        assert kill_ns - steps[-1].log_time_ns <= 1_000_000_000, trial
        assert [m.sequence for m in steps] == list(range(len(steps)))  # no gaps
        assert {"vehicle", "mission", "gains"} <= set(log.metadata)
