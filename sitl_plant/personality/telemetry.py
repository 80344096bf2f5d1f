"""The telemetry messages both personalities build, and when each exists.

A builder returns None when the autopilot would not send the message at that moment: no
LOCAL_POSITION_NED before the estimator has a horizontal position (PX4
`src/modules/mavlink/streams/LOCAL_POSITION_NED.hpp`: only with `xy_valid && v_xy_valid`;
ArduPilot `libraries/GCS_MAVLink/GCS_Common.cpp` `send_local_position`: only when
`get_relative_position_NED_origin` succeeds), no HOME_POSITION before home is set, no
GPS_GLOBAL_ORIGIN before there is an EKF origin. Personalities refine the rest (PX4 sends
GLOBAL_POSITION_INT only with a global position, ArduPilot sends it anyway with stale zeros).
Everything is stamped with the vehicle clock (`t_ns`, ns since boot).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from pymavlink.dialects.v20 import common as mav

from flightdefs import mavlink_ids
from flightdefs.mavlink_ids import EMULATOR_VENDOR_ID, MSG_DEBUG_FLOAT_ARRAY
from flightdefs.rotations import FloatArray, euler_from_quat, rotmat_from_quat
from sitl_plant.estimator import EstimatorStatus

HOME_LAT_DEG = 47.397742
HOME_LON_DEG = 8.545594
HOME_ALT_AMSL_M = 488.0
GPS_FIELD_LLA = (HOME_LAT_DEG, HOME_LON_DEG, HOME_ALT_AMSL_M)
"""Where the GPS puts the emulator's world origin: PX4 SITL's default field near Zurich."""
EARTH_RADIUS_M = 6_378_137.0
UNIX_EPOCH_AT_BOOT_US = 1_704_067_200_000_000  # 2024-01-01T00:00:00Z: deterministic wall time
SIM_TRUTH_NAME = mavlink_ids.SIM_TRUTH_NAME.encode()
"""DEBUG_FLOAT_ARRAY name of the emulator's ground-truth stream (opt-in, see docs/emulator.md):
array = pos_ned_m(3), vel_ned_m_s(3), q_ned_frd(4), omega_frd_rad_s(3), the rest 0."""


def lat_lon_alt(
    origin_lla: tuple[float, float, float], pos_ned_m: FloatArray
) -> tuple[int, int, int]:
    """(lat degE7, lon degE7, alt mm AMSL) of a local NED point, flat earth about the origin."""
    lat0, lon0, alt0 = origin_lla
    lat = lat0 + math.degrees(float(pos_ned_m[0]) / EARTH_RADIUS_M)
    lon = lon0 + math.degrees(float(pos_ned_m[1]) / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
    alt = alt0 - float(pos_ned_m[2])
    return round(lat * 1e7), round(lon * 1e7), round(alt * 1000.0)


class Telemetry:
    """Message builders; mixed into `Personality`, which provides the state below."""

    t_ns: int
    armed: bool
    failsafe: bool
    home_ned_m: FloatArray
    home_set: bool
    est: EstimatorStatus
    outbox: list[Any]
    sim: Any
    _meas: Any
    _last_attitude_target: tuple[FloatArray, FloatArray, float] | None
    AUTOPILOT_ID: int

    MESSAGE_BUILDERS: ClassVar[dict[int, str]] = {
        mav.MAVLINK_MSG_ID_HEARTBEAT: "msg_heartbeat",
        mav.MAVLINK_MSG_ID_SYS_STATUS: "msg_sys_status",
        mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: "msg_extended_sys_state",
        mav.MAVLINK_MSG_ID_HOME_POSITION: "msg_home_position",
        mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION: "msg_autopilot_version",
        mav.MAVLINK_MSG_ID_SYSTEM_TIME: "msg_system_time",
        mav.MAVLINK_MSG_ID_ATTITUDE: "msg_attitude",
        mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: "msg_attitude_quaternion",
        mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: "msg_local_position_ned",
        mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: "msg_global_position_int",
        mav.MAVLINK_MSG_ID_ODOMETRY: "msg_odometry",
        mav.MAVLINK_MSG_ID_HIGHRES_IMU: "msg_highres_imu",
        mav.MAVLINK_MSG_ID_ATTITUDE_TARGET: "msg_attitude_target",
        mav.MAVLINK_MSG_ID_GPS_RAW_INT: "msg_gps_raw_int",
        mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: "msg_gps_global_origin",
        MSG_DEBUG_FLOAT_ARRAY: "msg_debug_float_array",
    }

    # ------------------------------------------------------------------ hooks
    def custom_mode(self) -> int:
        raise NotImplementedError

    def base_mode_flags(self) -> int:
        return int(mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)

    def arming_check(self) -> str | None:
        return None

    def landed_state(self) -> int:
        return int(mav.MAV_LANDED_STATE_UNDEFINED)

    def capabilities(self) -> int:
        return 0

    def flight_sw_version(self) -> int:
        return 0

    def yaw_rad(self) -> float:
        return euler_from_quat(self._meas.q_ned_frd)[2]

    def battery_fraction(self) -> float:
        """Thrust per command left, 0..1 (1 = full battery)."""
        return 1.0

    def system_status(self) -> int:
        if self.failsafe:
            return int(mav.MAV_STATE_CRITICAL)
        return int(mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY)

    def _boot_ms(self) -> int:
        return (self.t_ns // 1_000_000) & 0xFFFFFFFF

    def origin_lla(self) -> tuple[float, float, float] | None:
        return self.est.origin_lla

    # ------------------------------------------------------------------ messages
    def msg_heartbeat(self) -> Any:
        base = self.base_mode_flags()
        if self.armed:
            base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        return mav.MAVLink_heartbeat_message(
            mav.MAV_TYPE_QUADROTOR, self.AUTOPILOT_ID, base, self.custom_mode(),
            self.system_status(), 3,
        )  # fmt: skip

    def sensor_bits(self) -> tuple[int, int, int]:
        """SYS_STATUS (present, enabled, health): GPS present once detected (healthy with a 3D
        fix), AHRS healthy once the attitude is aligned, PREARM_CHECK healthy when arming
        would be allowed (what MAVSDK calls "armable")."""
        always = int(
            mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
            | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
            | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            | mav.MAV_SYS_STATUS_SENSOR_BATTERY
        )
        present = always | mav.MAV_SYS_STATUS_AHRS | mav.MAV_SYS_STATUS_PREARM_CHECK
        health = always
        if self.est.gps_detected:
            present |= mav.MAV_SYS_STATUS_SENSOR_GPS
            if self.est.gps_fix_3d:
                health |= mav.MAV_SYS_STATUS_SENSOR_GPS
        if self.est.attitude:
            health |= mav.MAV_SYS_STATUS_AHRS
        if self.arming_check() is None:
            health |= mav.MAV_SYS_STATUS_PREARM_CHECK
        return int(present), int(present), int(health)

    def msg_sys_status(self) -> Any:
        present, enabled, health = self.sensor_bits()
        frac = self.battery_fraction()
        # Thrust ~ voltage^2 at a given command: the pack voltage follows sqrt(thrust left).
        millivolt = round(16200 * math.sqrt(frac))
        return mav.MAVLink_sys_status_message(
            present, enabled, health, 100, millivolt, 500 if self.armed else 50,
            round(100 * frac), 0, 0, 0, 0, 0, 0,
        )  # fmt: skip

    def msg_extended_sys_state(self) -> Any:
        return mav.MAVLink_extended_sys_state_message(
            mav.MAV_VTOL_STATE_UNDEFINED, self.landed_state()
        )

    def msg_home_position(self) -> Any:
        origin = self.origin_lla()
        if not self.home_set or origin is None:
            return None
        h = self.home_ned_m
        lat, lon, alt = lat_lon_alt(origin, h)
        return mav.MAVLink_home_position_message(
            lat, lon, alt, float(h[0]), float(h[1]), float(h[2]), [1.0, 0.0, 0.0, 0.0],
            0.0, 0.0, 0.0, self.t_ns // 1000,
        )  # fmt: skip

    def msg_gps_global_origin(self) -> Any:
        origin = self.origin_lla()
        if origin is None:
            return None
        lat, lon, alt = lat_lon_alt(origin, np.zeros(3))
        return mav.MAVLink_gps_global_origin_message(lat, lon, alt, self.t_ns // 1000)

    def msg_autopilot_version(self) -> Any:
        return mav.MAVLink_autopilot_version_message(
            self.capabilities(), self.flight_sw_version(), 0, 0, 0,
            [0] * 8, [0] * 8, [0] * 8, EMULATOR_VENDOR_ID, 0x0011, 0x464C41545350_0001,
        )  # fmt: skip

    def msg_system_time(self) -> Any:
        return mav.MAVLink_system_time_message(
            UNIX_EPOCH_AT_BOOT_US + self.t_ns // 1000, self._boot_ms()
        )

    def msg_attitude(self) -> Any:
        m = self._meas
        roll, pitch, yaw = euler_from_quat(m.q_ned_frd)
        w = m.omega_frd_rad_s
        return mav.MAVLink_attitude_message(
            self._boot_ms(), roll, pitch, yaw, float(w[0]), float(w[1]), float(w[2])
        )

    def msg_attitude_quaternion(self) -> Any:
        m = self._meas
        q = m.q_ned_frd
        w = m.omega_frd_rad_s
        return mav.MAVLink_attitude_quaternion_message(
            self._boot_ms(), float(q[0]), float(q[1]), float(q[2]), float(q[3]),
            float(w[0]), float(w[1]), float(w[2]), [0.0, 0.0, 0.0, 0.0],
        )  # fmt: skip

    def msg_local_position_ned(self) -> Any:
        if not self.est.local_position:
            return None
        m = self._meas
        p, v = m.pos_ned_m, m.vel_ned_m_s
        return mav.MAVLink_local_position_ned_message(
            self._boot_ms(), float(p[0]), float(p[1]), float(p[2]),
            float(v[0]), float(v[1]), float(v[2]),
        )  # fmt: skip

    def msg_global_position_int(self) -> Any:
        m = self._meas
        hdg = math.degrees(self.yaw_rad()) % 360.0
        origin = self.origin_lla()
        if origin is None or not self.est.local_position:
            return self.stale_global_position(round(hdg * 100) % 36000)
        lat, lon, alt = lat_lon_alt(origin, m.pos_ned_m)
        rel = round((self.home_ned_m[2] - m.pos_ned_m[2]) * 1000.0) if self.home_set else 0
        v = m.vel_ned_m_s
        return mav.MAVLink_global_position_int_message(
            self._boot_ms(), lat, lon, alt, rel,
            round(v[0] * 100), round(v[1] * 100), round(v[2] * 100), round(hdg * 100) % 36000,
        )  # fmt: skip

    def stale_global_position(self, hdg_cdeg: int) -> Any:
        """GLOBAL_POSITION_INT without a global position (None = not sent)."""
        return None

    def msg_gps_raw_int(self) -> Any:
        est = self.est
        if not est.gps_fix_3d:
            return mav.MAVLink_gps_raw_int_message(
                self.t_ns // 1000, est.gps_fix_type, 0, 0, 0, 65535, 65535, 0, 65535, 0
            )
        # The receiver's fix: the true position (the GPS is not the estimator), on the field.
        truth = self.sim.truth
        lat, lon, alt = lat_lon_alt(GPS_FIELD_LLA, truth.pos_ned_m)
        v = truth.vel_ned_m_s
        return mav.MAVLink_gps_raw_int_message(
            self.t_ns // 1000, 3, lat, lon, alt, 80, 120, round(math.hypot(v[0], v[1]) * 100),
            65535, 14,
        )  # fmt: skip

    def odometry_position(self) -> tuple[FloatArray, FloatArray]:
        """(position, velocity NED) for ODOMETRY: the estimate."""
        return self._meas.pos_ned_m, self._meas.vel_ned_m_s

    def msg_odometry(self) -> Any:
        """ODOMETRY: pose in MAV_FRAME_LOCAL_NED, twist in MAV_FRAME_BODY_FRD (as PX4 sends).

        The MAVLink spec puts vx/vy/vz in `child_frame_id`, so the velocity is the NED velocity
        rotated into body FRD axes; angular rates are body FRD.
        """
        m = self._meas
        p, vel = self.odometry_position()
        q, w = m.q_ned_frd, m.omega_frd_rad_s
        v_frd = rotmat_from_quat(q).T @ vel
        nan_cov = [math.nan] + [0.0] * 20
        return mav.MAVLink_odometry_message(
            self.t_ns // 1000, mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_FRD,
            float(p[0]), float(p[1]), float(p[2]), [float(x) for x in q],
            float(v_frd[0]), float(v_frd[1]), float(v_frd[2]),
            float(w[0]), float(w[1]), float(w[2]), nan_cov, nan_cov, 0,
            mav.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100,
        )  # fmt: skip

    def msg_highres_imu(self) -> Any:
        m = self._meas
        a, w = m.specific_force_frd_m_s2, m.omega_frd_rad_s
        # Earth field near Zurich (~0.21 G north, 0.43 G down), rotated into the body.
        mag_frd = rotmat_from_quat(m.q_ned_frd).T @ np.array([0.21, 0.01, 0.43])
        alt = HOME_ALT_AMSL_M - float(m.pos_ned_m[2])
        pressure_hpa = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588
        return mav.MAVLink_highres_imu_message(
            self.t_ns // 1000, float(a[0]), float(a[1]), float(a[2]),
            float(w[0]), float(w[1]), float(w[2]),
            float(mag_frd[0]), float(mag_frd[1]), float(mag_frd[2]),
            pressure_hpa, 0.0, alt, 25.0, 0x1FFF,
        )  # fmt: skip

    def msg_attitude_target(self) -> Any:
        if self._last_attitude_target is None:
            q, w, thrust = np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), 0.0
        else:
            q, w, thrust = self._last_attitude_target
        return mav.MAVLink_attitude_target_message(
            self._boot_ms(), 0, [float(x) for x in q], float(w[0]), float(w[1]), float(w[2]),
            float(thrust) if math.isfinite(thrust) else 0.0,
        )  # fmt: skip

    def msg_debug_float_array(self) -> Any:
        """The TRUE state (emulator extension, only when a client asks for message 350)."""
        floats = getattr(self.sim, "truth_floats", None)  # sitl_plant's Simulator: no arrays
        if floats is not None:
            values = floats()
        else:
            s = self.sim.truth
            values = [*s.pos_ned_m, *s.vel_ned_m_s, *s.q_ned_frd, *s.omega_frd_rad_s]
        data = [float(x) for x in values] + [0.0] * (58 - len(values))
        return mav.MAVLink_debug_float_array_message(self.t_ns // 1000, SIM_TRUTH_NAME, 0, data)
