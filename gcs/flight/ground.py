"""Leaving the ground and coming back to it: the lift-off ramp and the touchdown (issue 12
item 3), pure (no I/O, no clock: every time is the vehicle's, passed in).

Why: a law handed a reference that starts on the ground fights the ground. On ArduCopter the
vehicle sits through its arming delay and spool-up (ARMING_DELAY_SEC 2 s with the motor
interlock off, `motors.cpp`; then MOT_SPOOL_TIME, with the throttle zeroed while
`land_complete` is set, `mode_guided.cpp` `angle_control_run`) while the reference lifts away
and the law winds up; on PX4 an estimate that drifts up while landed (baro ground effect) makes
the law cut thrust and tilt the landed vehicle. So on the ground the core sends no law output:
a level attitude on the reference heading and a thrust of its own.

Lift-off (`Liftoff`): "spool" holds a low thrust (above PX4's landed-thrust threshold, below any
hover) until the autopilot stops reporting landed (ArduCopter clears `land_complete` only once
its motors reach THROTTLE_UNLIMITED; PX4's land detector once the thrust leaves idle) and at
least SPOOL_MIN_S; "ramp" raises the thrust from there, fast to RAMP_KNEE hover thrusts, then at
RAMP_PER_S hover thrusts per second (up to a ceiling), until lift-off is observed: the estimate
climbs LIFTOFF_CLIMB_M_S faster than its drift AND has risen LIFTOFF_RISE_M more than the drift
explains. The drift: PX4's EKF2 in ground effect drops the baro's corrections, so with the
motors spinning on the ground the reported height climbs at 0.1-0.2 m/s while the vehicle sits
(docs/emulator.md "Estimator"), as fast as a real lift-off's first climb. On the ground the
estimate's climb is drift only, and a drift does not accelerate the way a lift-off does, so
the baseline is the lowest (smoothed, DRIFT_SMOOTH_S) climb rate since the ramp began, at
`base_t_s`, clamped at 0 (a downward drift is corrected, not a baseline), and the rise is
counted from the estimate there minus the baseline's drift since. The rise condition makes it
robust to velocity noise. With the thrust ramping
at rate r past the hover thrust at time t_h, the vehicle rises h = g r tau^3 / (6 T_h) with
climb rate v = g r tau^2 / (2 T_h), tau = t - t_h, so tau = 3 h / v whatever T_h: the thrust at
t - tau is the lift-off (hover) thrust measured by the ramp, the seed of the hover-thrust
estimator (gcs/flight/hover.py), which gates it against the parameter.

Touchdown (`Touchdown`): "descend" keeps the law flying, on a reference that leaves the
trajectory's end point downwards at DESCENT_M_S (the trajectory ends on the ground as the
estimate saw it at lift-off; an estimate that drifted since ends a little above or below the
real ground), until ground contact: the reference is CONTACT_BELOW_M below the vehicle and the
vehicle no longer descends, for CONTACT_HOLD_S (or the autopilot reports landed); "spooldown"
ramps the law's last thrust linearly to zero, level on the heading; "idle" holds zero thrust
until the autopilot reports landed for LANDED_CONFIRM_S (ArduCopter's land detector needs its
throttle at the lower limit, `land_detector.cpp`, and a positive thrust on the ground makes it
spool up and clear `land_complete` again, so a report from before the idle does not count; PX4's
a thrust at idle, `MulticopterLandDetector.cpp`), or, for a vehicle that reports no landed
state, for IDLE_LANDED_S.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

# lift-off
SPOOL_FRACTION = 0.35  # spool thrust, in hover thrusts (at least SPOOL_MIN_NORM)
SPOOL_MIN_NORM = 0.12  # PX4 takes a thrust <= MPC_MANTHR_MIN + 0.01 (0.09) for landed
SPOOL_MIN_S = 0.5  # vehicle s
SPOOL_MAX_S = 8.0  # vehicle s: ArduCopter's 2 s arming delay + spool-up fit with margin
RAMP_FAST_PER_S = 1.0  # hover thrusts per vehicle second, up to the knee
RAMP_KNEE = 0.7  # hover thrusts: no vehicle lifts off below (a parameter 30 % high)
RAMP_PER_S = 0.25  # hover thrusts per vehicle second, from the knee on
CEILING_FACTOR = 1.7  # the ramp stops at this many hover thrusts (and at CEILING_NORM)
CEILING_NORM = 0.95
CEILING_HOLD_S = 2.0  # vehicle s at the ceiling without lift-off: give up
LIFTOFF_RISE_M = 0.05
LIFTOFF_CLIMB_M_S = 0.15  # above the drift baseline
DRIFT_SMOOTH_S = 0.15  # vehicle s: time constant of the climb rate the baseline takes
# touchdown
DESCENT_M_S = 0.3
CONTACT_BELOW_M = 0.1
CONTACT_STILL_M_S = 0.1
CONTACT_HOLD_S = 0.3  # vehicle s
SPOOLDOWN_S = 0.6  # vehicle s
IDLE_LANDED_S = 1.0  # vehicle s, only for a vehicle without a landed state
LANDED_CONFIRM_S = 0.5  # vehicle s the landed state must hold at idle (not a stale report)
TOUCHDOWN_TIMEOUT_S = 20.0  # vehicle s
# the level-attitude torque hold for torque-level laws on the ground (rad/s^2 per rad, 1/s)
LEVEL_KP = 36.0
LEVEL_KD = 10.8


@dataclass(frozen=True)
class GroundObservation:
    """What the ground logic reads each step: the estimate (vehicle time, NED) and the
    autopilot's landed state (None: the vehicle reports none)."""

    t_s: float
    down_m: float
    vd_m_s: float
    landed: bool | None


