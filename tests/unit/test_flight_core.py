"""The flight core through a port that is neither backend: a scripted vehicle behind the
VehiclePort protocol (no sockets, its own vehicle clock). Every abort the core owns is flown,
with what it asks the vehicle to do afterwards, and the status line is the core's."""

from __future__ import annotations

import io
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from gcs.autopilot import AutopilotFacts, AutopilotKind, Mode, Px4Facts
from gcs.flight import FlightConfig, Geofence
from gcs.flight.core import FlightCore
from gcs.flight.ports import CommandStatus, Identity, SetpointCommand
from gcs.flight.result import LinkCounts
from gcs.flightlog import FlightLogWriter, read_log
from gcs.laws import make_law
from gcs.mission import DEFAULT_MISSION, load_mission
from gcs.types import VehicleState

PERIOD_S = 0.01


class ScriptedTelemetry:
    def __init__(self) -> None:
        self.state: VehicleState | None = None
        self.armed = False
        self.mode = Mode.HOLD
        self.mode_name = "HOLD"
        self.landed: bool | None = True
        self.amsl_m: float | None = None
        self.statustexts: list[str] = []


class ScriptedPort:
    """A vehicle that flies exactly the reference it is sent (the core's own), on a clock
    that moves one period per tick; `script(port)` runs every tick to break something."""

    backend = "scripted"

    def __init__(self, script: Callable[[ScriptedPort], None] | None = None) -> None:
        self.tel = ScriptedTelemetry()
        self.t_s = 100.0  # vehicle clock: up for a while already
        self.pos = np.zeros(3)
        self.core: FlightCore | None = None
        self.script = script
        self.command: CommandStatus | None = None
        self.requests: list[str] = []
        self.sent = 0
        self.stale = False
        self.heartbeat_age: float | None = None
        self.offset = np.zeros(3)

    # clocks and health
    def vehicle_now_s(self) -> float:
        return self.t_s

    def link_now_ns(self) -> int:
        return round(self.t_s * 1e9)

    def state_age_s(self) -> float:
        return 1.0 if self.stale else 0.0

    def heartbeat_age_s(self) -> float | None:
        return self.heartbeat_age

    @property
    def link_stalled(self) -> bool:
        return False

    # connect, preflight
    def connect(self, timeout_s: float) -> tuple[AutopilotKind | None, int]:
        return AutopilotKind.PX4, 12

    def bind(self, kind: AutopilotKind) -> AutopilotFacts:
        return Px4Facts()

    def identify(self) -> Identity:
        return Identity(False, {"kind": "px4"})

    def read_params(self, names: tuple[str, ...]) -> dict[str, float]:
        return {"MPC_THR_HOVER": 0.5, "COM_OF_LOSS_T": 1.0}

    def set_param(self, name: str, value: float, param_type: int) -> float:
        raise AssertionError("not for PX4")

    def missing_for_takeoff(self, altitude_m: float) -> str:
        return ""

    def start_streams(self) -> None:
        self._publish()

    # the loop
    def wait_tick(self) -> float:
        self.t_s = round(self.t_s + PERIOD_S, 6)
        core = self.core
        assert core is not None
        if self.tel.mode is Mode.OFFBOARD and core.sup.streaming:
            ref, _, _ = core.ref.at(self.t_s, core.sup.tracking)
            self.pos = ref.pos_ned_m.copy()
        if self.script is not None:
            self.script(self)
        self._publish()
        return 0.0

    def _publish(self) -> None:
        self.tel.landed = bool(self.pos[2] > -0.05)
        self.tel.state = VehicleState(
            self.t_s, self.pos + self.offset, np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3)
        )

    def before_setpoint(self, tick: int) -> None:
        pass

    def encode_setpoint(self, cmd: SetpointCommand) -> Any:
        return cmd

    def send_setpoint(self, encoded: Any) -> None:
        self.sent += 1

    def idle_tick(self) -> None:
        pass

    def after_setpoint(self, tick: int) -> None:
        pass

    # commands: answered at once
    def _done(self, label: str) -> None:
        self.requests.append(label)
        self.command = CommandStatus(label, "ACCEPTED", True)

    def arm(self) -> None:
        self.tel.armed = True
        self._done("arm")

    def takeoff(self, altitude_m: float) -> None:
        raise AssertionError("the paper mission lifts off by itself")

    def request_mode(self, mode: Mode) -> None:
        self.tel.mode, self.tel.mode_name = mode, mode.value.upper()
        self._done(f"mode {mode.value}")

    def disarm(self) -> None:
        self.tel.armed = False
        self._done("disarm")

    # the end
    def handover_read(self) -> None:
        self.t_s = round(self.t_s + PERIOD_S, 6)

    def handover_keepalive(self, n: int) -> None:
        pass

    def counts(self) -> LinkCounts:
        return LinkCounts(self.sent, self.sent, 0, [], self.tel.statustexts)

    def result_extra(self) -> dict[str, Any]:
        return {}


