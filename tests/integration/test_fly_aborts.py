"""Every abort path hands the vehicle to the autopilot's HOLD/LAND (or leaves the pilot in
charge), exits non-zero and leaves a readable log; bad input gets one line and an exit code."""

from __future__ import annotations

import os
import signal
import socket
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest import Flight

from gcs.cli import main
from gcs.flightlog import read_log
from sitl_plant.link_impairment import ImpairmentConfig

pytestmark = pytest.mark.integration


def at_vehicle_time(f: Flight, t_s: float, action: Callable[[], None]) -> None:
    """Run `action` on the emulator's own thread once the vehicle has been in OFFBOARD for t_s
    seconds of its clock (deterministic; relative, as the hardened vehicle clock starts at a
    random uptime)."""
    pers = f.emulator.personality
    original = pers.on_time
    done = [False]
    since_ns: list[int | None] = [None]

    def on_time(t_ns: int) -> None:
        original(t_ns)
        if pers.mode != "OFFBOARD":
            since_ns[0] = None
            return
        if since_ns[0] is None:
            since_ns[0] = t_ns
        if not done[0] and t_ns - since_ns[0] >= t_s * 1e9:
            done[0] = True
            action()

    pers.on_time = on_time  # type: ignore[method-assign]


def assert_aborted(f: Flight, code: int, s: dict[str, Any], reason: str, modes: set[str]) -> None:
    assert code == 1, s
    assert not s["completed"] and s["abort_reason"] == reason
    assert f.mode in modes, f.mode
    assert f.emulator.personality.armed or f.emulator.sim.landed
    log = read_log(f.log)
    assert log.readable and log.complete
    assert any("abort" in str(e) for _, e in log.iter_json("/events"))
    assert "flight aborted" in f.err


