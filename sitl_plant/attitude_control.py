"""PX4-style attitude and rate controllers (pure functions of explicit state).

Attitude loop: quaternion error -> body-rate setpoint with P gains, using the reduced-attitude
("tilt first") construction with a yaw weight, so that roll/pitch (the thrust direction) are
corrected before yaw, as PX4's multicopter attitude controller does. Body-rate feed-forward is
added on top and the result is limited to the vehicle's maximum body rate.

Rate loop: PID on body rates with the integrator limited per axis and the derivative taken on
the (low-pass filtered) measured rate, never on the error, so a setpoint step gives no kick.
Its output is a body torque in N m (FRD).

Gains are stored in torque units (N m per rad/s, ...): `params.load_plant_params` converts the
TOML's angular-acceleration gains with the *nominal* inertia once, so a perturbed truth model
(`PlantParams.perturbed`) keeps the autopilot's tuning, as on a real vehicle.

The `*_f` functions are the float-only cores the simulator calls at physics rate; the array
functions wrap them for everyone else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flightdefs.rotations import FloatArray

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, eq=False)
class AttitudeControlGains:
    """Attitude P and rate PID gains of one vehicle, FRD axes [roll, pitch, yaw].

    `attitude_p_1_s`: rate setpoint per radian of attitude error (rad/s per rad).
    `rate_p_nm_s_rad`, `rate_i_nm_rad`, `rate_d_nm_s2_rad`: torque per rate error, per
    integrated rate error, per measured angular acceleration. `rate_integrator_limit_nm`: bound
    on the integrator's torque. `rate_d_cutoff_hz`: first-order low-pass on the D term.
    `max_body_rate_rad_s`: bound on each component of the rate setpoint.
    """

    attitude_p_1_s: FloatArray
    rate_p_nm_s_rad: FloatArray
    rate_i_nm_rad: FloatArray
    rate_d_nm_s2_rad: FloatArray
    rate_integrator_limit_nm: FloatArray
    rate_d_cutoff_hz: float
    max_body_rate_rad_s: float

    @property
    def yaw_weight(self) -> float:
        """PX4's yaw weight: yaw P over roll P, in [0, 1]."""
        return _yaw_weight(float(self.attitude_p_1_s[0]), float(self.attitude_p_1_s[2]))


def _yaw_weight(roll_p: float, yaw_p: float) -> float:
    if roll_p <= 0.0:
        return 0.0
    return min(1.0, max(0.0, yaw_p / roll_p))


@dataclass(frozen=True, eq=False)
class RateControllerState:
    """Rate-PID memory: integrator torque, previous measured rate and filtered derivative."""

    integral_nm: FloatArray
    prev_omega_frd_rad_s: FloatArray
    d_filtered_rad_s2: FloatArray
    initialized: bool = False

    @staticmethod
    def zero() -> RateControllerState:
        return RateControllerState(np.zeros(3), np.zeros(3), np.zeros(3), False)


# ----------------------------------------------------------------------------- float cores


