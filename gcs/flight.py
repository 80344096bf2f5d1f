"""The offboard flight loop over MAVLink (the pymavlink backend of `gcs fly`).

One thread, one loop: every iteration waits for its tick (an absolute deadline at `rate_hz` in
real time; in lockstep, the telemetry of the vehicle period the previous message advanced),
feeds observations to the pure supervisor, performs its actions, computes the control law on
the latency-extrapolated state and sends the setpoint — so a stalled loop stops both the
setpoints and the 1 Hz GCS heartbeat, and the autopilot's own failsafes see it.

Times: the trajectory is timed by the vehicle's clock (telemetry stamps, TIMESYNC-mapped), never
by the wall clock, so a SITL running slower than real time still flies the planned path.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal, TextIO

import numpy as np

from gcs.autopilot import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_TAKEOFF,
    MAV_PARAM_TYPE_INT32,
    AutopilotFacts,
    AutopilotKind,
    Mode,
    ThrustMap,
    guid_options_with_thrust,
    is_armed,
)
from gcs.errors import UserError
from gcs.flight_checks import REFUSALS as _REFUSALS
from gcs.flight_checks import percentile_or_nan as _p
from gcs.flight_checks import pilot_took_over, require_feasible
from gcs.flight_checks import send_rate_hz as _rate
from gcs.flightlog import ControllerStepRecord, FlightLogWriter
from gcs.interrupts import InterruptCounter
from gcs.laws.base import ControlLaw, LawStep
from gcs.link import LockstepClock, MavlinkLink, SetpointError
from gcs.link.codec import encode_actuator_control_target, encode_attitude_target
from gcs.link.connection import MAV_RESULT_ACCEPTED, MAV_RESULT_IN_PROGRESS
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
from gcs.types import AttitudeThrustSetpoint, TorqueThrustSetpoint, VehicleState
from gcs.vehicle_model import ControllerModel
from trajectories import FlatOutput
from trajectories.rotations import quat_integrate, quat_rotate

MSG_ODOMETRY = 331
MSG_LOCAL_POSITION_NED = 32
MSG_ATTITUDE_QUATERNION = 31
MSG_EXTENDED_SYS_STATE = 245
MSG_HEARTBEAT = 0
MSG_AUTOPILOT_VERSION = 148
MSG_GLOBAL_POSITION_INT = 33
MSG_SYSTEM_TIME = 2  # lockstep: the vehicle's end-of-period marker (gcs.link.connection)
# Lockstep: default streams the flight never reads (PX4 sends them unasked). Each costs a
# pack on the vehicle and a parse, a dispatch and two log records here per message, for
# nothing, so a lockstep flight switches them off (interval -1). Real time keeps the defaults;
# the fallback state pair (LOCAL_POSITION_NED + ATTITUDE_QUATERNION) keeps its default rates.
UNUSED_STREAMS = {
    30: "ATTITUDE",
    105: "HIGHRES_IMU",
    83: "ATTITUDE_TARGET",
    1: "SYS_STATUS",
    24: "GPS_RAW_INT",
    242: "HOME_POSITION",
}
MAV_LANDED_STATE_ON_GROUND = 1
MAV_FRAME_BODY_FRD = 12
MAV_FRAME_BODY_NED = 8
EMULATOR_VENDOR_ID = 0xF1A7  # sitl_plant's AUTOPILOT_VERSION.vendor_id: the only emulator marker

EXIT_OK = 0
EXIT_ABORTED = 1  # the flight started and was aborted (vehicle handed to HOLD/LAND or pilot)
EXIT_BAD_INPUT = 2  # bad input or refused by our preflight (UserError)
EXIT_LINK = 3  # link failure: unreachable endpoint, no heartbeat, no answers
EXIT_REFUSED = 4  # the vehicle refused: arming, takeoff or the offboard mode

PRESTREAM_S = 1.2  # PX4 wants > 2 Hz for > 1 s before OFFBOARD
HOLD_SETTLE_S = 1.0
TRACK_SETTLE_S = 0.5  # hover at the end point before handing over
TAKEOFF_TIMEOUT_S = 30.0
TAKEOFF_MIN_TOLERANCE_M = 0.2  # a real vehicle's altitude hold wanders by about 0.1 m
TAKEOFF_REL_TOLERANCE = 0.1
TAKEOFF_STILL_M_S = 0.2  # nearly still: a real estimator hovering shows ~0.1 m/s of noise
LAND_TIMEOUT_S = 60.0
MODE_TIMEOUT_S = 3.0
HANDOVER_TIMEOUT_S = 3.0
MAX_EXTRAPOLATION_S = 0.2


@dataclass(frozen=True)
class Geofence:
    """A cylinder around the mission origin: horizontal radius and height above home (m)."""

    radius_m: float
    max_height_m: float

    def breached(self, pos_ned_m: np.ndarray[Any, Any], origin_ned_m: np.ndarray[Any, Any],
                 home_ned_m: np.ndarray[Any, Any]) -> str:  # fmt: skip
        p, o = pos_ned_m.tolist(), origin_ned_m.tolist()  # plain floats: called every step
        d = math.hypot(p[0] - o[0], p[1] - o[1])
        h = float(home_ned_m[2]) - p[2]
        if d > self.radius_m:
            return f"{d:.1f} m from the mission origin (fence {self.radius_m:.1f} m)"
        if h > self.max_height_m:
            return f"{h:.1f} m above home (fence {self.max_height_m:.1f} m)"
        return ""


@dataclass(frozen=True)
class FlightConfig:
    """Everything the loop needs besides the link, the law and the log."""

    rate_hz: float
    lockstep: bool
    trajectory: Any  # trajectories.Trajectory
    origin: str  # "takeoff" | "absolute"
    takeoff_altitude_m: float
    autopilot: str  # "auto" | "px4" | "ardupilot"
    feasibility: Callable[[], Any] | None = None  # -> trajectories FeasibilityReport
    allow_set_guid_options: bool = False
    allow_torque_control: bool = False
    max_pos_err_m: float = 1.0
    stale_after_s: float = 0.5
    geofence: Geofence | None = None
    heartbeat_timeout_s: float = 3.0
    invert_thr_mdl_fac: bool = False
    hover_thrust_norm: float | None = None  # --hover-thrust: only if the parameter is unreadable
    status: bool = True


@dataclass
class FlightResult:
    """The summary `gcs fly` prints (and --json dumps)."""

    completed: bool
    exit_code: int
    abort_reason: str
    abort_detail: str
    autopilot: str
    law: str
    phases: list[dict[str, Any]]
    rms_pos_err_m: float
    max_pos_err_m: float
    setpoint_rate_hz: float
    wall_setpoint_rate_hz: float
    send_jitter_p50_ms: float
    send_jitter_p99_ms: float
    deadline_misses: int
    compute_time_p99_ms: float
    latency_ms: float
    track_steps: int
    messages_in: int
    messages_out: int
    messages_lost: int
    failsafes: list[str]
    statustexts: list[str]
    log: str
    lockstep: bool
    wall_time_s: float
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        d = {k: v for k, v in self.__dict__.items() if k != "extra"}
        d.update(self.extra)
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d


class TelemetryTracker:
    """Vehicle state and status from incoming messages (ODOMETRY, or LOCAL_POSITION_NED +
    ATTITUDE_QUATERNION; HEARTBEAT; EXTENDED_SYS_STATE; STATUSTEXT)."""

    def __init__(self, link: MavlinkLink, facts: AutopilotFacts | None) -> None:
        self.link = link
        self.facts = facts
        self.state: VehicleState | None = None
        self.state_local_ns = 0
        self.source = ""
        self.updates = 0
        self._lpn: Any = None
        self._att: Any = None
        self.mode = Mode.OTHER
        self.mode_name = "?"
        self.armed = False
        self.landed_state = 0
        self.statustexts: list[str] = []
        self.amsl_m: float | None = None
        self.on_text: Callable[[str, int], None] | None = None
        link.handlers.append(self.handle)

    def handle(self, msg: Any) -> None:
        t = msg.get_type()
        if t == "ODOMETRY":
            self._odometry(msg)
        elif t == "LOCAL_POSITION_NED":
            self._lpn = msg
            if self.source != "ODOMETRY":
                self._combine()
        elif t == "ATTITUDE_QUATERNION":
            self._att = msg
        elif t == "HEARTBEAT" and msg.get_srcComponent() == self.link.target_component:
            self.armed = is_armed(int(msg.base_mode))
            if self.facts is not None:
                self.mode, self.mode_name = self.facts.decode_mode(int(msg.custom_mode))
        elif t == "EXTENDED_SYS_STATE":
            self.landed_state = int(msg.landed_state)
        elif t == "STATUSTEXT":
            text = str(msg.text).rstrip("\0")
            self.statustexts.append(text)
            if self.on_text is not None:
                self.on_text(text, int(msg.severity))
        elif t == "GLOBAL_POSITION_INT":
            self.amsl_m = msg.alt / 1000.0

    def _set(self, state: VehicleState, source: str) -> None:
        if self.state is not None and state.t_s <= self.state.t_s:
            return  # duplicate or reordered: keep the newest
        self.state = state
        self.state_local_ns = self.link.now_ns()
        self.source = source
        self.updates += 1

    def _odometry(self, m: Any) -> None:
        # the finiteness checks on the decoded floats (math.isfinite), before any array is
        # built: numpy reductions on 3-4 numbers cost more than the rest of this handler
        isfinite = math.isfinite
        qs = m.q
        if not all(map(isfinite, qs)):
            return
        q = np.array(qs, dtype=float)
        # |q| as np.linalg.norm computes it for a 1-D float vector (sqrt of q.q), without its
        # argument handling: bit-identical, a few microseconds cheaper
        norm = math.sqrt(q.dot(q))
        if abs(norm - 1.0) > 0.01:
            return
        pos = [m.x, m.y, m.z]
        vel_l = [m.vx, m.vy, m.vz]
        omega = [m.rollspeed, m.pitchspeed, m.yawspeed]
        if not (all(map(isfinite, pos)) and all(map(isfinite, vel_l))
                and all(map(isfinite, omega))):  # fmt: skip
            return  # (a finite velocity rotated by a near-unit q stays finite)
        vel = np.array(vel_l, dtype=float)
        if m.child_frame_id in (MAV_FRAME_BODY_FRD, MAV_FRAME_BODY_NED):
            vel = quat_rotate(q, vel)  # PX4 sends the velocity in body axes
        t_s = m.time_usec * 1e-6
        if self.state is not None and t_s <= self.state.t_s:
            return  # duplicate or reordered: keep the newest (what `_set` would decide)
        state = VehicleState(
            t_s=t_s,
            pos_ned_m=np.array(pos, dtype=float),
            vel_ned_m_s=vel,
            q_ned_frd=q / norm,
            omega_frd_rad_s=np.array(omega, dtype=float),
        )
        self._set(state, "ODOMETRY")

    def _combine(self) -> None:
        p, a = self._lpn, self._att
        if p is None or a is None:
            return
        q = np.array([a.q1, a.q2, a.q3, a.q4], dtype=float)
        n = float(np.linalg.norm(q))
        if not math.isfinite(n) or abs(n - 1.0) > 0.01:
            return
        state = VehicleState(
            t_s=p.time_boot_ms * 1e-3,
            pos_ned_m=np.array([p.x, p.y, p.z], dtype=float),
            vel_ned_m_s=np.array([p.vx, p.vy, p.vz], dtype=float),
            q_ned_frd=q / n,
            omega_frd_rad_s=np.array([a.rollspeed, a.pitchspeed, a.yawspeed], dtype=float),
        )
        if _finite_state(state):
            self._set(state, "LOCAL_POSITION_NED+ATTITUDE_QUATERNION")


def _finite_state(s: VehicleState) -> bool:
    isfinite = math.isfinite
    return (
        all(map(isfinite, s.pos_ned_m.tolist()))
        and all(map(isfinite, s.vel_ned_m_s.tolist()))
        and all(map(isfinite, s.omega_frd_rad_s.tolist()))
    )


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


def shift_reference(ref: FlatOutput, offset_ned_m: np.ndarray[Any, Any], yaw_offset_rad: float,
                    t_s: float) -> FlatOutput:  # fmt: skip
    """A trajectory sample moved to the mission origin and stamped with vehicle time."""
    return replace(
        ref,
        t_s=t_s,
        pos_ned_m=ref.pos_ned_m + offset_ned_m,
        yaw_rad=ref.yaw_rad + yaw_offset_rad,
    )


class _PendingCommand:
    """A COMMAND_LONG in flight, re-sent from the loop (never blocking it) until ACKed."""

    def __init__(self, command: int, params: list[float], sent_ns: int) -> None:
        self.command = command
        self.params = params
        self.sent_ns = sent_ns
        self.tries = 1
        self.result: int | None = None


class FlightRunner:
    """Runs one flight: connect -> ... -> disarm or abort, logging everything."""

    def __init__(
        self,
        link: MavlinkLink,
        law: ControlLaw,
        model: ControllerModel,
        config: FlightConfig,
        log: FlightLogWriter,
        out: TextIO | None = None,
        is_emulator: bool = False,
    ) -> None:
        self.link = link
        self.law = law
        self.model = model
        self.cfg = config
        self.log = log
        self.out = out if out is not None else sys.stderr
        self.is_emulator = is_emulator
        self.period_s = 1.0 / config.rate_hz
        self.period_ns = round(1e9 / config.rate_hz)
        self.sup = SupervisorState()
        self.facts: AutopilotFacts | None = None
        self.kind: AutopilotKind | None = None
        self.params: dict[str, float] = {}
        self.thrust_map: ThrustMap | None = None
        self.tel = TelemetryTracker(link, None)
        self.tel.on_text = self._on_statustext
        self.law_state: Any = law.initial_state()
        self.pending: _PendingCommand | None = None
        self.phase_t0_s = 0.0
        self.phase_wall0 = time.monotonic()
        self.phase_log: list[dict[str, Any]] = []
        self.track_t0_s = 0.0
        self.origin_ned_m = np.zeros(3)
        self.home_ned_m = np.zeros(3)
        self.yaw_offset_rad = 0.0
        self.hold_ref: FlatOutput | None = None
        self.last_used_t_s = -math.inf
        self.ticks = 0
        self.tick_deadline_ns = 0
        self.deadline_misses = 0
        self.lockstep_waits_missed = 0
        self._lockstep_misses_in_row = 0
        self.failsafes: list[str] = []
        self.pos_errs: list[float] = []
        self.send_wall_ns: list[int] = []
        self.send_vehicle_s: list[float] = []
        self.compute_s: list[float] = []
        self.latencies_s: list[float] = []
        self.last_status_wall = 0.0
        self.last_diag: Any = None
        self._interrupts = InterruptCounter()
        self._handover_mode: Mode | None = None
        self._handover_deadline_s = 0.0
        self._last_timesync_tick = 0
        self._mode_ok_since_s: float | None = None
        self._takeoff_mode_seen = False
        self.started_wall = time.monotonic()
        link.observers.append(self._log_mavlink)
        self.lockstep_clock: LockstepClock | None = None
        if config.lockstep:
            # keep a lockstep clock the caller already gave the link (its log stamps then agree)
            clock = link.clock if isinstance(link.clock, LockstepClock) else LockstepClock()
            self.lockstep_clock = clock
            link.clock = clock
            link.tick = self._send_tick

    # ------------------------------------------------------------------ plumbing
    def _log_mavlink(self, direction: str, t_ns: int, raw: bytes, msg: Any) -> None:
        self.log.mavlink("in" if direction == "in" else "out", t_ns, raw, msg)

    def _on_statustext(self, text: str, severity: int) -> None:
        level: Literal["error", "warning", "info"] = (
            "error" if severity <= 3 else "warning" if severity <= 4 else "info"
        )
        if "failsafe" in text.lower():
            self.failsafes.append(text)
        self.log.event(self.link.now_ns(), level, f"vehicle: {text}")

    def event(self, level: Literal["debug", "info", "warning", "error"], text: str) -> None:
        self.log.event(self.link.now_ns(), level, text)

    def vehicle_now_s(self) -> float:
        """Best estimate of the vehicle clock now (TIMESYNC-mapped; in lockstep our clock is
        the tick counter, so the mapping is exact up to the link's asymmetry)."""
        if self.link.timesync.valid:
            return self.link.timesync.to_vehicle_ns(self.link.now_ns()) / 1e9
        st = self.tel.state
        if st is None:
            return 0.0
        return st.t_s + (self.link.now_ns() - self.tel.state_local_ns) / 1e9

    def feed(self, event: Event) -> None:
        """Give the supervisor an event and perform the actions it decides."""
        old = self.sup.phase
        self.sup, actions = transition(self.sup, event)
        if self.sup.phase is not old:
            now_s = self.vehicle_now_s()
            self.phase_log.append(
                {
                    "phase": self.sup.phase.value,
                    "t_vehicle_s": round(now_s, 4),
                    "t_wall_s": round(time.monotonic() - self.started_wall, 4),
                }
            )
            self.phase_t0_s = now_s
            self.phase_wall0 = time.monotonic()
            self.log.phase(self.link.now_ns(), self.sup.phase.value)
            if isinstance(event, Abort):
                self.event("error", f"abort: {event.reason.value} {event.detail}".strip())
            else:
                self.event("info", f"phase {self.sup.phase.value}")
        for action in actions:
            self._perform(action)

    def _perform(self, action: Action) -> None:
        assert self.facts is not None
        facts = self.facts
        if action is Action.COMMAND_ARM:
            if self.kind is AutopilotKind.ARDUPILOT:
                self._set_mode_blocking(Mode.OFFBOARD)  # GUIDED before arming
            self._start_command(MAV_CMD_COMPONENT_ARM_DISARM, [1.0])
        elif action is Action.COMMAND_TAKEOFF:
            st = self.tel.state
            if st is not None:
                self.home_ned_m = st.pos_ned_m.copy()
            if self.cfg.takeoff_altitude_m > 0.0:
                amsl = self.tel.amsl_m
                self._start_command(
                    MAV_CMD_NAV_TAKEOFF, facts.takeoff_params(self.cfg.takeoff_altitude_m, amsl)
                )
            # altitude 0: the trajectory itself lifts off (the paper scenario)
        elif action is Action.START_STREAMING:
            self.law_state = self.law.initial_state()
            st = self.tel.state
            assert st is not None
            start = self.cfg.trajectory.sample(self.cfg.trajectory.t0_s)
            if self.cfg.origin == "takeoff":
                # the mission begins where the vehicle is now (after takeoff)
                self.origin_ned_m = st.pos_ned_m - start.pos_ned_m
            self.hold_ref = shift_reference(start, self.origin_ned_m, self.yaw_offset_rad, 0.0)
            self._log_path()
        elif action is Action.COMMAND_OFFBOARD:
            self._start_mode(Mode.OFFBOARD)
        elif action is Action.START_TRACK:
            self.track_t0_s = self.vehicle_now_s()
        elif action is Action.STOP_STREAMING:
            pass  # streaming is decided by self.sup.streaming on every tick
        elif action is Action.COMMAND_HOLD:
            self._start_mode(Mode.HOLD)
            self._handover_mode = Mode.HOLD
            self._handover_deadline_s = self.vehicle_now_s() + HANDOVER_TIMEOUT_S
        elif action is Action.COMMAND_LAND:
            self._start_mode(Mode.LAND)
            self._handover_mode = Mode.LAND
            self._handover_deadline_s = self.vehicle_now_s() + HANDOVER_TIMEOUT_S
        elif action is Action.COMMAND_DISARM and self.tel.armed:
            # never forced (FORCE_DISARM_MAGIC would cut motors in the air)
            self._start_command(MAV_CMD_COMPONENT_ARM_DISARM, [0.0, 0.0])

    def _log_path(self) -> None:
        traj = self.cfg.trajectory
        ts = np.linspace(traj.t0_s, traj.t0_s + traj.duration_s, 200)
        pts = traj.sample_many(ts).pos_ned_m + self.origin_ned_m
        self.log.planned_path(self.link.now_ns(), pts)

    def _start_command(self, command: int, params: list[float]) -> None:
        self.pending = _PendingCommand(command, params, self.link.now_ns())
        self._send_command(self.pending, 0)

    def _start_mode(self, mode: Mode) -> None:
        assert self.facts is not None
        self._start_command(MAV_CMD_DO_SET_MODE, self.facts.mode_request(mode).params())

    def _send_command(self, cmd: _PendingCommand, confirmation: int) -> None:
        p = (cmd.params + [0.0] * 7)[:7]
        self.link.send(
            self.link.mav.command_long_encode(
                self.link.target_system, self.link.target_component, cmd.command, confirmation, *p
            )
        )

    def _service_command(self, msgs: list[Any]) -> None:
        cmd = self.pending
        if cmd is None or cmd.result is not None:
            return
        for m in msgs:
            if (
                m.get_type() == "COMMAND_ACK"
                and m.command == cmd.command
                and m.result != MAV_RESULT_IN_PROGRESS
            ):
                cmd.result = int(m.result)
                return
        if self.link.now_ns() - cmd.sent_ns > 500_000_000 and cmd.tries < 4:
            cmd.sent_ns = self.link.now_ns()
            self._send_command(cmd, cmd.tries)
            cmd.tries += 1
        elif self.link.now_ns() - cmd.sent_ns > 500_000_000:
            cmd.result = -1  # no answer

    def _set_mode_blocking(self, mode: Mode) -> None:
        assert self.facts is not None
        result = self.link.command_long(MAV_CMD_DO_SET_MODE, self.facts.mode_request(mode).params())
        if not result.accepted:
            self.event("warning", f"mode {mode.value} refused: {result.name}")

    # ------------------------------------------------------------------ phases
    def connect(self, timeout_s: float) -> None:
        hb = self.link.wait_heartbeat(timeout_s)
        from gcs.autopilot import facts_for, kind_from_heartbeat_autopilot

        detected = kind_from_heartbeat_autopilot(int(hb.autopilot))
        if self.cfg.autopilot != "auto":
            wanted = AutopilotKind(self.cfg.autopilot)
            if detected is not None and detected is not wanted:
                raise UserError(
                    f"--autopilot {wanted.value} but the vehicle's heartbeat says {detected.value}"
                )
            detected = wanted
        if detected is None:
            raise UserError(
                f"unsupported autopilot (HEARTBEAT autopilot={hb.autopilot}); "
                "use --autopilot px4|ardupilot to force one"
            )
        self.kind = detected
        self.facts = facts_for(detected, invert_thr_mdl_fac=self.cfg.invert_thr_mdl_fac)
        self.link.bytewise_param_ints = detected is AutopilotKind.PX4
        self.tel.facts = self.facts
        self.tel.handle(hb)
        self.feed(Connected(detected.value))

    def preflight(self) -> dict[str, str]:
        """Parameters, identity, streams, clock. Returns what the log's autopilot records say."""
        assert self.facts is not None and self.kind is not None
        link = self.link
        if self.cfg.lockstep:
            # one SYSTEM_TIME per vehicle period: the end-of-burst marker every lockstep wait
            # reads up to (gcs.link.connection), which makes a lockstep flight deterministic
            link.set_message_interval(MSG_SYSTEM_TIME, self.cfg.rate_hz)
        version = link.request_message(MSG_AUTOPILOT_VERSION, timeout_s=0.3, retries=1)
        vendor = int(version.vendor_id) if version is not None else -1
        if vendor == EMULATOR_VENDOR_ID:
            self.is_emulator = True  # (it only unlocks smc4's torque commands)
        if self.law.output_kind == "torque" and not (
            self.is_emulator or self.cfg.allow_torque_control
        ):
            raise UserError(
                f"law {self.law.name} sends torque-level commands (SET_ACTUATOR_CONTROL_TARGET), "
                f"which only the built-in emulator accepts; {self.kind.value} flies attitude "
                "setpoints: use --law smc2 (or --allow-torque-control for a custom autopilot)"
            )
        self.params = link.read_params(self.facts.params)
        self.event("info", f"parameters: {self.params}")
        hover_n = self.model.hover_thrust_n
        if self.facts.hover_param not in self.params and self.cfg.hover_thrust_norm is not None:
            self.event(
                "warning",
                f"{self.facts.hover_param} not readable: --hover-thrust "
                f"{self.cfg.hover_thrust_norm:g}",
            )
        # refuses (UserError) when the hover command is neither readable nor given
        self.thrust_map = self.facts.thrust_map(self.params, hover_n, self.cfg.hover_thrust_norm)
        if self.law.output_kind == "attitude" and self.facts.thrust_is_climb_rate(self.params):
            current = self.params.get("GUID_OPTIONS", 0.0)
            if not self.cfg.allow_set_guid_options:
                raise UserError(
                    f"ArduPilot GUID_OPTIONS={int(current)} makes SET_ATTITUDE_TARGET thrust a "
                    "climb rate; the controller sends thrust: set GUID_OPTIONS bit 3 (value "
                    f"{guid_options_with_thrust(current)}) or rerun with --yes to let gcs set it"
                )
            new = link.set_param(
                "GUID_OPTIONS", guid_options_with_thrust(current), MAV_PARAM_TYPE_INT32
            )
            self.params["GUID_OPTIONS"] = new
            self.event("warning", f"set GUID_OPTIONS {int(current)} -> {int(new)}")
            if self.facts.thrust_is_climb_rate(self.params):
                raise UserError(f"ArduPilot kept GUID_OPTIONS={int(new)}: bit 3 not accepted")
        timeout = self.facts.offboard_timeout_s(self.params)
        if timeout is not None and timeout < 5 * self.period_s:
            raise UserError(f"offboard-loss timeout {timeout} s is shorter than 5 control periods")
        # streams at the loop rate: ODOMETRY, else LOCAL_POSITION_NED + ATTITUDE_QUATERNION
        odo = link.set_message_interval(MSG_ODOMETRY, self.cfg.rate_hz)
        if not odo.accepted:
            link.set_message_interval(MSG_LOCAL_POSITION_NED, self.cfg.rate_hz)
            link.set_message_interval(MSG_ATTITUDE_QUATERNION, self.cfg.rate_hz)
        if self.cfg.lockstep:
            for msg_id in UNUSED_STREAMS:
                link.set_message_interval(msg_id, 0.0)  # interval -1: off
        for msg_id, hz in ((MSG_EXTENDED_SYS_STATE, 5.0), (MSG_HEARTBEAT, 1.0),
                           (MSG_GLOBAL_POSITION_INT, 2.0)):  # fmt: skip
            link.set_message_interval(msg_id, hz)
        if not link.sync_clock(exchanges=3 if self.cfg.lockstep else 5, timeout_s=0.3):
            self.event("warning", "no TIMESYNC answer: latency taken from telemetry stamps")
        return {
            "kind": self.kind.value,
            "autopilot_id": str(link.autopilot_id),
            "vendor_id": str(vendor),
            "emulator": str(self.is_emulator),
            "system_id": str(link.target_system),
            "flight_sw_version": str(version.flight_sw_version) if version is not None else "",
        }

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
        self.tick_deadline_ns = self.link.now_ns()
        heartbeat_every = max(1, round(self.cfg.rate_hz))
        while not self._finished():
            if self._interrupts.count and self.sup.abort_reason is None:
                self.feed(Abort(AbortReason.USER_INTERRUPT, "Ctrl-C"))
                if self._finished():
                    break
            lateness_s, msgs = self._wait_tick()
            self._service_command(msgs)
            self._observe(msgs)
            if self._finished():
                break
            if self.ticks % heartbeat_every == 0:
                self.link.send_heartbeat()
            if self.sup.streaming:
                self._control_step(lateness_s)
            elif self.cfg.lockstep:
                self._send_tick()
            if self.ticks - self._last_timesync_tick >= heartbeat_every:
                self._last_timesync_tick = self.ticks
                self.link.request_timesync()
            self.ticks += 1
            self._status()
        self._handover()
        return self._result(meta)

    def _finished(self) -> bool:
        return self.sup.terminal

    def _send_tick(self) -> None:
        """Lockstep: advance the vehicle one period without a setpoint (SYSTEM_TIME)."""
        self.link.send(self.link.mav.system_time_encode(int(time.time() * 1e6), 0))
        self._advanced()

    def _advanced(self) -> None:
        if self.lockstep_clock is not None:
            self.lockstep_clock.advance(self.period_ns)

    def _wait_tick(self) -> tuple[float, list[Any]]:
        """Real time: sleep to the next absolute deadline, reading the link meanwhile.
        Lockstep: read until the state of the new vehicle period arrives."""
        msgs: list[Any] = []
        if self.cfg.lockstep:
            # read the tick's burst up to its end marker, and the state of that period (the
            # newest state stamped no earlier than the marker), whatever their order
            until = self._state_caught_up if self.ticks > 0 else None
            msgs, answered = self.link.settle(until)
            if answered:
                self._lockstep_misses_in_row = 0
            else:
                self.lockstep_waits_missed += 1
                self._lockstep_misses_in_row += 1
            return 0.0, msgs
        self.tick_deadline_ns += self.period_ns
        while True:
            remaining_ns = self.tick_deadline_ns - self.link.now_ns()
            if remaining_ns <= 0:
                break
            msgs.extend(self.link.poll(remaining_ns / 1e9))
        lateness_ns = self.link.now_ns() - self.tick_deadline_ns
        if lateness_ns > self.period_ns:
            self.deadline_misses += 1
            missed = lateness_ns // self.period_ns
            self.tick_deadline_ns += missed * self.period_ns  # skip, do not burst
        msgs.extend(self._drain())
        return lateness_ns / 1e9, msgs

    def _state_caught_up(self) -> bool:
        st = self.tel.state  # (its stamp back in integer us: float seconds would round)
        return st is not None and round(st.t_s * 1e6) >= self.link.marker_vehicle_us

    def _drain(self) -> list[Any]:
        out: list[Any] = []
        while True:
            got = self.link.poll(0.0)
            if not got:
                return out
            out.extend(got)

    # ------------------------------------------------------------------ observations -> events
    def _observe(self, msgs: list[Any]) -> None:
        del msgs
        sup = self.sup
        phase = sup.phase
        now_s = self.vehicle_now_s()
        in_phase_s = now_s - self.phase_t0_s
        st = self.tel.state
        link = self.link
        # link health
        hb_age = (link.now_ns() - link.last_heartbeat_ns) / 1e9
        if (
            not self.cfg.lockstep
            and hb_age > self.cfg.heartbeat_timeout_s
            and phase not in (Phase.CONNECT,)
        ):
            self.feed(Abort(AbortReason.STALE_TELEMETRY, f"no heartbeat for {hb_age:.1f} s"))
            return
        if st is not None and phase in (Phase.TAKEOFF, Phase.PRESTREAM, Phase.OFFBOARD,
                                        Phase.TRACK, Phase.HOLD):  # fmt: skip
            age = (link.now_ns() - self.tel.state_local_ns) / 1e9
            stale = age > self.cfg.stale_after_s or self._lockstep_misses_in_row >= 3
            if stale:
                self.feed(Abort(AbortReason.STALE_TELEMETRY, f"last state {age:.2f} s old"))
                return
            if self.cfg.geofence is not None:
                why = self.cfg.geofence.breached(st.pos_ned_m, self.origin_ned_m, self.home_ned_m)
                if why:
                    self.feed(Abort(AbortReason.GEOFENCE, why))
                    return
        if self.sup.armed and not self.tel.armed and phase in (
            Phase.TAKEOFF, Phase.PRESTREAM, Phase.OFFBOARD, Phase.TRACK, Phase.HOLD, Phase.LAND,
            Phase.DISARM,
        ):  # fmt: skip
            if phase in (Phase.TAKEOFF,) and in_phase_s < 0.5:
                pass  # heartbeat may lag the ACK
            else:
                self.feed(Disarmed(on_ground=self._on_ground()))
                return
        if self._pilot_took_over(phase, in_phase_s):
            self.feed(Abort(AbortReason.PILOT_MODE_CHANGE, f"mode {self.tel.mode_name}"))
            return
        cmd = self.pending
        if phase is Phase.PREFLIGHT:
            if st is not None:
                self._preflight_state_checks(st)
                if not self.sup.terminal:
                    self.feed(PreflightPassed())
            elif in_phase_s > 10.0 or time.monotonic() - self.phase_wall0 > 10.0:
                self.feed(Abort(AbortReason.PREFLIGHT_FAILED, "no local position from vehicle"))
        elif phase is Phase.ARM:
            if cmd is not None and cmd.result is not None and cmd.result != MAV_RESULT_ACCEPTED:
                why = self.tel.statustexts[-1] if self.tel.statustexts else _result_name(cmd)
                self.feed(Abort(AbortReason.ARM_REFUSED, why))
            elif self.tel.armed:
                st = self.tel.state
                if st is not None:
                    self.home_ned_m = st.pos_ned_m.copy()
                self.feed(Armed())
            elif time.monotonic() - self.phase_wall0 > 5.0:
                self.feed(Abort(AbortReason.ARM_REFUSED, "vehicle did not arm"))
        elif phase is Phase.TAKEOFF:
            if cmd is not None and cmd.result is not None and cmd.result != MAV_RESULT_ACCEPTED:
                self.feed(Abort(AbortReason.TAKEOFF_FAILED, f"takeoff {_result_name(cmd)}"))
            elif st is not None:
                if self.tel.mode is Mode.TAKEOFF:
                    self._takeoff_mode_seen = True
                height = float(self.home_ned_m[2] - st.pos_ned_m[2])
                if self._takeoff_done(height, float(np.linalg.norm(st.vel_ned_m_s))):
                    self.feed(TakeoffReached())
                elif in_phase_s > TAKEOFF_TIMEOUT_S:
                    self.feed(Abort(AbortReason.TAKEOFF_FAILED, f"at {height:.2f} m after 30 s"))
        elif phase is Phase.PRESTREAM:
            assert self.facts is not None
            need = PRESTREAM_S if self.facts.needs_prestream else 0.0
            if in_phase_s >= need:
                self.feed(PrestreamElapsed())
        elif phase is Phase.OFFBOARD:
            if self.tel.mode is Mode.OFFBOARD:
                self.feed(OffboardConfirmed())
            elif cmd is not None and cmd.result is not None and cmd.result != MAV_RESULT_ACCEPTED:
                self.feed(Abort(AbortReason.OFFBOARD_REJECTED, _result_name(cmd)))
            elif in_phase_s > MODE_TIMEOUT_S:
                self.feed(Abort(AbortReason.OFFBOARD_REJECTED, "mode not confirmed"))
        elif phase is Phase.TRACK:
            if now_s - self.track_t0_s >= self.cfg.trajectory.duration_s + TRACK_SETTLE_S:
                self.feed(TrajectoryFinished())
        elif phase is Phase.HOLD:
            if self.tel.mode is Mode.HOLD or (self._on_ground() and not self.tel.armed):
                if self._mode_ok_since_s is None:
                    self._mode_ok_since_s = now_s
                if now_s - self._mode_ok_since_s >= HOLD_SETTLE_S:
                    self._mode_ok_since_s = None
                    self.feed(HoldSettled())
            elif in_phase_s > MODE_TIMEOUT_S:
                self.feed(HoldSettled())  # no hold confirmation: land anyway
        elif phase is Phase.LAND:
            if self._on_ground():
                self.feed(Landed())
            elif in_phase_s > LAND_TIMEOUT_S:
                self.feed(Abort(AbortReason.TAKEOFF_FAILED, "landing not detected in 60 s"))
        elif phase is Phase.DISARM:
            if not self.tel.armed:
                self.feed(Disarmed())
            elif cmd is not None and cmd.result == -1:
                self._start_command(MAV_CMD_COMPONENT_ARM_DISARM, [0.0, 0.0])

    def _takeoff_done(self, height_m: float, speed_m_s: float) -> bool:
        return takeoff_done(
            self.cfg.takeoff_altitude_m,
            height_m,
            speed_m_s,
            px4=self.kind is AutopilotKind.PX4,
            mode=self.tel.mode,
            takeoff_mode_seen=self._takeoff_mode_seen,
        )

    def _on_ground(self) -> bool:
        """EXTENDED_SYS_STATE says on ground (or, without it, within 10 cm of home, still)."""
        if self.tel.landed_state:
            return self.tel.landed_state == MAV_LANDED_STATE_ON_GROUND
        st = self.tel.state
        if st is None:
            return False
        height = float(self.home_ned_m[2] - st.pos_ned_m[2])
        return height < 0.1 and float(np.linalg.norm(st.vel_ned_m_s)) < 0.1

    def _pilot_took_over(self, phase: Phase, in_phase_s: float) -> bool:
        """A mode we did not ask for while we are in charge: the pilot (or a failsafe) took
        over. Never fought."""
        return pilot_took_over(phase, self.tel.mode, in_phase_s)

    def _preflight_state_checks(self, st: VehicleState) -> None:
        require_feasible(self.cfg.feasibility, self.model.name)

    # ------------------------------------------------------------------ control
    def _reference_sample(self, now_s: float) -> tuple[FlatOutput, float, FlatOutput | None]:
        """The reference at `now_s`, with the trajectory time and raw sample it came from (None
        when holding), so the tracking error can reuse the sample when its time is the same."""
        if self.sup.tracking:
            traj = self.cfg.trajectory
            t = traj.t0_s + min(now_s - self.track_t0_s, traj.duration_s)
            raw = traj.sample(t)
            return shift_reference(raw, self.origin_ned_m, self.yaw_offset_rad, now_s), t, raw
        assert self.hold_ref is not None
        return replace(self.hold_ref, t_s=now_s), 0.0, None

    def _control_step(self, lateness_s: float) -> None:
        st = self.tel.state
        if st is None:
            return
        wall0 = time.perf_counter()
        now_s = max(self.vehicle_now_s(), st.t_s)
        if now_s <= self.last_used_t_s:
            now_s = self.last_used_t_s + 1e-6
        self.latencies_s.append(now_s - st.t_s)
        est = extrapolate(st, now_s)
        est = replace(est, t_s=now_s)
        ref, t_ref, raw_ref = self._reference_sample(now_s)
        try:
            step = self.law.step(self.law_state, est, ref)
            msg = self._encode(step, ref)
        except (SetpointError, ValueError, FloatingPointError) as exc:
            self.feed(Abort(AbortReason.INTERNAL_ERROR, f"{self.law.name}: {exc}"))
            return
        compute_s = time.perf_counter() - wall0
        t_ns = self.link.now_ns()
        self.link.send(msg)
        self._advanced()
        self.last_used_t_s = now_s
        self.law_state = step.law_state
        self.last_diag = step.diagnostics
        self.compute_s.append(compute_s)
        if self.sup.tracking:
            # error of the measured state against the reference at the measurement's time
            traj = self.cfg.trajectory
            t_meas = traj.t0_s + min(max(st.t_s - self.track_t0_s, 0.0), traj.duration_s)
            # one trajectory sample per step when the state is of the reference's time (the
            # lockstep case); the sample is a pure function of t, so reuse changes nothing
            meas = raw_ref if raw_ref is not None and t_meas == t_ref else traj.sample(t_meas)
            ref_meas = meas.pos_ned_m + self.origin_ned_m
            err = float(np.linalg.norm(st.pos_ned_m - ref_meas))
            self.pos_errs.append(err)
            self.send_wall_ns.append(time.monotonic_ns())
            self.send_vehicle_s.append(now_s)
            if err > self.cfg.max_pos_err_m:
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
                setpoint=step.setpoint,
                diagnostics=step.diagnostics,
                deadline_lateness_s=lateness_s,
                compute_time_s=compute_s,
            ),
        )
        self.log.vehicle_pose(t_ns, st.pos_ned_m, st.q_ned_frd)
        self.log.reference_point(t_ns, ref.pos_ned_m)

    def _encode(self, step: LawStep, ref: FlatOutput) -> Any:
        sp = step.setpoint
        tm = self.thrust_map
        assert tm is not None
        link = self.link
        t_ms = int(self.vehicle_now_s() * 1000)
        if isinstance(sp, AttitudeThrustSetpoint):
            thrust = min(max(tm.norm_from_force(sp.thrust_n), 0.0), 1.0)
            if self.kind is AutopilotKind.PX4:
                # PX4 takes body_yaw_rate (with an attitude) as a WORLD-z yaw rate
                # (rate_sp += q^-1 * e_z * yawspeed) and ignores roll/pitch rates: send the
                # reference's psi', not the body omega_z
                rates = [0.0, 0.0, float(ref.yaw_rate_rad_s)]
                return encode_attitude_target(
                    link.mav, link.target_system, link.target_component, t_ms,
                    sp.q_ned_frd, rates, thrust, yaw_rate_only=True,
                )  # fmt: skip
            # ArduPilot: attitude + all three body rates as feed-forward
            return encode_attitude_target(
                link.mav,
                link.target_system,
                link.target_component,
                t_ms,
                sp.q_ned_frd,
                sp.omega_ff_frd_rad_s,
                thrust,
            )
        assert isinstance(sp, TorqueThrustSetpoint)
        thrust = min(max(tm.norm_from_force(sp.thrust_n), 0.0), 1.0)
        torque = np.clip(np.asarray(sp.torque_frd_nm) / self.model.max_torque_frd_nm, -1.0, 1.0)
        return encode_actuator_control_target(
            link.mav,
            link.target_system,
            link.target_component,
            int(self.vehicle_now_s() * 1e6),
            [*torque.tolist(), thrust],
        )

    # ------------------------------------------------------------------ end
    def _handover(self) -> None:
        """After an abort that commanded HOLD/LAND: wait (ticking in lockstep) until the
        heartbeat confirms the autopilot took over, re-sending the mode command if needed."""
        want = self._handover_mode
        if want is None or self.sup.completed:
            return
        wall_deadline = time.monotonic() + HANDOVER_TIMEOUT_S * (1 if self.cfg.lockstep else 1.5)
        beats = max(1, round(self.cfg.rate_hz))
        n = 0
        while time.monotonic() < wall_deadline:
            if self.tel.mode is want or self.tel.mode is Mode.LAND:
                self.event("info", f"vehicle in {self.tel.mode_name}")
                return
            if self.cfg.lockstep:
                self._send_tick()
                msgs, _ = self.link.settle()
            else:
                msgs = self.link.poll(self.period_s)
            self._service_command(msgs)
            if self.pending is not None and self.pending.result not in (None, 0):
                self._start_mode(want)
            if n % beats == 0:
                self.link.send_heartbeat()
            n += 1
            if self.cfg.lockstep and self.vehicle_now_s() > self._handover_deadline_s:
                break
        self.event("error", f"autopilot did not confirm {want.value}: now {self.tel.mode_name}")

    def _status(self) -> None:
        if not self.cfg.status:
            return
        now = time.monotonic()
        if now - self.last_status_wall < 0.2:
            return
        self.last_status_wall = now
        err = self.pos_errs[-1] if self.pos_errs and self.sup.tracking else float("nan")
        s = "-"
        if self.last_diag is not None:
            sv = np.asarray(self.last_diag.sliding_surface)[:3]
            s = " ".join(f"{v:+.2f}" for v in sv)
        rate = _rate(self.send_wall_ns[-50:])
        line = (
            f"\r{self.sup.phase.value:<9} t={self.vehicle_now_s() - self.track_t0_s:6.2f}s "
            f"err={err:5.3f}m s=[{s}] rate={rate:5.1f}Hz mode={self.tel.mode_name:<12} "
            f"rx={self.link.received} lost={self.link.lost}"
        )
        self.out.write(line[:160])
        self.out.flush()

    def _result(self, meta: dict[str, str]) -> FlightResult:
        if self.cfg.status:
            self.out.write("\n")
        errs = np.asarray(self.pos_errs, dtype=float)
        wall_ms = np.diff(np.asarray(self.send_wall_ns, dtype=float)) / 1e6
        wall_jitter = np.abs(wall_ms - self.period_s * 1e3) if wall_ms.size else np.zeros(0)
        if self.cfg.lockstep and len(self.send_vehicle_s) > 1:
            # lockstep: the vehicle sees the setpoints on its own clock, the wall is irrelevant
            v = np.asarray(self.send_vehicle_s)
            rate = (len(v) - 1) / float(v[-1] - v[0]) if v[-1] > v[0] else float("nan")
            jitter = np.abs(np.diff(v) * 1e3 - self.period_s * 1e3)
        else:
            rate = _rate(self.send_wall_ns)
            jitter = wall_jitter
        completed = self.sup.completed
        reason = self.sup.abort_reason
        return FlightResult(
            completed=completed,
            exit_code=EXIT_OK
            if completed
            else (EXIT_REFUSED if reason in _REFUSALS else EXIT_ABORTED),
            abort_reason=reason.value if reason is not None else "",
            abort_detail=self.sup.abort_detail,
            autopilot=meta.get("kind", ""),
            law=self.law.name,
            phases=self.phase_log,
            rms_pos_err_m=float(np.sqrt(np.mean(errs**2))) if errs.size else float("nan"),
            max_pos_err_m=float(errs.max()) if errs.size else float("nan"),
            setpoint_rate_hz=rate,
            wall_setpoint_rate_hz=_rate(self.send_wall_ns),
            send_jitter_p50_ms=float(np.percentile(jitter, 50)) if jitter.size else float("nan"),
            send_jitter_p99_ms=float(np.percentile(jitter, 99)) if jitter.size else float("nan"),
            deadline_misses=self.deadline_misses,
            compute_time_p99_ms=float(np.percentile(self.compute_s, 99) * 1e3)
            if self.compute_s
            else float("nan"),
            latency_ms=float(np.median(self.latencies_s) * 1e3) if self.latencies_s else 0.0,
            track_steps=len(self.pos_errs),
            messages_in=self.link.received,
            messages_out=self.link.sent,
            messages_lost=self.link.lost,
            failsafes=self.failsafes,
            statustexts=self.tel.statustexts[-20:],
            log="",
            lockstep=self.cfg.lockstep,
            wall_time_s=time.monotonic() - self.started_wall,
            extra={
                "final_mode": self.tel.mode_name,
                "state_source": self.tel.source,
                "wall_send_jitter_p99_ms": _p(wall_jitter, 99),
                "lockstep_waits_missed": self.lockstep_waits_missed,
            },
        )


