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
from gcs.flight.supervisor import Phase
from gcs.flightlog import FlightLogWriter, read_log
from gcs.laws import make_law
from gcs.link.budget import LinkPlan
from gcs.link.telemetry import EstimatorView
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
        self.truth: VehicleState | None = None


class ScriptedPort:
    """A vehicle that flies exactly the reference it is sent (the core's own), on a clock
    that moves one period per tick; `script(port)` runs every tick to break something. On the
    ground it reports landed until its thrust leaves idle (> 0.12), climbs at 0.5 m/s once
    the core's lift-off ramp passes its hover thrust (0.5), and stops on the ground (down 0)."""

    backend = "scripted"
    resends_setpoints = True  # as MAVSDK: the watchdog's thread is armed

    def __init__(self, script: Callable[[ScriptedPort], None] | None = None, *,
                 uptime_s: float = 100.0, clock_after_s: float = 0.0,
                 position_after_s: float = 0.0) -> None:  # fmt: skip
        self.tel = ScriptedTelemetry()
        self.t_s = uptime_s  # vehicle clock: up for a while already
        self.link_s = 0.0  # link clock: from gcs's start
        self.clock_after_s = clock_after_s  # link s before the first state / TIMESYNC
        self.position_after_s = position_after_s  # link s before the position estimate
        self.pos = np.zeros(3)
        self.core: FlightCore | None = None
        self.script = script
        self.command: CommandStatus | None = None
        self.requests: list[str] = []
        self.sent = 0
        self.stale = False
        self.stamp_lag_s = 0.0  # the states' stamps this far behind the vehicle clock
        self.cut = False  # the link is gone: nothing arrives, the state ages
        self.received = 0
        self._state_link_s = 0.0
        self.heartbeat_age: float | None = None
        self.uplink_delay: float | None = None
        self.streams_stopped = 0
        self.offset = np.zeros(3)
        self.thrust = 0.0
        self.vel = np.zeros(3)

    # clocks and health
    @property
    def vehicle_clock_known(self) -> bool:
        return self.link_s >= self.clock_after_s

    def vehicle_now_s(self) -> float:
        return self.t_s if self.vehicle_clock_known else 0.0  # as the real ports: 0 unknown

    def link_now_ns(self) -> int:
        return round(self.link_s * 1e9)

    def state_age_s(self) -> float:
        return 1.0 if self.stale else round(self.link_s - self._state_link_s, 6)

    def heartbeat_age_s(self) -> float | None:
        return self.heartbeat_age

    def uplink_delay_s(self) -> float | None:
        return self.uplink_delay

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

    def estimator_view(self) -> EstimatorView:
        ok = self.link_s >= self.position_after_s
        return EstimatorView(ok, ok, ok, 3 if ok else 1, True, True, "EKF3 waiting for GPS")

    def send_ekf_origin(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        raise AssertionError("not asked for")

    def start_streams(self, plan: LinkPlan) -> None:
        self._publish()

    # the loop
    def wait_tick(self) -> float:
        self.t_s = round(self.t_s + PERIOD_S, 6)
        self.link_s = round(self.link_s + PERIOD_S, 6)
        core = self.core
        assert core is not None
        before = self.pos.copy()
        flying_law = core.sup.tracking or (
            core.sup.phase is Phase.TOUCHDOWN and core.touchdown is not None
            and core.touchdown.stage == "descend"
        )  # fmt: skip
        if self.tel.mode is Mode.OFFBOARD and core.sup.streaming and flying_law:
            ref, _, _ = core._reference_now(self.t_s)
            self.pos = ref.pos_ned_m.copy()
        elif core.sup.phase is Phase.LIFTOFF and self.thrust >= 0.5:
            self.pos[2] -= 0.5 * PERIOD_S
        self.pos[2] = min(self.pos[2], 0.0)
        self.vel = (self.pos - before) / PERIOD_S
        if self.script is not None:
            self.script(self)
        if not self.cut:
            self.received += 1
            self._publish()
        return 0.0

    def _publish(self) -> None:
        if not self.vehicle_clock_known:
            return
        self._state_link_s = self.link_s
        self.tel.landed = bool(self.pos[2] > -0.02 and self.thrust <= 0.12)
        self.tel.state = VehicleState(
            round(self.t_s - self.stamp_lag_s, 6),
            self.pos + self.offset,
            self.vel.copy(),
            np.array([1.0, 0, 0, 0]),
            np.zeros(3),
        )

    state_missing_ticks = 0  # deadline-paced (one state per tick)

    def hold_setpoint(self) -> bool:
        return False

    def before_setpoint(self, tick: int) -> None:
        pass

    def encode_setpoint(self, cmd: SetpointCommand) -> Any:
        return cmd

    def send_setpoint(self, encoded: Any) -> None:
        self.sent += 1
        self.thrust = encoded.thrust_norm

    def idle_tick(self) -> None:
        pass

    def stop_stream(self) -> None:
        self.streams_stopped += 1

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
        self.link_s = round(self.link_s + PERIOD_S, 6)

    def handover_keepalive(self, n: int) -> None:
        pass

    def counts(self) -> LinkCounts:
        return LinkCounts(self.received, self.sent, 0, [], self.tel.statustexts)

    def result_extra(self) -> dict[str, Any]:
        return {}


def fly(tmp_path: Any, script: Callable[[ScriptedPort], None] | None = None,
        out: io.StringIO | None = None, port_kw: dict[str, float] | None = None,
        **cfg: Any) -> tuple[Any, ScriptedPort]:  # fmt: skip
    mission = load_mission(DEFAULT_MISSION)
    # the scripted vehicle's clock is its tick count, not the wall: a slow host must not trip
    # the loop watchdog (wall clock) here, except where a test asks for it
    cfg.setdefault("loop_watchdog_s", 60.0)
    config = FlightConfig(mission=mission, rate_hz=1 / PERIOD_S, status=out is not None, **cfg)
    port = ScriptedPort(script, **(port_kw or {}))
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
    assert port.sent > 1000  # a setpoint per period from prestream to the touchdown
    assert result.completed and result.exit_code == 0, result
    # the paper mission starts and ends on the ground: lift-off and touchdown phases
    assert [p["phase"] for p in result.phases] == [
        "preflight", "arm", "takeoff", "prestream", "offboard", "liftoff", "track",
        "touchdown", "disarm", "done",
    ]  # fmt: skip
    assert result.max_pos_err_m < 1e-9  # the scripted vehicle is where the reference is
    # phase times are on the vehicle clock (it started at 100 s)
    track = next(p for p in result.phases if p["phase"] == "track")
    touchdown = next(p for p in result.phases if p["phase"] == "touchdown")
    assert touchdown["t_vehicle_s"] - track["t_vehicle_s"] == pytest.approx(10.0, abs=0.02)
    lines = out.getvalue().split("\r")
    assert any(line.startswith("track") and "mode=OFFBOARD" in line for line in lines)
    assert out.getvalue().endswith("\n")
    assert read_log(tmp_path / "f.mcap").complete


def test_a_vehicle_left_in_offboard_is_switched_to_hold_and_the_wait_says_so(
    tmp_path: Any,
) -> None:
    """PX4 does not arm in OFFBOARD (a previous flight leaves it there): the core asks for HOLD
    and says it is waiting to arm, not for the position estimate, which is already there."""

    def left_in_offboard(port: ScriptedPort) -> None:
        core = port.core
        assert core is not None
        if core.sup.phase is Phase.PREFLIGHT and "mode hold" not in port.requests:
            port.tel.mode, port.tel.mode_name = Mode.OFFBOARD, "OFFBOARD"

    result, port = fly(tmp_path, left_in_offboard)
    assert result.completed, result
    assert port.requests.index("mode hold") < port.requests.index("arm")
    events = [d["message"] for _, d in read_log(tmp_path / "f.mcap").iter_json("/events")]
    assert any(e.startswith("waiting to arm: switching from OFFBOARD to HOLD") for e in events)
    assert not any(e.startswith("waiting for the position estimate") for e in events), events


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
        (in_track(2.0, lambda p: setattr(p, "cut", True)), {}, "comm lost", "mode land"),
        (in_track(2.0, lambda p: setattr(p, "uplink_delay", 0.31)), {},
         "link delay above bound", "mode hold"),
        (in_track(2.0, lambda p: p.core._interrupts.__setattr__("count", 1)), {},  # type: ignore[union-attr]
         "user interrupt", "mode hold"),
        (in_track(2.0, lambda p: setattr(p.tel, "mode", Mode.MANUAL)), {},
         "mode changed by pilot", None),
        (in_track(2.0, lambda p: setattr(p.tel, "armed", False)), {},
         "vehicle disarmed itself", None),
    ],
    ids=["tracking", "geofence", "stale", "heartbeat", "cut", "delay", "ctrl-c", "pilot",
         "disarmed"],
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


