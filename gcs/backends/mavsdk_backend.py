"""`gcs fly --backend mavsdk`: the same flight through the `mavsdk` package (PX4 only).

MAVSDK owns the protocol here (Action, Telemetry, Offboard, Param plugins); we own the socket
through a `raw://` connection, so every byte in and out still reaches the flight log.

The phases are the pymavlink backend's: MAVSDK telemetry (odometry, flight mode, armed, landed
state) and our bridge's view of HEARTBEAT / STATUSTEXT become `gcs.supervisor` events, its
actions become MAVSDK calls (the non-blocking `*_async` ones, so the loop keeps its rate), and
the abort checks are `gcs.flight_checks`' — stale state or heartbeat, geofence, tracking error,
Ctrl-C, a pilot's mode change (never fought), a disarm by the vehicle.

Limits of this path, by MAVSDK's design (documented in docs/guide_px4_sitl.md):
- the Offboard attitude setpoint is Euler angles in degrees + normalised thrust: no body-rate
  feed-forward (smc2's omega_ff is dropped) and a conversion through Euler angles;
- MAVSDK re-sends the last setpoint at 20 Hz from its own thread, so a stalled loop is hidden
  from PX4's offboard-loss failsafe (we still stop on stale telemetry ourselves), and "stop
  streaming" is only complete once MAVSDK stops too: `Offboard.stop()` (our HOLD: it switches
  PX4 to HOLD, then stops), or by itself when PX4's heartbeat leaves OFFBOARD (LAND, the pilot);
- no TIMESYNC mapping is exposed: the trajectory is timed by ODOMETRY's vehicle timestamps and
  latency is taken from the age of the newest sample;
- torque-level laws (smc4) are not offered (MAVSDK's actuator-control offboard is not ours).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from gcs.autopilot import Mode, Px4Facts, ThrustMap
from gcs.errors import UserError
from gcs.flight import (
    EXIT_ABORTED,
    EXIT_OK,
    EXIT_REFUSED,
    HANDOVER_TIMEOUT_S,
    HOLD_SETTLE_S,
    LAND_TIMEOUT_S,
    MODE_TIMEOUT_S,
    PRESTREAM_S,
    TAKEOFF_TIMEOUT_S,
    TRACK_SETTLE_S,
    FlightResult,
    Geofence,
    extrapolate,
    shift_reference,
    takeoff_done,
)
from gcs.flight_checks import (
    REFUSALS,
    percentile_or_nan,
    pilot_took_over,
    require_feasible,
    send_rate_hz,
    state_abort,
)
from gcs.flightlog import ControllerStepRecord, FlightLogWriter
from gcs.interrupts import InterruptCounter
from gcs.link import LinkError, PymavlinkTransport
from gcs.link.codec import validate_attitude_target
from gcs.supervisor import (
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
from gcs.types import AttitudeThrustSetpoint, VehicleState
from trajectories import FlatOutput
from trajectories.rotations import euler_from_quat, quat_rotate

HEARTBEAT_TIMEOUT_S = 3.0  # as FlightConfig.heartbeat_timeout_s
PREFLIGHT_TIMEOUT_S = 10.0
ARM_TIMEOUT_S = 5.0
MAV_TYPE_GCS = 6
# phases in which the vehicle disarming by itself is an event (as in FlightRunner._observe)
_DISARM_WATCHED = frozenset(
    {Phase.TAKEOFF, Phase.PRESTREAM, Phase.OFFBOARD, Phase.TRACK, Phase.HOLD, Phase.LAND,
     Phase.DISARM}
)  # fmt: skip

# MAVSDK Telemetry.FlightMode names -> the modes the supervisor reasons about
_MODES = {
    "OFFBOARD": Mode.OFFBOARD,
    "HOLD": Mode.HOLD,
    "LAND": Mode.LAND,
    "TAKEOFF": Mode.TAKEOFF,
    "RETURN_TO_LAUNCH": Mode.RTL,
    "MANUAL": Mode.MANUAL,
    "ALTCTL": Mode.MANUAL,
    "POSCTL": Mode.MANUAL,
    "ACRO": Mode.MANUAL,
    "STABILIZED": Mode.MANUAL,
    "RATTITUDE": Mode.MANUAL,
}


def mode_from_mavsdk(name: str) -> Mode:
    """A MAVSDK flight-mode name (`FlightMode.X.name`) as the supervisor's Mode."""
    return _MODES.get(name, Mode.OTHER)


