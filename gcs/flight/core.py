"""The flight core: one flight, connect -> ... -> disarm or abort, for any vehicle port.

One thread, one loop: every iteration waits for its tick (the port paces it: an absolute
deadline at `rate_hz` in real time; in lockstep, the vehicle's answer to the previous tick),
turns the observations into supervisor events (checks in gcs/flight/checks.py), performs the
actions it decides through the port, computes the law on the latency-extrapolated state and
sends the setpoint — so a stalled loop stops the setpoints and the GCS heartbeat, and the
autopilot's own failsafes see it.

Times: the trajectory and every phase timer run on the vehicle's clock (`port.vehicle_now_s`),
so a SITL slower than real time still flies the planned path; the few wall-clock bounds say so
in their names (gcs/flight/config.py).
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from typing import Any, TextIO

import numpy as np

from gcs.autopilot import AutopilotFacts, AutopilotKind, Mode, ThrustMap, guid_options_with_thrust
from gcs.errors import UserError
from gcs.flight import checks
from gcs.flight.config import (
    ARM_TIMEOUT_WALL_S,
    DISARM_HEARTBEAT_LAG_S,
    HANDOVER_TIMEOUT_S,
    HOLD_SETTLE_S,
    LAND_TIMEOUT_S,
    MAX_EXTRAPOLATION_S,
    MODE_TIMEOUT_S,
    PREFLIGHT_TIMEOUT_S,
    PRESTREAM_S,
    TAKEOFF_TIMEOUT_S,
    TRACK_SETTLE_S,
    FlightConfig,
)
from gcs.flight.ports import CommandStatus, SetpointCommand, VehiclePort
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
from gcs.flightlog import ControllerStepRecord, FlightLogWriter
from gcs.interrupts import InterruptCounter
from gcs.laws.base import ControlLaw
from gcs.link.codec import SetpointError
from gcs.link.mavlink_ids import MAV_PARAM_TYPE_INT32
from gcs.types import AttitudeThrustSetpoint, TorqueThrustSetpoint, VehicleState
from gcs.vehicle_model import ControllerModel
from trajectories.rotations import quat_integrate


def extrapolate(state: VehicleState, t_s: float) -> VehicleState:
    """The state moved forward to `t_s` at constant velocity and body rate (latency hiding)."""
    dt = min(max(t_s - state.t_s, 0.0), MAX_EXTRAPOLATION_S)
    if dt <= 0.0:
        return state
    return VehicleState(
        t_s=state.t_s + dt,
        pos_ned_m=state.pos_ned_m + state.vel_ned_m_s * dt,
        vel_ned_m_s=state.vel_ned_m_s,
        q_ned_frd=quat_integrate(state.q_ned_frd, state.omega_frd_rad_s, dt),
        omega_frd_rad_s=state.omega_frd_rad_s,
    )


class FlightCore:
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
        self.sup = SupervisorState()
        self.stats = FlightStats()
        self.ref = FlightReference(config.mission)
        self.facts: AutopilotFacts | None = None
        self.kind: AutopilotKind | None = None
        self.params: dict[str, float] = {}
        self.thrust_map: ThrustMap | None = None
        self.law_state: Any = law.initial_state()
        self.phase_t0_s = 0.0  # vehicle clock
        self.phase_wall0_s = time.monotonic()
        self.phase_log: list[dict[str, Any]] = []
        self.home_ned_m: np.ndarray[Any, Any] = np.zeros(3)
        self.last_used_t_s = -np.inf
        self.ticks = 0
        self.last_diag: Any = None
        self._interrupts = InterruptCounter()
        self._handover_mode: Mode | None = None
        self._handover_deadline_s = 0.0  # vehicle clock
        self._mode_ok_since_s: float | None = None  # vehicle clock
        self._takeoff_mode_seen = False

    # ------------------------------------------------------------------ plumbing
    def event(self, level: checks.EventLevel, text: str) -> None:
        self.log.event(self.port.link_now_ns(), level, text)

    def feed(self, event: Event) -> None:
        """Give the supervisor an event and perform the actions it decides."""
        old = self.sup.phase
        self.sup, actions = transition(self.sup, event)
        if self.sup.phase is not old:
            now_s = self.port.vehicle_now_s()
            wall = time.monotonic()
            self.phase_log.append(
                {
                    "phase": self.sup.phase.value,
                    "t_vehicle_s": round(now_s, 4),
                    "t_wall_s": round(wall - self.stats.started_wall_s, 4),
                }
            )
            self.phase_t0_s, self.phase_wall0_s = now_s, wall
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
            st = port.tel.state
            if st is not None:
                self.home_ned_m = st.pos_ned_m.copy()
            if self.cfg.takeoff_altitude_m > 0.0:
                port.takeoff(self.cfg.takeoff_altitude_m)
            # altitude 0: the trajectory itself lifts off (the paper scenario)
        elif action is Action.START_STREAMING:
            self.law_state = self.law.initial_state()
            st = port.tel.state
            assert st is not None
            self.ref.place(st.pos_ned_m)
            self.log.planned_path(port.link_now_ns(), self.ref.planned_path_ned_m())
        elif action is Action.COMMAND_OFFBOARD:
            port.request_mode(Mode.OFFBOARD)
        elif action is Action.START_TRACK:
            self.ref.start(port.vehicle_now_s())
        elif action is Action.STOP_STREAMING:
            pass  # streaming is decided by self.sup.streaming on every tick
        elif action in (Action.COMMAND_HOLD, Action.COMMAND_LAND):
            mode = Mode.HOLD if action is Action.COMMAND_HOLD else Mode.LAND
            port.request_mode(mode)
            self._handover_mode = mode
            self._handover_deadline_s = port.vehicle_now_s() + HANDOVER_TIMEOUT_S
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
        """Identity, parameters, thrust map, streams, clock. Returns the log's autopilot record."""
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
        hover = self.cfg.hover_thrust_norm
        if self.facts.hover_param not in self.params and hover is not None:
            self.event(
                "warning", f"{self.facts.hover_param} not readable: --hover-thrust {hover:g}"
            )
        # refuses (UserError) when the hover command is neither readable nor given
        self.thrust_map = self.facts.thrust_map(self.params, self.model.hover_thrust_n, hover)
        if law.output_kind == "attitude" and self.facts.thrust_is_climb_rate(self.params):
            self._set_guid_options()
        timeout = self.facts.offboard_timeout_s(self.params)
        if timeout is not None and timeout < 5 * self.cfg.period_s:
            raise UserError(f"offboard-loss timeout {timeout} s is shorter than 5 control periods")
        port.start_streams()
        return ident.metadata

    def _set_guid_options(self) -> None:
        """ArduPilot reads SET_ATTITUDE_TARGET thrust as a climb rate: set GUID_OPTIONS bit 3
        when allowed (--yes), else refuse."""
        assert self.facts is not None
        current = self.params.get("GUID_OPTIONS", 0.0)
        if not self.cfg.allow_set_guid_options:
            raise UserError(
                f"ArduPilot GUID_OPTIONS={int(current)} makes SET_ATTITUDE_TARGET thrust a "
                "climb rate; the controller sends thrust: set GUID_OPTIONS bit 3 (value "
                f"{guid_options_with_thrust(current)}) or rerun with --yes to let gcs set it"
            )
        new = self.port.set_param(
            "GUID_OPTIONS", guid_options_with_thrust(current), MAV_PARAM_TYPE_INT32
        )
        self.params["GUID_OPTIONS"] = new
        self.event("warning", f"set GUID_OPTIONS {int(current)} -> {int(new)}")
        if self.facts.thrust_is_climb_rate(self.params):
            raise UserError(f"ArduPilot kept GUID_OPTIONS={int(new)}: bit 3 not accepted")

    # ------------------------------------------------------------------ the loop
    def run(self, connect_timeout_s: float) -> FlightResult:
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
            self._observe()
            if self._finished():
                break
            port.before_setpoint(self.ticks)
            if self.sup.streaming:
                self._control_step(lateness_s)
            else:
                port.idle_tick()
            port.after_setpoint(self.ticks)
            self.ticks += 1
            self._status()
        self._handover()
        return self._result(meta)

    def _finished(self) -> bool:
        return self.sup.terminal

    # ------------------------------------------------------------------ observations -> events
    def _observe(self) -> None:
        """The aborts first (link, state age, geofence, disarm, pilot), then the phase's own
        progress; at most one event per tick."""
        port, phase = self.port, self.sup.phase
        now_s = port.vehicle_now_s()
        in_phase_s = now_s - self.phase_t0_s
        st = port.tel.state
        hb_age = port.heartbeat_age_s()
        if (
            hb_age is not None
            and hb_age > self.cfg.heartbeat_timeout_s
            and phase is not (Phase.CONNECT)
        ):
            self.feed(Abort(AbortReason.STALE_TELEMETRY, f"no heartbeat for {hb_age:.1f} s"))
            return
        if st is not None and phase in checks.WATCHED_PHASES:
            age = port.state_age_s()
            fence = self.cfg.geofence
            breach = None if fence is None else (
                lambda: fence.breached(st.pos_ned_m, self.ref.origin_ned_m, self.home_ned_m)
            )  # fmt: skip
            stale = age > self.cfg.stale_after_s or port.link_stalled
            abort = checks.state_abort(phase, age, stale, breach)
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
        if checks.pilot_took_over(phase, port.tel.mode, in_phase_s):
            self.feed(Abort(AbortReason.PILOT_MODE_CHANGE, f"mode {port.tel.mode_name}"))
            return
        self._progress(phase, now_s, in_phase_s, st)

    def _progress(self, phase: Phase, now_s: float, in_phase_s: float,
                  st: VehicleState | None) -> None:  # fmt: skip
        """The event that moves the current phase on, if its condition holds."""
        tel, cmd = self.port.tel, self.port.command
        if phase is Phase.PREFLIGHT:
            alt = self.cfg.takeoff_altitude_m
            missing = "no local position from vehicle" if st is None else (
                self.port.missing_for_takeoff(alt) if alt > 0.0 else ""
            )  # fmt: skip
            if not missing:
                checks.require_feasible(self.cfg.feasibility, self.model.name)
                if not self.sup.terminal:
                    self.feed(PreflightPassed())
            elif in_phase_s > PREFLIGHT_TIMEOUT_S or self._wall_in_phase_s() > PREFLIGHT_TIMEOUT_S:
                self.feed(Abort(AbortReason.PREFLIGHT_FAILED, missing))
        elif phase is Phase.ARM:
            if cmd is not None and cmd.failed:
                why = tel.statustexts[-1] if tel.statustexts else (cmd.outcome or "")
                self.feed(Abort(AbortReason.ARM_REFUSED, why))
            elif tel.armed:
                if st is not None:
                    self.home_ned_m = st.pos_ned_m.copy()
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
            if self.ref.finished(now_s, TRACK_SETTLE_S):
                self.feed(TrajectoryFinished())
        elif phase is Phase.HOLD:
            self._progress_hold(now_s, in_phase_s)
        elif phase is Phase.LAND:
            if self._on_ground():
                self.feed(Landed())
            elif in_phase_s > LAND_TIMEOUT_S:
                self.feed(Abort(AbortReason.TAKEOFF_FAILED, "landing not detected in 60 s"))
        elif phase is Phase.DISARM:
            if not tel.armed:
                self.feed(Disarmed())
            elif cmd is not None and cmd.unanswered:
                self.port.disarm()  # the disarm (or the command before it) went unanswered

    def _progress_takeoff(self, in_phase_s: float, st: VehicleState | None,
                          cmd: CommandStatus | None) -> None:  # fmt: skip
        if cmd is not None and cmd.label == "takeoff" and cmd.failed:
            self.feed(Abort(AbortReason.TAKEOFF_FAILED, f"takeoff {cmd.outcome}"))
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

    def _progress_hold(self, now_s: float, in_phase_s: float) -> None:
        """HOLD confirmed by the autopilot (or down and disarmed) for HOLD_SETTLE_S."""
        tel = self.port.tel
        if tel.mode is Mode.HOLD or (self._on_ground() and not tel.armed):
            if self._mode_ok_since_s is None:
                self._mode_ok_since_s = now_s
            if now_s - self._mode_ok_since_s >= HOLD_SETTLE_S:
                self._mode_ok_since_s = None
                self.feed(HoldSettled())
        elif in_phase_s > MODE_TIMEOUT_S:
            self.feed(HoldSettled())  # no hold confirmation: land anyway

    def _wall_in_phase_s(self) -> float:
        return time.monotonic() - self.phase_wall0_s

    def _on_ground(self) -> bool:
        st = self.port.tel.state
        height = speed = None
        if st is not None:
            height = float(self.home_ned_m[2] - st.pos_ned_m[2])
            speed = float(np.linalg.norm(st.vel_ned_m_s))
        return checks.on_ground(self.port.tel.landed, height, speed)

    # ------------------------------------------------------------------ control
    def _control_step(self, lateness_s: float) -> None:
        port = self.port
        st = port.tel.state
        if st is None:
            return
        wall0 = time.perf_counter()
        now_s = max(port.vehicle_now_s(), st.t_s)
        if now_s <= self.last_used_t_s:
            now_s = self.last_used_t_s + 1e-6
        self.stats.latencies_s.append(now_s - st.t_s)
        est = replace(extrapolate(st, now_s), t_s=now_s)
        tracking = self.sup.tracking
        ref, t_ref, raw_ref = self.ref.at(now_s, tracking)
        try:
            step = self.law.step(self.law_state, est, ref)
            encoded = port.encode_setpoint(self._command(step.setpoint, ref.yaw_rate_rad_s))
        except (SetpointError, ValueError, FloatingPointError) as exc:
            self.feed(Abort(AbortReason.INTERNAL_ERROR, f"{self.law.name}: {exc}"))
            return
        compute_s = time.perf_counter() - wall0
        t_ns = port.link_now_ns()
        port.send_setpoint(encoded)
        self.last_used_t_s = now_s
        self.law_state = step.law_state
        self.last_diag = step.diagnostics
        self.stats.compute_s.append(compute_s)
        if tracking:
            # error of the measured state against the reference at the measurement's time
            ref_pos = self.ref.position_at_state(st.t_s, t_ref, raw_ref)
            err = float(np.linalg.norm(st.pos_ned_m - ref_pos))
            self.stats.pos_errs.append(err)
            self.stats.send_wall_ns.append(time.monotonic_ns())
            self.stats.send_vehicle_s.append(now_s)
            if err > self.cfg.max_pos_err_m:
                self.feed(Abort(AbortReason.TRACKING_ERROR, f"{err:.2f} m"))
        record = ControllerStepRecord(
            t_vehicle_s=now_s, law=self.law.name, phase=self.sup.phase.value, state=est,
            reference=ref, raw_setpoint=step.raw_setpoint, setpoint=step.setpoint,
            diagnostics=step.diagnostics, deadline_lateness_s=lateness_s,
            compute_time_s=compute_s,
        )  # fmt: skip
        self.log.controller_step(t_ns, record)
        self.log.vehicle_pose(t_ns, st.pos_ned_m, st.q_ned_frd)
        self.log.reference_point(t_ns, ref.pos_ned_m)

    def _command(self, sp: Any, ref_yaw_rate_rad_s: float) -> SetpointCommand:
        """The setpoint in the autopilot's units: thrust through the thrust map, clamped to
        [0, 1]; torques over the vehicle's maximum, clamped to [-1, 1]."""
        tm = self.thrust_map
        assert tm is not None
        thrust = min(max(tm.norm_from_force(sp.thrust_n), 0.0), 1.0)
        torque = None
        if isinstance(sp, TorqueThrustSetpoint):
            t = np.clip(np.asarray(sp.torque_frd_nm) / self.model.max_torque_frd_nm, -1.0, 1.0)
            torque = t.tolist()
        else:
            assert isinstance(sp, AttitudeThrustSetpoint)
        return SetpointCommand(sp, thrust, torque, float(ref_yaw_rate_rad_s))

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
        self.status.write(
            status_line(
                self.sup.phase.value,
                self.ref.elapsed_s(port.vehicle_now_s()),
                err,
                sliding,
                checks.send_rate_hz(self.stats.send_wall_ns[-50:]),
                port.tel.mode_name,
                counts.messages_in,
                counts.messages_lost,
            )
        )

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
            extra={"final_mode": port.tel.mode_name, **port.result_extra()},
        )