def test_a_lost_link_is_declared_comm_lost_and_offboard_is_never_asked_again(tmp_path: Any) -> None:
    """Issue 14: silence is comm lost (not "telemetry stale"), said with the promise not to
    re-engage, and kept: the link coming back changes nothing."""

    def cut_then_back(port: ScriptedPort) -> None:
        core = port.core
        assert core is not None
        if core.sup.tracking and core.ref.elapsed_s(port.t_s) >= 2.0:
            port.cut = True
        elif core.sup.terminal:
            port.cut = False

    result, port = fly(tmp_path, cut_then_back)
    assert result.abort_reason == "comm lost" and result.exit_code == 1
    assert "nothing from the vehicle for 0.5" in result.abort_detail, result.abort_detail
    assert "will not re-engage offboard" in result.abort_detail
    assert port.requests.count("mode offboard") == 1 and port.requests[-1] == "mode land"


def test_a_state_that_arrives_promptly_with_an_old_stamp_is_stale(tmp_path: Any) -> None:
    """Issue 14 (CPU starvation): states that keep arriving on time but are stamped 1 s behind
    the vehicle clock (an estimator or emulator lagging its own clock) are stale telemetry,
    not fresh ones: the flight hands over (LAND) saying how old they are, instead of flying
    on them until the tracking error. The receive age alone (`state_age_s`) stays ~0 here."""
    result, port = fly(tmp_path, in_track(2.0, lambda p: setattr(p, "stamp_lag_s", 1.0)))
    assert result.abort_reason == "telemetry stale", result
    assert "last state 1.00 s old" in result.abort_detail, result.abort_detail
    assert port.requests[-1] == "mode land" and port.state_age_s() < 0.05


