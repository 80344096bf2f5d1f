"""`gcs fly --pace telemetry` end to end over loopback UDP against the emulator (issue 18).

Lockstep: each setpoint answers the state of its period (the newest state, stamped no earlier
than the period's end marker), one new state per setpoint. Real time: every setpoint follows a
new state, except over missing telemetry, where the watchdog deadline first holds the newest
setpoint (the same message again) for one period, then the deadline loop steps on the
extrapolated state each period until the stale rule (--stale-after) aborts.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from conftest import Flight
from fault_matrix_helpers import raised_priority

from gcs.cli import main
from gcs.flightlog import read_log
from sitl_plant.endpoint import LENIENT_SETTINGS, Emulator, EmulatorConfig

pytestmark = pytest.mark.integration

SP = "SET_ATTITUDE_TARGET"
CUT_S = 1.5  # wall: the downlink cut, longer than --stale-after, shorter than the handover wait
STALE_AFTER_S = 0.6


def wire(log_path: Path) -> list[tuple[int, str, str, dict[str, Any]]]:
    """(log time, "in"|"out", message name, fields) of every logged frame, in loop order."""
    out = []
    for m in read_log(log_path).iter_prefix("/mavlink/"):
        parts = m.topic.split("/")  # /mavlink/in/NAME, /mavlink/out/NAME (and /mavlink/raw...)
        if len(parts) != 4:
            continue
        _, _, direction, name = parts
        out.append((m.log_time_ns, direction, name, json.loads(m.data)))
    return out


def test_lockstep_each_setpoint_answers_the_newest_state(
    flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = Flight("px4")
    flights.append(f)
    code, s = f.fly(tmp_path, capsys, "--pace", "telemetry")
    assert code == 0 and s["completed"], s
    marker_us = newest_us = used_us = -1
    answered = 0
    for _, direction, name, fields in wire(f.log):
        if direction == "in" and name == "SYSTEM_TIME":
            marker_us = int(fields["time_boot_ms"]) * 1000
        elif direction == "in" and name == "ODOMETRY":
            newest_us = max(newest_us, int(fields["time_usec"]))
        elif direction == "out" and name == SP and marker_us >= 0:
            assert newest_us >= marker_us  # the state of the period just ended
            assert newest_us > used_us  # a new state for every setpoint
            used_us = newest_us
            answered += 1
    assert answered >= 0.9 * s["track_steps"]


def _cut_downlink_when_flying(em: Emulator, cut_s: float, done: threading.Event) -> None:
    """The test's thread: once the vehicle has been airborne for 1.5 s (TRACK), cut the whole
    downlink for `cut_s` (wall), then restore it, so the gcs sees the handover confirmed."""
    airborne_since: float | None = None
    while not done.wait(0.01):
        truth = em.sim.truth
        if truth is None or float(truth.pos_ned_m[2]) > -0.3:
            continue
        airborne_since = airborne_since or time.monotonic()
        if time.monotonic() - airborne_since >= 1.5:
            break
    if done.is_set():
        return
    em.downlink.config = replace(em.downlink.config, cut=True)
    done.wait(cut_s)
    em.downlink.config = replace(em.downlink.config, cut=False)


HOST_STALL = "control loop hung"  # the wall-clock watchdog: the host, not the link, stalled


def _fly_through_a_gap(log: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, dict[str, Any]]:
    """One real-time telemetry-paced flight whose downlink is cut for CUT_S once it flies."""
    with raised_priority():
        em = Emulator(EmulatorConfig(listen="udpin:127.0.0.1:0", autopilot="px4",
                                     **LENIENT_SETTINGS))  # fmt: skip
        url = "udpout:127.0.0.1:" + em.start().rpartition(":")[2]
        done = threading.Event()
        cutter = threading.Thread(target=_cut_downlink_when_flying, args=(em, CUT_S, done))
        cutter.start()
        try:
            code = main([
                "fly", "--connect", url, "--json", "--pace", "telemetry", "--rate", "100",
                "--stale-after", str(STALE_AFTER_S), "--log", str(log), "--connect-timeout", "5",
            ])  # fmt: skip
        finally:
            done.set()
            cutter.join()
            em.stop()
    return code, json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_a_telemetry_gap_holds_one_period_then_steps_until_the_stale_rule(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A host stall over the loop watchdog's 0.5 s (seen at load 10-16 on a shared 2-vCPU guest,
    # 3 flights in 13) ends the flight as "control loop hung" before the cut: that flight says
    # nothing about the gap, so it is flown once more; the second must show the gap's handling.
    for attempt in range(2):
        log = tmp_path / f"gap-{attempt}.mcap"
        code, s = _fly_through_a_gap(log, capsys)
        if s["abort_reason"] != HOST_STALL:
            break
    said = [text for _, text in _events(log)][-12:]
    assert code != 0 and s["abort_reason"] in ("comm lost", "telemetry stale"), (s, said)
    assert s["pace"] == "telemetry"

    frames = wire(log)
    abort_ns = next(t_ns for t_ns, text in _events(log) if text.startswith("abort"))
    new_state = False
    prev: dict[str, Any] | None = None
    missing_run, holds, runs = 0, 0, []  # runs: setpoints per stretch without a state
    for t_ns, direction, name, fields in frames:
        if t_ns > abort_ns:
            break
        if direction == "in" and name == "ODOMETRY":
            new_state = True
        elif direction == "out" and name == SP:
            if new_state:
                if missing_run:
                    runs.append(missing_run)
                missing_run, new_state = 0, False
            else:
                missing_run += 1
                if missing_run == 1:  # the first setpoint without a state is the hold
                    assert prev is not None and fields == prev
                    holds += 1
                else:  # then the deadline loop's steps: each a new setpoint
                    assert fields != prev
            prev = fields
    runs.append(missing_run)
    assert holds == s["setpoints_held"]  # what the port counted is what went out
    # the gap: one hold, then the deadline loop (~60 steps at 100 Hz if the host never stalls)
    # until the abort
    assert runs[-1] >= 3


def _events(log: Path) -> list[tuple[int, str]]:
    """(log time, text) of the flight's events."""
    return [(t_ns, str(rec.get("message", ""))) for t_ns, rec in read_log(log).iter_json("/events")]
