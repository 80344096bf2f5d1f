"""The log writer flushes on schedule while it works through a backlog (issue 14): a SIGKILL
then loses at most the flush interval of what was written, not everything since the backlog
began. Before, the writer thread drained its queue to empty before looking at the clock, so a
queue refilled as fast as it drained (a loaded host) held every flush off."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

from gcs.flightlog import FlightLogWriter, read_log
from gcs.flightlog.synthetic import synthetic_steps, write_metadata, write_step

FLUSH_S = 0.1


def test_a_backlog_does_not_hold_the_flush_off(tmp_path: Path) -> None:
    path = tmp_path / "backlog.mcap"
    writer = FlightLogWriter(path, flush_interval_s=FLUSH_S)
    try:
        write_metadata(writer)
        for step in synthetic_steps(16.0, 250.0):  # 4,000 steps at once: seconds of encoding
            write_step(writer, step)
        time.sleep(6 * FLUSH_S)  # wall
        assert writer.queued > 0  # premise: still working through the backlog
        assert writer.chunks_flushed >= 2
        snapshot = tmp_path / "as_if_killed.mcap"  # what a SIGKILL now would leave
        shutil.copyfile(path, snapshot)
    finally:
        writer.close()
    steps = [m for m in read_log(snapshot).messages if m.topic == "/controller/step"]
    assert steps and [m.sequence for m in steps] == list(range(len(steps)))
