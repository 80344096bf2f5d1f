"""PX4's multicopter land detector and attitude failure detector (pure state, vehicle time).

- `LandDetector` follows `src/modules/land_detector/MulticopterLandDetector.cpp` and
  `LandDetector.cpp`: three hysteresis-filtered states, each needing its condition for
  LNDMC_TRIG_TIME / 3 (1 s / 3) before it becomes true and none to become false:
  * ground contact: collective thrust at most MPC_THR_MIN + 30 % of (MPC_THR_HOVER -
    MPC_THR_MIN), no vertical movement (|vz| <= LNDMC_Z_VEL_MAX 0.25 m/s, x2.5 once maybe
    landed), no horizontal movement (LNDMC_XY_VEL_MAX 1.5 m/s); in modes that control the climb
    rate it also needs a commanded descent until maybe landed;
  * maybe landed: thrust at most MPC_THR_MIN + 10 % of the hover range (in modes that control
    the climb rate; otherwise MPC_MANTHR_MIN + 0.01, e.g. OFFBOARD attitude), not in free fall
    (specific force < 2 m/s^2 for 0.3 s), roll/pitch rate below LNDMC_ROT_MAX 20 deg/s (x2.5
    once maybe landed), and ground contact;
  * landed: maybe landed (held for another third).
  Not modelled: the distance-sensor checks (no rangefinder) and the hover-thrust-estimate
  variant of the 30 % (needs an HTE estimate; PX4 uses 60 % then).
- `FailureDetector` follows `src/modules/commander/failure_detector/FailureDetector.cpp`
  (FD_FAIL_R / FD_FAIL_P 60 deg for FD_FAIL_R_TTRI / FD_FAIL_P_TTRI 0.3 s) and what
  `Commander.cpp` does with it: within COM_LKDOWN_TKO (3 s) of the take-off it locks the
  motors down ("Critical failure detected: lockdown"); later it would terminate the flight, but
  CBRK_FLIGHTTERM disables that by default, so nothing happens.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

FREEFALL_TRIGGER_S = 0.3
FREEFALL_ACCEL_M_S2 = 2.0
DESCENT_TRAJECTORY_VZ_THRESHOLD_M_S = 0.1  # our value for PX4's constant (a commanded descent)


@dataclass
class Hysteresis:
    """systemlib::Hysteresis: a requested state takes effect after it has been held for the
    delay of that direction."""

    state: bool
    delay_to_true_s: float
    delay_to_false_s: float = 0.0
    _requested: bool | None = None
    _since_s: float = 0.0

    def update(self, requested: bool, now_s: float) -> bool:
        if requested == self.state:
            self._requested = requested
            return self.state
        if requested != self._requested:
            self._requested, self._since_s = requested, now_s
        delay = self.delay_to_true_s if requested else self.delay_to_false_s
        if now_s - self._since_s >= delay - 1e-9:
            self.state = requested
        return self.state


@dataclass(frozen=True)
class LandDetectorParams:
    thr_min: float = 0.12  # MPC_THR_MIN
    thr_hover: float = 0.5  # MPC_THR_HOVER
    manthr_min: float = 0.08  # MPC_MANTHR_MIN
    z_vel_max_m_s: float = 0.25  # LNDMC_Z_VEL_MAX
    xy_vel_max_m_s: float = 1.5  # LNDMC_XY_VEL_MAX
    rot_max_rad_s: float = math.radians(20.0)  # LNDMC_ROT_MAX
    trig_time_s: float = 1.0  # LNDMC_TRIG_TIME


@dataclass(frozen=True)
class LandDetectorInput:
    """What the detector reads at one update (estimates, not the truth)."""

    armed: bool
    thrust: float  # collective thrust command being applied, 0..1
    climb_rate_control: bool  # the flight mode controls the climb rate (position modes)
    in_descend: bool  # the trajectory setpoint asks to descend
    vz_m_s: float
    vxy_m_s: float
    v_z_valid: bool
    v_xy_valid: bool
    omega_xy_rad_s: float  # norm of the roll/pitch rates
    specific_force_m_s2: float  # norm of the accelerometer reading


def _third(p: LandDetectorParams) -> float:
    return p.trig_time_s / 3.0


@dataclass
class LandDetector:
    """The three states; `landed` at start (a vehicle boots on the ground, disarmed)."""

    params: LandDetectorParams = field(default_factory=LandDetectorParams)
    freefall: Hysteresis = field(default_factory=lambda: Hysteresis(False, FREEFALL_TRIGGER_S))
    ground_contact: Hysteresis = field(default_factory=lambda: Hysteresis(True, 1.0 / 3.0))
    maybe_landed: Hysteresis = field(default_factory=lambda: Hysteresis(True, 1.0 / 3.0))
    landed: Hysteresis = field(default_factory=lambda: Hysteresis(True, 1.0 / 3.0))
    _min_thrust_start_s: float | None = None

    def update(self, x: LandDetectorInput, now_s: float) -> None:
        third = _third(self.params)
        for h in (self.ground_contact, self.maybe_landed, self.landed):
            h.delay_to_true_s = third
        self.freefall.update(x.specific_force_m_s2 < FREEFALL_ACCEL_M_S2, now_s)
        self.ground_contact.update(self._ground_contact_state(x), now_s)
        self.maybe_landed.update(self._maybe_landed_state(x, now_s), now_s)
        self.landed.update(not x.armed or self.maybe_landed.state, now_s)

    def _ground_contact_state(self, x: LandDetectorInput) -> bool:
        p = self.params
        if not x.armed:
            return True
        vz_max = p.z_vel_max_m_s * (2.5 if self.maybe_landed.state else 1.0)
        vertical = abs(x.vz_m_s) > vz_max if x.v_z_valid else True
        horizontal = x.vxy_m_s > p.xy_vel_max_m_s if x.v_xy_valid else False
        contact = x.thrust <= p.thr_min + (p.thr_hover - p.thr_min) * 0.3
        if x.climb_rate_control and not (self.maybe_landed.state or self.landed.state):
            contact = contact and x.in_descend
        return contact and not horizontal and not vertical

    def _maybe_landed_state(self, x: LandDetectorInput, now_s: float) -> bool:
        p = self.params
        if not x.armed:
            return True
        if x.climb_rate_control:
            sys_min = p.thr_min + (p.thr_hover - p.thr_min) * 0.1
        else:
            sys_min = p.manthr_min + 0.01
        if x.thrust > sys_min:
            self._min_thrust_start_s = None
            return False
        if self._min_thrust_start_s is None:
            self._min_thrust_start_s = now_s
        if self.freefall.state:
            return False
        rot_max = p.rot_max_rad_s * (2.5 if self.maybe_landed.state else 1.0)
        if x.omega_xy_rad_s > rot_max:
            return False
        if x.v_z_valid:
            return self.ground_contact.state
        return now_s - self._min_thrust_start_s > 8.0


FD_FAIL_RP_RAD = math.radians(60.0)  # FD_FAIL_R, FD_FAIL_P
FD_FAIL_TTRI_S = 0.3  # FD_FAIL_R_TTRI, FD_FAIL_P_TTRI
COM_LKDOWN_TKO_S = 3.0


@dataclass
class FailureDetector:
    """Attitude failure (roll or pitch beyond 60 deg for 0.3 s) while armed."""

    _since_s: float | None = None

    def update(self, armed: bool, roll_rad: float, pitch_rad: float, now_s: float) -> bool:
        bad = armed and (abs(roll_rad) > FD_FAIL_RP_RAD or abs(pitch_rad) > FD_FAIL_RP_RAD)
        if not bad:
            self._since_s = None
            return False
        if self._since_s is None:
            self._since_s = now_s
        return now_s - self._since_s > FD_FAIL_TTRI_S
