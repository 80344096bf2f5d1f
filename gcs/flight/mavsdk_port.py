"""The vehicle port through the `mavsdk` package (`gcs fly --backend mavsdk`, PX4 only).

MAVSDK owns the protocol here (Action, Telemetry, Offboard, Param plugins); we own the socket
through a `raw://` connection, so every byte in and out still reaches the flight log. The
flight itself — phases, every abort (stale state or heartbeat, geofence, tracking error,
Ctrl-C, a pilot's mode change, a disarm by the vehicle), the time base, the status line and
the summary — is the flight core's, as for the pymavlink port.

Limits of this path, by MAVSDK's design (documented in docs/guide_px4_sitl.md):
- the Offboard attitude setpoint is Euler angles in degrees + normalised thrust: no body-rate
  feed-forward (smc2's omega_ff is dropped) and a conversion through Euler angles;
- MAVSDK re-sends the last setpoint at 20 Hz from its own thread, so a stalled loop is hidden
  from PX4's offboard-loss failsafe (we still stop on stale telemetry ourselves), and "stop
  streaming" is only complete once MAVSDK stops too: `Offboard.stop()` (our HOLD: it switches
  PX4 to HOLD, then stops), or by itself when PX4's heartbeat leaves OFFBOARD (LAND, the pilot);
- no TIMESYNC mapping is exposed: the vehicle clock is the newest ODOMETRY stamp plus its age
  on the wall clock, and the latency is that age;
- what MAVSDK does not expose is read from the raw bytes the bridge passes (STATUSTEXT chunks,
  the estimator's status for the preflight's wait, AUTOPILOT_VERSION's vendor, the emulator's
  SIM_TRUTH), and the few messages it cannot send (SET_GPS_GLOBAL_ORIGIN, the SIM_TRUTH
  request) go out through the same socket under the GCS's own MAVLink identity;
- torque-level laws (smc4) are not offered (MAVSDK's actuator-control offboard is not ours).
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from flightdefs import mavlink_ids as ids
from flightdefs.mavlink_ids import MAV_AUTOPILOT_PX4, MAV_TYPE_GCS
from flightdefs.rotations import euler_from_quat, quat_rotate
from gcs.autopilot import AutopilotFacts, AutopilotKind, Mode, Px4Facts
from gcs.errors import UserError
from gcs.flight import checks
from gcs.flight.config import FlightConfig
from gcs.flight.ports import CommandStatus, Identity, SetpointCommand
from gcs.flight.result import LinkCounts
from gcs.flightlog import FlightLogWriter
from gcs.link import LinkError, PymavlinkTransport
from gcs.link.budget import LinkPlan
from gcs.link.codec import validate_attitude_target
from gcs.link.telemetry import EstimatorView, VehicleStatus
from gcs.types import AttitudeThrustSetpoint, VehicleState

HANDOVER_POLL_WALL_S = 0.02
IDENTIFY_WAIT_WALL_S = 1.0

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


class Bridge:
    """Moves bytes between our transport and MAVSDK's raw connection, logging both ways; it
    also notes the vehicle's heartbeats and STATUSTEXTs (link health, failsafes)."""

    def __init__(self, transport: Any, log: FlightLogWriter) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink2

        self.transport = transport
        self.log = log
        self._in = mavlink2.MAVLink(None)
        self._in.robust_parsing = True
        self._out = mavlink2.MAVLink(None)
        self._out.robust_parsing = True
        self.encoder = mavlink2.MAVLink(None, srcSystem=ids.GCS_SYSTEM_ID,
                                     srcComponent=ids.GCS_COMPONENT_ID)  # fmt: skip
        self._stop = threading.Event()
        self.mavsdk: Any = None
        self.received = 0
        self.sent = 0
        self.last_heartbeat_s = -math.inf  # wall (monotonic)
        self.status = VehicleStatus()
        self.statustexts = self.status.statustexts
        self.failsafes: list[str] = []
        self.vendor_id: int | None = None  # AUTOPILOT_VERSION (MAVSDK asks for it)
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
                elif kind == "AUTOPILOT_VERSION":
                    self.vendor_id = int(msg.vendor_id)
                for text, severity in self.status.handle(msg):
                    self._text(t, text, severity)

    def send(self, msg: Any) -> None:
        """A message MAVSDK cannot send, under the GCS's own identity (sysid 255), logged."""
        raw = bytes(msg.pack(self.encoder))
        self.encoder.seq = (self.encoder.seq + 1) % 256
        try:
            self.transport.write(raw)
        except LinkError:
            return
        self.sent += 1
        self.log.mavlink("out", time.monotonic_ns(), raw, msg)

    def _text(self, t_ns: int, text: str, severity: int) -> None:
        if checks.is_failsafe_text(text):
            self.failsafes.append(text)
        self.log.event(t_ns, checks.statustext_level(severity), f"vehicle: {text}")

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(1.0)


