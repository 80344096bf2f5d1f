"""What failed against real ArduCopter 4.7-dev SITL and real PX4 main SITL (SIH), reproduced on
the hardened emulator in lockstep (issue 10), one test per failure of issue 12.

Each test states what a user of a real vehicle needs (the flight completes, a refusal is clear)
and was marked strict-xfail until its fix landed in the flight core (issue 12); all of them
pass now (item 10, the serial radio, was the last).

`Flight(hardened=True, ...)` runs the emulator with its realistic defaults: vehicle clock at a
random uptime (minutes to hours), estimator warm-up, hover parameter configured (not the truth),
ArduCopter spool-up / land detector / angle boost, PX4 land detector and ground handling.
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

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
PAPER = str(MISSIONS / "paper.toml")
FIGURE8 = str(MISSIONS / "figure8.toml")


def start(flights: list[Flight], **kw: Any) -> Flight:
    f = Flight(hardened=True, **kw)
    flights.append(f)
    return f


def assert_completed_and_down(f: Flight, code: int, s: dict[str, Any] | None) -> None:
    """The flight completed, the vehicle is on the ground and disarmed, the log is whole."""
    assert s is not None, f.err
    assert code == 0 and s["completed"], (s.get("abort_reason"), s.get("abort_detail"), f.err)
    assert f.emulator.sim.landed and not f.emulator.personality.armed
    log = read_log(f.log)
    assert log.readable and log.complete


# ------------------------------------------------------------------ 1, 2: preflight and clocks
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_vehicle_up_for_minutes_with_position_still_coming(
    autopilot: str, flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Real SITL: `gcs fly` started 15 s after the autopilot, its EKF not yet converged, aborted
    at once with 'preflight failed: no local position from vehicle'."""
    f = start(flights, autopilot=autopilot, boot_uptime_s=1800.0, ekf_warmup_s=3.0)
    code, s = f.fly(tmp_path, capsys, FIGURE8, "--yes")
    assert_completed_and_down(f, code, s)


