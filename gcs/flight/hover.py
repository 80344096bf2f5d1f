"""The hover thrust, estimated online from the flight (issue 12 item 9), pure (explicit state,
no I/O, no clock: vehicle times are passed in).

Why: the autopilot's hover parameter (PX4 MPC_THR_HOVER, ArduCopter MOT_THST_HOVER) is the
configured value, not the truth: PX4's own estimator starts from it and never writes it back
(`mc_hover_thrust_estimator/MulticopterHoverThrustEstimator.cpp`); ArduCopter learns it only
when its own vertical controller flies. A vehicle 20 % heavier than configured hovers at 1.2x
the parameter, and a thrust map built on the parameter alone gives every law a 20 % thrust
error, which the laws absorb only through their integral or sliding action.

Model (PX4's `zero_order_hover_thrust_ekf` model): the vertical acceleration (up, m/s^2) is
a = g (T_z / h - 1), with T_z the normalised thrust command's vertical component (the command
times cos(tilt) of the measured attitude: both autopilots present a collective command linear
in thrust, docs/emulator.md "Thrust map") and h the hover thrust, the state, a random walk
(HOVER_DRIFT_PER_SQRT_S: battery sag, payload). Each window gives a direct measurement of the
state, h_m = g T_z / (g + a), with sd sigma_h = g T_z sigma_a / (g + a)^2 (sigma_a: the window's
acceleration noise); a scalar Kalman filter fuses it. (PX4 fuses a itself with an extended
filter, H = -g T_z / h^2; measuring h directly is the same to first order and does not lose
its way after a large first correction, when the linearisation of H is poor.) The innovation
is gated at GATE_SIGMA standard deviations; after BUMP_AFTER rejected windows in a row the
variance is inflated (the hover thrust really changed: PX4's `bumpStateVariance`); the estimate
stays within [h0 - RANGE, h0 + RANGE] around the parameter (PX4's HTE_THR_RANGE idea).

Measurement: the GCS has no accelerometer stream, so a is the change of the estimated vertical
velocity over a window of WINDOW_S vehicle seconds (the velocity's white noise sigma_v becomes
sqrt(2) sigma_v / WINDOW_S), and T_z the mean over the same window of what was sent. Gating (a
window counts only if all of it is): airborne under our law (the caller says so: the track
phase after release), tilt below MAX_TILT_RAD, the command inside (0.02, 0.98) (not clamped),
|vz| below MAX_VZ_M_S (drag and prop wash, PX4's HTE_VZ_THR), and the samples evenly spaced (no
gap longer than 3 steps).

Seeds: the parameter with sd PARAM_SD (the configured value can be tens of percent off), then,
for a ground start, the lift-off thrust measured by the ramp (gcs/flight/ground.py) as a direct
measurement of h with sd LIFTOFF_SD. Effect on the laws: the core's thrust map normalises every
law's thrust force by the estimate (t = F / (m_nominal g) * h), so each law's vertical channel
sees the true vehicle's thrust per newton; the attitude part of each law is unchanged (a
direction); smc4's torques stay normalised by the nominal maximum torque.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

GRAVITY_M_S2 = 9.81
WINDOW_S = 0.1  # vehicle s
PARAM_SD = 0.1  # normalised thrust
LIFTOFF_SD = 0.04
HOVER_DRIFT_PER_SQRT_S = 0.003  # random-walk sd per sqrt(vehicle s)
VELOCITY_NOISE_M_S = 0.03  # the velocity estimate's noise the window sees (sd)
ACCEL_MODEL_SD = 0.3  # m/s^2: motor lag, drag, estimator delay within a window
GATE_SIGMA = 3.0
BUMP_AFTER = 5  # rejected windows in a row before the variance is inflated
RANGE = 0.25  # the estimate stays within the parameter +- this
MAX_TILT_RAD = math.radians(30.0)
MAX_VZ_M_S = 2.0
MIN_NORM, MAX_NORM = 0.02, 0.98


@dataclass(frozen=True)
class HoverEstimate:
    """The estimator's state: the estimate, its variance, and the window being collected."""

    hover_norm: float
    var: float
    param_norm: float
    updates: int = 0
    rejected: int = 0
    rejected_in_row: int = 0
    win_t0_s: float = math.nan  # vehicle time of the window's first sample
    win_vz0_m_s: float = 0.0
    win_last_t_s: float = math.nan
    win_thrust_sum: float = 0.0
    win_n: int = 0

    @property
    def sd(self) -> float:
        return math.sqrt(self.var)


def hover_seed(param_norm: float) -> HoverEstimate:
    """Start from the autopilot's hover parameter."""
    return HoverEstimate(param_norm, PARAM_SD**2, param_norm)