class MavsdkTelemetry:
    """The newest MAVSDK telemetry, written by MAVSDK's callback threads, read by the loop."""

    def __init__(self, status: VehicleStatus) -> None:
        self._status = status
        self._lock = threading.Lock()
        self._odo: Any = None
        self._odo_wall_s = 0.0  # wall clock when the newest odometry arrived
        self._state: VehicleState | None = None
        self._state_of: Any = None
        self.mode = Mode.OTHER
        self.mode_name = "?"
        self.armed = False
        self.landed_state = "UNKNOWN"
        self.statustexts = status.statustexts

    @property
    def amsl_m(self) -> float | None:
        return self._status.amsl_m

    @property
    def truth(self) -> VehicleState | None:
        return self._status.truth

    def subscribe(self, telemetry: Any, rate_hz: float) -> None:
        telemetry.set_rate_odometry(rate_hz)
        telemetry.subscribe_odometry(self.on_odometry)
        telemetry.subscribe_flight_mode(self.on_mode)
        telemetry.subscribe_armed(self.on_armed)
        telemetry.subscribe_landed_state(self.on_landed)

    def on_odometry(self, odo: Any, _ud: Any = None) -> None:
        with self._lock:
            if self._odo is None or odo.time_usec > self._odo.time_usec:
                self._odo, self._odo_wall_s = odo, time.monotonic()

    def on_mode(self, mode: Any, _ud: Any = None) -> None:
        self.mode_name = str(getattr(mode, "name", mode))
        self.mode = mode_from_mavsdk(self.mode_name)

    def on_armed(self, armed: Any, _ud: Any = None) -> None:
        self.armed = bool(armed)

    def on_landed(self, landed: Any, _ud: Any = None) -> None:
        self.landed_state = str(getattr(landed, "name", landed))

    @property
    def landed(self) -> bool | None:
        if self.landed_state == "UNKNOWN":
            return None
        return self.landed_state == "ON_GROUND"

    @property
    def state(self) -> VehicleState | None:
        """The newest odometry as a state (NED, FRD rates); None before any."""
        with self._lock:
            odo = self._odo
        if odo is not self._state_of:
            self._state, self._state_of = _state_from_odometry(odo), odo
        return self._state

    def age_s(self) -> float:
        """Wall seconds since the newest odometry arrived (inf before any)."""
        with self._lock:
            have, t = self._odo is not None, self._odo_wall_s
        return time.monotonic() - t if have else math.inf


def _state_from_odometry(odo: Any) -> VehicleState | None:
    if odo is None:
        return None
    q = np.array([odo.q.w, odo.q.x, odo.q.y, odo.q.z], dtype=float)
    norm = float(np.linalg.norm(q))
    if not math.isfinite(norm) or abs(norm - 1.0) > 0.01:
        return None
    q = q / norm
    vb, pb, w = odo.velocity_body, odo.position_body, odo.angular_velocity_body
    return VehicleState(
        t_s=odo.time_usec * 1e-6,
        pos_ned_m=np.array([pb.x_m, pb.y_m, pb.z_m], dtype=float),
        vel_ned_m_s=quat_rotate(q, np.array([vb.x_m_s, vb.y_m_s, vb.z_m_s], dtype=float)),
        q_ned_frd=q,
        omega_frd_rad_s=np.array([w.roll_rad_s, w.pitch_rad_s, w.yaw_rad_s], dtype=float),
    )


