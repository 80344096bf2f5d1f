"""SIGKILL at random moments of a logged real-time 250 Hz flight (issue 14): the children,
the kills and the checks, shared by tests/integration/test_replay_sigkill.py (5 kills) and
tests/slow/test_replay_sigkill_long.py (20). Not a test module (tests/ is on sys.path).

One child at a time, at a raised priority where permitted: the figure is the writer's, not the
neighbours' load. The lost tail is the log time of the last step the child handed to its writer
(it prints each) minus the last recovered step's (both on this host's monotonic clock).
"""

from __future__ import annotations

import contextlib
import io
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from fault_matrix_helpers import raise_priority

from gcs.cli import main
from gcs.flightlog import read_log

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
    print(step.t_ns, flush=True)  # what was handed to the writer
    t_next += period_ns
    delay = t_next - time.monotonic_ns()
    if delay > 0:
        time.sleep(delay / 1e9)
"""

LOST_TAIL_BOUND_NS = 1_000_000_000


def kill_round(paths: list[Path], moments_s: list[float]) -> list[tuple[int, int, int]]:
    """Start one child per path, SIGKILL each `moments_s[i]` after its first step; per child,
    the log times of the first and last steps it handed to the writer and the kill time
    (monotonic ns)."""
    children = [
        subprocess.Popen(
            [sys.executable, "-c", CHILD, str(p)],
            stdout=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
            preexec_fn=raise_priority,
        )
        for p in paths
    ]
    kill_ns = [0] * len(children)
    told: list[list[int]] = []
    try:
        ready_ns = []
        for child in children:
            assert child.stdout is not None
            told.append([int(child.stdout.readline())])  # the first step is written
            ready_ns.append(time.monotonic_ns())
        order = sorted(range(len(children)), key=lambda i: ready_ns[i] + moments_s[i] * 1e9)
        for i in order:
            delay_s = (ready_ns[i] + moments_s[i] * 1e9 - time.monotonic_ns()) / 1e9
            if delay_s > 0:
                time.sleep(delay_s)  # a random moment of the flight, not a timing check
            kill_ns[i] = time.monotonic_ns()
            children[i].send_signal(signal.SIGKILL)
        for child, steps in zip(children, told, strict=True):
            child.wait(timeout=10)
            assert child.returncode == -signal.SIGKILL
            assert child.stdout is not None
            steps += [int(ln) for ln in child.stdout.read().split("\n")[:-1] if ln.isdigit()]
    finally:
        for child in children:
            if child.poll() is None:
                child.kill()
                child.wait()
            if child.stdout is not None:
                child.stdout.close()
    return [(steps[0], steps[-1], k) for steps, k in zip(told, kill_ns, strict=True)]


def sigkill_trials(tmp_path: Path, kills: int, seed: int) -> list[float]:
    """`kills` children, each killed at a random moment of its first 2 s; every log read back
    (readable, no gaps, metadata, `gcs replay` exit 0); the lost tails (s), sorted."""
    rng = random.Random(seed)
    lost_tails_ns: list[int] = []
    for k in range(kills):
        path = tmp_path / f"killed{k}.mcap"
        ((first_ns, handed_ns, _),) = kill_round([path], [rng.uniform(0.0, 2.0)])
        log = read_log(path)
        assert log.readable and not log.complete, path
        steps = [m for m in log.messages if m.topic == "/controller/step"]
        # killed before the first flush, nothing is recovered: then all of it is the tail
        recovered_ns = steps[-1].log_time_ns if steps else first_ns
        lost_tails_ns.append(handed_ns - recovered_ns)
        assert [m.sequence for m in steps] == list(range(len(steps)))  # no gaps
        assert {"vehicle", "mission", "gains"} <= set(log.metadata)
        with contextlib.redirect_stdout(io.StringIO()):
            assert main(["replay", str(path)]) == 0  # it replays
    return sorted(t / 1e9 for t in lost_tails_ns)