def test_the_delay_bound_is_held_for_half_a_second_and_says_the_delay(tmp_path: Any) -> None:
    """A round trip (twice the uplink estimate) above --max-delay for 0.5 s of vehicle time:
    the core holds, naming the measured delay; a spike shorter than that, or a delay within
    the bound, flies on."""
    spikes: list[float] = []

    def spike(port: ScriptedPort) -> None:  # 0.4 s above the bound, every 2 s
        core = port.core
        assert core is not None
        t = core.ref.elapsed_s(port.t_s) % 2.0 if core.sup.tracking else 1.0
        port.uplink_delay = 0.25 if t < 0.4 else 0.145
        spikes.append(core.loop_delay_s)

    result, _ = fly(tmp_path, spike)
    assert result.completed, (result.abort_reason, result.abort_detail)
    assert max(spikes) == pytest.approx(0.25) and 0.145 in spikes  # (0 before the first step)
    result, port = fly(tmp_path, in_track(1.0, lambda p: setattr(p, "uplink_delay", 0.2)),
                       max_loop_delay_s=0.35)  # fmt: skip
    assert result.abort_reason == "link delay above bound", result
    said = "measured round trip 400 ms (TIMESYNC; the newest state 0 ms old) above the bound 350"
    assert said in result.abort_detail, result.abort_detail
    assert port.requests[-1] == "mode hold"
    # held for DELAY_BOUND_HOLD_S of vehicle time: the abort came 0.5 s after the delay rose
    track = next(p for p in result.phases if p["phase"] == "track")
    aborted = result.phases[-1]
    assert aborted["t_vehicle_s"] - track["t_vehicle_s"] == pytest.approx(1.5, abs=0.03)


