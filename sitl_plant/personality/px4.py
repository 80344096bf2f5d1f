"""PX4 personality: commander-style modes, offboard entry/loss rules, PX4 parameter encoding.

Modes (custom_mode = main << 16 | sub << 24): POSCTL 3, OFFBOARD 6, AUTO 4 with sub TAKEOFF 2,
LOITER (HOLD) 3, RTL 5, LAND 6. Offboard is available as soon as an offboard setpoint newer
than COM_OF_LOSS_T has arrived (HealthAndArmingChecks/checks/offboardCheck.cpp); DO_SET_MODE is
ACKed ACCEPTED whatever (as observed on PX4 main SIH), disarmed the mode changes anyway, armed
without an available offboard it does not; losing the setpoints for COM_OF_LOSS_T while armed
in OFFBOARD switches to the COM_OBL_RC_ACT action.

Ground handling follows PX4: the land detector (`px4_land_detector.py`, from
MulticopterLandDetector.cpp) decides landed / maybe landed / ground contact; the rate
integrators are frozen while maybe landed or landed (mc_rate_control); OFFBOARD attitude
setpoints are flown as sent on the ground (nothing levels them); only PX4's own position
control idles at maybe landed and levels in ground contact (MulticopterPositionControl
`limit_thrust_during_landing`) and waits COM_SPOOLUP_TIME after arming before a take-off.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from flightdefs.mavlink_ids import MAV_PARAM_TYPE_INT32 as I32
from flightdefs.mavlink_ids import MAV_PARAM_TYPE_REAL32 as F32
from flightdefs.rotations import FloatArray, euler_from_quat, quat_from_euler
from sitl_plant.params_store import ParamSpec
from sitl_plant.personality.base import HOME_ALT_AMSL_M, InnerSetpoint, Personality
from sitl_plant.personality.kinds import Navigator, NavKind, SetpointKind
from sitl_plant.personality.px4_modes import (
    BY_CODE,
    DISPLAY,
    DLL_ACTIONS,
    MAIN_POSCTL,
    OBL_ACTIONS,
    PX4_MODES,
)
from sitl_plant.position_control import PositionTarget
from sitl_plant.px4_land_detector import (
    FailureDetector,
    LandDetector,
    LandDetectorInput,
    LandDetectorParams,
)

TYPEMASK_ROLL_RATE_IGNORE = 1
TYPEMASK_PITCH_RATE_IGNORE = 2
TYPEMASK_YAW_RATE_IGNORE = 4
TYPEMASK_THROTTLE_IGNORE = 64
TYPEMASK_ATTITUDE_IGNORE = 128


class Px4Personality(Personality):
    AUTOPILOT_ID = mav.MAV_AUTOPILOT_PX4
    NAME = "px4"
    PARAM_ENCODING = "px4"
    HOVER_PARAM = "MPC_THR_HOVER"
    GCS_LOSS_ACTION_PARAM = "NAV_DLL_ACT"
    GCS_LOSS_TIMEOUT_PARAM = "COM_DL_LOSS_T"

    def param_specs(self) -> list[ParamSpec]:
        # The configured hover thrust: PX4's hover-thrust estimator starts from it and never
        # writes it back (MulticopterHoverThrustEstimator.cpp), so it is never the truth.
        hover = self.configured_hover_norm()
        return [
            ParamSpec("MPC_THR_HOVER", round(hover, 4), F32, 0.1, 0.8),
            ParamSpec("MPC_USE_HTE", 1, I32, 0, 1),
            ParamSpec("MPC_THR_MIN", 0.12, F32, 0.05, 1.0),
            ParamSpec("MPC_MANTHR_MIN", 0.08, F32, 0.0, 1.0),
            ParamSpec("LNDMC_TRIG_TIME", 1.0, F32, 0.1, 10.0),
            ParamSpec("LNDMC_Z_VEL_MAX", 0.25, F32, 0.0, 10.0),
            ParamSpec("LNDMC_XY_VEL_MAX", 1.5, F32, 0.0, 10.0),
            ParamSpec("LNDMC_ROT_MAX", 20.0, F32, 0.1, 180.0),
            ParamSpec("LNDMC_ALT_GND", 2.0, F32, -1.0, 10000.0),
            ParamSpec("COM_SPOOLUP_TIME", 1.0, F32, 0.0, 5.0),
            ParamSpec("COM_LKDOWN_TKO", 3.0, F32, -1.0, 5.0),
            ParamSpec("FD_FAIL_R", 60, I32, 0, 180),
            ParamSpec("FD_FAIL_P", 60, I32, 0, 180),
            ParamSpec("COM_HOME_EN", 1, I32, 0, 1),
            ParamSpec("MC_BAT_SCALE_EN", 0, I32, 0, 1),
            ParamSpec("THR_MDL_FAC", self.truth.thrust_model_factor, F32, 0.0, 1.0),
            ParamSpec("COM_OF_LOSS_T", 1.0, F32, 0.0, 60.0),
            ParamSpec("COM_OBL_RC_ACT", 0, I32, 0, 7),
            ParamSpec("COM_DL_LOSS_T", 10, I32, 5, 300),
            ParamSpec("NAV_DLL_ACT", 0, I32, 0, 6),
            ParamSpec("COM_DISARM_LAND", 2.0, F32, -1.0, 20.0),
            ParamSpec("COM_DISARM_PRFLT", 10.0, F32, -1.0, 30.0),
            ParamSpec("MIS_TAKEOFF_ALT", 2.5, F32, 0.0, 100.0),
            ParamSpec("NAV_MC_ALT_RAD", 0.8, F32, 0.05, 200.0),
            ParamSpec("MPC_TKO_SPEED", 1.5, F32, 1.0, 5.0),
            ParamSpec("MPC_LAND_SPEED", 0.7, F32, 0.6, 10.0),
            ParamSpec("MPC_XY_CRUISE", 5.0, F32, 3.0, 20.0),
            ParamSpec("MPC_Z_VEL_MAX_UP", 3.0, F32, 0.5, 8.0),
            ParamSpec("MPC_Z_VEL_MAX_DN", 1.5, F32, 0.5, 4.0),
            ParamSpec("MPC_TILTMAX_AIR", 45.0, F32, 20.0, 89.0),
            ParamSpec("RTL_RETURN_ALT", 60.0, F32, 0.0, 150.0),
            ParamSpec("RTL_MIN_DIST", 10.0, F32, 0.5, 100.0),
            ParamSpec("MAV_SYS_ID", 1, I32, 1, 250, True),
            ParamSpec("MAV_TYPE", mav.MAV_TYPE_QUADROTOR, I32, 0, 40, True),
        ]

    def boot_mode(self) -> str:
        return "HOLD"

    def nav_mode_for(self, mode: str) -> Navigator | None:
        return {
            "POSCTL": Navigator.HOLD,
            "HOLD": Navigator.HOLD,
            "TAKEOFF": Navigator.TAKEOFF,
            "LAND": Navigator.LAND,
            "RTL": Navigator.RTL,
        }.get(mode)

    def mode_name(self) -> str:
        return DISPLAY.get(self.mode, self.mode)

    def default_streams(self) -> dict[int, float]:
        # Roughly PX4's "onboard" MAVLink mode defaults.
        return {
            mav.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
            mav.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
            mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
            mav.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
            mav.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
            mav.MAVLINK_MSG_ID_ATTITUDE: 20.0,
            mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
            mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
            mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
            mav.MAVLINK_MSG_ID_ODOMETRY: 30.0,
            mav.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
            mav.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
            mav.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
        }

    def custom_mode(self) -> int:
        main, sub = PX4_MODES[self.mode]
        return (main << 16) | (sub << 24)

    def base_mode_flags(self) -> int:
        flags = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode == "POSCTL":
            flags |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mav.MAV_MODE_FLAG_GUIDED_ENABLED
        else:
            flags |= mav.MAV_MODE_FLAG_AUTO_ENABLED | mav.MAV_MODE_FLAG_GUIDED_ENABLED
        return int(flags)

    def sensor_bits(self) -> tuple[int, int, int]:
        """SYS_STATUS as `src/modules/mavlink/streams/SYS_STATUS.hpp` fills it from commander's
        health_report: per component present if detected, healthy unless it has an error or
        warning (so an absent component with no error is "healthy"), enabled if present or
        unhealthy; PREARM_CHECK only in health, when the current mode could arm. GEOFENCE is
        not a health component: PX4 never sets its bits (present, enabled or healthy)."""
        est = self.est
        gps_ok = est.gps_fix_3d if est.gps_detected else not self.estimator.config.gps
        components = [  # (bit, present, healthy)
            (mav.MAV_SYS_STATUS_SENSOR_BATTERY, True, True),
            (mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS, True, True),
            (mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL, True, True),
            (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO, True, True),
            (mav.MAV_SYS_STATUS_SENSOR_3D_MAG, True, True),
            (mav.MAV_SYS_STATUS_SENSOR_GPS, est.gps_detected, gps_ok),
            (mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION, True, est.attitude),
            (mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL, True, est.local_position),
            (mav.MAV_SYS_STATUS_AHRS, True, est.attitude),
            (mav.MAV_SYS_STATUS_LOGGING, True, True),
            (mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE, True, True),
            (mav.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE, False, True),
        ]
        present = enabled = health = 0
        for bit, is_present, healthy in components:
            present |= int(bit) if is_present else 0
            health |= int(bit) if healthy else 0
            enabled |= int(bit) if is_present or not healthy else 0
        if self.arming_check() is None:
            health |= int(mav.MAV_SYS_STATUS_PREARM_CHECK)
        return present, enabled, health

    def flight_sw_version(self) -> int:
        return (1 << 24) | (15 << 16) | (0 << 8) | 255  # v1.15.0 official

    def capabilities(self) -> int:
        return super().capabilities() | int(mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)

    def land_speed_m_s(self) -> float:
        return self.params.get("MPC_LAND_SPEED")

    def takeoff_speed_m_s(self) -> float:
        return self.params.get("MPC_TKO_SPEED")

    def rtl_altitude_m(self) -> float:
        pos = self.measurement.pos_ned_m
        dist = math.hypot(pos[0] - self.home_ned_m[0], pos[1] - self.home_ned_m[1])
        if dist < self.params.get("RTL_MIN_DIST"):
            return 0.0
        return self.params.get("RTL_RETURN_ALT")

    def rtl_speed_m_s(self) -> float:
        return self.params.get("MPC_XY_CRUISE")

    # ---------------------------------------------------------------- arming & modes
    HEALTH_FAILURES_TEXT = "Arming denied: Resolve system health failures first"
    """Commander's one STATUSTEXT when a health/arming check fails (the details go out as
    EVENT messages, not modelled): HealthAndArmingChecks, checks/modeCheck.cpp."""
    GLOBAL_POSITION_MODES = frozenset({"HOLD", "TAKEOFF", "RTL", "LAND"})

    def arming_check(self) -> str | None:
        if self.estimator_not_ready():
            return self.EKF_NOT_READY_TEXT
        # RTL/LAND prevent arming ("Mode not suitable for arming"), OFFBOARD needs its signal
        # ("No offboard signal"): events in PX4, the same one STATUSTEXT over MAVLink.
        if self.mode in ("RTL", "LAND"):
            return self.HEALTH_FAILURES_TEXT
        if self.mode == "OFFBOARD" and not self._offboard_available():
            return self.HEALTH_FAILURES_TEXT
        if not self.mode_requirements_met():
            return self.HEALTH_FAILURES_TEXT
        return None

    def mode_requirements_met(self) -> bool:
        """modeCheck.cpp: attitude for every mode, a global position for the AUTO modes
        (HOLD, TAKEOFF, RTL, LAND), a local position for POSCTL and for OFFBOARD position
        setpoints (offboardCheck.cpp); OFFBOARD attitude setpoints need the attitude only."""
        est = self.est
        if not est.attitude:
            return False
        if self.mode in self.GLOBAL_POSITION_MODES:
            return est.global_position
        if self.mode == "POSCTL" or (self.mode == "OFFBOARD" and self._setpoint_type == "position"):
            return est.local_position
        return True

    def disarm_delay_ns(self) -> int | None:
        seconds = self.params.get("COM_DISARM_LAND" if self._flew_since_arm else "COM_DISARM_PRFLT")
        return None if seconds <= 0 else int(seconds * 1e9)

    def _offboard_available(self) -> bool:
        """offboardCheck.cpp: an offboard setpoint newer than COM_OF_LOSS_T (`hrt_absolute_time()
        < timestamp + COM_OF_LOSS_T`), and for position (velocity) setpoints a valid local
        position (velocity): else `offboard_control_signal_lost`."""
        silence = self.setpoint_silence_ns()
        if silence is None or silence >= self.params.get("COM_OF_LOSS_T") * 1e9:
            return False
        return self._setpoint_type != "position" or self.est.local_position

    def request_mode(self, mode: str) -> int:
        if mode == self.mode:
            return int(mav.MAV_RESULT_ACCEPTED)
        if mode == "OFFBOARD" and self.armed and not self._offboard_available():
            # Commander (UserModeIntention::change): while disarmed any mode may be selected;
            # armed, a mode that cannot run is not entered. Observed on PX4 main SIH (DESIGN.md
            # section 4): ACKed ACCEPTED all the same, no STATUSTEXT, the vehicle stays in its
            # mode; only the HEARTBEAT tells.
            return int(mav.MAV_RESULT_ACCEPTED)
        if mode == "TAKEOFF":
            self._takeoff_alt_amsl_m = math.nan  # no takeoff command: MIS_TAKEOFF_ALT
        self.failsafe = False
        self.enter_mode(mode)
        if mode == "TAKEOFF" and self.armed:
            self.start_px4_takeoff()
        return int(mav.MAV_RESULT_ACCEPTED)

    _takeoff_alt_amsl_m = math.nan
    """The requested takeoff altitude, m AMSL (MAV_CMD_NAV_TAKEOFF param 7); NaN = none."""

    def altitude_amsl_m(self) -> float:
        """The estimated altitude above mean sea level (the EKF origin's altitude - down)."""
        origin = self.origin_lla()
        origin_alt = origin[2] if origin is not None else HOME_ALT_AMSL_M
        return origin_alt - float(self.measurement.pos_ned_m[2])

    def start_px4_takeoff(self) -> None:
        """navigator/takeoff.cpp `Takeoff::set_takeoff_position`: a finite requested AMSL
        altitude is taken as is; none (NaN) means the current altitude + MIS_TAKEOFF_ALT
        ("Using default takeoff altitude"); a target below the current altitude is raised to
        it ("Already higher than takeoff altitude": no descent, and a landed vehicle stays)."""
        current = self.altitude_amsl_m()
        target = self._takeoff_alt_amsl_m
        if not math.isfinite(target):
            default = self.params.get("MIS_TAKEOFF_ALT")
            target = current + default
            text = f"Using default takeoff altitude: {default:.1f} m"
            self.statustext(mav.MAV_SEVERITY_INFO, text)
        if target < current:
            target = current
            self.statustext(mav.MAV_SEVERITY_CRITICAL, "Already higher than takeoff altitude")
        home_amsl = current + float(self.measurement.pos_ned_m[2] - self.home_ned_m[2])
        self.start_takeoff(target - home_amsl)

    def handle_set_mode(self, base_mode: int, custom: float, sub: float) -> int:
        if not base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return int(mav.MAV_RESULT_DENIED)
        if not math.isfinite(custom) or not math.isfinite(sub):
            return int(mav.MAV_RESULT_DENIED)
        main_mode, sub_mode = round(custom), round(sub)
        if main_mode == MAIN_POSCTL:
            sub_mode = 0
        mode = BY_CODE.get((main_mode, sub_mode))
        if mode is None:
            self.statustext(
                mav.MAV_SEVERITY_CRITICAL, f"Mode {main_mode}/{sub_mode} not available (no RC)"
            )
            return int(mav.MAV_RESULT_TEMPORARILY_REJECTED)
        return self.request_mode(mode)

    def on_armed(self) -> None:
        self._lockdown = False
        if self.mode == "TAKEOFF":
            self.start_px4_takeoff()
        elif self.mode in ("HOLD", "POSCTL"):
            self.enter_mode(self.mode, announce=False)

    def takeoff_acceptance_m(self) -> float:
        return self.params.get("NAV_MC_ALT_RAD")

    def takeoff_reached(self) -> None:
        # PX4 navigator (takeoff.cpp / mission_block.cpp set_loiter_item): once the takeoff
        # item is reached (altitude within NAV_MC_ALT_RAD) it switches to AUTO.LOITER, which
        # loiters at the current position *setpoint*, i.e. the takeoff target (x, y of the
        # takeoff start, takeoff altitude), not where the vehicle happens to be.
        nav = self._nav
        if nav is None or nav.kind != NavKind.TAKEOFF:
            self.enter_mode("HOLD")
            return
        t = nav.target
        self.enter_mode("HOLD", hold_at=PositionTarget.hold(t.pos_ned_m, t.yaw_rad))

    def handle_takeoff(self, p: Any) -> int:
        """MAV_CMD_NAV_TAKEOFF: param 7 is an AMSL altitude, NaN = MIS_TAKEOFF_ALT above the
        current altitude; never refused for being low (navigator/takeoff.cpp, see
        `start_px4_takeoff`). Commander switches to AUTO.TAKEOFF; refused while landing/
        returning in the air (emulator reading of commander's mode transition rules)."""
        if self.mode in ("RTL", "LAND") and not self.landed:
            return int(mav.MAV_RESULT_TEMPORARILY_REJECTED)
        self._takeoff_alt_amsl_m = float(p[6])
        self.failsafe = False
        self.enter_mode("TAKEOFF")
        if self.armed:
            self.start_px4_takeoff()
        return int(mav.MAV_RESULT_ACCEPTED)

    # ---------------------------------------------------------------- setpoints & failsafes
    def setpoint_allowed_mode(self) -> bool:
        return self.mode == "OFFBOARD"

    def parse_attitude_target(self, msg: Any) -> InnerSetpoint | None:
        """mavlink_receiver.cpp handle_message_set_attitude_target + mc_att_control.

        PX4 validates nothing here: thrust goes to `thrust_body[2] = -thrust` unclamped (the
        allocator saturates the motors, so effectively 0..1), THROTTLE_IGNORE leaves
        thrust_body at 0, q is normalised by AttitudeControl::setAttitudeSetpoint, a
        non-finite yaw rate means no feed-forward. Emulator deviations (safety): non-finite
        thrust / q / body rates and a zero q are rejected with a STATUSTEXT.
        """
        tm = int(msg.type_mask)
        attitude = not tm & TYPEMASK_ATTITUDE_IGNORE
        if not attitude and tm & (TYPEMASK_ROLL_RATE_IGNORE | TYPEMASK_PITCH_RATE_IGNORE):
            return None  # PX4 publishes nothing at all (not even offboard_control_mode)
        thrust = 0.0 if tm & TYPEMASK_THROTTLE_IGNORE else float(msg.thrust)
        if not math.isfinite(thrust):
            self.reject_setpoint("Attitude target thrust invalid: ignored")
            return None
        thrust = min(max(thrust, 0.0), 1.0)  # what the saturating allocator makes of it
        rates = [float(msg.body_roll_rate), float(msg.body_pitch_rate), float(msg.body_yaw_rate)]
        if not attitude:
            # Yaw ignored: PX4 sends NaN (the rate controller's business); here: 0 rad/s.
            omega = np.array(
                [rates[0], rates[1], 0.0 if tm & TYPEMASK_YAW_RATE_IGNORE else rates[2]]
            )
            if not np.all(np.isfinite(omega)):
                self.reject_setpoint("Rate target not finite: ignored")
                return None
            return InnerSetpoint(SetpointKind.RATES, omega_frd_rad_s=omega, thrust_norm=thrust)
        q = np.array([float(v) for v in msg.q])
        n = float(np.linalg.norm(q)) if np.all(np.isfinite(q)) else math.nan
        if not math.isfinite(n) or n < 1e-6:
            self.reject_setpoint("Attitude target quaternion invalid: ignored")
            return None
        yaw_rate = 0.0 if tm & TYPEMASK_YAW_RATE_IGNORE else rates[2]
        if not math.isfinite(yaw_rate):
            yaw_rate = 0.0  # AttitudeControl: `if (std::isfinite(_yawspeed_setpoint))`
        # With an attitude, PX4 ignores roll/pitch rates; body_yaw_rate becomes
        # yaw_sp_move_rate (mavlink_receiver.cpp), a feed-forward about the WORLD z axis
        # (AttitudeControl.cpp: rate_sp += q.inversed().dcm_z() * yawspeed).
        return InnerSetpoint(
            SetpointKind.ATTITUDE, q_ned_frd=q / n, thrust_norm=thrust,
            yaw_rate_world_rad_s=yaw_rate,
        )  # fmt: skip

    def setpoint_loss_check(self) -> None:
        """Offboard loss failsafe: armed only (PX4's failsafe framework takes no action while
        disarmed, so a disarmed vehicle may sit in OFFBOARD without any setpoint)."""
        if self.mode != "OFFBOARD" or not self.armed:
            return
        silence = self.setpoint_silence_ns()
        limit = self.params.get("COM_OF_LOSS_T") * 1e9
        if silence is None or silence > limit:
            action = self.params.get_int("COM_OBL_RC_ACT")
            self.failsafe = True
            self._failsafe_text()
            if action in (6, 7):
                self.enter_mode("HOLD", announce=False)
                self.disarm("Disarmed by failsafe")
                return
            self.enter_mode(OBL_ACTIONS.get(action, "HOLD"))

    def gcs_loss_action(self) -> None:
        action = self.params.get_int("NAV_DLL_ACT")
        self.failsafe = True
        self._failsafe_text()
        if action in (5, 6):
            self.disarm("Disarmed by failsafe")
            return
        self.enter_mode(DLL_ACTIONS.get(action, "HOLD"))

    def _failsafe_text(self) -> None:
        """PX4's STATUSTEXT when a failsafe acts (`commander/failsafe/framework.cpp`
        `notifyUser`: `mavlink_log_critical("Failsafe activated\t")`; the cause and the action
        travel only in the events protocol, "{cause}: switching to {action}"). The delayed form
        ("Failsafe activated: entering Hold for N seconds", COM_FAIL_ACT_T) is not emulated:
        offboard loss cannot be deferred or delayed (`failsafe.cpp`)."""
        self.statustext(mav.MAV_SEVERITY_CRITICAL, "Failsafe activated")

    # ---------------------------------------------------------------- ground handling
    _lockdown = False
    _takeoff_at_ns: int | None = None
    _ld: LandDetector | None = None
    _fd: FailureDetector | None = None

    def land_detector(self) -> LandDetector:
        if self._ld is None:
            self._ld = LandDetector(self._land_detector_params())
            self._fd = FailureDetector()
        return self._ld

    def _land_detector_params(self) -> LandDetectorParams:
        g = self.params.get
        return LandDetectorParams(
            thr_min=g("MPC_THR_MIN"), thr_hover=g("MPC_THR_HOVER"), manthr_min=g("MPC_MANTHR_MIN"),
            z_vel_max_m_s=g("LNDMC_Z_VEL_MAX"), xy_vel_max_m_s=g("LNDMC_XY_VEL_MAX"),
            rot_max_rad_s=math.radians(g("LNDMC_ROT_MAX")), trig_time_s=g("LNDMC_TRIG_TIME"),
        )  # fmt: skip

    def on_param_changed(self, name: str, value: float) -> None:
        super().on_param_changed(name, value)
        if self._ld is not None and (name.startswith(("LNDMC_", "MPC_THR", "MPC_MANTHR"))):
            self._ld.params = self._land_detector_params()

    def land_detected(self) -> bool:
        return self.land_detector().landed.state

    def in_ground_effect(self) -> bool:
        """MulticopterLandDetector::_get_ground_effect_state: (in descend and no horizontal
        movement) or (below LNDMC_ALT_GND and takeoff state FLIGHT) or takeoff state RAMPUP.
        TakeoffHandling::updateTakeoffState: without position control (OFFBOARD attitude, rate
        or torque setpoints) `skip_takeoff` puts an armed vehicle in FLIGHT at once; with it,
        FLIGHT once not landed and RAMPUP while a take-off leaves the ground. The height above
        ground is the estimate's (dist_bottom from the EKF's terrain, the ground at down 0)."""
        m = self._meas
        vxy = math.hypot(float(m.vel_ned_m_s[0]), float(m.vel_ned_m_s[1]))
        moving = vxy > self.params.get("LNDMC_XY_VEL_MAX")
        position_control = self.climb_rate_control()
        if position_control and self.nav_wants_down() and not moving:
            return True
        landed = self.land_detected()
        flight = not position_control or not landed
        rampup = position_control and landed and self.nav_wants_up()
        alt_gnd = self.params.get("LNDMC_ALT_GND")
        below = alt_gnd > 0.0 and -float(m.pos_ned_m[2]) < alt_gnd
        return (below and flight) or rampup

    def maybe_landed(self) -> bool:
        ld = self.land_detector()
        return ld.maybe_landed.state or ld.landed.state

    def disarm_request(self, force: bool) -> int:
        """Commander: disarming needs `landed || maybe_landed` unless forced (21196)."""
        if self.armed and not force and not self.maybe_landed():
            self.statustext(mav.MAV_SEVERITY_CRITICAL, "Disarming denied! Not landed")
            return int(mav.MAV_RESULT_DENIED)
        return super().disarm_request(True)

    def landed_state(self) -> int:
        if not self.armed or self.land_detected():
            return int(mav.MAV_LANDED_STATE_ON_GROUND)
        return super().landed_state()

    def climb_rate_control(self) -> bool:
        """vehicle_control_mode.flag_control_climb_rate_enabled."""
        if self.mode == "OFFBOARD":
            return self._setpoint_type == "position"
        return self._nav is not None

    def ground_idle(self, wants_up: bool) -> bool:
        """mc_pos_control idles (thrust 0) once maybe landed, and a take-off waits
        COM_SPOOLUP_TIME after arming (TakeoffHandling)."""
        spooling = self.t_ns - self._armed_at_ns < self.params.get("COM_SPOOLUP_TIME") * 1e9
        if wants_up:
            return spooling and self.land_detected()
        return self.maybe_landed()

    def shape_position_output(self, q: FloatArray, thrust_norm: float) -> tuple[FloatArray, float]:
        """Ground contact while not climbing: no horizontal thrust, i.e. a level attitude with
        the same vertical thrust (limit_thrust_during_landing)."""
        if self.land_detector().ground_contact.state and not self.nav_wants_up():
            R22 = 1.0 - 2.0 * (float(q[1]) ** 2 + float(q[2]) ** 2)
            return quat_from_euler(0.0, 0.0, euler_from_quat(q)[2]), thrust_norm * max(R22, 0.0)
        return q, thrust_norm

    def actuate(self, dt_s: float) -> None:
        if self.armed and self._lockdown:
            self.out_motors_off()  # actuator_armed.lockdown: motors stopped, still armed
            return
        super().actuate(dt_s)

    def auto_disarm_check(self) -> None:
        """Commander auto-disarm: COM_DISARM_PRFLT after arming without a take-off, then
        COM_DISARM_LAND after landing, both on the land detector's `landed`."""
        self._disarm_after_landed_delay(self.land_detected())

    def after_actuate(self, dt_s: float) -> None:
        ld = self.land_detector()
        m = self._meas
        was_landed = ld.landed.state
        ld.update(
            LandDetectorInput(
                armed=self.armed and not self._lockdown,
                thrust=self._last_thrust_cmd,
                climb_rate_control=self.climb_rate_control(),
                in_descend=self.nav_wants_down(),
                vz_m_s=float(m.vel_ned_m_s[2]),
                vxy_m_s=math.hypot(float(m.vel_ned_m_s[0]), float(m.vel_ned_m_s[1])),
                v_z_valid=self.est.attitude,
                v_xy_valid=self.est.local_position,
                omega_xy_rad_s=math.hypot(float(m.omega_frd_rad_s[0]), float(m.omega_frd_rad_s[1])),
                specific_force_m_s2=_norm(m.specific_force_frd_m_s2),
            ),
            self.t_ns * 1e-9,
        )  # fmt: skip
        if self.armed and was_landed and not ld.landed.state:
            self._takeoff_at_ns = self.t_ns  # commander: takeoff detected
        self.sim.freeze_rate_integrators(self.maybe_landed())
        self._failure_check()

    def _failure_check(self) -> None:
        assert self._fd is not None
        roll, pitch, _ = euler_from_quat(self._meas.q_ned_frd)
        if not self._fd.update(self.armed, roll, pitch, self.t_ns * 1e-9) or self._lockdown:
            return
        tko = self._takeoff_at_ns
        if tko is not None and self.t_ns - tko < self.params.get("COM_LKDOWN_TKO") * 1e9:
            self._lockdown = True
            self.out_motors_off()
            self.statustext(mav.MAV_SEVERITY_EMERGENCY, "Critical failure detected: lockdown")
        # Later than COM_LKDOWN_TKO: flight termination, disabled by CBRK_FLIGHTTERM (default).

    # ---------------------------------------------------------------- estimator
    def stale_global_position(self, hdg_cdeg: int) -> None:
        return None  # GLOBAL_POSITION_INT only with a global position (vehicle_global_position)

    def msg_gps_raw_int(self) -> object:
        return super().msg_gps_raw_int() if self.estimator.config.gps else None

    def origin_accepts_reset(self) -> bool:
        return True

    _held_xy: FloatArray | None = None

    def odometry_position(self) -> tuple[FloatArray, FloatArray]:
        """ODOMETRY is sent whatever the validity (streams/ODOMETRY.hpp copies
        vehicle_odometry): before the horizontal position is valid the EKF holds it (at 0) with
        zero horizontal velocity; height and vertical speed come from the baro."""
        m = self._meas
        if self.est.local_position:
            return m.pos_ned_m, m.vel_ned_m_s
        z, vz = float(m.pos_ned_m[2]), float(m.vel_ned_m_s[2])
        return np.array([0.0, 0.0, z]), np.array([0.0, 0.0, vz])


def _norm(v: FloatArray) -> float:
    """|v| exactly as `np.linalg.norm` computes it for a 1-D float vector (the square root of
    `v.dot(v)`), without its argument handling."""
    return math.sqrt(float(v.dot(v)))