def _result_name(cmd: _PendingCommand) -> str:
    from gcs.link.connection import MAV_RESULT_NAMES

    if cmd.result == -1:
        return "no COMMAND_ACK"
    return MAV_RESULT_NAMES.get(cmd.result or 0, str(cmd.result))


def takeoff_tolerance_m(target_m: float) -> float:
    """How close to the takeoff altitude counts as there: max(0.2 m, 10 % of it)."""
    return max(TAKEOFF_MIN_TOLERANCE_M, TAKEOFF_REL_TOLERANCE * target_m)


def takeoff_done(
    target_m: float,
    height_m: float,
    speed_m_s: float,
    *,
    px4: bool,
    mode: Mode | None,
    takeoff_mode_seen: bool,
) -> bool:
    """The autopilot's own takeoff is over: PX4 has left AUTO.TAKEOFF for AUTO.LOITER
    (it does so within NAV_MC_ALT_RAD and then holds the target altitude); ArduPilot has
    reached the altitude. Either way at the target within max(0.2 m, 10 %), nearly still."""
    if target_m <= 0.0:
        return True  # no takeoff commanded: the trajectory itself lifts off
    if abs(height_m - target_m) > takeoff_tolerance_m(target_m) or speed_m_s > TAKEOFF_STILL_M_S:
        return False
    if px4:
        # HOLD before the takeoff started does not count (heartbeats are 1 Hz: a short
        # takeoff may pass unseen, so a vehicle clearly up in HOLD counts too)
        return mode is Mode.HOLD and (takeoff_mode_seen or height_m > 0.5 * target_m)
    return True


def default_log_path(runs_dir: Path) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return runs_dir / f"{stamp}.mcap"