def test_a_hung_control_loop_stops_the_stream_and_nothing_stale_is_sent(tmp_path: Any) -> None:
    """Issue 14: the control thread blocks inside the law for 0.8 s (wall) mid-track; the
    watchdog (0.3 s) stops the port's stream from its own thread while the loop is stuck, and
    the setpoint the law computed before the hang is never sent: the core aborts and holds."""
    import time

    hung: dict[str, Any] = {}

    def hang_once(port: ScriptedPort) -> None:
        core = port.core
        assert core is not None
        if "sent" in hung or core.ref.elapsed_s(port.t_s) < 2.0:
            return
        law = core.law

        class SlowLaw:  # the law, with one step that blocks
            def __getattr__(self, name: str) -> Any:
                return getattr(law, name)

            def step(self, *args: Any) -> Any:
                hung["sent"] = port.sent
                time.sleep(0.8)  # the control thread only: the watchdog thread runs on
                hung["stopped_during_hang"] = port.streams_stopped
                core.law = law
                return law.step(*args)

        core.law = SlowLaw()  # type: ignore[assignment]

    result, port = fly(tmp_path, in_track(0.0, hang_once), loop_watchdog_s=0.3)
    assert result.abort_reason == "control loop hung", result
    assert "no control step for 0.3" in result.abort_detail
    assert hung["stopped_during_hang"] == 1  # stopped while the loop was still stuck
    assert port.sent == hung["sent"]  # nothing sent after the hang began
    assert port.requests[-1] == "mode hold"


@pytest.mark.parametrize("uptime_s", [300.0, 7200.0])
def test_preflight_waits_on_the_link_clock_for_a_vehicle_up_for_minutes_or_hours(
    tmp_path: Any, uptime_s: float
) -> None:
    """Issue 12 item 1: the vehicle clock is unknown until the first state; the preflight
    wait is timed on the link clock, so a vehicle up for hours does not abort at once."""
    out = io.StringIO()
    result, _port = fly(tmp_path, out=out, port_kw={"uptime_s": uptime_s, "clock_after_s": 2.0,
                                                   "position_after_s": 15.0})  # fmt: skip
    assert result.completed, (result.abort_reason, result.abort_detail)
    pre = result.phases[0]
    assert pre["phase"] == "preflight" and pre["t_vehicle_s"] is None  # no vehicle time yet
    arm = result.phases[1]
    assert arm["phase"] == "arm" and arm["t_vehicle_s"] == pytest.approx(uptime_s + 15.0, abs=0.05)
    events = [str(e) for _, e in read_log(tmp_path / "f.mcap").iter_json("/events")]
    waits = [e for e in events if "waiting for the position estimate: no EKF origin" in e]
    assert len(waits) >= 2 and "EKF3 waiting for GPS" in waits[0]  # repeated, with the vehicle's
    assert "waiting for the position estimate" in out.getvalue()  # on the status line too


def test_a_position_that_never_comes_is_not_ready_after_the_timeout(tmp_path: Any) -> None:
    result, port = fly(tmp_path, preflight_timeout_s=20.0,
                       port_kw={"uptime_s": 3600.0, "position_after_s": 1e9})  # fmt: skip
    assert not result.completed and result.exit_code == 3
    assert result.abort_reason == "vehicle not ready"
    assert result.abort_detail.startswith("no position estimate after 20 s: no EKF origin")
    assert port.link_s == pytest.approx(20.0, abs=0.05)  # on the link clock
    assert port.requests == []  # never armed