def mavsdk_url_ok(url: str) -> str:
    """The pymavlink URL for our own socket (MAVSDK gets the bytes over raw://)."""
    if url.split(":", 1)[0] not in ("udpin", "udpout", "tcp", "udp"):
        raise UserError(f"--backend mavsdk: {url!r}: use a udpin:, udpout: or tcp: URL")
    return url


class _Bridge:
    """Moves bytes between our transport and MAVSDK's raw connection, logging both ways; it
    also notes the vehicle's heartbeats and STATUSTEXTs (link health, failsafes)."""

    def __init__(self, transport: PymavlinkTransport, log: FlightLogWriter) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink2

        self.transport = transport
        self.log = log
        self._in = mavlink2.MAVLink(None)
        self._in.robust_parsing = True
        self._out = mavlink2.MAVLink(None)
        self._out.robust_parsing = True
        self._stop = threading.Event()
        self.mavsdk: Any = None
        self.received = 0
        self.sent = 0
        self.last_heartbeat_s = -math.inf  # monotonic
        self.statustexts: list[str] = []
        self.failsafes: list[str] = []
        self._thread = threading.Thread(target=self._read, name="mavsdk-bridge", daemon=True)

    def start(self, mavsdk: Any) -> None:
        self.mavsdk = mavsdk
        mavsdk.subscribe_raw_bytes_to_be_sent(self._write)
        self._thread.start()

    def _write(self, data: bytes) -> None:
        data = bytes(data)
        try:
            self.transport.write(data)
        except LinkError:
            return
        t = time.monotonic_ns()
        for msg in self._out.parse_buffer(data) or []:
            if msg.get_type() != "BAD_DATA":
                self.sent += 1
                self.log.mavlink("out", t, bytes(msg.get_msgbuf()), msg)

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.transport.read(0.02)
            except LinkError:
                return
            if not data:
                continue
            self.mavsdk.pass_received_raw_bytes(data)
            t = time.monotonic_ns()
            for msg in self._in.parse_buffer(data) or []:
                kind = msg.get_type()
                if kind == "BAD_DATA":
                    continue
                self.received += 1
                self.log.mavlink("in", t, bytes(msg.get_msgbuf()), msg)
                if kind == "HEARTBEAT" and int(msg.type) != MAV_TYPE_GCS:
                    self.last_heartbeat_s = t / 1e9
                elif kind == "STATUSTEXT":
                    self._text(t, str(msg.text).rstrip("\0"), int(msg.severity))

    def _text(self, t_ns: int, text: str, severity: int) -> None:
        level: Literal["error", "warning", "info"] = (
            "error" if severity <= 3 else "warning" if severity <= 4 else "info"
        )
        self.statustexts.append(text)
        if "failsafe" in text.lower():
            self.failsafes.append(text)
        self.log.event(t_ns, level, f"vehicle: {text}")

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(1.0)