def attitude_rate_setpoint_f(
    q: tuple[float, float, float, float],
    qd: tuple[float, float, float, float],
    omega_ff: Vec3,
    roll_p: float,
    pitch_p: float,
    yaw_weight: float,
    max_rate: float,
) -> Vec3:
    """Body-rate setpoint (FRD, rad/s) that turns attitude `q` toward `qd` (both q_ned_frd).

    Roll and pitch use their own P gains; PX4 runs yaw with the roll gain on a yaw error scaled
    by `yaw_weight` (= yaw P / roll P), which is what makes tilt converge first.
    """
    # batch_control.batch_attitude_rate_setpoint is its numpy twin, line for line on purpose
    # (duplicates: deliberate), pinned to the bit by tests/unit/test_sweep_batched.py.
    w, x, y, z = q
    dw, dx, dy, dz = qd
    # Current and desired body z axes in NED (third columns of the rotation matrices).
    ezx = 2.0 * (x * z + w * y)
    ezy = 2.0 * (y * z - w * x)
    ezz = 1.0 - 2.0 * (x * x + y * y)
    edx = 2.0 * (dx * dz + dw * dy)
    edy = 2.0 * (dy * dz - dw * dx)
    edz = 1.0 - 2.0 * (dx * dx + dy * dy)
    # Shortest world-frame rotation taking ez onto ed: [1 + ez.ed, ez x ed], normalised.
    cw = 1.0 + ezx * edx + ezy * edy + ezz * edz
    cx = ezy * edz - ezz * edy
    cy = ezz * edx - ezx * edz
    cz = ezx * edy - ezy * edx
    n2 = cw * cw + cx * cx + cy * cy + cz * cz
    if cw < 1e-6 or n2 < 1e-12:
        # Thrust axes (nearly) opposite: rotate half a turn about the current body x axis.
        cw, cx, cy, cz = (
            0.0,
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y + w * z),
            2.0 * (x * z - w * y),
        )
        n2 = cx * cx + cy * cy + cz * cz
    inv = 1.0 / math.sqrt(n2)
    cw *= inv
    cx *= inv
    cy *= inv
    cz *= inv
    # Reduced desired attitude qr = c * q (current heading kept, desired thrust axis).
    rw = cw * w - cx * x - cy * y - cz * z
    rx = cw * x + cx * w + cy * z - cz * y
    ry = cw * y - cx * z + cy * w + cz * x
    rz = cw * z + cx * y - cy * x + cz * w
    # Remaining yaw rotation m = qr^-1 * qd (about the common body z axis).
    mw = rw * dw + rx * dx + ry * dy + rz * dz
    mz = rw * dz - rx * dy + ry * dx - rz * dw
    if mw < 0.0:
        mw, mz = -mw, -mz
    mw = (mw if mw < 1.0 else 1.0) if mw > -1.0 else -1.0  # min(1, max(-1, mw)), no calls
    mz = (mz if mz < 1.0 else 1.0) if mz > -1.0 else -1.0  # (the same value, NaN included)
    half_w = yaw_weight * math.acos(mw)
    half_z = yaw_weight * math.asin(mz)
    yw, yz = math.cos(half_w), math.sin(half_z)
    # Mixed desired attitude t = qr * (yw, 0, 0, yz).
    tw = rw * yw - rz * yz
    tx = rx * yw + ry * yz
    ty = ry * yw - rx * yz
    tz = rz * yw + rw * yz
    # Error quaternion e = q^-1 * t; attitude error = 2 sign(e_w) e_vec.
    ew = w * tw + x * tx + y * ty + z * tz
    ex = w * tx - x * tw - y * tz + z * ty
    ey = w * ty + x * tz - y * tw - z * tx
    ez = w * tz - x * ty + y * tx - z * tw
    s = 2.0 if ew >= 0.0 else -2.0
    p = s * ex * roll_p + omega_ff[0]
    qr_ = s * ey * pitch_p + omega_ff[1]
    r = s * ez * roll_p + omega_ff[2]
    lo, hi = -max_rate, max_rate  # min(hi, max(lo, x)) without the calls (same values)
    p, qr_, r = p if p > lo else lo, qr_ if qr_ > lo else lo, r if r > lo else lo
    return (p if p < hi else hi, qr_ if qr_ < hi else hi, r if r < hi else hi)


