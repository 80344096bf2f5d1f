"""Logs under faults (issue 14): a full disk while flying.

`gcs fly --lockstep` (the embedded emulator in its own process) runs under a real file-size
limit (RLIMIT_FSIZE, what a full disk or a quota looks like to write(2): a short write, then
EFBIG; CPython ignores SIGXFSZ, so the error reaches the writer). The flight must be exactly the
flight without the limit (lockstep is deterministic: same steps, same tracking error), the
operator is warned once on stderr, and the log reads back up to the failure, with the warning as
its last event. The writer side alone, with an injected size-limited stream: tests/unit/
test_flightlog_full_disk.py.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from gcs.flightlog import read_log

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(sys.platform == "win32", reason="RLIMIT_FSIZE"),
]

GCS = str(Path(sys.executable).parent / "gcs")
LIMIT_BYTES = 300_000  # a fifth of the flight's ~1.7 MB log: it fills about 4 s in


def fly(log: Path, limit_bytes: int | None) -> tuple[int, dict[str, Any], str]:
    def limit() -> None:
        assert limit_bytes is not None
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, resource.RLIM_INFINITY))

    proc = subprocess.run(
        [GCS, "fly", "--lockstep", "--json", "--log", str(log)], capture_output=True, text=True,
        timeout=600, preexec_fn=limit if limit_bytes is not None else None,
    )  # fmt: skip
    return proc.returncode, json.loads(proc.stdout.strip().splitlines()[-1]), proc.stderr


def test_full_disk_while_flying(tmp_path: Path) -> None:
    code, full, err = fly(tmp_path / "limited.mcap", LIMIT_BYTES)
    ref_code, ref, _ = fly(tmp_path / "free.mcap", None)
    assert ref_code == 0 and ref["completed"]
    # the control loop is unaffected: the flight completes, as the unlimited one
    assert code == 0 and full["completed"], (full, err)
    assert full["track_steps"] == ref["track_steps"]
    assert full["setpoint_rate_hz"] == pytest.approx(100.0, rel=1e-3)
    if full["lockstep_waits_missed"] == ref["lockstep_waits_missed"] == 0:
        assert full["rms_pos_err_m"] == ref["rms_pos_err_m"]  # bit for bit: the same flight
    # warned once, on stderr
    warnings = [ln for ln in err.splitlines() if "flight log" in ln and "write failed" in ln]
    assert len(warnings) == 1 and "File too large" in warnings[0], err
    # what was written stays readable: every byte is an intact record, a prefix of the flight
    path = tmp_path / "limited.mcap"
    assert path.stat().st_size <= LIMIT_BYTES
    log = read_log(path)
    assert log.readable and log.bytes_good == log.bytes_total and not log.complete
    # a prefix of the flight: fewer records than the whole flight's, none missing in between
    # (on the hardened emulator the first 300 kB may all be preflight telemetry, before the
    # core's first ground setpoint)
    free = read_log(tmp_path / "free.mcap")
    assert 0 < len(log.messages) < sum(free.message_counts.values())
    for topic in ("/controller/ground", "/controller/step"):
        records = [m for m in log.messages if m.topic == topic]
        assert [m.sequence for m in records] == list(range(len(records)))
    assert {"mission", "vehicle", "gains", "law"} <= set(log.metadata)
    last_event = list(log.iter_json("/events"))[-1][1]
    assert "write failed" in last_event["message"] and last_event["level"] == 3