class _Telemetry:
    """The newest MAVSDK telemetry, written by MAVSDK's callback threads, read by the loop."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._odo: Any = None
        self._odo_local_s = 0.0
        self.mode = Mode.OTHER
        self.mode_name = "?"
        self.armed = False
        self.landed_state = "UNKNOWN"

    def subscribe(self, telemetry: Any, rate_hz: float) -> None:
        telemetry.set_rate_odometry(rate_hz)
        telemetry.subscribe_odometry(self._on_odometry)
        telemetry.subscribe_flight_mode(self._on_mode)
        telemetry.subscribe_armed(self._on_armed)
        telemetry.subscribe_landed_state(self._on_landed)

    def _on_odometry(self, odo: Any, _ud: Any = None) -> None:
        with self._lock:
            if self._odo is None or odo.time_usec > self._odo.time_usec:
                self._odo, self._odo_local_s = odo, time.monotonic()

    def _on_mode(self, mode: Any, _ud: Any = None) -> None:
        self.mode_name = str(getattr(mode, "name", mode))
        self.mode = mode_from_mavsdk(self.mode_name)

    def _on_armed(self, armed: Any, _ud: Any = None) -> None:
        self.armed = bool(armed)

    def _on_landed(self, landed: Any, _ud: Any = None) -> None:
        self.landed_state = str(getattr(landed, "name", landed))

    def state(self) -> tuple[VehicleState | None, float]:
        """The newest state (NED, FRD rates) and its age on our clock (inf before any)."""
        with self._lock:
            odo, t_local = self._odo, self._odo_local_s
        if odo is None:
            return None, math.inf
        q = np.array([odo.q.w, odo.q.x, odo.q.y, odo.q.z], dtype=float)
        norm = float(np.linalg.norm(q))
        if not math.isfinite(norm) or abs(norm - 1.0) > 0.01:
            return None, math.inf
        q = q / norm
        vb = odo.velocity_body
        pb = odo.position_body
        w = odo.angular_velocity_body
        st = VehicleState(
            t_s=odo.time_usec * 1e-6,
            pos_ned_m=np.array([pb.x_m, pb.y_m, pb.z_m], dtype=float),
            vel_ned_m_s=quat_rotate(q, np.array([vb.x_m_s, vb.y_m_s, vb.z_m_s], dtype=float)),
            q_ned_frd=q,
            omega_frd_rad_s=np.array([w.roll_rad_s, w.pitch_rad_s, w.yaw_rad_s], dtype=float),
        )
        return st, time.monotonic() - t_local


@dataclass
class _Pending:
    """A MAVSDK request in flight; `result` is set by MAVSDK's callback thread."""

    label: str
    result: str | None = None

    @property
    def failed(self) -> bool:
        return self.result is not None and self.result != "SUCCESS"


