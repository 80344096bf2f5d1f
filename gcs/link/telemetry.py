"""Telemetry decoding: the vehicle's state and status from incoming MAVLink messages (ODOMETRY,
or LOCAL_POSITION_NED + ATTITUDE_QUATERNION; HEARTBEAT; EXTENDED_SYS_STATE; STATUSTEXT;
GLOBAL_POSITION_INT) — the receiving half of the codec, next to the link that reads them.

A state is kept only when finite, with a unit quaternion (within 1 %), and newer than the one
held (a duplicate or a reordered message is dropped).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from gcs.autopilot import AutopilotFacts, Mode, is_armed
from gcs.link.mavlink_ids import MAV_FRAME_BODY_FRD, MAV_FRAME_BODY_NED, MAV_LANDED_STATE_ON_GROUND
from gcs.types import VehicleState
from trajectories.rotations import quat_rotate

if TYPE_CHECKING:
    from gcs.link.connection import MavlinkLink

STATE_SOURCE_ODOMETRY = "ODOMETRY"
STATE_SOURCE_PAIR = "LOCAL_POSITION_NED+ATTITUDE_QUATERNION"


class TelemetryTracker:
    """Vehicle state and status from incoming messages (ODOMETRY, or LOCAL_POSITION_NED +
    ATTITUDE_QUATERNION; HEARTBEAT; EXTENDED_SYS_STATE; STATUSTEXT)."""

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
        elif t == "STATUSTEXT":
            text = str(msg.text).rstrip("\0")
            self.statustexts.append(text)
            if self.on_text is not None:
                self.on_text(text, int(msg.severity))
        elif t == "GLOBAL_POSITION_INT":
            self.amsl_m = msg.alt / 1000.0

    @property
    def landed(self) -> bool | None:
        """EXTENDED_SYS_STATE's landed state: on the ground or not (None: not reported)."""
        if self.landed_state:
            return self.landed_state == MAV_LANDED_STATE_ON_GROUND
        return None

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
