"""ArduPilot Copter personality: mode numbers, GUIDED setpoint rules, GUID_TIMEOUT, streams
only on request, ArduPilot parameter encoding (integers as float values).

Modes: STABILIZE 0, ALT_HOLD 2, GUIDED 4, LOITER 5, RTL 6, LAND 9, BRAKE 17, GUIDED_NOGPS 20.
SET_ATTITUDE_TARGET is used only in GUIDED / GUIDED_NOGPS (silently dropped otherwise); its
thrust is a climb rate (0.5 = hold) unless GUID_OPTIONS bit 3 (8) makes it a thrust.

Every motor output goes through ArduCopter's spool logic, land detector and crash check
(`sitl_plant/ardupilot_motors.py`) as `ModeGuided::angle_control_run` uses them: for
ARMING_DELAY_SEC (2 s) after arming the motor interlock is off and the motors stay shut down
(`Copter::motors_output`); while
`land_complete` is set the attitude controller is relaxed and the throttle is zero; a positive
thrust (or climb rate) then asks for THROTTLE_UNLIMITED and clears `land_complete` only once
the motors are there (MOT_SPOOL_TIME); GUIDED thrust goes through
`set_throttle_out(thrust, apply_angle_boost=true)` (ATC_ANGLE_BOOST).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from sitl_plant.ardupilot_motors import (
    GROUND_IDLE,
    THROTTLE_UNLIMITED,
    CrashCheck,
    DesiredSpool,
    LandDetector,
    Spool,
    angle_boost,
    arming_delay_over,
)
from sitl_plant.params_store import MAV_PARAM_TYPE_INT8 as I8
from sitl_plant.params_store import MAV_PARAM_TYPE_INT16 as I16
from sitl_plant.params_store import MAV_PARAM_TYPE_INT32 as I32
from sitl_plant.params_store import MAV_PARAM_TYPE_REAL32 as F32
from sitl_plant.params_store import ParamSpec
from sitl_plant.personality.base import InnerSetpoint, NavState, Personality
from sitl_plant.personality.telemetry import MSG_ID_DEBUG_FLOAT_ARRAY
from sitl_plant.position_control import PositionTarget
from trajectories.rotations import FloatArray, euler_from_quat, quat_from_euler, rotmat_from_quat

COPTER_MODES = {
    0: "STABILIZE",
    2: "ALT_HOLD",
    4: "GUIDED",
    5: "LOITER",
    6: "RTL",
    9: "LAND",
    17: "BRAKE",
    20: "GUIDED_NOGPS",
}
MODE_NUMBERS = {name: num for num, name in COPTER_MODES.items()}
ARMABLE_MODES = frozenset({"STABILIZE", "ALT_HOLD", "GUIDED", "LOITER", "GUIDED_NOGPS"})
TAKEOFF_MODES = frozenset({"GUIDED", "LOITER", "ALT_HOLD"})
GUIDED_MODES = frozenset({"GUIDED", "GUIDED_NOGPS"})
# Mode::requires_GPS(): these need a position estimate (Copter::set_mode refuses them armed
# without one, "Mode change to GUIDED failed: requires position"; arming checks likewise).
POSITION_MODES = frozenset({"GUIDED", "LOITER", "RTL", "BRAKE"})
MANUAL_THROTTLE_MODES = frozenset({"STABILIZE"})
LANDING_MODES = frozenset({"LAND"})
GUID_OPTION_THRUST = 8  # bit 3: SET_ATTITUDE_TARGET thrust is thrust, not climb rate
FORCE_ARM_MAGIC = 2989
FORCE_DISARM_MAGIC = 21196

# FS_GCS_ENABLE: 1 RTL, 2 RTL (continue mission), 3 SmartRTL->RTL, 4 SmartRTL->Land, 5 Land
GCS_FS_ACTIONS = {1: "RTL", 2: "RTL", 3: "RTL", 4: "LAND", 5: "LAND"}


class ArduPilotPersonality(Personality):
    AUTOPILOT_ID = mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    NAME = "ardupilot"
    PARAM_ENCODING = "ardupilot"
    HOVER_PARAM = "MOT_THST_HOVER"
    GCS_LOSS_ACTION_PARAM = "FS_GCS_ENABLE"
    GCS_LOSS_TIMEOUT_PARAM = "FS_GCS_TIMEOUT"
    EKF_NOT_READY_TEXT = "PreArm: EKF not ready (waiting for GPS)"

    def param_specs(self) -> list[ParamSpec]:
        # The configured hover throttle; MOT_HOVER_LEARN (default 2) then learns the true one
        # in level hover and keeps it (`learn_hover_throttle`).
        hover = self.configured_hover_norm()
        return [
            ParamSpec("GUID_OPTIONS", 0, I32, 0, 1 << 20),
            ParamSpec("GUID_TIMEOUT", 3.0, F32, 0.1, 5.0),
            ParamSpec("MOT_THST_HOVER", round(hover, 4), F32, 0.125, 0.6875),
            ParamSpec("MOT_HOVER_LEARN", 2, I8, 0, 2),
            ParamSpec("MOT_SPOOL_TIME", 0.5, F32, 0.05, 2.0),
            ParamSpec("MOT_SPIN_ARM", 0.10, F32, 0.0, 0.2),
            ParamSpec("MOT_SPIN_MIN", 0.15, F32, 0.0, 0.3),
            ParamSpec("MOT_BAT_VOLT_MAX", 0.0, F32, 0.0, 100.0),
            ParamSpec("ATC_ANGLE_BOOST", 1, I8, 0, 1),
            ParamSpec("FS_GCS_ENABLE", 0, I8, 0, 7),
            ParamSpec("FS_GCS_TIMEOUT", 5.0, F32, 2.0, 120.0),
            ParamSpec("SYSID_MYGCS", 255, I16, 1, 255),
            ParamSpec("SYSID_THISMAV", 1, I16, 1, 255, True),
            ParamSpec("DISARM_DELAY", 10, I8, 0, 127),
            ParamSpec("WPNAV_SPEED", 500.0, F32, 20.0, 2000.0),
            ParamSpec("WPNAV_SPEED_UP", 250.0, F32, 10.0, 1000.0),
            ParamSpec("WPNAV_SPEED_DN", 150.0, F32, 10.0, 500.0),
            ParamSpec("LAND_SPEED", 50.0, F32, 30.0, 200.0),
            ParamSpec("RTL_ALT", 1500.0, F32, 200.0, 300000.0),
            ParamSpec("PILOT_TKOFF_ALT", 0.0, F32, 0.0, 1000.0),
            ParamSpec("ANGLE_MAX", 3000.0, I16, 1000, 8000),
        ]

    def boot_mode(self) -> str:
        return "STABILIZE"

    def nav_mode_for(self, mode: str) -> str | None:
        return {
            "GUIDED": "hold",
            "LOITER": "hold",
            "ALT_HOLD": "hold",
            "BRAKE": "hold",
            "LAND": "land",
            "RTL": "rtl",
        }.get(mode)

    def default_streams(self) -> dict[int, float]:
        return {mav.MAVLINK_MSG_ID_HEARTBEAT: 1.0}

    def ardupilot_stream_groups(self) -> dict[int, tuple[int, ...]]:
        return {
            mav.MAV_DATA_STREAM_RAW_SENSORS: (mav.MAVLINK_MSG_ID_HIGHRES_IMU,),
            mav.MAV_DATA_STREAM_EXTENDED_STATUS: (
                mav.MAVLINK_MSG_ID_SYS_STATUS,
                mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                mav.MAVLINK_MSG_ID_GPS_RAW_INT,
            ),
            mav.MAV_DATA_STREAM_POSITION: (
                mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
            ),
            mav.MAV_DATA_STREAM_EXTRA1: (mav.MAVLINK_MSG_ID_ATTITUDE,),
            mav.MAV_DATA_STREAM_EXTRA3: (mav.MAVLINK_MSG_ID_SYSTEM_TIME,),
        }

    def custom_mode(self) -> int:
        return MODE_NUMBERS[self.mode]

    def base_mode_flags(self) -> int:
        flags = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode in GUIDED_MODES or self.mode in ("RTL", "LAND"):
            flags |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.mode in ("STABILIZE", "ALT_HOLD", "LOITER"):
            flags |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        return int(flags)

    def flight_sw_version(self) -> int:
        return (4 << 24) | (5 << 16) | (0 << 8) | 255  # 4.5.0 official

    def capabilities(self) -> int:
        return super().capabilities() | int(
            mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
            | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        )

    def params_gcs_sysid(self) -> int:
        return self.params.get_int("SYSID_MYGCS")

    def land_speed_m_s(self) -> float:
        return self.params.get("LAND_SPEED") / 100.0

    def takeoff_speed_m_s(self) -> float:
        return self.params.get("WPNAV_SPEED_UP") / 100.0

    def rtl_altitude_m(self) -> float:
        return self.params.get("RTL_ALT") / 100.0

    def rtl_speed_m_s(self) -> float:
        return self.params.get("WPNAV_SPEED") / 100.0

    # ---------------------------------------------------------------- arming & modes
    def arming_check(self) -> str | None:
        """AP_Arming_Copter: the EKF attitude first, then the mode, then (for a mode that
        requires GPS) a position estimate ("Need Position Estimate", mandatory_gps_checks)."""
        if self.estimator_not_ready():
            return self.EKF_NOT_READY_TEXT
        if not self.est.attitude:
            return "PreArm: EKF attitude is bad"
        if self.mode not in ARMABLE_MODES:
            return "Arm: Mode not armable"
        if self.mode in POSITION_MODES and not self.position_ok():
            return "PreArm: Need Position Estimate"
        return None

    def position_ok(self) -> bool:
        """Copter::position_ok / ekf_has_absolute_position: a position and an EKF origin."""
        return self.est.global_position

    def home_allowed(self) -> bool:
        return self.est.global_position

    def estimator_texts(self) -> dict[str, list[str]]:
        """What ArduCopter SITL prints while its EKF3 (two IMU lanes) comes up."""
        lanes = ("IMU0", "IMU1")
        texts = {
            "attitude": [f"EKF3 {i} tilt alignment complete" for i in lanes]
            + [f"EKF3 {i} MAG0 initial yaw alignment complete" for i in lanes],
            "gps_detected": ["GPS 1: detected u-blox"],
            "origin": [f"EKF3 {i} origin set" for i in lanes],
        }
        source = "GPS" if self.estimator.config.gps else "external nav data"
        texts["position"] = [f"EKF3 {i} is using {source}" for i in lanes]
        return texts

    def streamable(self, msg_id: int) -> bool:
        """ArduPilot has no ap_message for ODOMETRY (GCS_Common.cpp mavlink_id_to_ap_message_id);
        DEBUG_FLOAT_ARRAY is the emulator's opt-in truth stream (an extension)."""
        if msg_id == mav.MAVLINK_MSG_ID_ODOMETRY:
            return False
        return msg_id in self.MESSAGE_BUILDERS or msg_id == MSG_ID_DEBUG_FLOAT_ARRAY

    def refuse_message_interval(self, msg_id: int) -> int:
        """GCS_MAVLINK::set_mavlink_message_id_interval (SITL builds) + MAV_RESULT_DENIED."""
        self.statustext(mav.MAV_SEVERITY_INFO, f"No ap_message for mavlink id ({msg_id})")
        return int(mav.MAV_RESULT_DENIED)

    def msg_home_position(self) -> object:
        """GCS_Common.cpp send_home_position: the home Location only; the local x, y, z (and
        the approach vector) are sent as zeros, wherever home is in the EKF's frame."""
        msg = super().msg_home_position()
        if msg is not None:
            msg.x = msg.y = msg.z = 0.0
        return msg

    def stale_global_position(self, hdg_cdeg: int) -> object:
        """send_global_position_int ignores get_location's result ("we send stale data"):
        without a position the message still goes out, with a zero location."""
        v = self._meas.vel_ned_m_s if self.est.local_position else np.zeros(3)
        return mav.MAVLink_global_position_int_message(
            self._boot_ms(), 0, 0, 0, 0,
            round(v[0] * 100), round(v[1] * 100), round(v[2] * 100), hdg_cdeg,
        )  # fmt: skip

    def command(self, cmd: int, p: tuple[float, ...], msg: Any) -> int | None:
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            magic = round(p[1]) if math.isfinite(p[1]) else 0
            if not math.isfinite(p[0]):
                return int(mav.MAV_RESULT_DENIED)
            if p[0] > 0.5:
                result = self.arm(magic in (FORCE_ARM_MAGIC, FORCE_DISARM_MAGIC))
                # ArduPilot answers a refused arm with MAV_RESULT_FAILED.
                if result != mav.MAV_RESULT_ACCEPTED:
                    return int(mav.MAV_RESULT_FAILED)
                return result
            result = self.disarm_request(magic == FORCE_DISARM_MAGIC)
            return int(mav.MAV_RESULT_FAILED) if result != mav.MAV_RESULT_ACCEPTED else result
        return super().command(cmd, p, msg)

    def disarm_delay_ns(self) -> int | None:
        seconds = self.params.get_int("DISARM_DELAY")
        return None if seconds <= 0 else seconds * 1_000_000_000

    def handle_set_mode(self, base_mode: int, custom: float, sub: float) -> int:
        if not math.isfinite(custom):
            return int(mav.MAV_RESULT_FAILED)
        mode = COPTER_MODES.get(round(custom))
        if mode is None:
            self.statustext(mav.MAV_SEVERITY_WARNING, f"Mode change to {round(custom)} failed")
            return int(mav.MAV_RESULT_FAILED)
        if self.armed and mode in POSITION_MODES and not self.position_ok():
            # Copter::set_mode (checks only when armed; disarmed, arming checks take over).
            self.statustext(
                mav.MAV_SEVERITY_WARNING, f"Mode change to {mode} failed: requires position"
            )
            return int(mav.MAV_RESULT_FAILED)
        if mode != self.mode:
            self.failsafe = False
            self._forget_setpoint()
            self.enter_mode(mode)
        return int(mav.MAV_RESULT_ACCEPTED)

    def _forget_setpoint(self) -> None:
        """Drop the GUIDED target and its stream (a new mode or a takeoff starts afresh)."""
        self._setpoint = None
        self._last_setpoint_ns = None

    def handle_takeoff(self, p: Any) -> int:
        alt = p[6]
        if not self.armed or self.mode not in TAKEOFF_MODES or not self.landed:
            self.statustext(mav.MAV_SEVERITY_WARNING, "Takeoff refused: arm in GUIDED first")
            return int(mav.MAV_RESULT_FAILED)
        if not math.isfinite(alt) or alt <= 0.0:
            return int(mav.MAV_RESULT_FAILED)
        self._forget_setpoint()  # a takeoff replaces any attitude/position target
        self.start_takeoff(float(alt))
        self.statustext(mav.MAV_SEVERITY_INFO, f"Takeoff to {alt:.1f} m")
        return int(mav.MAV_RESULT_ACCEPTED)

    def fly_manual(self) -> None:
        # STABILIZE with no RC: throttle stick low, level attitude -> motors at idle.
        self._idle_on_ground()

    # ---------------------------------------------------------------- setpoints & failsafes
    def setpoint_allowed_mode(self) -> bool:
        return self.mode in GUIDED_MODES

    def accepts_setpoint_messages(self) -> bool:
        return self.mode in GUIDED_MODES

    def _note_setpoint(self, sp: InnerSetpoint, type_name: str) -> None:
        super()._note_setpoint(sp, type_name)
        self._nav = None  # the newest setpoint replaces takeoff/hold, as in ArduPilot
        self._guid_timed_out = False

    _guid_timed_out = False

    def _guided_init_hold(self) -> None:
        """ArduPilot `mode_guided.init(true)` on an invalid target: stop and hold here, no text."""
        self._setpoint = None
        self._applied = None
        pos = np.array(self.measurement.pos_ned_m, dtype=float)
        self.pos_ctrl.reset(self.yaw_rad())
        self._nav = NavState("hold", PositionTarget.hold(pos, self.yaw_rad()))

    def parse_attitude_target(self, msg: Any) -> InnerSetpoint | None:
        """GCS_Mavlink.cpp handle_message_set_attitude_target, rule for rule."""
        if self.mode not in GUIDED_MODES:
            return None  # ArduPilot drops it silently, no ACK, no text
        tm = int(msg.type_mask)
        rate_bits = tm & 0b111
        attitude_ignore = bool(tm & 128)
        if tm & 64:  # throttle ignored: "the throttle input is not defined"
            self._guided_init_hold()
            return None
        q: FloatArray | None = None
        if not attitude_ignore:
            q = np.array([float(v) for v in msg.q])
            # Quaternion::is_unit_length(): |q|^2 within 1e-3 of 1 (NaN fails the test).
            if not abs(float(q @ q) - 1.0) < 1e-3:
                self._guided_init_hold()
                return None
        omega = np.zeros(3)
        if rate_bits == 0:
            omega = np.array(
                [float(msg.body_roll_rate), float(msg.body_pitch_rate), float(msg.body_yaw_rate)]
            )
            if not np.all(np.isfinite(omega)):
                # Emulator deviation (safety): ArduPilot passes non-finite rates on.
                self._guided_init_hold()
                return None
        elif rate_bits != 0b111:  # "the body rates are ill-defined"
            self._guided_init_hold()
            return None
        thrust = float(msg.thrust)
        if self.params.get_int("GUID_OPTIONS") & GUID_OPTION_THRUST:
            # constrain_float(thrust, -1, 1); AP_Math's constrain maps NaN to the midpoint.
            thrust_norm = 0.0 if math.isnan(thrust) else min(max(thrust, -1.0), 1.0)
            climb = math.nan
        else:
            t = 0.5 if math.isnan(thrust) else min(max(thrust, 0.0), 1.0)
            up = self.params.get("WPNAV_SPEED_UP") / 100.0
            dn = self.params.get("WPNAV_SPEED_DN") / 100.0
            climb = (t - 0.5) * 2.0 * (up if t >= 0.5 else dn)
            thrust_norm = math.nan
        if q is None:  # attitude ignored: rate control (zero rates if all rates ignored)
            return InnerSetpoint(
                "rates", omega_frd_rad_s=omega, thrust_norm=thrust_norm, climb_rate_up_m_s=climb
            )
        return InnerSetpoint(
            "attitude", q_ned_frd=q / math.sqrt(float(q @ q)), omega_frd_rad_s=omega,
            thrust_norm=thrust_norm, climb_rate_up_m_s=climb,
        )  # fmt: skip

    def parse_position_target(self, msg: Any) -> InnerSetpoint | None:
        if self.mode != "GUIDED":
            return None
        return self._position_target_common(msg)

    def setpoint_loss_check(self) -> None:
        if self.mode not in GUIDED_MODES or self._setpoint is None or self._guid_timed_out:
            return
        sp = self._setpoint
        silence = self.setpoint_silence_ns()
        if silence is None or silence <= self.params.get("GUID_TIMEOUT") * 1e9:
            return
        if (
            sp.kind == "position"
            and sp.position is not None
            and not np.all(np.isnan(sp.position.pos_ned_m))
        ):
            return  # position targets do not time out
        self._guid_timed_out = True
        yaw = euler_from_quat(self.measurement.q_ned_frd)[2]
        self._setpoint = InnerSetpoint(
            "attitude", q_ned_frd=quat_from_euler(0.0, 0.0, yaw), climb_rate_up_m_s=0.0
        )

    def gcs_loss_action(self) -> None:
        self.failsafe = True
        mode = GCS_FS_ACTIONS.get(self.params.get_int("FS_GCS_ENABLE"), "LAND")
        self._setpoint = None
        self.enter_mode(mode, reason="GCS Failsafe")

    # ---------------------------------------------------------------- motors and land detector
    _spool: Spool | None = None
    _land: LandDetector | None = None
    _crash: CrashCheck | None = None
    _in_setpoint = False
    _request: tuple[str, Any, float, Any, bool] | None = None  # kind, q/omega, thrust, ff, boost
    _desired = DesiredSpool.SHUT_DOWN
    _throttle = 0.0  # throttle after angle boost (motors->get_throttle())
    _throttle_lower = True
    _target_tilt = 0.0
    _angle_error = 0.0
    _accel_f: FloatArray | None = None

    def motors(self) -> tuple[Spool, LandDetector]:
        if self._spool is None or self._land is None:
            g = self.params.get
            self._spool = Spool(g("MOT_SPOOL_TIME"), g("MOT_SPIN_ARM"), g("MOT_SPIN_MIN"))
            self._land = LandDetector()
            self._crash = CrashCheck()
        return self._spool, self._land

    def on_param_changed(self, name: str, value: float) -> None:
        super().on_param_changed(name, value)
        if self._spool is not None and name.startswith(("MOT_SPOOL", "MOT_SPIN")):
            g = self.params.get
            self._spool.spool_time_s = g("MOT_SPOOL_TIME")
            self._spool.spin_arm, self._spool.spin_min = g("MOT_SPIN_ARM"), g("MOT_SPIN_MIN")

    def land_detected(self) -> bool:
        return self.motors()[1].land_complete

    def landed_state(self) -> int:
        """Copter's EXTENDED_SYS_STATE: land_complete -> on the ground."""
        if not self.armed or self.land_detected():
            return int(mav.MAV_LANDED_STATE_ON_GROUND)
        return super().landed_state()

    def ground_idle(self, wants_up: bool) -> bool:
        return self.land_detected() and not wants_up

    def shape_position_output(self, q: FloatArray, thrust_norm: float) -> tuple[FloatArray, float]:
        """Descending onto the ground, the z controller winds the throttle down to zero (the
        lower limit the land detector waits for; the emulator's cascade stops at 12 %), and once
        `land_complete_maybe` the horizontal controller is relaxed "to prevent tipping over"
        (config.h LAND_DETECTOR_MAYBE_TRIGGER_SEC): a level attitude."""
        if self.motors()[1].land_complete_maybe and self.nav_wants_down():
            q = quat_from_euler(0.0, 0.0, euler_from_quat(q)[2])
        if self._meas.landed and self.nav_wants_down():
            return q, 0.0
        return q, thrust_norm

    def _fly_setpoint(self, sp: InnerSetpoint, dt_s: float) -> None:
        self._in_setpoint = True
        try:
            super()._fly_setpoint(sp, dt_s)
        finally:
            self._in_setpoint = False

    def _boost_wanted(self) -> bool:
        """GUIDED thrust (GUID_OPTIONS bit 3) goes through set_throttle_out(.., true, ..)."""
        return self._in_setpoint and bool(self.params.get_int("GUID_OPTIONS") & GUID_OPTION_THRUST)

    def out_attitude(self, q: FloatArray, thrust_norm: float, omega_ff: FloatArray) -> None:
        self._request = ("attitude", q, thrust_norm, omega_ff, self._boost_wanted())
        self._apply_output()

    def out_rates(self, omega: FloatArray, thrust_norm: float) -> None:
        self._request = ("rates", omega, thrust_norm, None, self._boost_wanted())
        self._apply_output()

    def out_torque(self, thrust_norm: float, torque_frd_nm: FloatArray) -> None:
        self._request = ("torque", torque_frd_nm, thrust_norm, None, False)
        self._apply_output()

    def out_motors_off(self) -> None:
        self._request = None
        super().out_motors_off()

    def _positive(self) -> bool:
        """angle_control_run's positive_thrust_or_climbrate (a take-off request); for the
        navigator's modes: a target above, or a take-off."""
        sp = self._setpoint
        if self.setpoint_allowed_mode() and sp is not None and self._nav_is_offboard():
            if sp.kind == "position":
                return self.nav_wants_up()
            if math.isfinite(sp.thrust_norm):
                return sp.thrust_norm > 0.0
            return sp.climb_rate_up_m_s > 0.0
        return self._nav is not None and self.nav_wants_up()

    def _apply_output(self) -> None:
        """Shape the request as AP_Motors would and hand it to the simulator."""
        spool, land = self.motors()
        req = self._request
        if not self.armed or req is None:
            return
        q_now = self._meas.q_ned_frd
        cos_now = float(rotmat_from_quat(q_now)[2, 2])
        if land.land_complete:
            # make_safe_ground_handling / zero_throttle_and_relax_ac: target = current attitude,
            # integrators reset, no throttle; spool up only for a take-off request.
            self._desired = (
                DesiredSpool.THROTTLE_UNLIMITED if self._positive() else DesiredSpool.GROUND_IDLE
            )
            self._throttle, self._throttle_lower = 0.0, True
            self._target_tilt, self._angle_error = math.acos(min(1.0, cos_now)), 0.0
            self._last_thrust_cmd = 0.0
            self.sim.freeze_rate_integrators(True)
            self.sim.command_attitude(self.sim_attitude(q_now), 0.0, np.zeros(3))
            return
        self._desired = DesiredSpool.THROTTLE_UNLIMITED
        kind, target, thrust, ff, boost = req
        enabled = self.params.get_int("ATC_ANGLE_BOOST") == 1
        throttle = angle_boost(thrust, cos_now, enabled) if boost else thrust
        self._throttle = throttle
        out, self._throttle_lower = spool.output(throttle)
        self._last_thrust_cmd = out
        self.sim.freeze_rate_integrators(False)
        if kind == "attitude":
            self._target_tilt = math.acos(
                min(1.0, max(-1.0, float(rotmat_from_quat(target)[2, 2])))
            )
            dot = min(1.0, abs(float(np.dot(target, q_now))))
            self._angle_error = 2.0 * math.acos(dot)
            self.sim.command_attitude(self.sim_attitude(target), self.thrust_n(out), ff)
        elif kind == "rates":
            self._target_tilt, self._angle_error = math.acos(min(1.0, cos_now)), 0.0
            self.sim.command_rates(target, self.thrust_n(out))
        else:
            self.sim.command_torque(self.thrust_n(out), target)

    def after_actuate(self, dt_s: float) -> None:
        spool, land = self.motors()
        m = self._meas
        R = rotmat_from_quat(m.q_ned_frd)
        a_ef = R @ np.asarray(m.specific_force_frd_m_s2, dtype=float) + np.array(
            [0.0, 0.0, self.truth.gravity_m_s2]
        )
        alpha = dt_s / (dt_s + 1.0 / (2.0 * math.pi * 1.0))  # LAND_DETECTOR_ACCEL_LPF_CUTOFF
        self._accel_f = (
            a_ef if self._accel_f is None else self._accel_f + alpha * (a_ef - self._accel_f)
        )
        accel = float(np.linalg.norm(self._accel_f))
        spool.update(dt_s, self.armed, self._desired, self._throttle, self.motor_interlock())
        if (
            self.armed
            and land.land_complete
            and self._positive()
            and spool.state == THROTTLE_UNLIMITED
        ):
            land.set_land_complete(False)  # angle_control_run / takeoff: the motors are up
            self._climb_int = 0.0
        land.update(
            dt_s, armed=self.armed, throttle_lower=self._throttle_lower,
            throttle_mix_min=self._throttle_mix_min(), target_tilt_rad=self._target_tilt,
            angle_error_rad=self._angle_error, accel_filtered_m_s2=accel,
            vz_m_s=float(m.vel_ned_m_s[2]),
        )  # fmt: skip
        self._crash_check(dt_s, accel)
        self.learn_hover_throttle(dt_s)
        self._apply_output()

    def _throttle_mix_min(self) -> bool:
        """Copter::update_throttle_mix: autopilot modes mix for attitude unless a descent is
        demanded; GUIDED thrust does not run the z controller (assumed at mix min, so its land
        detector can trigger, as observed on SITL)."""
        if self._in_guided_thrust() or self.mode in MANUAL_THROTTLE_MODES:
            return True
        return self.nav_wants_down()

    def _in_guided_thrust(self) -> bool:
        sp = self._setpoint
        return (
            self.setpoint_allowed_mode()
            and sp is not None
            and sp.kind != "position"
            and self._nav_is_offboard()
        )

    def _crash_check(self, dt_s: float, accel: float) -> None:
        assert self._crash is not None
        speed = float(np.linalg.norm(self._meas.vel_ned_m_s))
        active = self.armed and not self.land_detected()
        crashed = self._crash.update(
            dt_s, active=active, angle_error_rad=self._angle_error,
            accel_filtered_m_s2=accel, speed_m_s=speed,
        )  # fmt: skip
        if crashed:
            text = (
                f"Crash: Disarming: AngErr={math.degrees(self._angle_error):.0f}>30, "
                f"Accel={accel:.1f}<3.0"
            )
            self.statustext(mav.MAV_SEVERITY_EMERGENCY, text)
            self.disarm("Disarmed: crash")

    def learn_hover_throttle(self, dt_s: float) -> None:
        """MOT_HOVER_LEARN (Copter::update_throttle_hover, AP_MotorsMulticopter::
        update_throttle_hover): armed, not landed, not manual throttle, no climb or descent
        demanded, |vz| < 0.6 m/s, roll and pitch within 5 deg: MOT_THST_HOVER +=
        dt / (dt + 10 s) (throttle - MOT_THST_HOVER), within 0.125..0.6875."""
        if self.params.get_int("MOT_HOVER_LEARN") == 0 or not self.armed or self.land_detected():
            return
        if self.mode in MANUAL_THROTTLE_MODES or not self._vel_desired_z_zero():
            return
        m = self._meas
        roll, pitch, _ = euler_from_quat(m.q_ned_frd)
        level = abs(roll) < math.radians(5.0) and abs(pitch) < math.radians(5.0)
        if self._throttle <= 0.0 or abs(float(m.vel_ned_m_s[2])) >= 0.6 or not level:
            return
        hover = self.params.get("MOT_THST_HOVER")
        hover += dt_s / (dt_s + 10.0) * (self._throttle - hover)
        self.params.set("MOT_THST_HOVER", min(max(hover, 0.125), 0.6875))

    def _vel_desired_z_zero(self) -> bool:
        """pos_control's desired vertical velocity is exactly zero: a navigator hold, or a
        GUIDED climb rate of 0 (thrust 0.5). GUIDED thrust does not update it (its value from
        D_init_controller, the climb speed at the time, is not exactly zero)."""
        sp = self._setpoint
        if self._in_guided_thrust() and sp is not None:
            return not math.isfinite(sp.thrust_norm) and sp.climb_rate_up_m_s == 0.0
        nav = self._nav
        holding = nav is not None and (
            nav.kind in ("hold", "offboard") or (nav.kind == "takeoff" and nav.done)
        )
        if nav is None or not holding:
            return False
        return bool(nav.target.vel_ff_ned_m_s[2] == 0.0 and not math.isnan(nav.target.pos_ned_m[2]))

    def auto_disarm_check(self) -> None:
        """ArduCopter motors.cpp auto_disarm_check: DISARM_DELAY s of land_complete (the pilot's
        throttle is at zero: no RC); LAND disarms once landed and spooled down to ground idle."""
        spool, _ = self.motors()
        if not self.land_detected():
            self._flew_since_arm = True
            self._landed_since_ns = None
            return
        landing = self.mode in LANDING_MODES or (
            self._nav is not None and self._nav.kind == "rtl_land"
        )
        if landing and self._flew_since_arm and spool.state == GROUND_IDLE:
            self.disarm("Disarmed: landed")
            return
        if self._landed_since_ns is None:
            self._landed_since_ns = self.t_ns
        delay = self.disarm_delay_ns()
        if delay is not None and self.t_ns - self._landed_since_ns >= delay:
            self.disarm("Disarmed: landed" if self._flew_since_arm else "Disarmed: no takeoff")

    def motor_interlock(self) -> bool:
        """`Copter::motors_output`: the interlock is off while `ap.in_arming_delay`, i.e. for
        ARMING_DELAY_SEC (SIM_MOT_ARM_DLY, 2 s by default) after arming (ArduCopter/motors.cpp,
        config.h); the motors stay in SHUT_DOWN meanwhile, silently."""
        return self.armed and arming_delay_over(
            self.t_ns - self._armed_at_ns, self.params.get("SIM_MOT_ARM_DLY")
        )

    def on_armed(self) -> None:
        self.motors()[1].set_land_complete(True)
        self._accel_f = None