def fly(tmp_path: Any, script: Callable[[ScriptedPort], None] | None = None,
        out: io.StringIO | None = None, **cfg: Any) -> tuple[Any, ScriptedPort]:  # fmt: skip
    mission = load_mission(DEFAULT_MISSION)
    config = FlightConfig(mission=mission, rate_hz=1 / PERIOD_S, status=out is not None, **cfg)
    port = ScriptedPort(script)
    log = FlightLogWriter(tmp_path / "f.mcap")
    core = FlightCore(port, make_law("smc2", mission.vehicle_model), mission.vehicle_model,
                      config, log, out=out)  # fmt: skip
    port.core = core
    try:
        result = core.run(1.0)
    finally:
        log.close()
    return result, port


def in_track(after_s: float, action: Callable[[ScriptedPort], None]) -> Callable[..., None]:
    """Run `action` every tick once tracking has gone on for `after_s` vehicle seconds."""

    def script(port: ScriptedPort) -> None:
        core = port.core
        assert core is not None
        if core.sup.tracking and core.ref.elapsed_s(port.t_s) >= after_s:
            action(port)

    return script


def test_a_whole_flight_with_the_status_line(tmp_path: Any) -> None:
    out = io.StringIO()
    result, port = fly(tmp_path, out=out)
    assert port.sent > 1000  # a setpoint per period from prestream to hold
    assert result.completed and result.exit_code == 0, result
    assert [p["phase"] for p in result.phases] == [
        "preflight", "arm", "takeoff", "prestream", "offboard", "track", "hold", "land",
        "disarm", "done",
    ]  # fmt: skip
    assert result.max_pos_err_m < 1e-9  # the scripted vehicle is where the reference is
    # phase times are on the vehicle clock (it started at 100 s)
    track = next(p for p in result.phases if p["phase"] == "track")
    hold = next(p for p in result.phases if p["phase"] == "hold")
    assert hold["t_vehicle_s"] - track["t_vehicle_s"] == pytest.approx(10.5, abs=0.02)
    lines = out.getvalue().split("\r")
    assert any(line.startswith("track") and "mode=OFFBOARD" in line for line in lines)
    assert out.getvalue().endswith("\n")
    assert read_log(tmp_path / "f.mcap").complete


@pytest.mark.parametrize(
    ("script", "cfg", "reason", "asked"),
    [
        (in_track(2.0, lambda p: p.offset.__setitem__(0, 2.0)), {},
         "tracking error above bound", "mode hold"),
        (in_track(2.0, lambda p: p.offset.__setitem__(1, 50.0)),
         {"geofence": Geofence(10.0, 10.0)}, "geofence breached", "mode hold"),
        (in_track(2.0, lambda p: setattr(p, "stale", True)), {}, "telemetry stale",
         "mode land"),
        (in_track(2.0, lambda p: setattr(p, "heartbeat_age", 5.0)), {}, "telemetry stale",
         "mode land"),
        (in_track(2.0, lambda p: p.core._interrupts.__setattr__("count", 1)), {},  # type: ignore[union-attr]
         "user interrupt", "mode hold"),
        (in_track(2.0, lambda p: setattr(p.tel, "mode", Mode.MANUAL)), {},
         "mode changed by pilot", None),
        (in_track(2.0, lambda p: setattr(p.tel, "armed", False)), {},
         "vehicle disarmed itself", None),
    ],
    ids=["tracking", "geofence", "stale", "heartbeat", "ctrl-c", "pilot", "disarmed"],
)  # fmt: skip
def test_every_abort_of_the_core(tmp_path: Any, script: Any, cfg: dict[str, Any],
                                 reason: str, asked: str | None) -> None:  # fmt: skip
    result, port = fly(tmp_path, script, **cfg)
    assert not result.completed and result.exit_code == 1
    assert result.abort_reason == reason, result
    last = port.requests[-1]
    if asked is None:  # the pilot / the vehicle is in charge: nothing commanded after it
        assert last == "mode offboard"
    else:
        assert last == asked
    assert result.phases[-1]["phase"] == "aborted"
