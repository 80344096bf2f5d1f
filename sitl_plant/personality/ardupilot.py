"""ArduPilot Copter personality: mode numbers, GUIDED setpoint rules, GUID_TIMEOUT, streams
only on request, ArduPilot parameter encoding (integers as float values).

Modes: STABILIZE 0, ALT_HOLD 2, GUIDED 4, LOITER 5, RTL 6, LAND 9, BRAKE 17, GUIDED_NOGPS 20.
SET_ATTITUDE_TARGET is used only in GUIDED / GUIDED_NOGPS (silently dropped otherwise); its
thrust is a climb rate (0.5 = hold) unless GUID_OPTIONS bit 3 (8) makes it a thrust.

Every motor output goes through ArduCopter's spool logic, land detector and crash check
(`arducopter_output.py`, from the pieces in `sitl_plant/ardupilot_motors.py`) as
`ModeGuided::angle_control_run` uses them: for ARMING_DELAY_SEC (2 s) after arming the motor
interlock is off and the motors stay shut down (`Copter::motors_output`); while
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

from flightdefs.mavlink_ids import MAV_PARAM_TYPE_INT8 as I8
from flightdefs.mavlink_ids import MAV_PARAM_TYPE_INT16 as I16
from flightdefs.mavlink_ids import MAV_PARAM_TYPE_INT32 as I32
from flightdefs.mavlink_ids import MAV_PARAM_TYPE_REAL32 as F32
from flightdefs.mavlink_ids import MSG_DEBUG_FLOAT_ARRAY
from flightdefs.rotations import FloatArray, euler_from_quat, quat_from_euler
from sitl_plant.mission_protocol import ARDUPILOT_MISSION_PROFILE
from sitl_plant.params_store import ParamSpec
from sitl_plant.personality.arducopter_output import (
    ARMABLE_MODES,
    COPTER_MODES,
    FORCE_ARM_MAGIC,
    FORCE_DISARM_MAGIC,
    GCS_FS_ACTIONS,
    GUID_OPTION_THRUST,
    GUIDED_MODES,
    MODE_NUMBERS,
    POSITION_MODES,
    TAKEOFF_MODES,
    ArduCopterOutput,
)
from sitl_plant.personality.ardupilot_send_order import ArduPilotSendOrder
from sitl_plant.personality.base import InnerSetpoint, NavState
from sitl_plant.personality.kinds import Navigator, NavKind, SetpointKind
from sitl_plant.position_control import PositionTarget


class ArduPilotPersonality(ArduCopterOutput):
    AUTOPILOT_ID = mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    NAME = "ardupilot"
    PARAM_ENCODING = "ardupilot"
    HOVER_PARAM = "MOT_THST_HOVER"
    GCS_LOSS_ACTION_PARAM = "FS_GCS_ENABLE"
    GCS_LOSS_TIMEOUT_PARAM = "FS_GCS_TIMEOUT"
    EKF_NOT_READY_TEXT = "PreArm: EKF not ready (waiting for GPS)"
    MISSION_PROFILE = ARDUPILOT_MISSION_PROFILE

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

    def nav_mode_for(self, mode: str) -> Navigator | None:
        return {
            "GUIDED": Navigator.HOLD,
            "LOITER": Navigator.HOLD,
            "ALT_HOLD": Navigator.HOLD,
            "BRAKE": Navigator.HOLD,
            "LAND": Navigator.LAND,
            "RTL": Navigator.RTL,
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

    _send_order: ArduPilotSendOrder | None = None

    def _buckets(self) -> ArduPilotSendOrder:
        if self._send_order is None:  # (streams are set during the base __init__)
            self._send_order = ArduPilotSendOrder(frozenset({MSG_DEBUG_FLOAT_ARRAY}))
        return self._send_order

    def on_stream_changed(self, msg_id: int, interval_ns: int) -> None:
        """ArduPilot's deferred-message buckets follow the streams (ardupilot_send_order.py)."""
        if interval_ns > 0:
            self._buckets().set_interval(msg_id, interval_ns)
        else:
            self._buckets().remove(msg_id)

    def stream_order(self) -> list[int]:
        """ArduPilot's order at one instant: HEARTBEAT, then each bucket lowest `ap_message`
        first (ATTITUDE_QUATERNION before LOCAL_POSITION_NED), the lockstep marker last."""
        return self._buckets().order(list(self.streams), self.lockstep_marker_id)

    def custom_mode(self) -> int:
        return MODE_NUMBERS[self.mode]

    def base_mode_flags(self) -> int:
        """`ArduCopter/GCS_MAVLink_Copter.cpp` `GCS_MAVLINK_Copter::base_mode`: STABILIZE and
        MANUAL_INPUT always ("all modes except INITIALISING have some form of manual
        override"), CUSTOM_MODE always, GUIDED only while the horizontal position controller is
        active (`pos_control->is_active_NE()`: it ran on the last loop), never AUTO. Armed
        GUIDED flying attitude targets: 209; position targets (or LOITER/RTL/LAND flying): 217;
        disarmed: 81. ALT_HOLD runs only the vertical controller on ArduCopter (the emulator
        holds x/y there as with centred sticks), so it never reports GUIDED."""
        flags = int(
            mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
            | mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        )
        if self.mode != "ALT_HOLD" and self.position_control_ran_last_tick():
            flags |= int(mav.MAV_MODE_FLAG_GUIDED_ENABLED)
        return flags

    def sensor_bits(self) -> tuple[int, int, int]:
        """SYS_STATUS as `libraries/GCS_MAVLink/GCS_Common.cpp` `update_sensor_status_flags`
        plus ArduCopter's `update_vehicle_sensor_status_flags` (`GCS_MAVLink_Copter.cpp`):
        the sensors (base), angular-rate / attitude / yaw control always present, enabled and
        healthy; altitude control enabled in the modes that run it, horizontal position control
        in those that also hold a position. No fence is configured: `AC_Fence::sys_status_*`
        leave GEOFENCE not present, not enabled and *healthy* ("not failed if not present")."""
        present, enabled, health = super().sensor_bits()
        control = int(
            mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | mav.MAV_SYS_STATUS_SENSOR_YAW_POSITION
        )
        z_ctrl = int(mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL)
        xy_ctrl = int(mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL)
        present |= control | z_ctrl | xy_ctrl
        enabled |= control
        health |= control | z_ctrl | xy_ctrl | int(mav.MAV_SYS_STATUS_GEOFENCE)
        if self.mode in ("ALT_HOLD", "LOITER", "GUIDED", "RTL", "LAND", "BRAKE"):
            enabled |= z_ctrl
        if self.mode in ("LOITER", "GUIDED", "RTL", "LAND", "BRAKE"):
            enabled |= xy_ctrl
        return present, enabled, health

    def flight_sw_version(self) -> int:
        return (4 << 24) | (5 << 16) | (0 << 8) | 255  # 4.5.0 official

    def capabilities(self) -> int:
        return super().capabilities() | int(mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)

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
        return msg_id in self.MESSAGE_BUILDERS or msg_id == MSG_DEBUG_FLOAT_ARRAY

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
        self._nav = NavState(NavKind.HOLD, PositionTarget.hold(pos, self.yaw_rad()))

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
                SetpointKind.RATES,
                omega_frd_rad_s=omega,
                thrust_norm=thrust_norm,
                climb_rate_up_m_s=climb,
            )
        return InnerSetpoint(
            SetpointKind.ATTITUDE, q_ned_frd=q / math.sqrt(float(q @ q)), omega_frd_rad_s=omega,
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
            sp.kind == SetpointKind.POSITION
            and sp.position is not None
            and not np.all(np.isnan(sp.position.pos_ned_m))
        ):
            return  # position targets do not time out
        self._guid_timed_out = True
        yaw = euler_from_quat(self.measurement.q_ned_frd)[2]
        self._setpoint = InnerSetpoint(
            SetpointKind.ATTITUDE, q_ned_frd=quat_from_euler(0.0, 0.0, yaw), climb_rate_up_m_s=0.0
        )

    def gcs_loss_action(self) -> None:
        self.failsafe = True
        mode = GCS_FS_ACTIONS.get(self.params.get_int("FS_GCS_ENABLE"), "LAND")
        self._setpoint = None
        self.enter_mode(mode, reason="GCS Failsafe")
