"""Every process a command starts dies with it, and stop signals finish the logs (issue 14).

Real subprocesses, real signals, real MCAP files read back with `mcap`'s indexed reader
(`make_reader(...).get_summary()` is what Foxglove and `@mcap/core` need: a file without it is
"damaged" to them). Linux only (/proc tells the children, their sockets and signal masks).

- `gcs fly --lockstep` forks its emulator (sitl_plant/serving.py::start_process). Under
  SIGKILL, SIGTERM, SIGHUP and Ctrl-C (SIGINT to the process group, as a terminal sends it) the
  child ends and its UDP port is free again; under the three catchable ones the flight is
  aborted like a Ctrl-C (exit 1, "user interrupt: <signal>") and the log is complete.
- `sitl-plant --log x.mcap &` from a script (SIGINT ignored in the background job, as POSIX
  shells do) stops cleanly on `kill -INT`, `kill` (SIGTERM) and SIGHUP with a complete log;
  under nohup (SIGHUP inherited ignored) it survives the hang-up.
- a real-time `gcs fly` (the embedded default) under SIGTERM hands over and finishes its log.
- `gcs paper --jobs 2` killed with SIGKILL leaves no pool worker behind.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from gcs.flightlog import read_log

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc"),
]

BIN = Path(sys.executable).parent
GCS = str(BIN / "gcs")
SITL_PLANT = str(BIN / "sitl-plant")
CHILD_GONE_S = 5.0  # wall: how long a child may take to notice and end
STREAMING = {"prestream", "offboard", "liftoff", "track"}  # phases that send setpoints


# ----------------------------------------------------------------------------- /proc helpers
def children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except (FileNotFoundError, ProcessLookupError):
        return []


def alive(pid: int) -> bool:
    """Running (a zombie has released everything it held: it counts as dead)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return stat.rpartition(")")[2].split()[0] != "Z"


