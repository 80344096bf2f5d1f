"""ArduPilot Copter personality: mode numbers, GUIDED setpoint rules, GUID_TIMEOUT, streams
only on request, ArduPilot parameter encoding (integers as float values).

Modes: STABILIZE 0, ALT_HOLD 2, GUIDED 4, LOITER 5, RTL 6, LAND 9, BRAKE 17, GUIDED_NOGPS 20.
SET_ATTITUDE_TARGET is used only in GUIDED / GUIDED_NOGPS (silently dropped otherwise); its
thrust is a climb rate (0.5 = hold) unless GUID_OPTIONS bit 3 (8) makes it a thrust.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from sitl_plant.params_store import MAV_PARAM_TYPE_INT8 as I8
from sitl_plant.params_store import MAV_PARAM_TYPE_INT16 as I16
from sitl_plant.params_store import MAV_PARAM_TYPE_INT32 as I32
from sitl_plant.params_store import MAV_PARAM_TYPE_REAL32 as F32
from sitl_plant.params_store import ParamSpec
from sitl_plant.personality.base import InnerSetpoint, NavState, Personality
from sitl_plant.position_control import PositionTarget
from trajectories.rotations import FloatArray, euler_from_quat, quat_from_euler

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
        hover = self.truth_hover_norm()
        return [
            ParamSpec("GUID_OPTIONS", 0, I32, 0, 1 << 20),
            ParamSpec("GUID_TIMEOUT", 3.0, F32, 0.1, 5.0),
            ParamSpec("MOT_THST_HOVER", round(hover, 4), F32, 0.125, 0.6875),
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
        if self.estimator_not_ready():
            return self.EKF_NOT_READY_TEXT
        if self.mode not in ARMABLE_MODES:
            return "Arm: Mode not armable"
        return None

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
        if self.mode in ("LAND", "RTL") and self._flew_since_arm:
            return 1_000_000_000  # land complete: disarm promptly
        return None if seconds <= 0 else seconds * 1_000_000_000

    def handle_set_mode(self, base_mode: int, custom: float, sub: float) -> int:
        if not math.isfinite(custom):
            return int(mav.MAV_RESULT_FAILED)
        mode = COPTER_MODES.get(round(custom))
        if mode is None:
            self.statustext(mav.MAV_SEVERITY_WARNING, f"Mode change to {round(custom)} failed")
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