@dataclass(frozen=True)
class Liftoff:
    """The lift-off ramp's state (vehicle times)."""

    stage: Literal["spool", "ramp"]
    stage_t0_s: float
    hover_seed_norm: float
    ground_down_m: float  # the estimate's down where the ramp began
    ceiling_since_s: float | None = None
    # the drift baseline: the smoothed climb rate, its lowest value since the ramp began,
    # and the estimate's time and down there
    climb_smooth_m_s: float = math.nan
    base_climb_m_s: float = math.inf
    base_t_s: float = math.nan
    base_down_m: float = math.nan
    last_t_s: float = math.nan

    @property
    def spool_norm(self) -> float:
        return max(SPOOL_FRACTION * self.hover_seed_norm, SPOOL_MIN_NORM)

    @property
    def ceiling_norm(self) -> float:
        return min(CEILING_FACTOR * self.hover_seed_norm, CEILING_NORM)

    def thrust_at(self, t_s: float) -> float:
        """The ramp's thrust command at vehicle time `t_s`: fast to the knee, then slow."""
        if self.stage == "spool":
            return self.spool_norm
        dt = max(t_s - self.stage_t0_s, 0.0)
        h = self.hover_seed_norm
        knee = max(RAMP_KNEE * h, self.spool_norm)
        t_knee = (knee - self.spool_norm) / (RAMP_FAST_PER_S * h)
        if dt <= t_knee:
            thrust = self.spool_norm + RAMP_FAST_PER_S * h * dt
        else:
            thrust = knee + RAMP_PER_S * h * (dt - t_knee)
        return min(thrust, self.ceiling_norm)


@dataclass(frozen=True)
class LiftoffStep:
    """One step of the ramp: the thrust to send, and the outcome once there is one."""

    state: Liftoff
    thrust_norm: float
    lifted_off: bool = False
    liftoff_thrust_norm: float = math.nan  # the measured hover thrust, once lifted off
    failure: str = ""


def start_liftoff(t_s: float, hover_seed_norm: float, down_m: float) -> Liftoff:
    return Liftoff("spool", t_s, hover_seed_norm, down_m)


def liftoff_step(lo: Liftoff, obs: GroundObservation) -> LiftoffStep:
    """Advance the ramp with one observation."""
    t = obs.t_s
    if lo.stage == "spool":
        in_stage = t - lo.stage_t0_s
        if in_stage >= SPOOL_MIN_S and obs.landed is not True:
            lo = Liftoff("ramp", t, lo.hover_seed_norm, obs.down_m)
        elif in_stage > SPOOL_MAX_S:
            return LiftoffStep(lo, 0.0, failure=(
                f"the vehicle still reports landed after {in_stage:.1f} s at thrust "
                f"{lo.spool_norm:.2f}: its motors did not spool up"))  # fmt: skip
        else:
            return LiftoffStep(lo, lo.spool_norm)
    thrust = lo.thrust_at(t)
    lo = _track_drift(lo, obs)
    drift_m_s = max(lo.base_climb_m_s, 0.0)
    climb = -obs.vd_m_s - drift_m_s
    rise = lo.base_down_m - obs.down_m - drift_m_s * (t - lo.base_t_s)
    if rise >= LIFTOFF_RISE_M and climb >= LIFTOFF_CLIMB_M_S:
        tau = min(3.0 * rise / climb, t - lo.stage_t0_s)
        return LiftoffStep(lo, thrust, True, lo.thrust_at(t - tau))
    if thrust >= lo.ceiling_norm:
        since = lo.ceiling_since_s if lo.ceiling_since_s is not None else t
        lo = replace(lo, ceiling_since_s=since)
        if t - since > CEILING_HOLD_S:
            return LiftoffStep(lo, 0.0, failure=(
                f"no lift-off at thrust {thrust:.2f} ({CEILING_FACTOR:g} x the hover thrust "
                f"{lo.hover_seed_norm:.2f}), risen {rise:.2f} m"))  # fmt: skip
    return LiftoffStep(lo, thrust)


