"""Link delay 20, 50 and 200 ms with jitter, each way (issue 14): `sitl-plant --delay-ms D-J
--jitter-ms 2J` (uniform in [D-J, D+J] per packet, both directions) while a real-time `gcs fly`
(smc2) flies the paper mission. Today's figure per row in docs/reliability.md; the same rows in
lockstep without jitter, exact: tests/integration/test_fault_matrix_delay.py.

What the gcs does: it maps the vehicle clock by TIMESYNC, takes the age of each state from that
mapping (`latency_ms` in the summary is the median age of the state it used), estimates the
uplink delay as half the smallest recent TIMESYNC round trip, and predicts the state to the
instant the setpoint reaches the vehicle through the setpoints sent meanwhile
(gcs/flight/predictor.py). Above the loop-delay bound (--max-delay, 0.3 s of state age plus
uplink, held 0.5 s) it hands the vehicle to HOLD and says the measured delay.

Real time, on a loaded shared machine the rows measure the host too: a clean flight beside
other people's test runs (load 11-14 on 2 cores) gave 25 cm RMS and 300 ms state age even at a
raised priority (docs/reliability.md, "CPU starvation").
"""

from __future__ import annotations

from pathlib import Path

import pytest
from fault_matrix_helpers import FlightRun, FlightSpec, fly_all

pytestmark = [pytest.mark.slow, pytest.mark.long]  # real time, minutes: python -m pytest -m long

ROWS_MS = ((20.0, 4.0), (50.0, 10.0), (200.0, 40.0))  # (mean one-way delay, +- jitter)
TARGET_RMS_M = 0.01  # issue 14: 50 ms costs <= 1 cm RMS once the delay is compensated
_runs: dict[float, FlightRun] = {}


def run(delay_ms: float, tmp_path_factory: pytest.TempPathFactory) -> FlightRun:
    if not _runs:
        specs = [FlightSpec(f"delay {d:g}+-{j:g} ms", plant_args=[
            "--delay-ms", f"{d - j:g}", "--jitter-ms", f"{2 * j:g}", "--seed", "1"])
            for d, j in ROWS_MS]  # fmt: skip
        workdir: Path = tmp_path_factory.mktemp("delay")
        for (d, _), flown in zip(ROWS_MS, fly_all(specs, workdir, parallel=1, report=print),
                                 strict=True):  # fmt: skip
            _runs[d] = flown
    return _runs[delay_ms]


@pytest.mark.parametrize("delay_ms", [20.0, 50.0])
def test_the_mission_completes_under_delay(
    delay_ms: float, tmp_path_factory: pytest.TempPathFactory
) -> None:
    r = run(delay_ms, tmp_path_factory)
    assert r.code == 0 and r.summary["completed"], (r.row(), r.stderr[-600:])


@pytest.mark.parametrize("delay_ms", [50.0, 200.0])
def test_the_gcs_knows_how_old_its_state_is(
    delay_ms: float, tmp_path_factory: pytest.TempPathFactory
) -> None:
    # the state the law used was at least the downlink delay old, and the gcs knew it
    r = run(delay_ms, tmp_path_factory)
    assert r.summary["latency_ms"] >= 0.8 * delay_ms, r.row()


def test_50_ms_costs_at_most_1_cm_rms(tmp_path_factory: pytest.TempPathFactory) -> None:
    r = run(50.0, tmp_path_factory)
    assert r.summary.get("completed") and r.summary["rms_pos_err_m"] <= TARGET_RMS_M, r.row()


def test_above_the_delay_bound_the_gcs_holds(tmp_path_factory: pytest.TempPathFactory) -> None:
    r = run(200.0, tmp_path_factory)
    said = f"{r.summary.get('abort_reason', '')} {r.summary.get('abort_detail', '')} {r.stderr}"
    held = r.summary.get("final_mode") in {"AUTO.LOITER", "HOLD"}
    assert r.code == 1 and "delay" in said and held, r.row()
