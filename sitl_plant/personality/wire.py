"""The MAVLink side of a personality: decoding what a ground station sends (commands,
parameters, message intervals, setpoints, mission and FTP requests) and queueing the answers.

`WireProtocol` is the first layer of `Personality` (`base.py`): it turns messages into calls of
the behaviour layers above it (arming, modes, navigation), declared here for the type checker
only, and owns the outgoing queue, STATUSTEXT chunking, COMMAND_ACK and the telemetry schedule.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from sitl_plant.estimator import Estimator
from sitl_plant.ftp import ftp_reply
from sitl_plant.mission_protocol import MISSION_MESSAGES, MissionStore
from sitl_plant.params_store import ParamError, ParamStore
from sitl_plant.personality.kinds import SetpointKind
from sitl_plant.personality.telemetry import Telemetry
from sitl_plant.personality.types import (
    MIN_MESSAGE_INTERVAL_US,
    SETPOINT_STREAM_GAP_NS,
    STATUSTEXT_REPEAT_NS,
    InnerSetpoint,
    Stream,
)
from sitl_plant.personality.types import finite as _finite
from sitl_plant.position_control import PositionTarget


class WireProtocol(Telemetry):
    """Message handling and encoding; the behaviour comes from the subclasses."""

    sysid: int
    compid: int
    params: ParamStore
    missions: MissionStore
    estimator: Estimator
    streams: dict[int, Stream]
    t_start_ns: int
    gcs_sysid: int
    gcs_compid: int
    _last_setpoint_ns: int | None
    _stream_start_ns: int | None
    _setpoint: InnerSetpoint | None
    _setpoint_type: str
    _last_gcs_heartbeat_ns: int | None
    _gcs_lost: bool
    _text_last: dict[str, int]
    _texts_done: set[str]
    _origin_texts_done: bool

    if TYPE_CHECKING:  # the behaviour layers (navigation.py, base.py) define these

        def arm(self, force: bool) -> int: ...
        def disarm_request(self, force: bool) -> int: ...
        def enter_mode(self, mode: str, *, announce: bool = True, reason: str = "",
                       hold_at: PositionTarget | None = None) -> None: ...  # fmt: skip
        def setpoint_allowed_mode(self) -> bool: ...
        def _fly_setpoint(self, sp: InnerSetpoint, dt_s: float) -> None: ...
        def update_estimator_state(self) -> None: ...
        def _refresh_measurement(self) -> None: ...

    def default_streams(self) -> dict[int, float]:
        return {}

    def handle_set_mode(self, base_mode: int, custom: float, sub: float) -> int:
        raise NotImplementedError

    def handle_takeoff(self, msg: Any) -> int:
        raise NotImplementedError

    def parse_attitude_target(self, msg: Any) -> InnerSetpoint | None:
        raise NotImplementedError

    def parse_position_target(self, msg: Any) -> InnerSetpoint | None:
        return self._position_target_common(msg)

    def ardupilot_stream_groups(self) -> dict[int, tuple[int, ...]]:
        return {}

    def send(self, msg: Any) -> None:
        self.outbox.append(msg)

    def statustext(self, severity: int, text: str, *, key: str | None = None) -> None:
        """Queue a STATUSTEXT; with `key`, the same reason repeats at most once a second."""
        if key is not None:
            last = self._text_last.get(key)
            if last is not None and self.t_ns - last < STATUSTEXT_REPEAT_NS:
                return
            self._text_last[key] = self.t_ns
        raw = text.encode("ascii", "replace")
        if len(raw) <= 50:
            self.send(mav.MAVLink_statustext_message(severity, raw))
            return
        # Longer texts go out in 50-byte chunks sharing a non-zero id (MAVLink STATUSTEXT
        # id / chunk_seq, as PX4 and ArduPilot send them); a final shorter chunk ends it.
        self._text_id = self._text_id % 65535 + 1
        chunks = [raw[i : i + 50] for i in range(0, len(raw), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")
        for seq, chunk in enumerate(chunks):
            self.send(mav.MAVLink_statustext_message(severity, chunk, self._text_id, seq))

    _text_id = 0

    def ack(self, command: int, result: int) -> None:
        self.send(
            mav.MAVLink_command_ack_message(command, result, 0, 0, self.gcs_sysid, self.gcs_compid)
        )

    def handle(self, msg: Any, t_ns: int) -> None:
        """React to one decoded message from the GCS side (never raises on bad content)."""
        self.t_ns = t_ns
        name = msg.get_type()
        target_sys = getattr(msg, "target_system", 0)
        if target_sys not in (0, self.sysid) and name != "HEARTBEAT":
            return
        if name in MISSION_MESSAGES:
            self._send_mission_replies(self.missions.handle(msg, t_ns))
            return
        handler = getattr(self, "_on_" + name.lower(), None)
        if handler is not None:
            handler(msg)

    def _send_mission_replies(self, replies: list[Any]) -> None:
        for reply in replies:
            self.send(reply)
        for severity, text in self.missions.texts:
            self.statustext(severity, text)
        self.missions.texts.clear()

    def _on_heartbeat(self, msg: Any) -> None:
        if msg.get_srcSystem() == self.params_gcs_sysid():
            self._last_gcs_heartbeat_ns = self.t_ns
            if self._gcs_lost:
                self._gcs_lost = False
                self.statustext(mav.MAV_SEVERITY_INFO, "GCS connection regained")

    def params_gcs_sysid(self) -> int:
        return self.gcs_sysid

    def _remember_sender(self, msg: Any) -> None:
        self.gcs_sysid = msg.get_srcSystem()
        self.gcs_compid = msg.get_srcComponent()

    def _on_command_long(self, msg: Any) -> None:
        if msg.target_component not in (0, self.compid):
            return
        self._remember_sender(msg)
        params = (
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.param5,
            msg.param6,
            msg.param7,
        )
        result = self.command(msg.command, params, msg)
        if result is not None:
            self.ack(msg.command, result)

    def _on_command_int(self, msg: Any) -> None:
        if msg.target_component not in (0, self.compid):
            return
        self._remember_sender(msg)
        natural = {
            mav.MAV_CMD_NAV_TAKEOFF,
            mav.MAV_CMD_NAV_LAND,
            mav.MAV_CMD_NAV_RETURN_TO_LAUNCH,
            mav.MAV_CMD_DO_SET_MODE,
            mav.MAV_CMD_SET_MESSAGE_INTERVAL,
            mav.MAV_CMD_REQUEST_MESSAGE,
            mav.MAV_CMD_COMPONENT_ARM_DISARM,
        }
        if msg.command not in natural:
            self.ack(msg.command, int(mav.MAV_RESULT_UNSUPPORTED))
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x * 1e-7, msg.y * 1e-7, msg.z)
        result = self.command(msg.command, params, msg)
        if result is not None:
            self.ack(msg.command, result)

    def command(self, cmd: int, p: tuple[float, ...], msg: Any) -> int | None:
        """Dispatch a COMMAND_LONG/INT; return the MAV_RESULT to ACK (None: no ACK)."""
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            force = _finite(p[1]) and round(p[1]) == 21196
            if not _finite(p[0]):
                return int(mav.MAV_RESULT_DENIED)
            return self.arm(force) if p[0] > 0.5 else self.disarm_request(force)
        if cmd == mav.MAV_CMD_DO_SET_MODE:
            if not _finite(p[0]):
                return int(mav.MAV_RESULT_DENIED)
            return self.handle_set_mode(round(p[0]), p[1], p[2])
        if cmd == mav.MAV_CMD_NAV_TAKEOFF:
            return self.handle_takeoff(p)
        if cmd == mav.MAV_CMD_NAV_LAND:
            return self.handle_land()
        if cmd == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self.handle_rtl()
        if cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._cmd_message_interval(p[0], p[1])
        if cmd == mav.MAV_CMD_REQUEST_MESSAGE:
            return self._cmd_request_message(p[0], p[1])
        if cmd == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.ack(cmd, int(mav.MAV_RESULT_ACCEPTED))
            self.send(self.msg_autopilot_version())
            return None
        if cmd == mav.MAV_CMD_GET_HOME_POSITION:
            home = self.msg_home_position()
            if home is None:  # no home yet (no global position)
                return int(mav.MAV_RESULT_FAILED)
            self.ack(cmd, int(mav.MAV_RESULT_ACCEPTED))
            self.send(home)
            return None
        return int(mav.MAV_RESULT_UNSUPPORTED)

    def handle_land(self) -> int:
        """MAV_CMD_NAV_LAND: both autopilots switch to their LAND mode from any mode."""
        self.enter_mode("LAND")
        return int(mav.MAV_RESULT_ACCEPTED)

    def handle_rtl(self) -> int:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH: both autopilots switch to their RTL mode."""
        self.enter_mode("RTL")
        return int(mav.MAV_RESULT_ACCEPTED)

    def _cmd_message_interval(self, msg_id_f: float, interval_us: float) -> int:
        if not _finite(msg_id_f, interval_us):
            return int(mav.MAV_RESULT_DENIED)
        msg_id = round(msg_id_f)
        if not self.streamable(msg_id):
            return self.refuse_message_interval(msg_id)
        if interval_us < 0:
            self._stop_stream(msg_id)
            return int(mav.MAV_RESULT_ACCEPTED)
        if interval_us == 0:
            default = self.default_streams().get(msg_id, 0.0)
            if default <= 0:
                self._stop_stream(msg_id)
            else:
                self._set_stream(msg_id, default)
            return int(mav.MAV_RESULT_ACCEPTED)
        interval_us = max(float(interval_us), float(MIN_MESSAGE_INTERVAL_US))
        self._set_stream(msg_id, 1e6 / interval_us)
        return int(mav.MAV_RESULT_ACCEPTED)

    def streamable(self, msg_id: int) -> bool:
        """Whether SET_MESSAGE_INTERVAL can schedule this message on this autopilot."""
        return msg_id in self.MESSAGE_BUILDERS

    def refuse_message_interval(self, msg_id: int) -> int:
        """The answer to SET_MESSAGE_INTERVAL for a message the autopilot cannot stream."""
        return int(mav.MAV_RESULT_DENIED)

    def _cmd_request_message(self, msg_id_f: float, param2: float) -> int | None:
        if not _finite(msg_id_f):
            return int(mav.MAV_RESULT_DENIED)
        msg_id = round(msg_id_f)
        if msg_id == mav.MAVLINK_MSG_ID_PARAM_VALUE:
            return int(mav.MAV_RESULT_UNSUPPORTED)
        builder = self.MESSAGE_BUILDERS.get(msg_id)
        if builder is None or not self.streamable(msg_id):
            return int(mav.MAV_RESULT_DENIED)
        msg = getattr(self, builder)()
        if msg is None:  # not available now (no position, no home, no origin)
            return int(mav.MAV_RESULT_FAILED)
        self.ack(mav.MAV_CMD_REQUEST_MESSAGE, int(mav.MAV_RESULT_ACCEPTED))
        self.send(msg)
        return None

    def _set_stream(self, msg_id: int, rate_hz: float) -> None:
        if rate_hz <= 0:
            self._stop_stream(msg_id)
            return
        interval = max(round(1e9 / rate_hz), MIN_MESSAGE_INTERVAL_US * 1000)
        # Due times on the interval's grid counted from the emulator's start, so lockstep steps
        # (start + k periods) see exactly one per period whatever the vehicle's uptime.
        since = self.t_ns - self.t_start_ns
        first = self.t_start_ns + (since // interval + 1) * interval
        self.streams[msg_id] = Stream(interval, first)
        self._emit_order = None
        self._streams_due_ns = -1
        self.on_stream_changed(msg_id, interval)

    def _stop_stream(self, msg_id: int) -> None:
        if self.streams.pop(msg_id, None) is not None:
            self._emit_order = None
            self._streams_due_ns = -1
            self.on_stream_changed(msg_id, 0)

    def on_stream_changed(self, msg_id: int, interval_ns: int) -> None:
        """A stream was set to `interval_ns` (0: stopped); for a personality's send order."""

    def stream_order(self) -> list[int]:
        """The order of the streams due at one instant: here the order they were asked in
        (the PX4 personality's, unchanged; PX4's own order is not modelled)."""
        return list(self.streams)

    def _on_request_data_stream(self, msg: Any) -> None:
        groups = self.ardupilot_stream_groups()
        if not groups:
            return
        ids = groups.get(msg.req_stream_id, ())
        if msg.req_stream_id == mav.MAV_DATA_STREAM_ALL:
            ids = tuple(i for g in groups.values() for i in g)
        rate = float(msg.req_message_rate) if msg.start_stop else 0.0
        for msg_id in ids:
            self._set_stream(msg_id, rate)

    def _on_set_mode(self, msg: Any) -> None:
        self._remember_sender(msg)  # its ACK goes to whoever asked
        result = self.handle_set_mode(msg.base_mode, float(msg.custom_mode), 0.0)
        self.ack(mav.MAVLINK_MSG_ID_SET_MODE, result)

    def _on_file_transfer_protocol(self, msg: Any) -> None:
        """MAVLink FTP is not implemented (nor advertised): NAK at once (`sitl_plant/ftp.py`)."""
        reply = ftp_reply(msg, self.sysid, self.compid)
        if reply is not None:
            self.send(reply)

    def _on_timesync(self, msg: Any) -> None:
        if msg.tc1 == 0:
            self.send(mav.MAVLink_timesync_message(self.t_ns, msg.ts1))

    def _on_set_gps_global_origin(self, msg: Any) -> None:
        """SET_GPS_GLOBAL_ORIGIN: the EKF origin for a vehicle without GPS (ArduPilot
        `GCS_Common.cpp` `handle_set_gps_global_origin` / `set_ekf_origin`: ignored once an
        origin exists; PX4 `mavlink_receiver.cpp` -> ekf2 `setEkfGlobalOrigin`: ignored while GPS
        is fused). Answered with GPS_GLOBAL_ORIGIN when taken."""
        if not self.origin_accepts_reset() and self.est.origin_lla is not None:
            return
        if not self.est.attitude:
            return  # the EKF has not started yet
        lat, lon, alt = msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3
        if self.estimator.set_origin(lat, lon, alt):
            self._origin_texts_done = False
            self._texts_done.discard("origin")
            self.update_estimator_state()
            origin = self.msg_gps_global_origin()
            if origin is not None:
                self.send(origin)

    def origin_accepts_reset(self) -> bool:
        """Whether a second SET_GPS_GLOBAL_ORIGIN moves an existing EKF origin."""
        return False

    def _on_param_request_list(self, msg: Any) -> None:
        for name in self.params.names:
            self.send(self._param_value(name))

    def _on_param_request_read(self, msg: Any) -> None:
        try:
            if msg.param_index >= 0:
                name = self.params.name_at(msg.param_index)
            else:
                name = _param_id(msg.param_id)
            self.send(self._param_value(name))
        except ParamError:
            pass  # both autopilots stay silent on unknown parameters

    def _on_param_set(self, msg: Any) -> None:
        name = _param_id(msg.param_id)
        if name not in self.params:
            self.statustext(mav.MAV_SEVERITY_WARNING, f"Unknown parameter {name}", key="param")
            return
        try:
            value = self.params.decode(name, msg.param_value, msg.param_type)
            self.params.set(name, value)
        except ParamError as exc:
            self.statustext(mav.MAV_SEVERITY_WARNING, str(exc), key="param")
        self.send(self._param_value(name))  # echo the value now in force

    def _param_value(self, name: str) -> Any:
        value, ptype = self.params.encode(name)
        return mav.MAVLink_param_value_message(
            name.encode("ascii"), value, ptype, len(self.params), self.params.index(name)
        )

    # setpoints --------------------------------------------------------------
    def _note_setpoint(self, sp: InnerSetpoint, type_name: str) -> None:
        if (
            self._last_setpoint_ns is None
            or self.t_ns - self._last_setpoint_ns > SETPOINT_STREAM_GAP_NS
            or type_name != self._setpoint_type
        ):
            self._stream_start_ns = self.t_ns
        self._last_setpoint_ns = self.t_ns
        self._setpoint = sp
        self._setpoint_type = type_name

    def reject_setpoint(self, text: str) -> None:
        self.statustext(mav.MAV_SEVERITY_WARNING, text, key="setpoint:" + text)

    def _apply_if_active(self) -> None:
        sp = self._setpoint
        if (
            self.armed
            and self.setpoint_allowed_mode()
            and sp is not None
            and sp.kind != SetpointKind.POSITION
        ):
            self._fly_setpoint(sp, 0.0)

    def _on_set_attitude_target(self, msg: Any) -> None:
        if msg.target_component not in (0, self.compid):
            return
        sp = self.parse_attitude_target(msg)
        if sp is not None:
            self._note_setpoint(sp, "attitude")
            self._apply_if_active()

    def _on_set_position_target_local_ned(self, msg: Any) -> None:
        if msg.target_component not in (0, self.compid):
            return
        sp = self.parse_position_target(msg)
        if sp is not None:
            self._note_setpoint(sp, "position")

    def _on_set_actuator_control_target(self, msg: Any) -> None:
        sp = self.parse_actuator_target(msg)
        if sp is not None:
            self._note_setpoint(sp, "actuator")
            self._apply_if_active()

    def accepts_setpoint_messages(self) -> bool:
        """False where the autopilot drops setpoints silently (ArduPilot outside GUIDED)."""
        return True

    def parse_actuator_target(self, msg: Any) -> InnerSetpoint | None:
        """Emulator extension (neither PX4 nor ArduPilot has a torque-level offboard input)."""
        if not self.accepts_setpoint_messages():
            return None
        if msg.group_mlx != 0:
            self.reject_setpoint(f"Actuator control group {msg.group_mlx} unsupported")
            return None
        c = [float(v) for v in msg.controls[:4]]
        if not _finite(*c):
            self.reject_setpoint("Actuator setpoint not finite: ignored")
            return None
        if any(abs(v) > 1.0 for v in c[:3]) or not 0.0 <= c[3] <= 1.0:
            self.reject_setpoint("Actuator setpoint out of range: ignored")
            return None
        return InnerSetpoint(SetpointKind.TORQUE, thrust_norm=c[3], torque_norm_frd=np.array(c[:3]))

    def _position_target_common(self, msg: Any) -> InnerSetpoint | None:
        if msg.coordinate_frame not in (mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_NED):
            self.reject_setpoint(f"Position target frame {msg.coordinate_frame} unsupported")
            return None
        tm = int(msg.type_mask)
        pos = np.array([msg.x, msg.y, msg.z], dtype=float)
        vel = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
        acc = np.array([msg.afx, msg.afy, msg.afz], dtype=float)
        pos_ign = tm & 0b111 == 0b111
        vel_ign = tm & 0b111000 == 0b111000
        acc_ign = tm & 0b111000000 == 0b111000000
        if pos_ign and vel_ign:
            self.reject_setpoint("Position target needs position or velocity")
            return None
        checks = [] if pos_ign else list(pos)
        checks += [] if vel_ign else list(vel)
        checks += [] if acc_ign else list(acc)
        yaw = math.nan if tm & 1024 else float(msg.yaw)
        yaw_rate = 0.0 if tm & 2048 else float(msg.yaw_rate)
        if not _finite(*checks, 0.0 if math.isnan(yaw) else yaw, yaw_rate):
            self.reject_setpoint("Position target not finite: ignored")
            return None
        if msg.coordinate_frame == mav.MAV_FRAME_BODY_NED:
            # BODY_NED: offsets/velocities rotated by yaw only, relative to the vehicle.
            cy, sy = math.cos(self.yaw_rad()), math.sin(self.yaw_rad())
            rot = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
            # Only the fields type_mask uses are rotated: an ignored field may hold anything
            # (NaN, inf), and rotating it would spread that into the warnings/errors path.
            if not pos_ign:
                pos = self._meas.pos_ned_m + rot @ pos
            if not vel_ign:
                vel = rot @ vel
            if not acc_ign:
                acc = rot @ acc
        target = PositionTarget(
            np.full(3, math.nan) if pos_ign else pos,
            np.zeros(3) if vel_ign else vel,
            np.zeros(3) if acc_ign else acc,
            yaw,
            yaw_rate,
        )
        return InnerSetpoint(SetpointKind.POSITION, position=target)

    lockstep_marker_id: int | None = None
    """Lockstep: the stream that ends every tick (SYSTEM_TIME; set by the endpoint)."""
    _emit_order: list[tuple[int, Stream]] | None = None  # `stream_order`, until a stream changes
    _streams_due_ns = -1  # vehicle ns: the earliest stream due time (-1: not known yet)

    def streams_due_ns(self) -> int:
        """Vehicle ns of the earliest stream due time (a far future without streams)."""
        due = self._streams_due_ns
        if due < 0:
            due = min((s.next_due_ns for s in self.streams.values()), default=_NEVER_NS)
            self._streams_due_ns = due
        return due

    def _emit_due(self, t_ns: int) -> None:
        if t_ns < self.streams_due_ns():
            return  # (a control tick between due times: nothing to send)
        order = self._emit_order
        if order is None:
            streams = self.streams
            order = self._emit_order = [(i, streams[i]) for i in self.stream_order()]
        fresh = False
        earliest = _NEVER_NS
        for msg_id, stream in order:
            if stream.next_due_ns <= t_ns:
                if not fresh:
                    self._refresh_measurement()
                    fresh = True
                msg = getattr(self, self.MESSAGE_BUILDERS[msg_id])()
                if msg is not None:  # None: the autopilot would not send it now
                    self.send(msg)
                stream.next_due_ns += stream.interval_ns
                if stream.next_due_ns <= t_ns:  # fell behind: skip, never burst
                    stream.next_due_ns = (t_ns // stream.interval_ns + 1) * stream.interval_ns
            if stream.next_due_ns < earliest:
                earliest = stream.next_due_ns
        self._streams_due_ns = earliest


_NEVER_NS = 1 << 62  # vehicle ns: later than any due time


def _param_id(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0].strip()
