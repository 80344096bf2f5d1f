"""`gcs sweep` stopped mid-campaign (SIGTERM from a service manager, Ctrl-C at a terminal):
the workers stop promptly (no chunk is waited for), every flight already finished stays in a
readable results.csv, none twice, the command says so on one line and exits 128 + the signal
(130 for Ctrl-C). Real processes: the CLI in a subprocess with a pool of 2 spawned workers."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mission_toml import SWEEP_HOP_TOML

from gcs.sweep.executors import Chunk, run_chunk
from gcs.sweep.results import read_csv
from gcs.sweep.scenario import CampaignConfig
from gcs.sweep.space import parse_space, sample_space

pytestmark = [pytest.mark.integration, pytest.mark.timeout(300)]

HOP = SWEEP_HOP_TOML
VARY = "mass=-30%..+30%,noise=on"
STOP_BOUND_S = 10.0
"""Wall seconds from the signal to the exit of the command and of its workers. Observed:
under 1 s on an idle 2-core machine (the workers are terminated, STOP_GRACE_S = 2 s before a
SIGKILL); the bound leaves room for a loaded CI machine."""


def _children(pid: int) -> set[int]:
    """Every process whose parent is `pid` (from /proc: Linux)."""
    out = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.add(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.parametrize(("signum", "code", "what"), [(signal.SIGTERM, 143, "SIGTERM"),
                                                      (signal.SIGINT, 130, "Ctrl-C")])  # fmt: skip
def test_a_stopped_campaign_stops_its_workers_and_keeps_what_finished(
    tmp_path: Path, signum: int, code: int, what: str
) -> None:
    mission = tmp_path / "hop.toml"
    mission.write_text(HOP)
    out = tmp_path / "out"
    n = 40  # 80 flights of 3 s, one per chunk: far more than finish before the signal
    argv = [sys.executable, "-m", "gcs.cli", "sweep", str(mission), "--laws", "smc2,pid",
            "--n", str(n), "--seed", "3", "--vary", VARY, "--workers", "2", "--chunk", "1",
            "--engine", "single", "--out", str(out), "--no-progress"]  # fmt: skip
    proc = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        results = out / "results.csv"
        deadline = time.monotonic() + 200.0
        while time.monotonic() < deadline and proc.poll() is None:
            if results.exists() and len(results.read_text().splitlines()) >= 3:
                break  # two flights finished (and journalled)
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        workers = _children(proc.pid)
        assert len(workers) >= 2, workers  # the pool (and its resource tracker)
        t0 = time.monotonic()
        if signum == signal.SIGINT:
            os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C: the whole group
        else:
            proc.send_signal(signum)  # a service manager's SIGTERM: the command only
        stdout, stderr = proc.communicate(timeout=60)
        stopped_s = time.monotonic() - t0
        while any(_alive(p) for p in workers) and time.monotonic() - t0 < STOP_BOUND_S:
            time.sleep(0.05)
        gone_s = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == code, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and f"stopped by {what}" in lines[0], stderr
    assert "kept in" in lines[0] and stdout == ""
    assert stopped_s < STOP_BOUND_S and gone_s < STOP_BOUND_S, (stopped_s, gone_s)
    assert not any(_alive(p) for p in workers)

    rows = read_csv(out / "results.csv")
    keys = [(r["law"], r["sample"]) for r in rows]
    assert 2 <= len(rows) < 2 * n and len(set(keys)) == len(keys)
    assert f"{len(rows)} of {2 * n} flights" in lines[0]
    assert keys == sorted(keys, key=lambda k: (("smc2", "pid").index(k[0]), k[1]))
    assert not (out / "summary.json").exists()
    # a kept row is the flight itself: the same figures as flying that sample again here
    cfg = CampaignConfig(mission, ("smc2", "pid"))
    samples = sample_space(parse_space(VARY), n, 3)
    law, index = keys[0]
    again = run_chunk(Chunk(cfg, law, (samples[index],), "single"))[0]
    for key in ("err_truth_rms_m", "err_truth_max_m", "completed", "seed"):
        assert rows[0][key] == again[key], key
