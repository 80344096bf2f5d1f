"""The flight core: one flight, connect -> ... -> disarm or abort, for any vehicle port.

One thread, one loop: every iteration waits for its tick (the port paces it: an absolute
deadline at `rate_hz` in real time; in lockstep, the vehicle's answer to the previous tick),
turns the observations into supervisor events (checks in gcs/flight/checks.py), performs the
actions it decides through the port, computes the setpoint on the latency-extrapolated state
and sends it — so a stalled loop stops the setpoints and the GCS heartbeat, and the autopilot's
own failsafes see it. The setpoint is the law's, except next to the ground (prestream and
offboard before a ground start, lift-off, the end of a touchdown), where the core sends a level
attitude on the reference heading and a thrust of its own (gcs/flight/ground.py).

Times: the trajectory and the phase timers from ARM on run on the vehicle's clock
(`port.vehicle_now_s`), so a SITL slower than real time still flies the planned path; before the
vehicle clock is known (CONNECT, PREFLIGHT) the timers run on the link clock, and the few
wall-clock bounds say so in their names (gcs/flight/config.py).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import replace
from typing import Any, TextIO

import numpy as np

from gcs.autopilot import AutopilotFacts, AutopilotKind, Mode, ThrustMap
from gcs.errors import UserError
from gcs.flight import checks, hover
from gcs.flight.config import (
    ARM_TIMEOUT_WALL_S,
    DISARM_HEARTBEAT_LAG_S,
    DISARM_RETRY_S,
    HANDOVER_TIMEOUT_S,
    LAND_TIMEOUT_S,
    MODE_TIMEOUT_S,
    PREFLIGHT_NOTE_EVERY_S,
    PRESTREAM_S,
    SYS_STATUS_WAIT_S,
    TAKEOFF_TIMEOUT_S,
    TRACK_SETTLE_S,
    FlightConfig,
)
from gcs.flight.control import ControlMixin
from gcs.flight.health import LinkHealthMixin
from gcs.flight.ports import CommandStatus, VehiclePort
from gcs.flight.preflight import (
    ARMING_PREFIX,
    WAITING_PREFIX,
    PreflightMixin,
    apply_param_changes,
    position_missing,
    waiting_text,
)
from gcs.flight.reference import FlightReference
from gcs.flight.result import FlightResult, FlightStats, build_result
from gcs.flight.status import StatusLine, status_line
from gcs.flight.supervisor import (
    Abort,
    AbortReason,
    Action,
    Armed,
    Connected,
    Disarmed,
    Event,
    HoldSettled,
    Landed,
    OffboardConfirmed,
    Phase,
    PreflightPassed,
    PrestreamElapsed,
    SupervisorState,
    TakeoffReached,
    TrajectoryFinished,
    transition,
)
from gcs.flightlog import FlightLogWriter
from gcs.interrupts import InterruptCounter
from gcs.laws.base import ControlLaw
from gcs.link.budget import LinkBudgetError, LinkPlan, plan_link
from gcs.types import VehicleState
from gcs.vehicle_model import ControllerModel


class FlightCore(ControlMixin, LinkHealthMixin, PreflightMixin):
    """Runs one flight through `port`, logging everything to `log`."""

    def __init__(self, port: VehiclePort, law: ControlLaw, model: ControllerModel,
                 config: FlightConfig, log: FlightLogWriter,
                 out: TextIO | None = None) -> None:  # fmt: skip
        self.port = port
        self.law = law
        self.model = model
        self.cfg = config
        self.log = log
        self.status = StatusLine(out if out is not None else sys.stderr, config.status)
        self.stats = FlightStats()
        self.ref = FlightReference(config.mission)
        self.sup = SupervisorState(ground_start=self._starts_on_ground(),
                                   ground_end=self._ends_on_ground())  # fmt: skip
        self.facts: AutopilotFacts | None = None
        self.kind: AutopilotKind | None = None
        self.params: dict[str, float] = {}
        self.thrust_map: ThrustMap | None = None
        self.plan: LinkPlan | None = None
        self.law_state: Any = law.initial_state()
        self.phase_t0_link_ns = port.link_now_ns()
        self.phase_t0_vehicle_s: float | None = None  # None until the vehicle clock is known
        self.phase_wall0_s = time.monotonic()
        self.phase_log: list[dict[str, Any]] = []
        self.home_ned_m: np.ndarray[Any, Any] = np.zeros(3)  # where the vehicle armed
        self.fence_centre_ned_m: np.ndarray[Any, Any] | None = None
        self.nogps = False
        self.wait_note = ""  # the status line's text while the preflight waits
        self._last_note = ("", -math.inf)
        self._origin_sent_link_ns: int | None = None
        self._hold_sent_link_ns: int | None = None
        self.ticks = 0
        self._interrupts = InterruptCounter()
        self._handover_mode: Mode | None = None
        self._handover_deadline_s = 0.0  # vehicle clock
        self._mode_ok_since_s: float | None = None  # vehicle clock
        self._takeoff_mode_seen = False
        self._disarm_tries = 1
        self.init_control()
        self.init_health()
        self.init_watchdog()

    # ------------------------------------------------------------------ mission shape
    def _starts_on_ground(self) -> bool:
        """No autopilot takeoff: the trajectory itself lifts off (the paper mission)."""
        return self.cfg.takeoff_altitude_m <= 0.0

    def _ends_on_ground(self) -> bool:
        """A ground start whose trajectory ends at its start height: a touchdown, not a hold."""
        if not self._starts_on_ground():
            return False
        traj = self.cfg.mission.trajectory
        z0 = float(traj.sample(traj.t0_s).pos_ned_m[2])
        z1 = float(traj.sample(traj.t0_s + traj.duration_s).pos_ned_m[2])
        return z1 - z0 > -0.05

    # ------------------------------------------------------------------ plumbing
    def event(self, level: checks.EventLevel, text: str) -> None:
        self.log.event(self.port.link_now_ns(), level, text)

    def feed(self, event: Event) -> None:
        """Give the supervisor an event and perform the actions it decides."""
        old = self.sup.phase
        self.sup, actions = transition(self.sup, event)
        if self.sup.phase is not old:
            known = self.port.vehicle_clock_known
            now_s = self.port.vehicle_now_s() if known else None
            wall = time.monotonic()
            self.phase_log.append(
                {
                    "phase": self.sup.phase.value,
                    "t_vehicle_s": None if now_s is None else round(now_s, 4),
                    "t_wall_s": round(wall - self.stats.started_wall_s, 4),
                }
            )
            self.phase_t0_vehicle_s, self.phase_wall0_s = now_s, wall
            self.phase_t0_link_ns = self.port.link_now_ns()
            self._mode_ok_since_s = None
            self.log.phase(self.port.link_now_ns(), self.sup.phase.value)
            if isinstance(event, Abort):
                self.event("error", f"abort: {event.reason.value} {event.detail}".strip())
            else:
                self.event("info", f"phase {self.sup.phase.value}")
        for action in actions:
            self._perform(action)

    def _perform(self, action: Action) -> None:
        port = self.port
        if action is Action.COMMAND_ARM:
            port.arm()
        elif action is Action.COMMAND_TAKEOFF:
            if self.cfg.takeoff_altitude_m > 0.0 and not self.sup.ground_start:
                port.takeoff(self.cfg.takeoff_altitude_m)
            # otherwise the core lifts off itself (LIFTOFF phase)
        elif action is Action.START_STREAMING:
            self.law_state = self.law.initial_state()
            st = port.tel.state
            assert st is not None
            self.ref.place(st.pos_ned_m)
            self.log.planned_path(port.link_now_ns(), self.ref.planned_path_ned_m())
        elif action is Action.COMMAND_OFFBOARD:
            port.request_mode(Mode.OFFBOARD)
        elif action is Action.START_LIFTOFF:
            self.start_liftoff()
        elif action is Action.START_TRACK:
            self.start_track()
        elif action is Action.START_TOUCHDOWN:
            self.start_touchdown()
        elif action is Action.STOP_STREAMING:
            pass  # streaming is decided by self.sup.streaming on every tick
        elif action in (Action.COMMAND_HOLD, Action.COMMAND_LAND):
            mode = Mode.HOLD if action is Action.COMMAND_HOLD else Mode.LAND
            port.request_mode(mode)
            self._handover_mode = mode
            now = port.vehicle_now_s() if port.vehicle_clock_known else 0.0
            self._handover_deadline_s = now + HANDOVER_TIMEOUT_S
        elif action is Action.COMMAND_DISARM and port.tel.armed:
            port.disarm()  # never forced (a forced disarm cuts the motors in the air)

    # ------------------------------------------------------------------ connect, preflight
    def connect(self, timeout_s: float) -> None:
        """The vehicle's heartbeat, and which autopilot it is (or the one forced)."""
        detected, autopilot_id = self.port.connect(timeout_s)
        if self.cfg.autopilot != "auto":
            wanted = AutopilotKind(self.cfg.autopilot)
            if detected is not None and detected is not wanted:
                raise UserError(
                    f"--autopilot {wanted.value} but the vehicle's heartbeat says {detected.value}"
                )
            detected = wanted
        if detected is None:
            raise UserError(
                f"unsupported autopilot (HEARTBEAT autopilot={autopilot_id}); "
                "use --autopilot px4|ardupilot to force one"
            )
        self.kind = detected
        self.facts = self.port.bind(detected)
        self.feed(Connected(detected.value))

    def preflight(self) -> dict[str, str]:
        """Identity, parameters, thrust map, link budget, streams. Returns the log's autopilot
        record. The wait for the position estimate follows in the loop (PREFLIGHT phase)."""
        port, law = self.port, self.law
        assert self.facts is not None and self.kind is not None
        ident = port.identify()
        if law.output_kind == "torque" and not (ident.is_emulator or self.cfg.allow_torque_control):
            raise UserError(
                f"law {law.name} sends torque-level commands (SET_ACTUATOR_CONTROL_TARGET), "
                f"which only the built-in emulator accepts; {self.kind.value} flies attitude "
                "setpoints: use --law smc2 (or --allow-torque-control for a custom autopilot)"
            )
        self.params = port.read_params(self.facts.params)
        self.event("info", f"parameters: {self.params}")
        hover_cfg = self.cfg.hover_thrust_norm
        if self.facts.hover_param not in self.params and hover_cfg is not None:
            self.event(
                "warning", f"{self.facts.hover_param} not readable: --hover-thrust {hover_cfg:g}"
            )
        # refuses (UserError) when the hover command is neither readable nor given
        self.thrust_map = self.facts.thrust_map(self.params, self.model.hover_thrust_n, hover_cfg)
        self.hover = hover.hover_seed(self.thrust_map.hover_thrust_norm)
        apply_param_changes(
            port, self.facts, self.params, attitude_law=law.output_kind == "attitude",
            allowed=self.cfg.allow_set_params, event=lambda text: self.event("warning", text),
        )  # fmt: skip
        timeout = self.facts.offboard_timeout_s(self.params)
        if timeout is not None and timeout < 5 * self.cfg.period_s:
            raise UserError(f"offboard-loss timeout {timeout} s is shorter than 5 control periods")
        self.plan = self._link_plan(ident.is_emulator)
        port.start_streams(self.plan)
        return ident.metadata

    def _link_plan(self, is_emulator: bool) -> LinkPlan:
        """The stream rates that fit the link (UserError, exit 2, when even the minimum does
        not); a lowered plan is a warning event and a status-line note."""
        assert self.kind is not None
        cap = self.cfg.link_capacity_bytes_s
        sp_msg = "SET_ACTUATOR_CONTROL_TARGET" if self.law.output_kind == "torque" else (
            "SET_ATTITUDE_TARGET"
        )  # fmt: skip
        try:
            plan = plan_link(
                self.cfg.rate_hz, cap, setpoint_message=sp_msg,
                odometry=self.kind is AutopilotKind.PX4, pair=self.port.backend != "mavsdk",
                lockstep=self.cfg.lockstep, truth=is_emulator,
            )  # fmt: skip
        except LinkBudgetError as exc:
            raise UserError(str(exc)) from None
        if cap is not None:
            level: checks.EventLevel = "warning" if plan.lowered else "info"
            lowered = " (lowered to fit)" if plan.lowered else ""
            self.event(level, plan.describe() + lowered)
            if plan.lowered:
                self.wait_note = f"link budget: {plan.setpoint_rate_hz:.0f} Hz"
        return plan

    # ------------------------------------------------------------------ the loop
    def run(self, connect_timeout_s: float) -> FlightResult:
        watchdog = self.watchdog
        if watchdog is not None:
            watchdog.start()
        try:
            with self._interrupts:
                return self._run(connect_timeout_s)
        except BaseException as exc:
            # whatever went wrong, never leave the vehicle without a controller
            if self.facts is not None and (self.sup.airborne or self.sup.streaming):
                self.feed(Abort(AbortReason.INTERNAL_ERROR, f"{type(exc).__name__}: {exc}"))
                try:
                    self._handover()
                except Exception as handover_exc:  # pragma: no cover - best effort
                    self.event("error", f"handover failed: {handover_exc}")
            raise
        finally:
            if watchdog is not None:
                watchdog.stop()

    def _run(self, connect_timeout_s: float) -> FlightResult:
        self.connect(connect_timeout_s)
        meta = self.preflight()
        self.log.metadata("autopilot", meta)
        self.log.metadata("autopilot_params", {k: repr(v) for k, v in self.params.items()})
        port = self.port
        while not self._finished():
            if self._interrupts.count and self.sup.abort_reason is None:
                self.feed(Abort(AbortReason.USER_INTERRUPT, self._interrupts.what))
                if self._finished():
                    break
            lateness_s = port.wait_tick()
            if self.loop_hung() or self.stalled():
                break
            if self.watchdog is not None:
                self.watchdog.feed(self.sup.streaming)
            self._observe()
            if self._finished():
                break
            port.before_setpoint(self.ticks)
            if not (self.sup.streaming and (self._hold() or self.control_step(lateness_s))):
                port.idle_tick()
            port.after_setpoint(self.ticks)
            self.ticks += 1
            self._status()
        self._handover()
        return self._result(meta)

    def _finished(self) -> bool:
        return self.sup.terminal

    def _hold(self) -> bool:
        """Telemetry pace, the first wake-up without a new state: the newest setpoint again;
        from the second one the deadline loop steps (docs/theory.md Part IV §6)."""
        if self.port.state_missing_ticks != 1:
            return False
        return self.setpoint_stale() or self.port.hold_setpoint()

    # ------------------------------------------------------------------ clocks
    def _in_phase_s(self) -> float:
        """Vehicle seconds in the current phase (0 until the vehicle clock is known: the
        phase's vehicle time starts when it becomes known)."""
        port = self.port
        if not port.vehicle_clock_known:
            return 0.0
        now = port.vehicle_now_s()
        if self.phase_t0_vehicle_s is None:
            self.phase_t0_vehicle_s = now
        return now - self.phase_t0_vehicle_s

    def _link_in_phase_s(self) -> float:
        return (self.port.link_now_ns() - self.phase_t0_link_ns) / 1e9

    def _wall_in_phase_s(self) -> float:
        return time.monotonic() - self.phase_wall0_s

    # ------------------------------------------------------------------ observations -> events
    def _observe(self) -> None:
        """The aborts first (link, state age, geofence, disarm, pilot), then the phase's own
        progress; at most one event per tick."""
        port, phase = self.port, self.sup.phase
        in_phase_s = self._in_phase_s()
        st = port.tel.state
        self.log_vehicle(st)
        abort = self.link_abort(phase, st)
        if abort is not None:
            self.feed(abort)
            return
        heartbeat_may_lag = phase is Phase.TAKEOFF and in_phase_s < DISARM_HEARTBEAT_LAG_S
        if (
            self.sup.armed
            and not port.tel.armed
            and phase in checks.DISARM_WATCHED
            and not heartbeat_may_lag
        ):
            self.feed(Disarmed(on_ground=self._on_ground()))
            return
        if checks.pilot_took_over(phase, port.tel.mode, in_phase_s, land_holds=self.nogps):
            self.feed(Abort(AbortReason.PILOT_MODE_CHANGE, f"mode {port.tel.mode_name}"))
            return
        self._progress(phase, in_phase_s, st)

    def _progress(self, phase: Phase, in_phase_s: float, st: VehicleState | None) -> None:
        """The event that moves the current phase on, if its condition holds."""
        tel, cmd = self.port.tel, self.port.command
        if phase is Phase.PREFLIGHT:
            self._progress_preflight()
        elif phase is Phase.ARM:
            if cmd is not None and cmd.failed:
                why = tel.statustexts[-1] if tel.statustexts else (cmd.outcome or "")
                self.feed(Abort(AbortReason.ARM_REFUSED, why))
            elif tel.armed and st is not None:
                self.home_ned_m = st.pos_ned_m.copy()
                self.fence_centre_ned_m = self.ref.start_point_for(st.pos_ned_m)
                self.feed(Armed())
            elif self._wall_in_phase_s() > ARM_TIMEOUT_WALL_S:
                self.feed(Abort(AbortReason.ARM_REFUSED, "vehicle did not arm"))
        elif phase is Phase.TAKEOFF:
            self._progress_takeoff(in_phase_s, st, cmd)
        elif phase is Phase.PRESTREAM:
            assert self.facts is not None
            if in_phase_s >= (PRESTREAM_S if self.facts.needs_prestream else 0.0):
                self.feed(PrestreamElapsed())
        elif phase is Phase.OFFBOARD:
            if tel.mode is Mode.OFFBOARD:
                self.feed(OffboardConfirmed())
            elif cmd is not None and cmd.failed:
                self.feed(Abort(AbortReason.OFFBOARD_REJECTED, cmd.outcome or ""))
            elif in_phase_s > MODE_TIMEOUT_S:
                self.feed(Abort(AbortReason.OFFBOARD_REJECTED, "mode not confirmed"))
        elif phase is Phase.TRACK:
            settle = 0.0 if self.sup.ground_end else TRACK_SETTLE_S
            if self.ref.finished(self.port.vehicle_now_s(), settle):
                self.feed(TrajectoryFinished())
        elif phase is Phase.HOLD:
            self._progress_hold(in_phase_s)
        elif phase is Phase.LAND:
            if self._on_ground():
                self.feed(Landed())
            elif in_phase_s > LAND_TIMEOUT_S:
                self.feed(Abort(AbortReason.TAKEOFF_FAILED, "landing not detected in 60 s"))
        elif phase is Phase.DISARM:
            if not tel.armed:
                self.feed(Disarmed())
            elif cmd is not None and (cmd.unanswered or (cmd.failed and in_phase_s >= (
                self._disarm_tries * DISARM_RETRY_S
            ))):  # fmt: skip
                # unanswered, or refused ("not landed" while the land detector settles): again
                self._disarm_tries += 1
                self.port.disarm()
        # LIFTOFF and TOUCHDOWN move on from the control step (ControlMixin)

    def _progress_preflight(self) -> None:
        """Wait for the position estimate (and the global position PX4's takeoff needs),
        saying what is missing; exit 3 at --preflight-timeout (link clock, and wall)."""
        port = self.port
        assert self.kind is not None and self.facts is not None
        self._send_ekf_origin()
        view = port.estimator_view()
        waited_s = self._link_in_phase_s()
        needs_global = self.kind is AutopilotKind.PX4  # PX4 arms in HOLD: a global position
        missing = position_missing(view, needs_global, self.cfg.ekf_origin is not None)
        if not missing and self.cfg.ekf_origin is not None and not view.origin_known:
            missing = "the EKF origin sent is not confirmed yet"
        if not missing and view.gps_present is None and waited_s < SYS_STATUS_WAIT_S:
            missing = "no SYS_STATUS yet (is there a GPS?)"
        alt = self.cfg.takeoff_altitude_m
        if not missing and alt > 0.0:
            missing = port.missing_for_takeoff(alt)
        waiting_for = WAITING_PREFIX
        if not missing:
            missing, waiting_for = self._arming_mode_missing(), ARMING_PREFIX
        if not missing:
            self.wait_note = ""
            self._choose_offboard_mode(view.gps_present)
            checks.require_feasible(self.cfg.feasibility, self.model.name)
            if not self.sup.terminal:
                self.feed(PreflightPassed())
            return
        note = waiting_text(missing, waited_s, waiting_for)
        self.wait_note = note
        last_missing, last_s = self._last_note
        if missing != last_missing or waited_s - last_s >= PREFLIGHT_NOTE_EVERY_S:
            self._last_note = (missing, waited_s)
            vehicle = f" (vehicle: {view.last_text})" if view.last_text else ""
            self.event("info", note + vehicle)
        limit = self.cfg.preflight_timeout_s
        if waited_s > limit or self._wall_in_phase_s() > limit:
            what = "no position estimate" if waiting_for is WAITING_PREFIX else "not ready to arm"
            self.feed(Abort(AbortReason.NOT_READY, f"{what} after {limit:g} s: {missing}"))

    def _choose_offboard_mode(self, gps_present: bool | None) -> None:
        """A vehicle without GPS flies the autopilot's no-GPS offboard mode (ArduCopter
        GUIDED_NOGPS), and, as that mode has no takeoff command, the core flies the climb."""
        assert self.facts is not None
        if not self.facts.flies_without_gps(gps_present):
            return
        self.nogps = True
        self.facts.use_nogps()
        self.event("warning", "no GPS receiver on the vehicle (SYS_STATUS): flying "
                              f"{self.facts.offboard_mode_name()}, LAND as the hold")  # fmt: skip
        if self.cfg.takeoff_altitude_m > 0.0 and not self.sup.ground_start:
            self.sup = replace(self.sup, ground_start=True)
            self.ref.set_climb(self.cfg.takeoff_altitude_m)

    def _progress_takeoff(self, in_phase_s: float, st: VehicleState | None,
                          cmd: CommandStatus | None) -> None:  # fmt: skip
        if cmd is not None and cmd.label == "takeoff" and cmd.failed:
            self.feed(Abort(AbortReason.TAKEOFF_FAILED, f"takeoff {cmd.outcome}"))
        elif self.sup.ground_start:
            self.feed(TakeoffReached())  # the core lifts off itself, after offboard
        elif st is not None:
            tel = self.port.tel
            if tel.mode is Mode.TAKEOFF:
                self._takeoff_mode_seen = True
            height = float(self.home_ned_m[2] - st.pos_ned_m[2])
            done = checks.takeoff_done(
                self.cfg.takeoff_altitude_m,
                height,
                float(np.linalg.norm(st.vel_ned_m_s)),
                px4=self.kind is AutopilotKind.PX4,
                mode=tel.mode,
                takeoff_mode_seen=self._takeoff_mode_seen,
            )
            if done:
                self.feed(TakeoffReached())
            elif in_phase_s > TAKEOFF_TIMEOUT_S:
                self.feed(Abort(AbortReason.TAKEOFF_FAILED, f"at {height:.2f} m after 30 s"))

    def _progress_hold(self, in_phase_s: float) -> None:
        """HOLD confirmed by the autopilot (or down and disarmed) for HOLD_SETTLE_S."""
        from gcs.flight.config import HOLD_SETTLE_S

        tel = self.port.tel
        now_s = self.port.vehicle_now_s()
        held = tel.mode is Mode.HOLD or (self.nogps and tel.mode is Mode.LAND)
        if held or (self._on_ground() and not tel.armed):
            if self._mode_ok_since_s is None:
                self._mode_ok_since_s = now_s
            if now_s - self._mode_ok_since_s >= HOLD_SETTLE_S:
                self._mode_ok_since_s = None
                self.feed(HoldSettled())
        elif in_phase_s > MODE_TIMEOUT_S:
            self.feed(HoldSettled())  # no hold confirmation: land anyway

    def _on_ground(self) -> bool:
        st = self.port.tel.state
        height = speed = None
        if st is not None:
            height = float(self.home_ned_m[2] - st.pos_ned_m[2])
            speed = float(np.linalg.norm(st.vel_ned_m_s))
        return checks.on_ground(self.port.tel.landed, height, speed)

    def landed_event(self) -> None:
        self.feed(Landed())

    # ------------------------------------------------------------------ the end
    def _handover(self) -> None:
        """After an abort that commanded HOLD/LAND: wait until the autopilot confirms it took
        over, asking again when the request failed. Bounded on the vehicle clock (lockstep)
        and on the wall clock (a vehicle that stopped answering)."""
        want = self._handover_mode
        if want is None or self.sup.completed:
            return
        port = self.port
        wall_deadline = time.monotonic() + HANDOVER_TIMEOUT_S * (1 if self.cfg.lockstep else 1.5)
        n = 0
        while time.monotonic() < wall_deadline:
            if port.tel.mode is want or port.tel.mode is Mode.LAND:
                self.event("info", f"vehicle in {port.tel.mode_name}")
                return
            port.handover_read()
            cmd = port.command
            if cmd is not None and cmd.failed:
                self.event("warning", f"{cmd.label}: {cmd.outcome}; again")
                port.request_mode(want)
            port.handover_keepalive(n)
            n += 1
            if self.cfg.lockstep and port.vehicle_now_s() > self._handover_deadline_s:
                break
        self.event("error", f"autopilot did not confirm {want.value}: now {port.tel.mode_name}")

    def _status(self) -> None:
        if not self.status.due():
            return
        port = self.port
        errs = self.stats.pos_errs
        err = errs[-1] if errs and self.sup.tracking else float("nan")
        sliding = None if self.last_diag is None else self.last_diag.sliding_surface
        counts = port.counts()
        t_track = self.ref.elapsed_s(port.vehicle_now_s()) if self.sup.tracking else 0.0
        note = self.wait_note if self.sup.phase is Phase.PREFLIGHT else self.link_note()
        rate = checks.send_rate_hz(self.stats.send_wall_ns[-50:])
        line = status_line(self.sup.phase.value, t_track, err, sliding, rate, port.tel.mode_name,
                           counts.messages_in, counts.messages_lost, note=note)  # fmt: skip
        self.status.write(line)

    def _result(self, meta: dict[str, str]) -> FlightResult:
        self.status.close()
        port = self.port
        return build_result(
            self.sup,
            self.stats,
            period_s=self.cfg.period_s,
            lockstep=self.cfg.lockstep,
            autopilot=meta.get("kind", ""),
            law=self.law.name,
            phases=self.phase_log,
            counts=port.counts(),
            extra={
                "final_mode": port.tel.mode_name,
                "stale_setpoints_dropped": self.stale_setpoints_dropped,
                **self.result_figures(),
                **port.result_extra(),
            },
        )