def rate_pid_f(
    mem: list[float],
    sp: Vec3,
    omega: Vec3,
    kp: Vec3,
    ki: Vec3,
    kd: Vec3,
    ilim: Vec3,
    d_alpha: float,
    dt_s: float,
) -> Vec3:
    """One rate-PID step; `mem` = [i0, i1, i2, prev0, prev1, prev2, d0, d1, d2, initialized]
    is updated in place. Returns the body torque (N m, FRD).

    torque = kp (sp - omega) + I - kd LPF(d omega / dt); then I += ki (sp - omega) dt, limited
    to +-ilim (the integrator acts from the next step, as PX4's does)."""
    w0, w1, w2 = omega
    if mem[9] == 0.0:
        mem[3], mem[4], mem[5] = w0, w1, w2
        mem[9] = 1.0
    e0, e1, e2 = sp[0] - w0, sp[1] - w1, sp[2] - w2
    inv_dt = 1.0 / dt_s
    f0 = mem[6] + d_alpha * ((w0 - mem[3]) * inv_dt - mem[6])
    f1 = mem[7] + d_alpha * ((w1 - mem[4]) * inv_dt - mem[7])
    f2 = mem[8] + d_alpha * ((w2 - mem[5]) * inv_dt - mem[8])
    i0, i1, i2 = mem[0], mem[1], mem[2]
    out = (kp[0] * e0 + i0 - kd[0] * f0, kp[1] * e1 + i1 - kd[1] * f1, kp[2] * e2 + i2 - kd[2] * f2)
    i0 += ki[0] * e0 * dt_s
    i1 += ki[1] * e1 * dt_s
    i2 += ki[2] * e2 * dt_s
    l0, l1, l2 = ilim
    mem[0] = l0 if i0 > l0 else (-l0 if i0 < -l0 else i0)
    mem[1] = l1 if i1 > l1 else (-l1 if i1 < -l1 else i1)
    mem[2] = l2 if i2 > l2 else (-l2 if i2 < -l2 else i2)
    mem[3], mem[4], mem[5] = w0, w1, w2
    mem[6], mem[7], mem[8] = f0, f1, f2
    return out


def d_filter_alpha(cutoff_hz: float, dt_s: float) -> float:
    """Smoothing factor of a first-order low-pass at `cutoff_hz` sampled every `dt_s`."""
    if cutoff_hz <= 0.0:
        return 1.0
    tc = 1.0 / (2.0 * math.pi * cutoff_hz)
    return dt_s / (dt_s + tc)


# ----------------------------------------------------------------------------- array API


def attitude_rate_setpoint(
    q_ned_frd: FloatArray,
    q_sp_ned_frd: FloatArray,
    omega_ff_frd_rad_s: FloatArray,
    gains: AttitudeControlGains,
) -> FloatArray:
    """Body-rate setpoint (FRD, rad/s) from the attitude error plus feed-forward rates."""
    q = q_ned_frd
    qd = q_sp_ned_frd
    kp = gains.attitude_p_1_s
    out = attitude_rate_setpoint_f(
        (float(q[0]), float(q[1]), float(q[2]), float(q[3])),
        (float(qd[0]), float(qd[1]), float(qd[2]), float(qd[3])),
        (float(omega_ff_frd_rad_s[0]), float(omega_ff_frd_rad_s[1]), float(omega_ff_frd_rad_s[2])),
        float(kp[0]),
        float(kp[1]),
        gains.yaw_weight,
        gains.max_body_rate_rad_s,
    )
    return np.array(out)


def rate_control_step(
    state: RateControllerState,
    omega_sp_frd_rad_s: FloatArray,
    omega_frd_rad_s: FloatArray,
    gains: AttitudeControlGains,
    dt_s: float,
) -> tuple[RateControllerState, FloatArray]:
    """One rate-PID step: (next state, body torque in N m, FRD)."""
    mem = [
        *map(float, state.integral_nm),
        *map(float, state.prev_omega_frd_rad_s),
        *map(float, state.d_filtered_rad_s2),
        1.0 if state.initialized else 0.0,
    ]
    torque = rate_pid_f(
        mem,
        _vec3(omega_sp_frd_rad_s),
        _vec3(omega_frd_rad_s),
        _vec3(gains.rate_p_nm_s_rad),
        _vec3(gains.rate_i_nm_rad),
        _vec3(gains.rate_d_nm_s2_rad),
        _vec3(gains.rate_integrator_limit_nm),
        d_filter_alpha(gains.rate_d_cutoff_hz, dt_s),
        dt_s,
    )
    nxt = RateControllerState(np.array(mem[0:3]), np.array(mem[3:6]), np.array(mem[6:9]), True)
    return nxt, np.array(torque)


def _vec3(v: FloatArray) -> Vec3:
    return float(v[0]), float(v[1]), float(v[2])
