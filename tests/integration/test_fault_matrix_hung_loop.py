"""A hung control loop (issue 14): the control thread blocks for 1.5 s mid-track, the process
does not (the emulator, MAVSDK's threads and the loop watchdog run on). Real time: a hang is a
wall-clock event (in lockstep the vehicle's clock stops with the loop, so nothing goes stale:
the watchdog is off there, gcs/flight/watchdog.py).

- pymavlink: one thread sends everything, so the stream stops the moment the loop hangs; the
  vehicle flies the last setpoint until its own failsafe (PX4 COM_OF_LOSS_T) takes over. On
  resume after a stall longer than the watchdog's 0.5 s the core aborts before sending: the
  vehicle has flown blind for that long.
- MAVSDK: its thread re-sends the last setpoint at 20 Hz, hiding the hang from PX4; the
  watchdog stops it (Offboard.stop: PX4 to HOLD) within WATCHDOG_BOUND_S of the hang.

Either way nothing computed before the hang is sent after it (the vehicle's log of what it
received, on the wall clock of this process).
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from mission_toml import bezier_mission_toml

from gcs.cli import main
from gcs.flight.control import ControlMixin
from gcs.flight.watchdog import POLL_FRACTION, WATCHDOG_WALL_S
from sitl_plant.endpoint import LENIENT_SETTINGS, Emulator, EmulatorConfig

pytestmark = [pytest.mark.integration, pytest.mark.slow]

HANG_S = 1.5  # wall
AFTER_TRACK_S = 1.0  # vehicle s of tracking before the hang
# the watchdog's timeout and poll, plus MAVSDK's mode command reaching the emulator and its
# re-send stopping (a few of its 50 ms periods)
WATCHDOG_BOUND_S = WATCHDOG_WALL_S * (1 + POLL_FRACTION) + 0.3
HOP = bezier_mission_toml("hop", 4.0, [[0.2, -0.3, -1.0], [0.4, -0.6, -1.0], [0.6, -0.9, -1.0]],
                          [0.8, -1.2, 0.0])  # fmt: skip


@pytest.fixture
def emulator() -> Iterator[tuple[Emulator, str]]:
    em = Emulator(EmulatorConfig(listen="udpin:127.0.0.1:0", autopilot="px4", **LENIENT_SETTINGS))
    url = em.start()
    yield em, url
    em.stop()


def record_setpoints(em: Emulator) -> list[float]:
    """Wall times at which the emulator's personality handled a SET_ATTITUDE_TARGET."""
    seen: list[float] = []
    pers = em.personality
    original = pers.handle

    def handle(msg: Any, t_ns: int) -> Any:
        if msg.get_type() == "SET_ATTITUDE_TARGET":
            seen.append(time.monotonic())
        return original(msg, t_ns)

    pers.handle = handle  # type: ignore[method-assign]
    return seen


def hang_once(monkeypatch: pytest.MonkeyPatch, em: Emulator, hang_s: float) -> dict[str, Any]:
    """Block the control thread (inside the law step) once, AFTER_TRACK_S into tracking."""
    hang: dict[str, Any] = {}
    original = ControlMixin._law_step

    def law_step(self: Any, st: Any, now_s: float, *rest: Any) -> None:
        if "start" not in hang and self.sup.tracking and (
            self.ref.elapsed_s(now_s) >= AFTER_TRACK_S
        ):  # fmt: skip
            hang["start"] = time.monotonic()
            time.sleep(hang_s)
            hang["end"] = time.monotonic()
            hang["mode_at_end"] = em.personality.mode
        original(self, st, now_s, *rest)

    monkeypatch.setattr(ControlMixin, "_law_step", law_step)
    return hang


def fly(backend: str, url: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> Any:
    mission = tmp_path / "hop.toml"
    mission.write_text(HOP)
    connect = "udpout:127.0.0.1:" + url.rpartition(":")[2]
    code = main(["fly", str(mission), "--backend", backend, "--json", "--log",
                 str(tmp_path / "f.mcap"), "--connect", connect])  # fmt: skip
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    s["exit_code"] = code
    return s


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_a_hung_loop_stops_the_stream_and_sends_nothing_stale(
    backend: str, emulator: tuple[Emulator, str], tmp_path: Path,
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    em, url = emulator
    seen = record_setpoints(em)
    hang = hang_once(monkeypatch, em, HANG_S)
    s = fly(backend, url, tmp_path, capsys)
    assert "start" in hang, s  # the flight got to the hang
    assert s["exit_code"] == 1 and s["abort_reason"] == "control loop hung", s
    assert "nothing computed before the" in s["abort_detail"], s["abort_detail"]
    during = [t - hang["start"] for t in seen if t > hang["start"]]
    print(f"{backend}: setpoints after the hang began at +{[round(d, 3) for d in during[-3:]]} s")
    if backend == "pymavlink":
        # single-threaded: nothing left after the hang began (a datagram in flight at most)
        assert not [d for d in during if d > 0.05], during
        # PX4's own offboard-loss failsafe (COM_OF_LOSS_T 1 s) fired during the 1.5 s hang
        assert hang["mode_at_end"] != "OFFBOARD"
    else:
        # MAVSDK re-sent the last setpoint until the watchdog stopped it, then nothing
        assert during and max(during) <= WATCHDOG_BOUND_S, during
        assert hang["mode_at_end"] == "HOLD"
        assert s["watchdog_stop"] in ("SUCCESS", "pending"), s
    assert em.personality.mode != "OFFBOARD"
