"""ArduCopter's motor spool logic, angle boost, land detector and crash check (pure state).

Each class follows one ArduPilot source, rule for rule where it matters to a ground station:

- `Spool`: `libraries/AP_Motors/AP_MotorsMulticopter.cpp` `output_logic` (SHUT_DOWN ->
  GROUND_IDLE -> SPOOLING_UP -> THROTTLE_UNLIMITED -> SPOOLING_DOWN; disarmed or without the
  motor interlock both the desired and the current state are forced to SHUT_DOWN, which is
  where ArduCopter holds the motors for ARMING_DELAY_SEC after arming, see `arming_delay_over`):
  in GROUND_IDLE the spin
  ratio ramps by dt / MOT_SPOOL_TIME toward MOT_SPIN_ARM / MOT_SPIN_MIN (or to 1 when full
  throttle is wanted, then SPOOLING_UP); in SPOOLING_UP the throttle ceiling rises by
  dt / MOT_SPOOL_TIME until it passes the demanded throttle; the output is the throttle clipped
  to that ceiling (`AP_MotorsMatrix::output_armed_stabilizing`), and `limit.throttle_lower`
  is set at zero throttle, in SHUT_DOWN and in GROUND_IDLE.
- `angle_boost`: `libraries/AC_AttitudeControl/AC_AttitudeControl_Multi.cpp`
  `get_throttle_boosted`; the lean `_thrust_angle` is the body's (acos of the body z axis'
  vertical component, `AC_AttitudeControl::thrust_vector_rotation_angles`).
- `LandDetector`: `ArduCopter/land_detector.cpp` `update_land_detector` with the
  `ArduCopter/config.h` constants (LAND_DETECTOR_TRIGGER_SEC 1.0, MAYBE 0.2, ACCEL_MAX 1 m/s^2
  on a 1 Hz low-pass, VEL_Z_MAX 1 m/s; 15 deg angle request, 30 deg angle error).
- `CrashCheck`: `ArduCopter/crash_check.cpp` `crash_check` (angle error > 30 deg, filtered
  acceleration < 3 m/s^2, speed < 10 m/s, for 2 s -> "Crash: Disarming ...").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

SHUT_DOWN, GROUND_IDLE, SPOOLING_UP, THROTTLE_UNLIMITED, SPOOLING_DOWN = (
    "SHUT_DOWN",
    "GROUND_IDLE",
    "SPOOLING_UP",
    "THROTTLE_UNLIMITED",
    "SPOOLING_DOWN",
)


class DesiredSpool(Enum):
    SHUT_DOWN = 0
    GROUND_IDLE = 1
    THROTTLE_UNLIMITED = 2


@dataclass
class Spool:
    """AP_MotorsMulticopter spool state and ramps; `throttle_max` is `_throttle_thrust_max`."""

    spool_time_s: float = 0.5  # MOT_SPOOL_TIME
    spin_arm: float = 0.10  # MOT_SPIN_ARM
    spin_min: float = 0.15  # MOT_SPIN_MIN
    state: str = SHUT_DOWN
    spin_up_ratio: float = 0.0
    throttle_max: float = 0.0

    def update(
        self,
        dt_s: float,
        armed: bool,
        desired: DesiredSpool,
        throttle: float,
        interlock: bool = True,
    ) -> None:
        """One `output_logic` step of `dt_s` toward `desired` with the demanded `throttle`.

        `interlock` is `motors->get_interlock()`: without it (ArduCopter's arming delay) the
        motors are forced to SHUT_DOWN like disarmed ones. Leaving SHUT_DOWN also needs
        `_disarm_safe_timer >= MOT_SAFE_TIME`, which is always true with MOT_SAFE_DISARM = 0
        (default: the timer is set to the safe time at once while armed)."""
        if not armed or not interlock:
            self.state, self.spin_up_ratio, self.throttle_max = SHUT_DOWN, 0.0, 0.0
            return
        step = dt_s / max(self.spool_time_s, 0.05)
        if self.state == SHUT_DOWN:
            if desired != DesiredSpool.SHUT_DOWN:
                self.state = GROUND_IDLE
            self.spin_up_ratio = self.throttle_max = 0.0
        elif self.state == GROUND_IDLE:
            self._ground_idle(step, desired)
        elif self.state == SPOOLING_UP:
            if desired != DesiredSpool.THROTTLE_UNLIMITED:
                self.state = SPOOLING_DOWN
                return
            self.spin_up_ratio = 1.0
            self.throttle_max += step
            if self.throttle_max >= min(max(throttle, 0.0), 1.0):
                self.throttle_max = 1.0
                self.state = THROTTLE_UNLIMITED
        elif self.state == THROTTLE_UNLIMITED:
            if desired != DesiredSpool.THROTTLE_UNLIMITED:
                self.state = SPOOLING_DOWN
                return
            self.spin_up_ratio, self.throttle_max = 1.0, 1.0
        else:  # SPOOLING_DOWN
            if desired == DesiredSpool.THROTTLE_UNLIMITED:
                self.state = SPOOLING_UP
                return
            self.spin_up_ratio = 1.0
            self.throttle_max = max(0.0, self.throttle_max - step)
            if self.throttle_max == 0.0:
                self.state = GROUND_IDLE

    def _ground_idle(self, step: float, desired: DesiredSpool) -> None:
        if desired == DesiredSpool.SHUT_DOWN:
            self.spin_up_ratio -= step
            if self.spin_up_ratio <= 0.0:
                self.spin_up_ratio, self.state = 0.0, SHUT_DOWN
        elif desired == DesiredSpool.THROTTLE_UNLIMITED:
            self.spin_up_ratio += step
            if self.spin_up_ratio >= 1.0:
                self.spin_up_ratio, self.state = 1.0, SPOOLING_UP
        else:
            target = self.spin_arm / self.spin_min if self.spin_min > 0.0 else 0.0
            self.spin_up_ratio += min(step, max(-step, target - self.spin_up_ratio))
        self.throttle_max = 0.0

    def output(self, throttle: float) -> tuple[float, bool]:
        """(thrust fraction reaching the motors, `limit.throttle_lower`) for `throttle`.

        In SHUT_DOWN and GROUND_IDLE the motors spin at most at idle: no thrust (the thrust
        curve starts at MOT_SPIN_MIN; spin_arm < spin_min).
        """
        if self.state in (SHUT_DOWN, GROUND_IDLE):
            return 0.0, True
        t = min(max(throttle, 0.0), self.throttle_max, 1.0)
        return t, t <= 0.0


ARMING_DELAY_S = 2.0
"""ArduCopter `config.h` ARMING_DELAY_SEC (a build constant, not a parameter)."""


def arming_delay_over(since_arming_ns: int, delay_s: float) -> bool:
    """`Copter::motors_output` (ArduCopter/motors.cpp): `ap.in_arming_delay` is set at arming
    and cleared once `millis() - arm_time_ms > ARMING_DELAY_SEC * 1000`; until then the motor
    interlock is off (`interlock = armed && !ap.in_arming_delay && ...`), so `output_logic`
    keeps the motors in SHUT_DOWN whatever the flight mode asks for."""
    return delay_s <= 0.0 or since_arming_ns > round(delay_s * 1e9)


def angle_boost(throttle: float, cos_tilt: float, enabled: bool) -> float:
    """`get_throttle_boosted`: throttle / cos(lean), boost capped at 1/0.1, faded to 0 past
    ~84 deg of lean (`inverted_factor` = clamp(10 cos, 0, 1)). `cos_tilt` = body z axis'
    vertical component (cos_pitch * cos_roll = cos(_thrust_angle) for the body attitude)."""
    if not enabled:
        return throttle
    inverted_factor = min(max(10.0 * cos_tilt, 0.0), 1.0)
    return throttle * inverted_factor / min(max(cos_tilt, 0.1), 1.0)


LAND_DETECTOR_TRIGGER_S = 1.0
LAND_DETECTOR_MAYBE_TRIGGER_S = 0.2
LAND_DETECTOR_ACCEL_MAX = 1.0  # m/s^2, on the 1 Hz filtered earth-frame acceleration
LAND_DETECTOR_VEL_Z_MAX = 1.0  # m/s
LAND_CHECK_LARGE_ANGLE_RAD = math.radians(15.0)
LAND_CHECK_ANGLE_ERROR_RAD = math.radians(30.0)


@dataclass
class LandDetector:
    """`update_land_detector`: `land_complete` and `land_complete_maybe`."""

    land_complete: bool = True
    land_complete_maybe: bool = True
    count_s: float = 0.0

    def update(
        self,
        dt_s: float,
        *,
        armed: bool,
        throttle_lower: bool,
        throttle_mix_min: bool,
        target_tilt_rad: float,
        angle_error_rad: float,
        accel_filtered_m_s2: float,
        vz_m_s: float,
    ) -> None:
        """One step. A cleared `land_complete` is the flight mode's business (take-off)."""
        if not armed:
            self.set_land_complete(True)
        elif not self.land_complete:
            landed_now = (
                throttle_lower
                and throttle_mix_min
                and target_tilt_rad <= LAND_CHECK_LARGE_ANGLE_RAD
                and angle_error_rad <= LAND_CHECK_ANGLE_ERROR_RAD
                and accel_filtered_m_s2 <= LAND_DETECTOR_ACCEL_MAX
                and abs(vz_m_s) < LAND_DETECTOR_VEL_Z_MAX
            )
            if landed_now:
                if self.count_s < LAND_DETECTOR_TRIGGER_S - 1e-9:
                    self.count_s += dt_s
                else:
                    self.set_land_complete(True)
            else:
                self.count_s = 0.0
        maybe = self.count_s >= LAND_DETECTOR_MAYBE_TRIGGER_S - 1e-9
        self.land_complete_maybe = self.land_complete or maybe

    def set_land_complete(self, value: bool) -> None:
        if self.land_complete != value:
            self.count_s = 0.0
        self.land_complete = value


CRASH_CHECK_TRIGGER_S = 2.0
CRASH_CHECK_ANGLE_DEVIATION_RAD = math.radians(30.0)
CRASH_CHECK_ACCEL_MAX = 3.0  # m/s^2
CRASH_CHECK_SPEED_MAX = 10.0  # m/s


@dataclass
class CrashCheck:
    """`Copter::crash_check`: True once the vehicle has been "crashed" for 2 s."""

    crashed_s: float = 0.0

    def update(
        self,
        dt_s: float,
        *,
        active: bool,
        angle_error_rad: float,
        accel_filtered_m_s2: float,
        speed_m_s: float,
    ) -> bool:
        if (
            not active
            or accel_filtered_m_s2 >= CRASH_CHECK_ACCEL_MAX
            or angle_error_rad <= CRASH_CHECK_ANGLE_DEVIATION_RAD
            or speed_m_s >= CRASH_CHECK_SPEED_MAX
        ):
            self.crashed_s = 0.0
            return False
        self.crashed_s += dt_s
        return self.crashed_s >= CRASH_CHECK_TRIGGER_S - 1e-9