class MavsdkPort:
    """A `VehiclePort` (gcs/flight/ports.py) through MAVSDK. `close()` when done."""

    backend = "mavsdk"
    resends_setpoints = True

    def __init__(self, url: str, config: FlightConfig, log: FlightLogWriter) -> None:
        if config.autopilot == "ardupilot":
            raise UserError("--backend mavsdk supports PX4 only (its offboard plugin is PX4's)")
        from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe

        def mavsdk_log(level: Any, message: str, file: Any, line: int) -> bool:
            if int(level) >= 2:  # warnings and errors go to the flight log, the rest is dropped
                log.event(time.monotonic_ns(), "warning", f"mavsdk: {message}")
            return True  # suppress MAVSDK's own console output

        log_subscribe(mavsdk_log)
        self.cfg = config
        self.log = log
        self.period_s = config.period_s
        self.transport = PymavlinkTransport(mavsdk_url_ok(url))
        self.bridge = Bridge(self.transport, log)
        self.tel = MavsdkTelemetry(self.bridge.status)
        self.sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        self.facts: AutopilotFacts | None = None
        self.system: Any = None
        self.action: Any = None
        self.offboard: Any = None
        self.telemetry: Any = None
        self.setpoints_sent = False
        self.is_emulator = False
        self.deadline_misses = 0
        self._t_next_wall_s: float | None = None
        self._pending: list[Any] | None = None  # [label, result or None]
        self.watchdog_stop = ""  # the watchdog's Offboard.stop: "", "pending" or its result

    def close(self) -> None:
        self.bridge.stop()
        self.transport.close()
        with contextlib.suppress(Exception):  # teardown best effort
            self.sdk.destroy()

    # ------------------------------------------------------------------ clocks and health
    @property
    def vehicle_clock_known(self) -> bool:
        return self.tel.state is not None

    def vehicle_now_s(self) -> float:
        """The vehicle clock now: the newest odometry stamp plus its age (no TIMESYNC)."""
        st = self.tel.state
        return 0.0 if st is None else st.t_s + self.tel.age_s()

    def link_now_ns(self) -> int:
        return time.monotonic_ns()

    def state_age_s(self) -> float:
        return self.tel.age_s()

    def uplink_delay_s(self) -> float | None:
        return None  # no TIMESYNC mapping through MAVSDK: the delay is not measured

    def heartbeat_age_s(self) -> float | None:
        return time.monotonic() - self.bridge.last_heartbeat_s

    @property
    def link_stalled(self) -> bool:
        return False  # real time only: the state's age says it

    # ------------------------------------------------------------------ connect, preflight
    def connect(self, timeout_s: float) -> tuple[AutopilotKind | None, int]:
        from mavsdk.plugins.action import Action as MavsdkAction
        from mavsdk.plugins.offboard import Offboard
        from mavsdk.plugins.telemetry import Telemetry

        self.sdk.add_any_connection("raw://")
        self.bridge.start(self.sdk)
        # udpout peers learn our address from the first packet: MAVSDK's own heartbeat does it
        system = self.sdk.first_autopilot(timeout_s)
        if system is None:
            raise LinkError(f"no vehicle heartbeat within {timeout_s:g} s")
        self.system = system
        self.telemetry = Telemetry(system)
        self.action, self.offboard = MavsdkAction(system), Offboard(system)
        return AutopilotKind.PX4, MAV_AUTOPILOT_PX4  # MAVSDK's autopilot: PX4 by design

    def bind(self, kind: AutopilotKind) -> AutopilotFacts:
        if kind is not AutopilotKind.PX4:
            raise UserError("--backend mavsdk supports PX4 only (its offboard plugin is PX4's)")
        self.facts = Px4Facts(invert_thr_mdl_fac=self.cfg.invert_thr_mdl_fac)
        return self.facts

    def identify(self) -> Identity:
        """MAVSDK asks for AUTOPILOT_VERSION itself; the bridge reads its vendor (the emulator's
        0xF1A7 unlocks the SIM_TRUTH request). Waits up to IDENTIFY_WAIT_WALL_S for it."""
        deadline = time.monotonic() + IDENTIFY_WAIT_WALL_S
        while self.bridge.vendor_id is None and time.monotonic() < deadline:
            time.sleep(0.02)
        vendor = self.bridge.vendor_id
        self.is_emulator = vendor == ids.EMULATOR_VENDOR_ID
        meta = {"kind": "px4", "backend": "mavsdk", "vendor_id": str(vendor),
                "emulator": str(self.is_emulator)}  # fmt: skip
        return Identity(self.is_emulator, meta)

    def read_params(self, names: tuple[str, ...]) -> dict[str, float]:
        from mavsdk.plugins.param import Param

        pp = Param(self.system)
        out: dict[str, float] = {}
        for name in names:
            try:
                out[name] = float(pp.get_param_float(name))
            except Exception as exc:  # MAVSDK raises ParamError (wrong type, missing)
                try:
                    out[name] = float(pp.get_param_int(name))
                except Exception:
                    self.log.event(time.monotonic_ns(), "warning", f"param {name}: {exc}")
        return out

    def set_param(self, name: str, value: float, param_type: int) -> float:
        raise UserError(f"--backend mavsdk does not set parameters ({name})")

    def missing_for_takeoff(self, altitude_m: float) -> str:
        return ""  # MAVSDK's set_takeoff_altitude is relative to home

    def estimator_view(self) -> EstimatorView:
        return self.bridge.status.estimator_view()

    def send_ekf_origin(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        enc = self.bridge.encoder
        self.bridge.send(enc.set_gps_global_origin_encode(
            1, round(lat_deg * 1e7), round(lon_deg * 1e7), round(alt_m * 1e3), 0
        ))  # fmt: skip

    def start_streams(self, plan: LinkPlan) -> None:
        self.tel.subscribe(self.telemetry, float(plan.state_rate_hz))
        if self.is_emulator and plan.truth_rate_hz > 0.0:
            enc = self.bridge.encoder
            self.bridge.send(enc.command_long_encode(
                1, 1, ids.MAV_CMD_SET_MESSAGE_INTERVAL, 0, ids.MSG_DEBUG_FLOAT_ARRAY,
                1e6 / plan.truth_rate_hz, 0, 0, 0, 0, 0,
            ))  # fmt: skip

    # ------------------------------------------------------------------ the loop
    def wait_tick(self) -> float:
        """Sleep to the next absolute deadline (wall clock); a deadline missed by more than
        a period is skipped, not caught up."""
        now = time.monotonic()
        if self._t_next_wall_s is None:
            self._t_next_wall_s = now
        self._t_next_wall_s += self.period_s
        delay = self._t_next_wall_s - now
        if delay > 0:
            time.sleep(delay)
            return 0.0
        if -delay > self.period_s:
            self.deadline_misses += 1
            self._t_next_wall_s += (-delay // self.period_s) * self.period_s
        return -delay

    # MAVSDK's telemetry arrives on its own thread: the loop is deadline-paced (`--pace`
    # applies to the pymavlink backend), and MAVSDK re-sends the last setpoint itself
    state_missing_ticks = 0

    def hold_setpoint(self) -> bool:
        return False

    def before_setpoint(self, tick: int) -> None:
        pass  # MAVSDK sends its own heartbeat

    def encode_setpoint(self, cmd: SetpointCommand) -> Any:
        from mavsdk.plugins.offboard import Attitude

        sp = cmd.setpoint
        if not isinstance(sp, AttitudeThrustSetpoint):
            raise ValueError("--backend mavsdk flies attitude setpoints only")
        validate_attitude_target(sp.q_ned_frd, None, cmd.thrust_norm)
        roll, pitch, yaw = (math.degrees(a) for a in euler_from_quat(sp.q_ned_frd))
        return Attitude(roll, pitch, yaw, cmd.thrust_norm)

    def send_setpoint(self, encoded: Any) -> None:
        self.offboard.set_attitude(encoded)
        self.setpoints_sent = True

    def stop_stream(self) -> None:
        """The watchdog's thread: MAVSDK re-sends our last setpoint at 20 Hz on its own, so a
        hung loop is stopped here: Offboard.stop switches PX4 to HOLD and ends the re-sending.
        Its result is kept apart from the loop's command (`watchdog_stop`)."""
        if not self.setpoints_sent or self.offboard is None:
            return

        def done(result: Any, _ud: Any = None) -> None:
            self.watchdog_stop = str(getattr(result, "name", result))

        self.watchdog_stop = "pending"
        try:
            self.offboard.stop_async(done)
        except Exception as exc:  # reported in the summary; the core aborts on resume anyway
            self.watchdog_stop = f"{type(exc).__name__}: {exc}"

    def idle_tick(self) -> None:
        pass

    def after_setpoint(self, tick: int) -> None:
        pass

    # ------------------------------------------------------------------ commands
    def _request(self, label: str, start: Callable[[Callable[[Any, Any], None]], None]) -> None:
        """Start a MAVSDK `*_async` request; its result lands in self._pending."""
        pending: list[Any] = [label, None]
        self._pending = pending

        def done(result: Any, _ud: Any = None) -> None:
            pending[1] = str(getattr(result, "name", result))

        try:
            start(done)
        except Exception as exc:  # MAVSDK raises its own errors: report them as a failure
            pending[1] = f"{type(exc).__name__}: {exc}"

    @property
    def command(self) -> CommandStatus | None:
        if self._pending is None:
            return None
        label, result = self._pending
        if result is None:
            return CommandStatus(label)
        return CommandStatus(label, result, result == "SUCCESS", result == "TIMEOUT")

    def arm(self) -> None:
        self._request("arm", self.action.arm_async)

    def takeoff(self, altitude_m: float) -> None:
        try:
            self.action.set_takeoff_altitude(altitude_m)
        except Exception as exc:
            self.log.event(time.monotonic_ns(), "warning",
                           f"set_takeoff_altitude({altitude_m:g}): {exc}")  # fmt: skip
        self._request("takeoff", self.action.takeoff_async)

    def request_mode(self, mode: Mode) -> None:
        if mode is Mode.OFFBOARD:
            self._request("mode offboard", self.offboard.start_async)
        elif mode is Mode.LAND:
            self._request("mode land", self.action.land_async)
        elif self.setpoints_sent:
            # HOLD, and MAVSDK stops re-sending our last setpoint once PX4 accepted it
            self._request("mode hold", self.offboard.stop_async)
        else:
            self._request("mode hold", self.action.hold_async)

    def disarm(self) -> None:
        self._request("disarm", self.action.disarm_async)  # MAVSDK's disarm is never forced

    # ------------------------------------------------------------------ the end
    def handover_read(self) -> None:
        time.sleep(HANDOVER_POLL_WALL_S)  # MAVSDK's threads update the telemetry

    def handover_keepalive(self, n: int) -> None:
        pass

    def counts(self) -> LinkCounts:
        b = self.bridge
        return LinkCounts(b.received, b.sent, 0, b.failsafes, b.statustexts,
                          self.deadline_misses, 0)  # fmt: skip

    def result_extra(self) -> dict[str, Any]:
        return {"backend": "mavsdk", "watchdog_stop": self.watchdog_stop}