def test_tracking_error_holds(flights: list[Flight], tmp_path: Path,
                              capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    f = Flight(perturb_mass_pct=20.0)
    flights.append(f)
    code, s = f.fly(tmp_path, capsys, "--law", "ff", "--max-error", "0.3")  # ff drifts
    assert_aborted(f, code, s, "tracking error above bound", {"HOLD"})


def test_geofence_holds(flights: list[Flight], tmp_path: Path,
                        capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    f = Flight()
    flights.append(f)
    code, s = f.fly(tmp_path, capsys, "--fence-radius", "2")
    assert_aborted(f, code, s, "geofence breached", {"HOLD"})


def test_ctrl_c_holds(flights: list[Flight], tmp_path: Path,
                      capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    f = Flight()
    flights.append(f)
    at_vehicle_time(f, 5.0, lambda: os.kill(os.getpid(), signal.SIGINT))
    code, s = f.fly(tmp_path, capsys)
    assert_aborted(f, code, s, "user interrupt", {"HOLD"})


def test_pilot_mode_change_is_not_fought(flights: list[Flight], tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    f = Flight()
    flights.append(f)
    at_vehicle_time(f, 5.0, lambda: f.emulator.personality.enter_mode("POSCTL"))
    code, s = f.fly(tmp_path, capsys)
    assert_aborted(f, code, s, "mode changed by pilot", {"POSCTL"})


def test_ardupilot_pilot_mode_change(flights: list[Flight], tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    f = Flight(autopilot="ardupilot")
    flights.append(f)
    pers = f.emulator.personality
    original = pers.on_time

    armed_ns: list[int] = []

    def on_time(t_ns: int) -> None:  # 5 s (vehicle clock) after arming in GUIDED
        original(t_ns)
        if pers.mode == "GUIDED" and pers.armed:
            if not armed_ns:
                armed_ns.append(t_ns)
            if t_ns - armed_ns[0] >= 5e9:
                pers.enter_mode("LOITER")

    pers.on_time = on_time  # type: ignore[method-assign]
    code, s = f.fly(tmp_path, capsys, "--yes")
    assert_aborted(f, code, s, "mode changed by pilot", {"LOITER"})


def test_a_lost_downlink_is_comm_lost_and_lands(
    flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cut = ImpairmentConfig(cuts_ns=((6_000_000_000, 600_000_000_000),))
    f = Flight(downlink=cut)
    flights.append(f)
    code, s = f.fly(tmp_path, capsys)
    # we command LAND; PX4's own offboard-loss failsafe (hold) may win the race
    assert_aborted(f, code, s, "comm lost", {"LAND", "HOLD"})
    assert "will not re-engage offboard" in s["abort_detail"]


# ------------------------------------------------------------------------------ bad input
def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    code = main(["fly", *argv])
    err = capsys.readouterr().err.strip()
    return code, err


def test_missing_and_invalid_mission(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, err = run(capsys, str(tmp_path / "nope.toml"))
    assert code == 2 and "nope.toml" in err and len(err.splitlines()) == 1
    bad = tmp_path / "bad.toml"
    bad.write_text("[mission]\nname = 3\n")
    code, err = run(capsys, str(bad))
    assert code == 2 and "bad.toml" in err and len(err.splitlines()) == 1


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--perturb", "nan"], "--perturb nan: not finite"),
        (["--perturb", "inf"], "--perturb inf: not finite"),
        (["--perturb", "-95"], "--perturb -95: must be > -90 (%)"),
        (["--delay-ms", "nan"], "--delay-ms nan: not finite"),
    ],
)
def test_non_finite_emulator_options_are_named(
    argv: list[str], expected: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = run(capsys, *argv, "--log", str(tmp_path / "f.mcap"))
    assert code == 2 and err == f"gcs fly: error: {expected}"
    assert not (tmp_path / "f.mcap").exists()


def test_unreachable_endpoint_fails_within_the_timeout(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]  # bound but silent: nobody answers
        code, err = run(capsys, "--connect", f"udpout:127.0.0.1:{port}", "--connect-timeout",
                        "1", "--log", str(tmp_path / "x.mcap"), "--json")  # fmt: skip
    assert code == 3
    assert err == "gcs fly: error: no vehicle heartbeat within 1 s"
    assert read_log(tmp_path / "x.mcap").readable


def test_wrong_autopilot(flights: list[Flight], tmp_path: Path,
                         capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    f = Flight(autopilot="px4")
    flights.append(f)
    code, _ = f.fly(tmp_path, capsys, "--autopilot", "ardupilot")
    assert code == 2
    assert "heartbeat says px4" in f.err and len(f.err.strip().splitlines()) == 1


def test_vehicle_refusing_to_arm(flights: list[Flight], tmp_path: Path,
                                 capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    f = Flight(params=(("SIM_EKF_OK", 0.0),))
    flights.append(f)
    code, s = f.fly(tmp_path, capsys)
    assert code == 4 and s["abort_reason"] == "arming refused"
    assert "estimator not ready" in f.err and len(f.err.strip().splitlines()) == 1
    assert not f.emulator.personality.armed


def test_smc4_refused_against_a_real_autopilot(
    flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    import flightdefs.mavlink_ids

    monkeypatch.setattr(flightdefs.mavlink_ids, "EMULATOR_VENDOR_ID", -1)  # not the emulator
    f = Flight()
    flights.append(f)
    code, _ = f.fly(tmp_path, capsys, "--law", "smc4")
    assert code == 2 and "only the built-in emulator" in f.err


def test_unreadable_hover_thrust_is_refused_unless_given(
    flights: list[Flight], tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    import gcs.autopilot

    # the preflight never gets MPC_THR_HOVER (as when a vehicle does not answer for it)
    without = tuple(p for p in gcs.autopilot.Px4Facts.params if p != "MPC_THR_HOVER")
    monkeypatch.setattr(gcs.autopilot.Px4Facts, "params", without)
    f = Flight()
    flights.append(f)
    code, s = f.fly(tmp_path, capsys)
    assert code == 2 and s["completed"] is False and s["exit_code"] == 2
    assert "MPC_THR_HOVER" in f.err and "--hover-thrust" in f.err
    assert len(f.err.strip().splitlines()) == 1
    assert not f.emulator.personality.armed  # refused before arming
    # with the user's hover thrust (the emulator's own value) the same flight completes
    hover = f.emulator.personality.params.get("MPC_THR_HOVER")
    code, s = f.fly(tmp_path, capsys, "--hover-thrust", f"{hover:.4f}")
    assert code == 0 and s["completed"], s
