"""Link delay in lockstep (issue 14): measured by TIMESYNC, compensated by the flight core's
predictor (gcs/flight/predictor.py), and above the delay bound the gcs holds.

Lockstep, so the figures are exact and the host's load changes nothing: the emulator delays
each packet on the vehicle clock (`ImpairmentConfig.delay_ns`, sitl_plant/link_impairment.py),
and the lockstep pacing reads each tick's answer however late the link makes it. A constant
delay keeps the packets in order, so a flight is deterministic; jitter (which reorders them
and makes the reading order depend on the host) is the real-time rows'
(tests/slow/test_fault_matrix_delay_long.py).

Paper mission, smc2, hardened PX4 emulator. Before the predictor 50 ms each way cost 21.9 cm
RMS (true position against the reference; 0.18 cm without delay); the issue's target is 1 cm.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from conftest import Flight

from sitl_plant.link_impairment import ImpairmentConfig

pytestmark = pytest.mark.integration

TARGET_RMS_M = 0.01  # issue 14: 50 ms costs <= 1 cm RMS once compensated


def delayed(flights: list[Flight], up_ms: float, down_ms: float) -> Flight:
    f = Flight(uplink=ImpairmentConfig(delay_ns=round(up_ms * 1e6)),
               downlink=ImpairmentConfig(delay_ns=round(down_ms * 1e6)))  # fmt: skip
    flights.append(f)
    return f


def fly(f: Flight, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> dict[str, Any]:
    tmp_path.mkdir(parents=True, exist_ok=True)
    code, s = f.fly(tmp_path, capsys, "--law", "smc2")
    assert s is not None, f.err
    s["exit_code"] = code
    return dict(s)


def test_50_ms_each_way_costs_at_most_1_cm_rms(
    flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    s = fly(delayed(flights, 50.0, 50.0), tmp_path, capsys)
    assert s["exit_code"] == 0 and s["completed"], s
    assert s["latency_ms"] == pytest.approx(50.0, abs=1.0)  # the state's age, by TIMESYNC
    assert s["rms_pos_err_truth_m"] <= TARGET_RMS_M, s["rms_pos_err_truth_m"]


def test_above_the_delay_bound_the_gcs_holds_and_says_the_delay(
    flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = delayed(flights, 200.0, 200.0)
    s = fly(f, tmp_path, capsys)
    assert s["exit_code"] == 1 and s["abort_reason"] == "link delay above bound", s
    # the measured round trip (lockstep: exact) against the 300 ms default
    said = "measured round trip 400 ms (TIMESYNC; the newest state 200 ms old) above the bound 300"
    assert said in s["abort_detail"], s["abort_detail"]
    assert f.mode in ("HOLD", "LOITER") and s["final_mode"] in ("AUTO.LOITER", "HOLD"), s
    assert "flight aborted: link delay above bound: measured round trip" in f.err
    assert s["track_steps"] == 0  # never flew the trajectory on states that old


@pytest.mark.slow
def test_only_the_round_trip_matters_an_asymmetric_link_flies_the_same(
    flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """80 ms up and 20 ms down against 50 / 50: TIMESYNC cannot see the asymmetry, and it
    need not (docs/theory.md Part IV section 3): the mapped clock is off by half the asymmetry
    and the uplink estimate by the same the other way, so the predicted arrival is exact."""
    sym = fly(delayed(flights, 50.0, 50.0), tmp_path / "sym", capsys)
    asym = fly(delayed(flights, 80.0, 20.0), tmp_path / "asym", capsys)
    assert sym["completed"] and asym["completed"], (sym, asym)
    assert asym["latency_ms"] == pytest.approx(50.0, abs=1.0)  # RTT / 2, not the true 20 ms
    assert asym["rms_pos_err_truth_m"] == pytest.approx(sym["rms_pos_err_truth_m"], rel=1e-6)
