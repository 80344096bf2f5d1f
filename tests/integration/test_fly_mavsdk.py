"""`gcs fly --backend mavsdk` against the emulator's PX4 personality (real time: it is MAVSDK)."""

from __future__ import annotations

import json
import os
import signal
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from fault_matrix_helpers import raised_priority
from mission_toml import bezier_mission_toml

from gcs.cli import main
from gcs.flightlog import read_log
from sitl_plant.endpoint import LENIENT_SETTINGS, Emulator, EmulatorConfig

pytestmark = [pytest.mark.integration, pytest.mark.slow]

HOP = bezier_mission_toml("hop", 4.0, [[0.2, -0.3, -1.0], [0.4, -0.6, -1.0], [0.6, -0.9, -1.0]],
                          [0.8, -1.2, 0.0])  # fmt: skip


@pytest.fixture
def emulator() -> Iterator[Emulator]:
    """The emulator's PX4 personality on a free loopback port (its URL in `URLS`), the test's
    threads at a raised priority where permitted (real time: a host stall over the loop
    watchdog's 0.5 s ends a flight as "control loop hung", seen once under a loaded run)."""
    with raised_priority():
        em = Emulator(EmulatorConfig(listen="udpin:127.0.0.1:0", autopilot="px4",
                                     **LENIENT_SETTINGS))  # fmt: skip
        URLS[id(em)] = em.start()
        yield em
        em.stop()
        del URLS[id(em)]


URLS: dict[int, str] = {}


def fly(emulator: Emulator, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        *extra: str) -> tuple[int, dict[str, Any], str]:  # fmt: skip
    """`gcs fly --backend mavsdk` of the hop mission; (exit code, --json summary, stderr)."""
    mission = tmp_path / "hop.toml"
    mission.write_text(HOP)
    port = URLS[id(emulator)].rpartition(":")[2]
    code = main(["fly", str(mission), "--backend", "mavsdk", "--json", "--log",
                 str(tmp_path / "mavsdk.mcap"), "--connect", f"udpout:127.0.0.1:{port}",
                 *extra])  # fmt: skip
    out = capsys.readouterr()
    return code, json.loads(out.out.strip().splitlines()[-1]), out.err


def assert_aborted(emulator: Emulator, tmp_path: Path, code: int, s: dict[str, Any], err: str,
                   reason: str, mode: str) -> None:  # fmt: skip
    """Exit 1, the reason in the summary and on stderr, the vehicle in `mode` (still flying
    or landed by the autopilot), and a complete log that records the abort."""
    assert code == 1 and not s["completed"] and s["abort_reason"] == reason, s
    assert s["phases"][-1]["phase"] == "aborted"
    assert emulator.personality.mode == mode
    assert emulator.personality.armed or emulator.sim.landed
    assert f"flight aborted: {reason}" in err
    r = read_log(tmp_path / "mavsdk.mcap")
    assert r.readable and r.complete
    assert any(f"abort: {reason}" in str(e) for _, e in r.iter_json("/events"))


def test_mavsdk_backend_completes_against_px4(
    emulator: Emulator, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, s, _ = fly(emulator, tmp_path, capsys)
    assert code == 0 and s["completed"], s
    # the supervisor's phases: the hop starts and ends on the ground (gcs's lift-off and
    # touchdown, issue 12 item 3)
    phases = [p["phase"] for p in s["phases"]]
    assert phases == ["preflight", "arm", "takeoff", "prestream", "offboard", "liftoff", "track",
                      "touchdown", "disarm", "done"]  # fmt: skip
    assert s["rms_pos_err_m"] < 0.1
    assert s["setpoint_rate_hz"] > 50
    assert not emulator.personality.armed and emulator.sim.landed
    r = read_log(tmp_path / "mavsdk.mcap")
    assert r.readable and any(t.startswith("/mavlink/out/SET_ATTITUDE_TARGET") for t in r.topics())


def test_mavsdk_geofence_breach_holds(
    emulator: Emulator, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the hop goes 1.4 m from its origin: a 0.5 m fence is crossed a second into the track
    code, s, err = fly(emulator, tmp_path, capsys, "--fence-radius", "0.5")
    assert_aborted(emulator, tmp_path, code, s, err, "geofence breached", "HOLD")


def after_offboard(emulator: Emulator, action: Callable[[], None], after_s: float = 1.0) -> None:
    """Run `action` once on the emulator's own thread, `after_s` of vehicle time into OFFBOARD."""
    pers = emulator.personality
    original = pers.on_time
    since_ns: list[int] = []

    def on_time(t_ns: int) -> None:
        original(t_ns)
        if pers.mode != "OFFBOARD" or len(since_ns) == 2:
            return
        if not since_ns:
            since_ns.append(t_ns)
        elif t_ns - since_ns[0] >= after_s * 1e9:
            since_ns.append(t_ns)  # done: once only
            action()

    pers.on_time = on_time  # type: ignore[method-assign]


def test_mavsdk_ctrl_c_holds(
    emulator: Emulator, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 5 s into OFFBOARD: tracking the 4 s hop, past gcs's lift-off (~3.5 s after OFFBOARD here:
    # the confirmation, PX4's land detector, the ramp; an abort next to the ground asks for
    # LAND instead, gcs/flight/supervisor.py LAND_PHASES)
    after_offboard(emulator, lambda: os.kill(os.getpid(), signal.SIGINT), after_s=5.0)
    code, s, err = fly(emulator, tmp_path, capsys)
    assert_aborted(emulator, tmp_path, code, s, err, "user interrupt", "HOLD")


def test_mavsdk_pilot_mode_change_is_not_fought(
    emulator: Emulator, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    after_offboard(emulator, lambda: emulator.personality.enter_mode("POSCTL"))
    code, s, err = fly(emulator, tmp_path, capsys)
    # we stopped streaming and commanded nothing: the vehicle stays in the pilot's mode
    assert_aborted(emulator, tmp_path, code, s, err, "mode changed by pilot", "POSCTL")


def test_mavsdk_tracking_error_holds(
    emulator: Emulator, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the flight core's tracking bound, now on this path too: 1 mm is crossed at once
    code, s, err = fly(emulator, tmp_path, capsys, "--max-error", "0.001")
    assert_aborted(emulator, tmp_path, code, s, err, "tracking error above bound", "HOLD")
    assert s["track_steps"] >= 1


def test_mavsdk_lost_downlink_is_comm_lost_and_lands(
    emulator: Emulator, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import dataclasses

    def cut_downlink() -> None:  # everything the vehicle sends is lost from now on
        emulator.downlink.config = dataclasses.replace(emulator.downlink.config, cut=True)

    after_offboard(emulator, cut_downlink)
    code, s, err = fly(emulator, tmp_path, capsys)
    # we command LAND (MAVSDK still reaches the vehicle); PX4's own offboard-loss failsafe
    # (MAVSDK keeps re-sending the last setpoint, so it should not trigger) would be HOLD
    assert code == 1 and s["abort_reason"] == "comm lost", s
    assert "last state" in s["abort_detail"] and "will not re-engage" in s["abort_detail"]
    assert emulator.personality.mode in ("LAND", "HOLD")
    assert "flight aborted: comm lost" in err