def _track_drift(lo: Liftoff, obs: GroundObservation) -> Liftoff:
    """Update the drift baseline with one observation (see the module docstring)."""
    climb = -obs.vd_m_s
    if math.isnan(lo.climb_smooth_m_s):
        smooth = climb
    else:
        dt = max(obs.t_s - lo.last_t_s, 0.0)
        smooth = lo.climb_smooth_m_s + (1.0 - math.exp(-dt / DRIFT_SMOOTH_S)) * (
            climb - lo.climb_smooth_m_s
        )
    lo = replace(lo, climb_smooth_m_s=smooth, last_t_s=obs.t_s)
    if smooth < lo.base_climb_m_s:
        lo = replace(lo, base_climb_m_s=smooth, base_t_s=obs.t_s, base_down_m=obs.down_m)
    return lo


@dataclass(frozen=True)
class Touchdown:
    """The touchdown's state (vehicle times; `end_down_m`: the trajectory's last point)."""

    stage: Literal["descend", "spooldown", "idle"]
    stage_t0_s: float
    start_t_s: float
    end_down_m: float
    contact_since_s: float | None = None
    spool_from_norm: float = 0.0
    landed_since_s: float | None = None

    def reference_down(self, t_s: float) -> tuple[float, float]:
        """The descending reference's down (m) and down velocity (m/s) at `t_s`."""
        if self.stage != "descend":
            return self.end_down_m, 0.0
        return self.end_down_m + DESCENT_M_S * max(t_s - self.stage_t0_s, 0.0), DESCENT_M_S


@dataclass(frozen=True)
class TouchdownStep:
    """One step: `thrust_norm` overrides the law (None: the law flies the reference)."""

    state: Touchdown
    thrust_norm: float | None
    landed: bool = False
    failure: str = ""


def start_touchdown(t_s: float, end_down_m: float) -> Touchdown:
    return Touchdown("descend", t_s, t_s, end_down_m)


def touchdown_step(td: Touchdown, obs: GroundObservation, law_thrust_norm: float) -> TouchdownStep:
    """Advance the touchdown with one observation and the law's thrust of the last step."""
    t = obs.t_s
    if t - td.start_t_s > TOUCHDOWN_TIMEOUT_S:
        return TouchdownStep(td, 0.0, failure=f"no touchdown within {TOUCHDOWN_TIMEOUT_S:g} s")
    if td.stage == "descend":
        ref_down, _ = td.reference_down(t)
        blocked = ref_down - obs.down_m >= CONTACT_BELOW_M and abs(obs.vd_m_s) < CONTACT_STILL_M_S
        since = (td.contact_since_s if td.contact_since_s is not None else t) if blocked else None
        if obs.landed is True or (since is not None and t - since >= CONTACT_HOLD_S):
            td = Touchdown("spooldown", t, td.start_t_s, td.end_down_m, None,
                           min(max(law_thrust_norm, 0.0), 1.0))  # fmt: skip
        else:
            return TouchdownStep(replace(td, contact_since_s=since), None)
    if td.stage == "spooldown":
        frac = (t - td.stage_t0_s) / SPOOLDOWN_S
        if frac < 1.0:
            return TouchdownStep(td, td.spool_from_norm * (1.0 - frac))
        td = Touchdown("idle", t, td.start_t_s, td.end_down_m)
    if obs.landed is None:
        return TouchdownStep(td, 0.0, t - td.stage_t0_s >= IDLE_LANDED_S)
    since = (td.landed_since_s if td.landed_since_s is not None else t) if obs.landed else None
    td = replace(td, landed_since_s=since)
    return TouchdownStep(td, 0.0, since is not None and t - since >= LANDED_CONFIRM_S)


def level_quat(yaw_rad: float) -> np.ndarray[Any, Any]:
    """q_ned_frd of a level attitude on heading `yaw_rad`."""
    return np.array([math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0)])


def level_torque_frd(
    q_ned_frd: Any, omega_frd_rad_s: Any, yaw_rad: float, inertia_kg_m2: Any
) -> np.ndarray[Any, Any]:
    """Body torques (FRD, N m) that hold a level attitude on `yaw_rad`: a PD on the rotation
    vector of q_des^-1 q (for torque-level laws, whose output the autopilot does not stabilise)."""
    w0, _, _, z0 = level_quat(yaw_rad)
    w1, x1, y1, z1 = (float(v) for v in q_ned_frd)
    # q_err = conj(q_des) * q
    ew = w0 * w1 + z0 * z1
    ex = w0 * x1 + z0 * y1
    ey = w0 * y1 - z0 * x1
    ez = w0 * z1 - z0 * w1
    sign = 1.0 if ew >= 0.0 else -1.0
    err = 2.0 * sign * np.array([ex, ey, ez])
    torque: np.ndarray[Any, Any] = np.asarray(inertia_kg_m2, dtype=float) * (
        -LEVEL_KP * err - LEVEL_KD * np.asarray(omega_frd_rad_s, dtype=float)
    )
    return torque
