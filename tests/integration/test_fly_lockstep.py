"""`gcs fly` end to end over loopback UDP against the emulator in lockstep (issue 5 acceptance).

Each flight is the 10 s paper mission at 100 Hz; in lockstep it takes a few seconds of wall time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import Flight

from gcs.flightlog import read_log
from sitl_plant.link_impairment import ImpairmentConfig

pytestmark = pytest.mark.integration

ROUGH = {"perturb_mass_pct": 20.0, "perturb_inertia_pct": 20.0, "noise": True}
DELAY = ImpairmentConfig(delay_ns=10_000_000)
MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def start(flights: list[Flight], **kw: Any) -> Flight:
    f = Flight(**kw)
    flights.append(f)
    return f


def assert_landed_and_logged(f: Flight, summary: dict[str, Any]) -> None:
    truth = f.emulator.sim.truth
    assert f.emulator.sim.landed and not f.emulator.personality.armed
    assert truth is not None
    log = read_log(f.log)
    assert log.readable and log.complete
    assert {"mission", "vehicle", "gains", "law", "autopilot"} <= set(log.metadata)
    assert any(t.startswith("/mavlink/out/SET_") for t in log.topics())
    assert summary["log"] == str(f.log)


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_smc2_paper_mission_under_model_error_noise_and_delay(
    autopilot: str, flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = start(flights, autopilot=autopilot, uplink=DELAY, downlink=DELAY, **ROUGH)
    code, s = f.fly(tmp_path, capsys, "--law", "smc2", "--yes")
    assert code == 0 and s["completed"], s
    assert s["rms_pos_err_m"] <= 0.05
    assert s["setpoint_rate_hz"] == pytest.approx(100.0, rel=1e-3)
    assert s["latency_ms"] == pytest.approx(10.0, abs=1.0)  # the delay, measured by TIMESYNC
    # the paper mission ends on the ground: gcs's touchdown lands it (issue 12 item 3)
    assert [p["phase"] for p in s["phases"]][-4:] == ["track", "touchdown", "disarm", "done"]
    assert_landed_and_logged(f, s)
    # the vehicle ended where the mission ends: paper (2, 8) m = NED (2, -8)
    assert np.allclose(np.asarray(f.emulator.sim.truth.pos_ned_m)[:2], [2.0, -8.0], atol=0.15)


def test_ardupilot_refuses_climb_rate_thrust_without_yes(
    flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = start(flights, autopilot="ardupilot")
    code, s = f.fly(tmp_path, capsys)
    assert code == 2
    # --json: the refusal is one JSON object on stdout too
    assert s["completed"] is False and s["exit_code"] == 2 and "GUID_OPTIONS" in s["error"]
    assert s["log"] == str(f.log)
    assert "GUID_OPTIONS" in f.err and len(f.err.strip().splitlines()) == 1
    assert not f.emulator.personality.armed


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_figure8_with_autopilot_takeoff_completes(
    autopilot: str, flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """missions/figure8.toml takes off to 1.5 m with the autopilot's own takeoff first: PX4
    holds at the takeoff target after AUTO.TAKEOFF, ArduPilot climbs to it in GUIDED."""
    f = start(flights, autopilot=autopilot)
    code, s = f.fly(tmp_path, capsys, str(MISSIONS / "figure8.toml"), "--yes")
    assert code == 0 and s["completed"], (s, f.err)
    phases = [p["phase"] for p in s["phases"]]
    assert phases[phases.index("takeoff") + 1] == "prestream"
    assert phases[-4:] == ["hold", "land", "disarm", "done"]
    assert s["rms_pos_err_m"] < 0.1
    assert_landed_and_logged(f, s)
    # the yaw feed-forward each autopilot understands (the figure eight turns up to ~1 rad/s)
    log = read_log(f.log)
    steps = [d for _, d in log.iter_json("/controller/step")]
    sent = [d for _, d in log.iter_json("/mavlink/out/SET_ATTITUDE_TARGET")]
    assert len(steps) == len(sent) > 0
    for step, msg in zip(steps, sent, strict=True):
        if autopilot == "px4":
            # PX4: body_yaw_rate is a world-z yaw rate: the reference psi', roll/pitch masked
            assert msg["type_mask"] == 3
            assert msg["body_yaw_rate"] == pytest.approx(step["reference"]["yaw_rate_rad_s"])
        else:
            # ArduPilot: attitude + all three body rates
            assert msg["type_mask"] == 0
            rates = [msg["body_roll_rate"], msg["body_pitch_rate"], msg["body_yaw_rate"]]
            assert rates == pytest.approx(step["setpoint"]["omega_ff_frd_rad_s"], abs=1e-6)
    assert max(abs(d["body_yaw_rate"]) for d in sent) > 0.5


@pytest.mark.parametrize("law", ["smc4", "pid", "se3"])
def test_other_laws_fly_the_same_mission(
    law: str, flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = start(flights, uplink=DELAY, downlink=DELAY, **ROUGH)
    code, s = f.fly(tmp_path, capsys, "--law", law)
    assert code == 0 and s["completed"], s
    assert s["law"] == law
    assert s["rms_pos_err_m"] < 0.15
    assert_landed_and_logged(f, s)


def test_feedforward_runs_nominal(
    flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = start(flights)
    code, s = f.fly(tmp_path, capsys, "--law", "ff")
    assert s["law"] == "ff" and s["track_steps"] > 0
    assert code in (0, 1)