def udp_ports(pid: int) -> set[int]:
    """The local UDP ports of the sockets `pid` holds (from /proc/<pid>/fd and /proc/net/udp)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    ports = set()
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[9] in inodes:
            ports.add(int(fields[1].rpartition(":")[2], 16))
    return ports


def ignored(pid: int, signum: int) -> bool:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigIgn:"):
            return bool(int(line.split()[1], 16) & (1 << (signum - 1)))
    raise AssertionError("no SigIgn line")


def wait_until(what: str, cond: Any, timeout_s: float, every_s: float = 0.05) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got = cond()
        if got:
            return got
        time.sleep(every_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def port_is_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def phases_logged(path: Path) -> list[str]:
    """The phases a growing log shows so far (the writer flushes every 0.5 s)."""
    if not path.exists():
        return []
    return [d["phase"] for _, d in read_log(path, topics={"/phase"}).iter_json("/phase")]


def indexed_read(path: Path) -> tuple[Any, dict[str, int]]:
    """The summary and the message count per topic through the index (raises when damaged)."""
    with path.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None, f"{path}: no MCAP summary (indexed readers call it damaged)"
        counts: dict[str, int] = {}
        for _, channel, _ in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return summary, counts


BACKGROUND: list[int] = []  # pids of background jobs a shell started for a test


@pytest.fixture
def procs() -> Iterator[list[subprocess.Popen[str]]]:
    """Processes a test starts; whatever is left (and its background jobs) is killed after."""
    started: list[subprocess.Popen[str]] = []
    yield started
    for p in started:
        if p.poll() is None:
            p.kill()
            p.wait()
    while BACKGROUND:
        pid = BACKGROUND.pop()
        if alive(pid):
            os.kill(pid, signal.SIGKILL)


def send(p: subprocess.Popen[str], signum: int) -> None:
    """Ctrl-C goes to the whole foreground process group, as a terminal sends it."""
    if signum == signal.SIGINT:
        os.killpg(p.pid, signum)
    else:
        p.send_signal(signum)


# ----------------------------------------------------------------------------- gcs fly
@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM, signal.SIGHUP, signal.SIGINT],
                         ids=lambda s: signal.Signals(s).name)  # fmt: skip
def test_lockstep_emulator_child_dies_with_gcs_fly(
    signum: int, tmp_path: Path, procs: list[subprocess.Popen[str]]
) -> None:
    log = tmp_path / "flight.mcap"
    p = subprocess.Popen(
        [GCS, "fly", "--lockstep", "--json", "--log", str(log)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    procs.append(p)
    child = wait_until("the forked emulator", lambda: children(p.pid), 20.0)[0]
    ports = udp_ports(child)
    assert ports, "the emulator child holds no UDP socket"
    # setpoints stream from prestream on: a signal while arming would leave none to check
    wait_until("the setpoint stream", lambda: STREAMING & set(phases_logged(log)), 30.0)
    send(p, signum)
    out, err = p.communicate(timeout=60)
    wait_until("the emulator child to end", lambda: not alive(child), CHILD_GONE_S)
    assert all(port_is_free(port) for port in ports), ports
    if signum == signal.SIGKILL:
        assert p.returncode == -signal.SIGKILL
        assert read_log(log).readable  # what was flushed is there (see test_replay_sigkill)
        return
    name = "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name
    result = json.loads(out.strip().splitlines()[-1])
    assert p.returncode == 1, (out, err)  # aborted in flight: the vehicle was handed over
    assert result["abort_reason"] == "user interrupt" and result["abort_detail"] == name, result
    assert f"user interrupt: {name}" in err
    _, counts = indexed_read(log)
    # the setpoint records: the law's steps and, next to the ground, the core's (issue 12)
    setpoints = counts.get("/controller/step", 0) + counts.get("/controller/ground", 0)
    assert setpoints > 0 and counts["/events"] > 0
    events = [d["message"] for _, d in read_log(log).iter_json("/events")]
    assert f"abort: user interrupt {name}" in events


def test_realtime_gcs_fly_sigterm_hands_over_and_finishes_its_log(
    tmp_path: Path, procs: list[subprocess.Popen[str]]
) -> None:
    """The embedded default (real time, emulator in-process): `kill` mid-flight."""
    log = tmp_path / "flight.mcap"
    p = subprocess.Popen([GCS, "fly", "--json", "--log", str(log)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)  # fmt: skip
    procs.append(p)
    wait_until("the track phase", lambda: "track" in phases_logged(log), 60.0, every_s=0.2)
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=60)
    result = json.loads(out.strip().splitlines()[-1])
    assert p.returncode == 1, (out, err)
    assert (result["abort_reason"], result["abort_detail"]) == ("user interrupt", "SIGTERM")
    phases = [ph["phase"] for ph in result["phases"]]
    assert phases[phases.index("track") + 1] == "aborted"
    assert result["final_mode"] == "AUTO.LOITER"  # handed to the autopilot's HOLD
    _, counts = indexed_read(log)
    # the law's steps and the core's own setpoints before them (prestream, lift-off: issue 12)
    assert counts["/controller/step"] > 0
    assert counts["/controller/step"] + counts["/controller/ground"] > 100


def test_gcs_paper_pool_workers_die_with_it(
    tmp_path: Path, procs: list[subprocess.Popen[str]]
) -> None:
    p = subprocess.Popen([GCS, "paper", "--jobs", "2", "--json"], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, text=True, cwd=tmp_path)  # fmt: skip
    procs.append(p)
    wait_until("two pool workers", lambda: len(children(p.pid)) >= 2, 30.0)
    workers = children(p.pid)
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=10)
    try:
        wait_until("the pool workers to end", lambda: not any(map(alive, workers)), CHILD_GONE_S)
    finally:
        for w in workers:
            if alive(w):
                os.kill(w, signal.SIGKILL)


# ----------------------------------------------------------------------------- sitl-plant
def start_background_plant(log: Path, procs: list[subprocess.Popen[str]],
                           nohup: bool = False) -> tuple[subprocess.Popen[str], int]:  # fmt: skip
    """`sitl-plant --log LOG &` started by a non-interactive shell, as a script would."""
    prefix = "trap '' HUP; " if nohup else ""  # what nohup does: SIGHUP ignored, inherited
    script = (f"{prefix}{SITL_PLANT} --listen udpin:127.0.0.1:0 --log {log} & echo $!; "
              "wait $!; echo exit=$?")  # fmt: skip
    sh = subprocess.Popen(["sh", "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True)  # fmt: skip
    procs.append(sh)
    assert sh.stdout is not None
    pid = int(sh.stdout.readline())
    BACKGROUND.append(pid)
    assert "listening on" in sh.stdout.readline()
    return sh, pid


def background_jobs_ignore_sigint() -> bool:
    """What `sh -c 'cmd &'` does to a job's SIGINT, seen on a `sleep` started the same way."""
    sh = subprocess.Popen(["sh", "-c", "sleep 30 & echo $!; wait"], stdout=subprocess.PIPE,
                          text=True)  # fmt: skip
    try:
        assert sh.stdout is not None
        pid = int(sh.stdout.readline())
        time.sleep(0.1)  # past the exec
        return ignored(pid, signal.SIGINT)
    finally:
        os.kill(pid, signal.SIGKILL)
        sh.wait()
        if sh.stdout is not None:
            sh.stdout.close()


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP],
                         ids=lambda s: signal.Signals(s).name)  # fmt: skip
def test_background_sitl_plant_stops_with_a_complete_log(
    signum: int, tmp_path: Path, procs: list[subprocess.Popen[str]]
) -> None:
    log = tmp_path / "vehicle.mcap"
    sh, pid = start_background_plant(log, procs)
    assert background_jobs_ignore_sigint()  # the premise (sitl-plant overrides it at start)
    wait_until("a flushed log", lambda: log.exists() and log.stat().st_size > 1000, 10.0)
    time.sleep(0.5)  # some vehicle time to log
    os.kill(pid, signum)
    out, err = sh.communicate(timeout=20)
    assert "exit=0" in out, (out, err)
    assert f"stopped by {signal.Signals(signum).name}" in err
    summary, counts = indexed_read(log)
    assert counts["/truth/state"] > 10 and summary.statistics.message_count == sum(counts.values())


def test_nohup_sitl_plant_survives_a_hangup(
    tmp_path: Path, procs: list[subprocess.Popen[str]]
) -> None:
    log = tmp_path / "vehicle.mcap"
    sh, pid = start_background_plant(log, procs, nohup=True)
    os.kill(pid, signal.SIGHUP)
    time.sleep(0.5)
    assert alive(pid) and sh.poll() is None
    os.kill(pid, signal.SIGTERM)
    out, _ = sh.communicate(timeout=20)
    assert "exit=0" in out
    indexed_read(log)