def fuse_direct(est: HoverEstimate, measured_norm: float, sd: float = LIFTOFF_SD) -> HoverEstimate:
    """A direct measurement of the hover thrust (the lift-off thrust), gated at GATE_SIGMA
    (a lift-off observed late or early, e.g. on a drifting estimate, is not used)."""
    if not math.isfinite(measured_norm) or not MIN_NORM < measured_norm < MAX_NORM:
        return est
    innov = measured_norm - est.hover_norm
    if innov * innov > GATE_SIGMA**2 * (est.var + sd * sd):
        return replace(est, rejected=est.rejected + 1)
    k = est.var / (est.var + sd * sd)
    h = _constrain(est, est.hover_norm + k * (measured_norm - est.hover_norm))
    return replace(est, hover_norm=h, var=(1.0 - k) * est.var, updates=est.updates + 1)


def hover_sample(
    est: HoverEstimate, t_s: float, vz_ned_m_s: float, cos_tilt: float, thrust_norm: float,
    period_s: float,
) -> HoverEstimate:  # fmt: skip
    """One control step's sample (state time, its down velocity, cos of its tilt, the thrust
    command sent for it). The caller calls it only while the window may count (airborne under
    our law); `close_window` starts over after a gap in eligibility."""
    usable = (
        cos_tilt >= math.cos(MAX_TILT_RAD)
        and MIN_NORM < thrust_norm < MAX_NORM
        and abs(vz_ned_m_s) < MAX_VZ_M_S
        and all(map(math.isfinite, (t_s, vz_ned_m_s, cos_tilt, thrust_norm)))
    )
    gap = math.isfinite(est.win_last_t_s) and t_s - est.win_last_t_s > 3.0 * period_s
    if not usable or gap:
        return close_window(est)
    if est.win_n == 0:
        return _open_window(est, t_s, vz_ned_m_s, thrust_norm * cos_tilt)
    if t_s <= est.win_last_t_s:
        return est  # the same state again: nothing new
    dt = t_s - est.win_t0_s
    if dt + 0.5 * period_s < WINDOW_S:
        return replace(est, win_last_t_s=t_s, win_n=est.win_n + 1,
                       win_thrust_sum=est.win_thrust_sum + thrust_norm * cos_tilt)  # fmt: skip
    # the velocity change over the window came from the commands sent at its samples before
    # this one (each acts until the next state); this one's opens the next window
    acc_up = -(vz_ned_m_s - est.win_vz0_m_s) / dt
    est = _fuse_acc(est, acc_up, est.win_thrust_sum / est.win_n, dt)
    return _open_window(est, t_s, vz_ned_m_s, thrust_norm * cos_tilt)


def _open_window(est: HoverEstimate, t_s: float, vz_m_s: float, thrust_z: float) -> HoverEstimate:
    return replace(est, win_t0_s=t_s, win_vz0_m_s=vz_m_s, win_last_t_s=t_s,
                   win_thrust_sum=thrust_z, win_n=1)  # fmt: skip


def close_window(est: HoverEstimate) -> HoverEstimate:
    """Drop the window being collected (its samples no longer form one)."""
    return replace(est, win_t0_s=math.nan, win_last_t_s=math.nan, win_thrust_sum=0.0, win_n=0)


def _fuse_acc(est: HoverEstimate, acc_up: float, thrust_z: float, dt: float) -> HoverEstimate:
    var = est.var + HOVER_DRIFT_PER_SQRT_S**2 * dt
    g_a = GRAVITY_M_S2 + acc_up
    if g_a < 0.2 * GRAVITY_M_S2:
        return replace(est, var=var)  # falling: no usable measurement
    measured = GRAVITY_M_S2 * thrust_z / g_a
    sigma_a = math.hypot(math.sqrt(2.0) * VELOCITY_NOISE_M_S / dt, ACCEL_MODEL_SD)
    r = (GRAVITY_M_S2 * thrust_z * sigma_a / (g_a * g_a)) ** 2
    innov = measured - est.hover_norm
    s = var + r
    if innov * innov > GATE_SIGMA**2 * s:
        n = est.rejected_in_row + 1
        if n >= BUMP_AFTER:
            var, n = var + RANGE**2, 0
        return replace(est, var=var, rejected=est.rejected + 1, rejected_in_row=n)
    k = var / s
    return replace(est, hover_norm=_constrain(est, est.hover_norm + k * innov),
                   var=(1.0 - k) * var, updates=est.updates + 1, rejected_in_row=0)  # fmt: skip


def _constrain(est: HoverEstimate, h: float) -> float:
    lo = max(est.param_norm - RANGE, MIN_NORM)
    hi = min(est.param_norm + RANGE, MAX_NORM)
    return min(max(h, lo), hi)