class _MavsdkFlight:
    """One flight through MAVSDK, driven by the pure supervisor (as FlightRunner does)."""

    def __init__(
        self,
        law: Any,
        mission: Any,
        args: argparse.Namespace,
        log: FlightLogWriter,
        bridge: _Bridge,
        geofence: Geofence | None,
    ) -> None:
        self.law = law
        self.mission = mission
        self.args = args
        self.log = log
        self.bridge = bridge
        self.geofence = geofence
        self.period_s = 1.0 / float(args.rate)
        self.tel = _Telemetry()
        self.sup = SupervisorState()
        self.action: Any = None
        self.offboard: Any = None
        self.thrust_map: ThrustMap | None = None
        self.pending: _Pending | None = None
        self.law_state: Any = law.initial_state()
        self.started_wall = time.monotonic()
        self.phase_wall0 = self.started_wall
        self.phase_log: list[dict[str, Any]] = []
        self.home_ned_m = np.zeros(3)
        self.origin_ned_m = np.zeros(3)
        self.hold_ref: FlatOutput | None = None
        self.track_t0_s = 0.0
        self.setpoints_sent = False
        self.handover_mode: Mode | None = None
        self._mode_ok_since: float | None = None
        self._takeoff_mode_seen = False
        self._interrupts = InterruptCounter()
        self.pos_errs: list[float] = []
        self.send_wall_ns: list[int] = []
        self.compute_s: list[float] = []
        self.latencies_s: list[float] = []
        self.deadline_misses = 0

    # ------------------------------------------------------------------ plumbing
    def event(self, level: Literal["debug", "info", "warning", "error"], text: str) -> None:
        self.log.event(time.monotonic_ns(), level, text)

    def vehicle_now_s(self) -> float:
        """The vehicle clock now: the newest odometry stamp plus its age (no TIMESYNC)."""
        st, age = self.tel.state()
        return 0.0 if st is None else st.t_s + age

    def feed(self, event: Event) -> None:
        """Give the supervisor an event and perform the actions it decides."""
        old = self.sup.phase
        self.sup, actions = transition(self.sup, event)
        if self.sup.phase is not old:
            self.phase_log.append(
                {
                    "phase": self.sup.phase.value,
                    "t_vehicle_s": round(self.vehicle_now_s(), 4),
                    "t_wall_s": round(time.monotonic() - self.started_wall, 4),
                }
            )
            self.phase_wall0 = time.monotonic()
            self._mode_ok_since = None
            self.log.phase(time.monotonic_ns(), self.sup.phase.value)
            if isinstance(event, Abort):
                self.event("error", f"abort: {event.reason.value} {event.detail}".strip())
            else:
                self.event("info", f"phase {self.sup.phase.value}")
        for action in actions:
            self._perform(action)

    def _request(self, label: str, start: Callable[[Callable[[Any, Any], None]], None]) -> None:
        """Start a MAVSDK `*_async` request; its result lands in self.pending."""
        pending = _Pending(label)
        self.pending = pending

        def done(result: Any, _ud: Any = None) -> None:
            pending.result = str(getattr(result, "name", result))

        try:
            start(done)
        except Exception as exc:  # MAVSDK raises its own errors: report them as a failure
            pending.result = f"{type(exc).__name__}: {exc}"

    def _perform(self, action: Action) -> None:
        act, off = self.action, self.offboard
        if action is Action.COMMAND_ARM:
            self._request("arm", act.arm_async)
        elif action is Action.COMMAND_TAKEOFF:
            st, _ = self.tel.state()
            if st is not None:
                self.home_ned_m = st.pos_ned_m.copy()
            alt = float(self.mission.takeoff_altitude_m)
            if alt > 0.0:
                try:
                    act.set_takeoff_altitude(alt)
                except Exception as exc:
                    self.event("warning", f"set_takeoff_altitude({alt:g}): {exc}")
                self._request("takeoff", act.takeoff_async)
            # altitude 0: the trajectory itself lifts off (the paper scenario)
        elif action is Action.START_STREAMING:
            self.law_state = self.law.initial_state()
            st, _ = self.tel.state()
            assert st is not None
            traj = self.mission.trajectory
            start = traj.sample(traj.t0_s)
            if self.mission.origin == "takeoff":
                self.origin_ned_m = st.pos_ned_m - start.pos_ned_m
            self.hold_ref = shift_reference(start, self.origin_ned_m, 0.0, 0.0)
            ts = np.linspace(traj.t0_s, traj.t0_s + traj.duration_s, 200)
            pts = traj.sample_many(ts).pos_ned_m + self.origin_ned_m
            self.log.planned_path(time.monotonic_ns(), pts)
        elif action is Action.COMMAND_OFFBOARD:
            self._request("offboard start", off.start_async)
        elif action is Action.START_TRACK:
            self.track_t0_s = self.vehicle_now_s()
        elif action is Action.STOP_STREAMING:
            pass  # the loop stops calling set_attitude (self.sup.streaming); see the docstring
        elif action is Action.COMMAND_HOLD:
            self._command_mode(Mode.HOLD)
        elif action is Action.COMMAND_LAND:
            self._command_mode(Mode.LAND)
        elif action is Action.COMMAND_DISARM and self.tel.armed:
            self._request("disarm", act.disarm_async)  # MAVSDK's disarm is never forced

    def _command_mode(self, mode: Mode) -> None:
        self.handover_mode = mode
        if mode is Mode.LAND:
            self._request("land", self.action.land_async)
        elif self.setpoints_sent:
            # HOLD, and MAVSDK stops re-sending our last setpoint once PX4 accepted it
            self._request("offboard stop (hold)", self.offboard.stop_async)
        else:
            self._request("hold", self.action.hold_async)

    # ------------------------------------------------------------------ observations -> events
    def on_ground(self) -> bool:
        """MAVSDK's landed state says on ground (or, without one, within 10 cm of home, still)."""
        if self.tel.landed_state != "UNKNOWN":
            return self.tel.landed_state == "ON_GROUND"
        st, _ = self.tel.state()
        if st is None:
            return False
        height = float(self.home_ned_m[2] - st.pos_ned_m[2])
        return height < 0.1 and float(np.linalg.norm(st.vel_ned_m_s)) < 0.1

    def observe(self) -> None:
        """The same checks, in the same order, as FlightRunner._observe."""
        phase = self.sup.phase
        now = time.monotonic()
        in_phase_s = now - self.phase_wall0
        st, age = self.tel.state()
        hb_age = now - self.bridge.last_heartbeat_s
        if hb_age > HEARTBEAT_TIMEOUT_S and phase is not Phase.CONNECT:
            self.feed(Abort(AbortReason.STALE_TELEMETRY, f"no heartbeat for {hb_age:.1f} s"))
            return
        if st is not None:
            fence = self.geofence
            breach = (
                None
                if fence is None
                else lambda: fence.breached(st.pos_ned_m, self.origin_ned_m, self.home_ned_m)
            )
            abort = state_abort(phase, age, float(self.args.stale_after), breach)
            if abort is not None:
                self.feed(abort)
                return
        if (
            self.sup.armed
            and not self.tel.armed
            and phase in _DISARM_WATCHED
            and not (phase is Phase.TAKEOFF and in_phase_s < 0.5)  # the heartbeat may lag
        ):
            self.feed(Disarmed(on_ground=self.on_ground()))
            return
        if pilot_took_over(phase, self.tel.mode, in_phase_s):
            self.feed(Abort(AbortReason.PILOT_MODE_CHANGE, f"mode {self.tel.mode_name}"))
            return
        self._progress(phase, in_phase_s, st)

    def _progress(self, phase: Phase, in_phase_s: float, st: VehicleState | None) -> None:
        cmd = self.pending
        if phase is Phase.PREFLIGHT:
            if st is not None:
                require_feasible(getattr(self.mission, "feasibility", None), self._vehicle_name())
                self.feed(PreflightPassed())
            elif in_phase_s > PREFLIGHT_TIMEOUT_S:
                self.feed(Abort(AbortReason.PREFLIGHT_FAILED, "no odometry from the vehicle"))
        elif phase is Phase.ARM:
            if cmd is not None and cmd.failed:
                why = self.bridge.statustexts[-1] if self.bridge.statustexts else cmd.result
                self.feed(Abort(AbortReason.ARM_REFUSED, why or ""))
            elif self.tel.armed:
                if st is not None:
                    self.home_ned_m = st.pos_ned_m.copy()
                self.feed(Armed())
            elif in_phase_s > ARM_TIMEOUT_S:
                self.feed(Abort(AbortReason.ARM_REFUSED, "vehicle did not arm"))
        elif phase is Phase.TAKEOFF:
            if cmd is not None and cmd.label == "takeoff" and cmd.failed:
                self.feed(Abort(AbortReason.TAKEOFF_FAILED, f"takeoff {cmd.result}"))
            elif st is not None:
                if self.tel.mode is Mode.TAKEOFF:
                    self._takeoff_mode_seen = True
                height = float(self.home_ned_m[2] - st.pos_ned_m[2])
                if self._takeoff_done(height, float(np.linalg.norm(st.vel_ned_m_s))):
                    self.feed(TakeoffReached())
                elif in_phase_s > TAKEOFF_TIMEOUT_S:
                    self.feed(Abort(AbortReason.TAKEOFF_FAILED, f"at {height:.2f} m after 30 s"))
        elif phase is Phase.PRESTREAM:
            if in_phase_s >= PRESTREAM_S:
                self.feed(PrestreamElapsed())
        elif phase is Phase.OFFBOARD:
            if self.tel.mode is Mode.OFFBOARD:
                self.feed(OffboardConfirmed())
            elif cmd is not None and cmd.failed:
                self.feed(Abort(AbortReason.OFFBOARD_REJECTED, cmd.result or ""))
            elif in_phase_s > MODE_TIMEOUT_S:
                self.feed(Abort(AbortReason.OFFBOARD_REJECTED, "mode not confirmed"))
        elif phase is Phase.TRACK:
            duration = self.mission.trajectory.duration_s
            if self.vehicle_now_s() - self.track_t0_s >= duration + TRACK_SETTLE_S:
                self.feed(TrajectoryFinished())
        elif phase is Phase.HOLD:
            # instead of a fixed pause: HOLD confirmed by PX4 (or down and disarmed) for a while
            if self.tel.mode is Mode.HOLD or (self.on_ground() and not self.tel.armed):
                now = time.monotonic()
                if self._mode_ok_since is None:
                    self._mode_ok_since = now
                if now - self._mode_ok_since >= HOLD_SETTLE_S:
                    self.feed(HoldSettled())
            elif in_phase_s > MODE_TIMEOUT_S:
                self.feed(HoldSettled())  # no hold confirmation: land anyway
        elif phase is Phase.LAND:
            if self.on_ground():
                self.feed(Landed())
            elif in_phase_s > LAND_TIMEOUT_S:
                self.feed(Abort(AbortReason.TAKEOFF_FAILED, "landing not detected in 60 s"))
        elif phase is Phase.DISARM:
            if not self.tel.armed:
                self.feed(Disarmed())
            elif cmd is not None and cmd.label == "disarm" and cmd.failed:
                self._request("disarm", self.action.disarm_async)

    def _vehicle_name(self) -> str:
        return str(self.mission.vehicle_model.name)

    def _takeoff_done(self, height_m: float, speed_m_s: float) -> bool:
        return takeoff_done(
            float(self.mission.takeoff_altitude_m),
            height_m,
            speed_m_s,
            px4=True,  # this backend flies PX4 only
            mode=self.tel.mode,
            takeoff_mode_seen=self._takeoff_mode_seen,
        )

    # ------------------------------------------------------------------ control
    def control_step(self) -> None:
        st, age = self.tel.state()
        if st is None:
            return
        assert self.thrust_map is not None and self.hold_ref is not None
        c0 = time.perf_counter()
        now_s = st.t_s + age
        self.latencies_s.append(age)
        est = replace(extrapolate(st, now_s), t_s=now_s)
        traj = self.mission.trajectory
        if self.sup.tracking:
            t = traj.t0_s + min(now_s - self.track_t0_s, traj.duration_s)
            ref = shift_reference(traj.sample(t), self.origin_ned_m, 0.0, now_s)
        else:
            ref = replace(self.hold_ref, t_s=now_s)
        try:
            step = self.law.step(self.law_state, est, ref)
            sp = step.setpoint
            assert isinstance(sp, AttitudeThrustSetpoint)
            thrust = min(max(self.thrust_map.norm_from_force(sp.thrust_n), 0.0), 1.0)
            validate_attitude_target(sp.q_ned_frd, None, thrust)
        except (ValueError, FloatingPointError) as exc:  # SetpointError is a ValueError
            self.feed(Abort(AbortReason.INTERNAL_ERROR, f"{self.law.name}: {exc}"))
            return
        from mavsdk.plugins.offboard import Attitude

        roll, pitch, yaw = (math.degrees(a) for a in euler_from_quat(sp.q_ned_frd))
        self.offboard.set_attitude(Attitude(roll, pitch, yaw, thrust))
        self.setpoints_sent = True
        compute = time.perf_counter() - c0
        t_ns = time.monotonic_ns()
        self.law_state = step.law_state
        self.compute_s.append(compute)
        if self.sup.tracking:
            t_m = traj.t0_s + min(max(st.t_s - self.track_t0_s, 0.0), traj.duration_s)
            err = float(np.linalg.norm(st.pos_ned_m - (traj.sample(t_m).pos_ned_m
                                                       + self.origin_ned_m)))  # fmt: skip
            self.pos_errs.append(err)
            self.send_wall_ns.append(t_ns)
            if err > float(self.args.max_error):
                self.feed(Abort(AbortReason.TRACKING_ERROR, f"{err:.2f} m"))
        self.log.controller_step(
            t_ns,
            ControllerStepRecord(
                t_vehicle_s=now_s,
                law=self.law.name,
                phase=self.sup.phase.value,
                state=est,
                reference=ref,
                raw_setpoint=step.raw_setpoint,
                setpoint=sp,
                diagnostics=step.diagnostics,
                deadline_lateness_s=0.0,
                compute_time_s=compute,
            ),
        )
        self.log.vehicle_pose(t_ns, st.pos_ned_m, st.q_ned_frd)
        self.log.reference_point(t_ns, ref.pos_ned_m)

    # ------------------------------------------------------------------ the loop
    def run(self) -> FlightResult:
        try:
            with self._interrupts:
                return self._run()
        except BaseException as exc:
            # whatever went wrong, never leave the vehicle without a controller
            if self.action is not None and (self.sup.airborne or self.sup.streaming):
                self.feed(Abort(AbortReason.INTERNAL_ERROR, f"{type(exc).__name__}: {exc}"))
                try:
                    self.handover()
                except Exception as handover_exc:  # pragma: no cover - best effort
                    self.event("error", f"handover failed: {handover_exc}")
            raise

    def _run(self) -> FlightResult:
        t_next = time.monotonic()
        while not self._finished():
            if self._interrupts.count and self.sup.abort_reason is None:
                self.feed(Abort(AbortReason.USER_INTERRUPT, "Ctrl-C"))
                if self._finished():
                    break
            t_next += self.period_s
            delay = t_next - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif -delay > self.period_s:
                self.deadline_misses += 1
                t_next += (-delay // self.period_s) * self.period_s  # skip, do not burst
            self.observe()
            if self._finished():
                break
            if self.sup.streaming:
                self.control_step()
        self.handover()
        return self.result()

    def _finished(self) -> bool:
        return self.sup.terminal

    def handover(self) -> None:
        """After an abort that commanded HOLD/LAND: wait until PX4's flight mode confirms
        the autopilot took over, re-asking once a request fails."""
        want = self.handover_mode
        if want is None or self.sup.completed:
            return
        deadline = time.monotonic() + HANDOVER_TIMEOUT_S * 1.5
        while time.monotonic() < deadline:
            if self.tel.mode is want or self.tel.mode is Mode.LAND:
                self.event("info", f"vehicle in {self.tel.mode_name}")
                return
            if self.pending is not None and self.pending.failed:
                self.event("warning", f"{self.pending.label}: {self.pending.result}; again")
                if want is Mode.HOLD:
                    self._request("hold", self.action.hold_async)
                else:
                    self._request("land", self.action.land_async)
            time.sleep(0.02)
        self.event("error", f"autopilot did not confirm {want.value}: now {self.tel.mode_name}")

    def result(self) -> FlightResult:
        errs = np.asarray(self.pos_errs, dtype=float)
        wall_ms = np.diff(np.asarray(self.send_wall_ns, dtype=float)) / 1e6
        jitter = np.abs(wall_ms - self.period_s * 1e3)
        rate = send_rate_hz(self.send_wall_ns)
        completed = self.sup.completed
        reason = self.sup.abort_reason
        return FlightResult(
            completed=completed,
            exit_code=EXIT_OK
            if completed
            else (EXIT_REFUSED if reason in REFUSALS else EXIT_ABORTED),
            abort_reason=reason.value if reason is not None else "",
            abort_detail=self.sup.abort_detail,
            autopilot="px4",
            law=self.law.name,
            phases=self.phase_log,
            rms_pos_err_m=float(np.sqrt(np.mean(errs**2))) if errs.size else math.nan,
            max_pos_err_m=float(errs.max()) if errs.size else math.nan,
            setpoint_rate_hz=rate,
            wall_setpoint_rate_hz=rate,
            send_jitter_p50_ms=percentile_or_nan(jitter, 50),
            send_jitter_p99_ms=percentile_or_nan(jitter, 99),
            deadline_misses=self.deadline_misses,
            compute_time_p99_ms=percentile_or_nan(self.compute_s, 99) * 1e3,
            latency_ms=float(np.median(self.latencies_s) * 1e3) if self.latencies_s else 0.0,
            track_steps=len(self.pos_errs),
            messages_in=self.bridge.received,
            messages_out=self.bridge.sent,
            messages_lost=0,
            failsafes=self.bridge.failsafes,
            statustexts=self.bridge.statustexts[-20:],
            log="",
            lockstep=False,
            wall_time_s=time.monotonic() - self.started_wall,
            extra={"backend": "mavsdk", "final_mode": self.tel.mode_name},
        )


def fly_mavsdk(
    url: str, law: Any, mission: Any, args: argparse.Namespace, log: FlightLogWriter
) -> FlightResult:
    """Fly `mission` with `law` through MAVSDK; returns the same summary as the pymavlink path."""
    if law.output_kind != "attitude":
        raise UserError(f"--backend mavsdk flies attitude laws only; {law.name} sends torques")
    if args.autopilot == "ardupilot":
        raise UserError("--backend mavsdk supports PX4 only (its offboard plugin is PX4's)")
    from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe
    from mavsdk.plugins.action import Action as MavsdkAction
    from mavsdk.plugins.offboard import Offboard
    from mavsdk.plugins.param import Param
    from mavsdk.plugins.telemetry import Telemetry

    from gcs.commands.fly import geofence_for

    def mavsdk_log(level: Any, message: str, file: Any, line: int) -> bool:
        if int(level) >= 2:  # warnings and errors go to the flight log, the rest is dropped
            log.event(time.monotonic_ns(), "warning", f"mavsdk: {message}")
        return True  # suppress MAVSDK's own console output

    log_subscribe(mavsdk_log)
    transport = PymavlinkTransport(mavsdk_url_ok(url))
    bridge = _Bridge(transport, log)
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    fence = geofence_for(mission, args.fence_radius, args.fence_height)
    flight = _MavsdkFlight(law, mission, args, log, bridge, fence)
    try:
        sdk.add_any_connection("raw://")
        bridge.start(sdk)
        # udpout peers learn our address from the first packet: MAVSDK's own heartbeat does it
        system = sdk.first_autopilot(args.connect_timeout)
        if system is None:
            raise LinkError(f"no vehicle heartbeat within {args.connect_timeout:g} s")
        telemetry = Telemetry(system)
        flight.action, flight.offboard = MavsdkAction(system), Offboard(system)
        flight.feed(Connected("px4"))
        params: dict[str, float] = {}
        pp = Param(system)
        for name in ("MPC_THR_HOVER", "THR_MDL_FAC", "COM_OF_LOSS_T"):
            try:
                params[name] = float(pp.get_param_float(name))
            except Exception as exc:  # MAVSDK raises ParamError
                log.event(time.monotonic_ns(), "warning", f"param {name}: {exc}")
        log.metadata("autopilot", {"kind": "px4", "backend": "mavsdk"})
        log.metadata("autopilot_params", {k: repr(v) for k, v in params.items()})
        # PX4's mixer inverts THR_MDL_FAC itself: linear around MPC_THR_HOVER unless asked;
        # an unreadable MPC_THR_HOVER without --hover-thrust is refused (no guessed hover)
        facts = Px4Facts(invert_thr_mdl_fac=args.invert_thr_mdl_fac)
        flight.thrust_map = facts.thrust_map(
            params, mission.vehicle_model.hover_thrust_n, getattr(args, "hover_thrust", None)
        )
        flight.tel.subscribe(telemetry, float(args.rate))
        return flight.run()
    finally:
        bridge.stop()
        transport.close()
        with contextlib.suppress(Exception):  # teardown best effort
            sdk.destroy()
