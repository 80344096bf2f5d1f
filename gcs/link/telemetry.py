"""Telemetry decoding: the vehicle's state and status from incoming MAVLink messages (ODOMETRY,
or LOCAL_POSITION_NED + ATTITUDE_QUATERNION; HEARTBEAT; EXTENDED_SYS_STATE; STATUSTEXT, chunks
reassembled; GLOBAL_POSITION_INT; what the estimator lacks: GPS_RAW_INT, SYS_STATUS,
GPS_GLOBAL_ORIGIN, HOME_POSITION; the emulator's SIM_TRUTH) — the receiving half of the codec,
next to the link that reads them.

A state is kept only when finite, with a unit quaternion (within 1 %), and newer than the one
held (a duplicate or a reordered message is dropped). Clocks: `state_local_ns` is on the link
clock; every state's `t_s` is vehicle time.

The pair (ArduPilot; PX4 without ODOMETRY): each LOCAL_POSITION_NED completes a state with the
newest ATTITUDE_QUATERNION. ArduPilot sends the attitude first (a deferred bucket goes lowest
`ap_message` id first, `libraries/GCS_MAVLink/GCS_Common.cpp`
`next_deferred_bucket_message_to_send`; MSG_ATTITUDE_QUATERNION = 2, MSG_LOCAL_POSITION = 49 in
`ap_message.h`), so that is the attitude of the same instant; the stamps are not asked to match
(each message stamps its own `AP_HAL::millis()`). The emulator's ArduPilot sends in that
order too (`sitl_plant/personality/ardupilot_send_order.py`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from flightdefs.mavlink_ids import (
    MAV_FRAME_BODY_FRD,
    MAV_FRAME_BODY_NED,
    MAV_LANDED_STATE_ON_GROUND,
    MAV_SYS_STATUS_AHRS,
    MAV_SYS_STATUS_SENSOR_GPS,
    SIM_TRUTH_NAME,
)
from flightdefs.rotations import quat_rotate
from gcs.autopilot import AutopilotFacts, Mode, is_armed
from gcs.link.statustext import StatustextAssembler
from gcs.types import VehicleState

if TYPE_CHECKING:
    from gcs.link.connection import MavlinkLink

STATE_SOURCE_ODOMETRY = "ODOMETRY"
STATE_SOURCE_PAIR = "LOCAL_POSITION_NED+ATTITUDE_QUATERNION"
STATUSTEXT_KEEP = 100  # the newest STATUSTEXTs kept (the list is trimmed at twice this)
# vehicle s: a state stamped this much before the newest is a new clock (a reboot restarts the
# vehicle clock near 0; a stray far-future stamp would otherwise hide every later state), not
# a reordered frame (those are late by a few link latencies)
CLOCK_RESTART_S = 5.0


def truth_from_debug_array(msg: Any) -> VehicleState | None:
    """The emulator's SIM_TRUTH DEBUG_FLOAT_ARRAY (docs/emulator.md: data[0:13] = true pos,
    vel, q [w, x, y, z], omega; time_usec = vehicle time) as a state; None for anything else."""
    name = msg.name
    if isinstance(name, bytes):
        name = name.decode("ascii", "replace")
    if str(name).rstrip("\0") != SIM_TRUTH_NAME:
        return None
    d = [float(x) for x in msg.data[:13]]
    if len(d) < 13 or not all(map(math.isfinite, d)):
        return None
    q = np.array(d[6:10])
    n = float(np.linalg.norm(q))
    if abs(n - 1.0) > 0.01:
        return None
    return VehicleState(
        t_s=msg.time_usec * 1e-6,
        pos_ned_m=np.array(d[0:3]),
        vel_ned_m_s=np.array(d[3:6]),
        q_ned_frd=q / n,
        omega_frd_rad_s=np.array(d[10:13]),
    )


@dataclass(frozen=True)
class EstimatorView:
    """What the vehicle has said about its estimator, for the preflight's wait (None: it has
    not said). `local_position`: a LOCAL_POSITION_NED arrived (both autopilots send it only
    once the horizontal position is valid); `origin_known`: a GPS_GLOBAL_ORIGIN or a
    HOME_POSITION arrived (there is an EKF origin); `global_position`: a GLOBAL_POSITION_INT
    with a location."""

    local_position: bool
    global_position: bool
    origin_known: bool
    gps_fix_type: int | None
    gps_present: bool | None
    ahrs_healthy: bool | None
    last_text: str = ""


class VehicleStatus:
    """The vehicle's status messages, for any port that sees the raw messages: STATUSTEXT
    (chunks reassembled), GLOBAL_POSITION_INT's altitude, the estimator's progress (GPS_RAW_INT,
    SYS_STATUS, LOCAL_POSITION_NED, GPS_GLOBAL_ORIGIN, HOME_POSITION) and the emulator's
    SIM_TRUTH. `handle` returns the whole STATUSTEXTs the message completed."""

    def __init__(self) -> None:
        self.statustexts: list[str] = []
        self.amsl_m: float | None = None
        self.local_position_seen = False
        self.gps_fix_type: int | None = None
        self.sys_status: tuple[int, int, int] | None = None  # present, enabled, healthy bits
        self.origin_seen = False
        self.truth: VehicleState | None = None  # the emulator's SIM_TRUTH (vehicle time)
        self.truth_updates = 0
        self._texts = StatustextAssembler()

    def handle(self, msg: Any) -> list[tuple[str, int]]:
        t = msg.get_type()
        if t == "STATUSTEXT":
            texts = self._texts.add(
                str(msg.text), int(msg.severity), int(getattr(msg, "id", 0) or 0),
                int(getattr(msg, "chunk_seq", 0) or 0),
            )  # fmt: skip
            self.statustexts.extend(text for text, _ in texts)
            if len(self.statustexts) > 2 * STATUSTEXT_KEEP:  # bounded, trimmed in place
                del self.statustexts[:-STATUSTEXT_KEEP]
            return texts
        if t == "GLOBAL_POSITION_INT":
            if msg.lat != 0 or msg.lon != 0 or msg.alt != 0:
                self.amsl_m = msg.alt / 1000.0  # ArduPilot sends zeros before it has one
        elif t == "LOCAL_POSITION_NED":
            self.local_position_seen = True
        elif t == "DEBUG_FLOAT_ARRAY":
            truth = truth_from_debug_array(msg)
            if truth is not None and (self.truth is None or truth.t_s > self.truth.t_s):
                self.truth = truth
                self.truth_updates += 1
        elif t == "GPS_RAW_INT":
            self.gps_fix_type = int(msg.fix_type)
        elif t == "SYS_STATUS":
            self.sys_status = (int(msg.onboard_control_sensors_present),
                               int(msg.onboard_control_sensors_enabled),
                               int(msg.onboard_control_sensors_health))  # fmt: skip
        elif t in ("GPS_GLOBAL_ORIGIN", "HOME_POSITION"):
            self.origin_seen = True
        return []

    @property
    def gps_present(self) -> bool | None:
        """SYS_STATUS lists a GPS receiver (None before any SYS_STATUS)."""
        if self.sys_status is None:
            return None
        return bool(self.sys_status[0] & MAV_SYS_STATUS_SENSOR_GPS)

    def estimator_view(self) -> EstimatorView:
        ahrs: bool | None = None
        if self.sys_status is not None and self.sys_status[0] & MAV_SYS_STATUS_AHRS:
            ahrs = bool(self.sys_status[2] & MAV_SYS_STATUS_AHRS)
        return EstimatorView(
            local_position=self.local_position_seen,
            global_position=self.amsl_m is not None,
            origin_known=self.origin_seen,
            gps_fix_type=self.gps_fix_type,
            gps_present=self.gps_present,
            ahrs_healthy=ahrs,
            last_text=self.statustexts[-1] if self.statustexts else "",
        )


class TelemetryTracker:
    """Vehicle state and status from incoming messages (ODOMETRY, or LOCAL_POSITION_NED +
    ATTITUDE_QUATERNION; HEARTBEAT; EXTENDED_SYS_STATE; the rest through `VehicleStatus`)."""

    def __init__(self, link: MavlinkLink, facts: AutopilotFacts | None) -> None:
        self.link = link
        self.facts = facts
        self.state: VehicleState | None = None
        self.state_local_ns = 0  # link clock when the newest state arrived
        self.source = ""
        self.updates = 0
        self._lpn: Any = None
        self._att: Any = None
        self.mode = Mode.OTHER
        self.mode_name = "?"
        self.armed = False
        self.landed_state = 0
        self.status = VehicleStatus()
        self.on_text: Callable[[str, int], None] | None = None
        link.handlers.append(self.handle)

    @property
    def statustexts(self) -> list[str]:
        return self.status.statustexts

    @property
    def amsl_m(self) -> float | None:
        return self.status.amsl_m

    @property
    def truth(self) -> VehicleState | None:
        return self.status.truth

    def handle(self, msg: Any) -> None:
        t = msg.get_type()
        if t == "ODOMETRY":
            self._odometry(msg)
        elif t == "LOCAL_POSITION_NED":
            self._lpn = msg
            self.status.handle(msg)
            if self.source != STATE_SOURCE_ODOMETRY:
                self._combine()
        elif t == "ATTITUDE_QUATERNION":
            self._att = msg
        elif t == "HEARTBEAT" and msg.get_srcComponent() == self.link.target_component:
            self.armed = is_armed(int(msg.base_mode))
            if self.facts is not None:
                self.mode, self.mode_name = self.facts.decode_mode(int(msg.custom_mode))
        elif t == "EXTENDED_SYS_STATE":
            self.landed_state = int(msg.landed_state)
        else:
            for text, severity in self.status.handle(msg):
                if self.on_text is not None:
                    self.on_text(text, severity)

    @property
    def landed(self) -> bool | None:
        """EXTENDED_SYS_STATE's landed state: on the ground or not (None: not reported)."""
        if self.landed_state:
            return self.landed_state == MAV_LANDED_STATE_ON_GROUND
        return None

    def _is_stale(self, t_s: float) -> bool:
        """A duplicate or reordered state (keep the newest); a stamp more than
        CLOCK_RESTART_S before the newest is a restarted vehicle clock and is taken."""
        newest = self.state
        return newest is not None and newest.t_s - CLOCK_RESTART_S <= t_s <= newest.t_s

    def _set(self, state: VehicleState, source: str) -> None:
        if self._is_stale(state.t_s):
            return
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
        if self._is_stale(t_s):
            return  # duplicate or reordered: keep the newest (what `_set` would decide)
        state = VehicleState(
            t_s=t_s,
            pos_ned_m=np.array(pos, dtype=float),
            vel_ned_m_s=vel,
            q_ned_frd=q / norm,
            omega_frd_rad_s=np.array(omega, dtype=float),
        )
        self._set(state, STATE_SOURCE_ODOMETRY)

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
            self._set(state, STATE_SOURCE_PAIR)


def _finite_state(s: VehicleState) -> bool:
    isfinite = math.isfinite
    return (
        all(map(isfinite, s.pos_ned_m.tolist()))
        and all(map(isfinite, s.vel_ned_m_s.tolist()))
        and all(map(isfinite, s.omega_frd_rad_s.tolist()))
    )
