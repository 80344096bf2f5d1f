"""The MAVLink numbers the ground station and the emulator share, in one place (values from the
MAVLink common and ardupilotmega message definitions; names as there).

Pure constants: no pymavlink import, so modules that only need a number stay cheap to import.
"""

from __future__ import annotations

# --------------------------------------------------------------------------- our identity
GCS_SYSTEM_ID = 255  # SYSID_MYGCS default on ArduPilot
GCS_COMPONENT_ID = 190  # MAV_COMP_ID_MISSIONPLANNER

# ------------------------------------------------------------------- MAV_TYPE, MAV_AUTOPILOT
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_PX4 = 12

# --------------------------------------------------------------------------- message ids
MSG_HEARTBEAT = 0
MSG_SYS_STATUS = 1
MSG_SYSTEM_TIME = 2
MSG_GPS_RAW_INT = 24
MSG_ATTITUDE = 30
MSG_ATTITUDE_QUATERNION = 31
MSG_LOCAL_POSITION_NED = 32
MSG_GLOBAL_POSITION_INT = 33
MSG_SET_GPS_GLOBAL_ORIGIN = 48
MSG_GPS_GLOBAL_ORIGIN = 49
MSG_ATTITUDE_TARGET = 83
MSG_HIGHRES_IMU = 105
MSG_AUTOPILOT_VERSION = 148
MSG_HOME_POSITION = 242
MSG_EXTENDED_SYS_STATE = 245
MSG_ODOMETRY = 331
MSG_DEBUG_FLOAT_ARRAY = 350  # the emulator's SIM_TRUTH stream (docs/emulator.md)

# --------------------------------------------------------------------------- MAV_CMD
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512

# --------------------------------------------------------------------------- MAV_RESULT
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_IN_PROGRESS = 5
MAV_RESULT_NAMES = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
}

# --------------------------------------------------------------------------- flags and enums
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_LANDED_STATE_ON_GROUND = 1
MAV_FRAME_BODY_NED = 8
MAV_FRAME_BODY_FRD = 12
MAV_PARAM_TYPE_UINT8 = 1
MAV_PARAM_TYPE_INT8 = 2
MAV_PARAM_TYPE_INT16 = 4
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
# SYS_STATUS onboard_control_sensors_* bits (MAV_SYS_STATUS_SENSOR)
MAV_SYS_STATUS_SENSOR_GPS = 32
MAV_SYS_STATUS_AHRS = 0x200000
MAV_SYS_STATUS_PREARM_CHECK = 0x10000000
# GPS_RAW_INT fix_type (GPS_FIX_TYPE)
GPS_FIX_TYPE_NO_GPS = 0
GPS_FIX_TYPE_NO_FIX = 1
GPS_FIX_TYPE_3D_FIX = 3
FORCE_DISARM_MAGIC = 21196.0  # ARM_DISARM param2 that disarms in the air: never sent by us

# SET_ATTITUDE_TARGET type_mask bits (ATTITUDE_TARGET_TYPEMASK)
IGNORE_ROLL_RATE = 1
IGNORE_PITCH_RATE = 2
IGNORE_YAW_RATE = 4
IGNORE_THRUST = 64
IGNORE_ATTITUDE = 128

# sitl_plant's AUTOPILOT_VERSION.vendor_id: the only emulator marker we trust
EMULATOR_VENDOR_ID = 0xF1A7
SIM_TRUTH_NAME = "SIM_TRUTH"  # its DEBUG_FLOAT_ARRAY name: the true state, on request
