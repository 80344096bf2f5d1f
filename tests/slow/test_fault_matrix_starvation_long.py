"""CPU starvation (issue 14): the embedded default `gcs fly` (real time, its emulator a thread of
the gcs process) beside 2, 4 and 8 CPU-bound processes on this machine, all at the default
priority: it completes, or it aborts cleanly with the reason (exit 1, a named abort reason, the
vehicle handed over, the log finished). The achieved setpoint rate and RMS per level are
printed; the figures (and the emulator-as-its-own-process comparison) are in
docs/reliability.md ("CPU starvation").
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gcs.flightlog import read_log

pytestmark = [pytest.mark.slow, pytest.mark.long]  # real time, minutes: python -m pytest -m long

GCS = str(Path(sys.executable).parent / "gcs")
LEVELS = (2, 4, 8)


@pytest.fixture
def busy() -> Iterator[list[subprocess.Popen[bytes]]]:
    procs: list[subprocess.Popen[bytes]] = []
    yield procs
    for p in procs:
        p.kill()
        p.wait()


def spin(procs: list[subprocess.Popen[bytes]], n: int) -> None:
    procs.extend(subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n))


def fly_embedded(log: Path) -> tuple[int, dict[str, Any], str]:
    proc = subprocess.run([GCS, "fly", "--json", "--no-status", "--log", str(log)],
                          capture_output=True, text=True, timeout=240)  # fmt: skip
    lines = proc.stdout.strip().splitlines()
    return proc.returncode, json.loads(lines[-1]) if lines else {}, proc.stderr


def row(n: int, code: int, s: dict[str, Any]) -> str:
    what = "completed" if s.get("completed") else f"ABORT {s.get('abort_reason')}"

    def num(key: str, scale: float = 1.0) -> str:
        v = s.get(key)
        return "-" if v is None else f"{v * scale:.1f}"

    return (f"busy {n}: exit {code} {what} ({s.get('abort_detail', '')}), rms "
            f"{num('rms_pos_err_m', 100)} cm, rate {num('setpoint_rate_hz')} Hz, latency "
            f"{num('latency_ms')} ms, deadline misses {s.get('deadline_misses')}")  # fmt: skip


@pytest.mark.parametrize("n_busy", LEVELS)
def test_the_embedded_flight_completes_or_aborts_cleanly_beside_busy_processes(
    n_busy: int, busy: list[subprocess.Popen[bytes]], tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    spin(busy, n_busy)
    log = tmp_path / "starved.mcap"
    code, s, err = fly_embedded(log)
    with capsys.disabled():
        print("\n" + row(n_busy, code, s))
    if code == 0:
        assert s["completed"] and s["rms_pos_err_m"] < 1.0
    else:
        # a clean abort: the reason named, the vehicle handed over, the log finished
        assert code == 1 and s["abort_reason"], (code, s, err[-500:])
        assert s["final_mode"] != "OFFBOARD" and "flight aborted" in err
    assert read_log(log).complete
