"""SIGKILL right after the setup wrote the log's metadata (issue 14): the metadata records are in
the file. Before the fix `FlightLogWriter.metadata` only queued the record for the writer
thread, which sleeps up to 10 ms between drains and encodes the backlog queued before it (the
MAVLink of connect and preflight, for `gcs fly`): a kill in that window left a log with its
messages' header but no metadata, which `gcs replay --verify` and the long SIGKILL run refuse.
Here the child queues a backlog of steps the writer cannot have encoded by the time it kills
itself (250 steps: about 25 ms of encoding, while the kill follows the queueing within
microseconds; well inside the wait's 1 s bound even on a loaded host: 2000 steps once missed
it at load 10), so without the wait the kill lands before the metadata every time, not by
luck of timing.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.flightlog import read_log

pytestmark = pytest.mark.integration

CHILD = r"""
import os, signal, sys
from gcs.flightlog import FlightLogWriter
from gcs.flightlog.synthetic import synthetic_steps, write_step

writer = FlightLogWriter(sys.argv[1])
for step in synthetic_steps(1.0, 250.0):  # 250 steps queued ahead of the metadata
    write_step(writer, step)
written = [
    writer.metadata("mission", {"path": "<synthetic>", "toml": "[mission]\n"}),
    writer.metadata("vehicle", {"path": "<demo>", "toml": "[vehicle]\n"}),
]
print(written, writer.queued, flush=True)
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_metadata_survives_a_sigkill_right_after_it_was_written(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    child = subprocess.run(
        [sys.executable, "-c", CHILD, str(path)], capture_output=True, text=True, timeout=60
    )
    assert child.returncode == -signal.SIGKILL, child.stderr
    log = read_log(path)
    assert log.readable and not log.complete
    assert log.metadata.get("mission") == {"path": "<synthetic>", "toml": "[mission]\n"}
    assert log.metadata.get("vehicle") == {"path": "<demo>", "toml": "[vehicle]\n"}
    assert child.stdout.split()[:2] == ["[True,", "True]"], child.stdout  # said so, in time