def test_ardupilot_ekf_warm_up_of_40_s_is_waited_for(
    flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = start(flights, autopilot="ardupilot", ekf_warmup_s=40.0)
    code, s = f.fly(tmp_path, capsys, FIGURE8, "--yes")
    assert_completed_and_down(f, code, s)
    events = " ".join(str(e) for _, e in read_log(f.log).iter_json("/events"))
    assert "waiting for the position estimate" in events


def test_position_that_never_comes_exits_3_with_the_reason(
    flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = start(flights, autopilot="ardupilot", ekf_warmup_s=600.0)
    code, s = f.fly(tmp_path, capsys, "--yes", "--preflight-timeout", "20")
    assert code == 3 and s is not None and not s["completed"]
    assert "position estimate" in f.err and len(f.err.strip().splitlines()) == 1
    assert not f.emulator.personality.armed


def test_no_gps_flies_with_an_ekf_origin_in_guided_nogps(
    flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = start(flights, autopilot="ardupilot", gps=False, ekf_warmup_s=2.0)
    code, s = f.fly(tmp_path, capsys, FIGURE8, "--yes", "--ekf-origin", "47.397742,8.545594,488")
    assert_completed_and_down(f, code, s)
    assert s is not None
    modes = " ".join(str(e) for _, e in read_log(f.log).iter_json("/events"))
    assert "GUIDED_NOGPS" in modes


# ------------------------------------------------------------------ 3: ground start, touchdown
@pytest.mark.parametrize("law", ["smc2", "se3"])
def test_ardupilot_paper_mission_from_the_ground(
    law: str, flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Real ArduCopter SITL: smc2 and se3 aborted 'tracking error above bound: 1.00 m' 2.5 s
    into tracking: the vehicle sat through spool-up while the reference lifted away, the law
    wound up to 2x hover thrust, the vehicle jumped and overshot."""
    f = start(flights, autopilot="ardupilot")
    code, s = f.fly(tmp_path, capsys, PAPER, "--law", law, "--yes")
    assert_completed_and_down(f, code, s)
    assert s is not None and s["rms_pos_err_m"] < 0.05
    # it ended where the paper mission ends: (2, 8) m paper = NED (2, -8) from the start
    assert np.allclose(np.asarray(f.emulator.sim.truth.pos_ned_m)[:2], [2.0, -8.0], atol=0.2)


@pytest.mark.parametrize(  # seed 0 in every run, the rest with the slow tests (suite time)
    "seed", [0, *(pytest.param(s, marks=pytest.mark.slow) for s in range(1, 5))]
)
def test_px4_paper_mission_from_the_ground_with_estimator_drift(
    seed: int, flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Real PX4 SIH: 1 of 5 ground starts diverged (the estimate drifted up 0.3 m while landed,
    the law cut thrust and tilted the landed vehicle to the 30 deg clamp, it tipped)."""
    f = start(flights, autopilot="px4", estimator_error=True, seed=seed)
    code, s = f.fly(tmp_path, capsys, PAPER)
    assert_completed_and_down(f, code, s)


# ------------------------------------------------------------------ 4: ArduCopter angle boost
def test_ardupilot_angle_boost_is_refused_without_yes(
    flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = start(flights, autopilot="ardupilot", params=(("GUID_OPTIONS", 8.0),))
    code, _ = f.fly(tmp_path, capsys, FIGURE8)
    assert code == 2 and "ATC_ANGLE_BOOST" in f.err and len(f.err.strip().splitlines()) == 1
    assert not f.emulator.personality.armed


def test_ardupilot_angle_boost_set_off_with_yes(
    flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = start(flights, autopilot="ardupilot")
    code, s = f.fly(tmp_path, capsys, FIGURE8, "--yes")
    assert_completed_and_down(f, code, s)
    assert f.emulator.personality.params.get("ATC_ANGLE_BOOST") == 0.0
    assert s is not None and s["rms_pos_err_m"] < 0.1


# ------------------------------------------------------------------ 5: flights back to back
@pytest.mark.slow  # three flights in one test (40-60 s on a loaded 2-core machine)
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_three_missions_back_to_back(
    autopilot: str, flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Real SITL: the second flight without restarting the vehicle was refused with
    'geofence breached: 16.6 m from the mission origin (fence 11.2 m)'."""
    f = start(flights, autopilot=autopilot)
    for n, mission in enumerate((PAPER, FIGURE8, PAPER)):
        before = np.asarray(f.emulator.sim.truth.pos_ned_m).copy()
        code, s = f.fly(tmp_path / f"flight{n}", capsys, mission, "--yes")
        assert_completed_and_down(f, code, s)
        if mission == PAPER:
            moved = np.asarray(f.emulator.sim.truth.pos_ned_m)[:2] - before[:2]
            assert np.allclose(moved, [2.0, -8.0], atol=0.2)


# ------------------------------------------------------------------ 8: baselines
@pytest.mark.slow  # four flights beside the smc2/se3 ground starts above
@pytest.mark.parametrize("law", ["pid", "se3"])
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_baselines_fly_the_paper_mission_from_the_ground(
    law: str, autopilot: str, flights: list[Flight], tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    f = start(flights, autopilot=autopilot, estimator_error=True)
    code, s = f.fly(tmp_path, capsys, PAPER, "--law", law, "--yes")
    assert_completed_and_down(f, code, s)


# ------------------------------------------------------------------ 9: hover thrust
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_hover_thrust_estimated_in_flight_when_the_parameter_is_nominal(
    autopilot: str, flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The truth is 20 % heavier; the autopilot's hover parameter is the configured (nominal)
    value, as on a real vehicle. The flight's hover estimate converges to the truth."""
    f = start(flights, autopilot=autopilot, perturb_mass_pct=20.0)
    code, s = f.fly(tmp_path, capsys, FIGURE8, "--yes")
    assert_completed_and_down(f, code, s)
    assert s is not None
    true_hover = f.emulator.personality.truth_hover_norm()
    assert s["hover_thrust_norm_estimated"] == pytest.approx(true_hover, rel=0.03)
    assert s["rms_pos_err_m"] < 0.05


# ------------------------------------------------------------------ 10: serial radio budget
def test_serial_radio_link_budget_lowers_the_rates(
    flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A 57600 baud radio (5760 B/s each way, a 2 kB SiK-like queue) in lockstep: the preflight
    plans rates that fit (the pair at 20 Hz, setpoints at 20 Hz), the figure-8 completes at the
    lowered rates, the budget is a warning event, and the downlink only overflowed while PX4's
    unasked default streams (~9 kB/s) were still on (before the preflight switched them off).
    The end-of-tick markers jump the radio's queue (sitl_plant/link_impairment.py), so the
    flight runs at lockstep speed instead of crawling behind them."""
    radio = ImpairmentConfig(bandwidth_bytes_s=5760.0)
    f = start(flights, autopilot="px4", uplink=radio, downlink=radio)
    code, s = f.fly(tmp_path, capsys, FIGURE8, "--baud", "57600")
    assert_completed_and_down(f, code, s)
    assert s is not None and s["setpoint_rate_hz"] == pytest.approx(20.0, rel=0.1)
    assert s["state_source"] == "LOCAL_POSITION_NED+ATTITUDE_QUATERNION"
    assert s["rms_pos_err_m"] < 0.1 and s["lockstep_waits_missed"] == 0
    down = f.emulator.downlink.stats
    assert s["messages_lost"] == down.overflowed + down.lost  # reordered markers are not lost
    assert down.overflowed < 0.05 * down.submitted
    events = [e for _, e in read_log(f.log).iter_json("/events")]
    budget = [e for e in events if str(e["message"]).startswith("link budget")]
    assert budget and "lowered to fit" in budget[0]["message"]
