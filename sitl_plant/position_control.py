"""The emulator's own PX4-style position/velocity cascade (HOLD, POSCTL, LOITER, TAKEOFF, LAND,
RTL and SET_POSITION_TARGET_LOCAL_NED). Pure: explicit state, no clock, no I/O.

Structure and default gains follow PX4's multicopter position controller (MPC_XY_P,
MPC_Z_P, MPC_XY_VEL_*_ACC, MPC_Z_VEL_*_ACC): a P position loop gives a velocity setpoint,
a PID velocity loop gives an acceleration setpoint, and the acceleration is turned into a
thrust direction (tilt-limited) and a normalised collective thrust scaled by the hover throttle.
The output is an attitude + thrust command for the vehicle's inner attitude loop, which is what
the 'pid' baseline sends on the wire too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from flightdefs.rotations import FloatArray, quat_from_rotmat


@dataclass(frozen=True)
class PositionControlConfig:
    """Gains (PX4 defaults) and limits of the cascade."""

    # Same shape as link_impairment.BurstLoss's fields by coincidence (duplicates).

    hover_thrust_norm: float
    gravity_m_s2: float
    pos_p_xy: float = 0.95
    pos_p_z: float = 1.0
    vel_p_xy: float = 1.8
    vel_i_xy: float = 0.4
    vel_d_xy: float = 0.2
    vel_p_z: float = 4.0
    vel_i_z: float = 2.0
    vel_d_z: float = 0.0
    vel_max_xy_m_s: float = 5.0
    vel_max_up_m_s: float = 3.0
    vel_max_down_m_s: float = 1.5
    tilt_max_rad: float = math.radians(35.0)
    thrust_min_norm: float = 0.12
    thrust_max_norm: float = 1.0
    integrator_limit_m_s2: float = 5.0
    vel_d_cutoff_hz: float = 5.0  # low-pass on the velocity derivative (PX4 MPC_VELD_LP)

    def with_hover(self, hover_thrust_norm: float) -> PositionControlConfig:
        return replace(self, hover_thrust_norm=hover_thrust_norm)


@dataclass(frozen=True, eq=False)
class PositionTarget:
    """What to track. NaN in a position component means 'velocity control on that axis'.

    NaN yaw keeps the yaw the controller last used.
    """

    pos_ned_m: FloatArray
    vel_ff_ned_m_s: FloatArray
    acc_ff_ned_m_s2: FloatArray
    yaw_rad: float = math.nan
    yaw_rate_rad_s: float = 0.0
    vel_max_up_m_s: float | None = None
    vel_max_down_m_s: float | None = None
    vel_max_xy_m_s: float | None = None

    @staticmethod
    def hold(pos_ned_m: FloatArray, yaw_rad: float) -> PositionTarget:
        zero = np.zeros(3)
        return PositionTarget(np.array(pos_ned_m, dtype=float), zero, zero, yaw_rad)

    @staticmethod
    def velocity(vel_ned_m_s: FloatArray, yaw_rad: float = math.nan) -> PositionTarget:
        return PositionTarget(
            np.full(3, math.nan), np.array(vel_ned_m_s, dtype=float), np.zeros(3), yaw_rad
        )


@dataclass(frozen=True, eq=False)
class AttitudeThrustCommand:
    """Output of the cascade: attitude, yaw-rate feed-forward and normalised thrust."""

    q_ned_frd: FloatArray
    thrust_norm: float
    yaw_rate_ff_rad_s: float
    acc_sp_ned_m_s2: FloatArray


def attitude_from_thrust_dir(body_z_ned: FloatArray, yaw_rad: float) -> FloatArray:
    """q_ned_frd whose body z axis is `body_z_ned` (unit) and whose heading is `yaw_rad`."""
    x_c = np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])
    b_y = np.cross(body_z_ned, x_c)
    n = float(np.linalg.norm(b_y))
    # A thrust direction horizontal along the heading: any orthogonal axis will do.
    b_y = np.array([-math.sin(yaw_rad), math.cos(yaw_rad), 0.0]) if n < 1e-6 else b_y / n
    b_x = np.cross(b_y, body_z_ned)
    R = np.column_stack((b_x, b_y, body_z_ned))
    return quat_from_rotmat(R)


class PositionController:
    """PX4-style position -> velocity -> acceleration -> attitude/thrust cascade."""

    def __init__(self, config: PositionControlConfig) -> None:
        self.config = config
        self._vel_int = np.zeros(3)
        self._prev_vel: FloatArray | None = None
        self._acc_d = np.zeros(3)
        self._yaw_rad = 0.0

    def reset(self, yaw_rad: float) -> None:
        """Forget the integrator and derivative history (on mode entry)."""
        self._vel_int = np.zeros(3)
        self._prev_vel = None
        self._acc_d = np.zeros(3)
        self._yaw_rad = yaw_rad

    def velocity_setpoint(self, pos_ned_m: FloatArray, target: PositionTarget) -> FloatArray:
        cfg = self.config
        vel_ff = np.nan_to_num(target.vel_ff_ned_m_s, nan=0.0)
        err = target.pos_ned_m - pos_ned_m
        gains = np.array([cfg.pos_p_xy, cfg.pos_p_xy, cfg.pos_p_z])
        p_term = np.where(np.isnan(err), 0.0, gains * np.nan_to_num(err, nan=0.0))
        vel_sp = vel_ff + p_term
        vmax_xy = cfg.vel_max_xy_m_s if target.vel_max_xy_m_s is None else target.vel_max_xy_m_s
        vmax_up = cfg.vel_max_up_m_s if target.vel_max_up_m_s is None else target.vel_max_up_m_s
        vmax_dn = (
            cfg.vel_max_down_m_s if target.vel_max_down_m_s is None else target.vel_max_down_m_s
        )
        xy = math.hypot(vel_sp[0], vel_sp[1])
        if xy > vmax_xy > 0.0:
            vel_sp[:2] *= vmax_xy / xy
        vel_sp[2] = min(max(vel_sp[2], -vmax_up), vmax_dn)
        return vel_sp

    def update(
        self, dt_s: float, pos_ned_m: FloatArray, vel_ned_m_s: FloatArray, target: PositionTarget
    ) -> AttitudeThrustCommand:
        """One controller step of length `dt_s` (>0) from the measured state."""
        cfg = self.config
        g = cfg.gravity_m_s2
        vel_sp = self.velocity_setpoint(pos_ned_m, target)
        vel_err = vel_sp - vel_ned_m_s
        if self._prev_vel is not None and dt_s > 0.0:
            raw = (vel_ned_m_s - self._prev_vel) / dt_s
            tc = 1.0 / (2.0 * math.pi * cfg.vel_d_cutoff_hz) if cfg.vel_d_cutoff_hz > 0 else 0.0
            self._acc_d = self._acc_d + dt_s / (dt_s + tc) * (raw - self._acc_d)
        acc_d = self._acc_d
        self._prev_vel = np.array(vel_ned_m_s, dtype=float)
        kp = np.array([cfg.vel_p_xy, cfg.vel_p_xy, cfg.vel_p_z])
        ki = np.array([cfg.vel_i_xy, cfg.vel_i_xy, cfg.vel_i_z])
        kd = np.array([cfg.vel_d_xy, cfg.vel_d_xy, cfg.vel_d_z])
        acc_ff = np.nan_to_num(target.acc_ff_ned_m_s2, nan=0.0)
        acc_sp = kp * vel_err + self._vel_int - kd * acc_d + acc_ff

        # Thrust direction from the required specific force, tilt-limited.
        lift = max(g - acc_sp[2], 0.1 * g)  # never ask for less than 10 % g of lift
        horiz = acc_sp[:2].copy()
        max_horiz = lift * math.tan(cfg.tilt_max_rad)
        hn = math.hypot(horiz[0], horiz[1])
        if hn > max_horiz:
            horiz *= max_horiz / hn
        f = np.array([horiz[0], horiz[1], -lift])
        body_z = -f / float(np.linalg.norm(f))
        thrust = cfg.hover_thrust_norm * lift / (g * body_z[2])
        saturated_hi = thrust > cfg.thrust_max_norm
        saturated_lo = thrust < cfg.thrust_min_norm
        thrust = min(max(thrust, cfg.thrust_min_norm), cfg.thrust_max_norm)

        # Integrator with anti-windup: stop integrating z into the saturated direction.
        if dt_s > 0.0:
            step = ki * vel_err * dt_s
            if (saturated_hi and step[2] < 0.0) or (saturated_lo and step[2] > 0.0):
                step[2] = 0.0
            lim = cfg.integrator_limit_m_s2
            self._vel_int = np.clip(self._vel_int + step, -lim, lim)

        if math.isfinite(target.yaw_rad):
            self._yaw_rad = target.yaw_rad
        elif dt_s > 0.0 and target.yaw_rate_rad_s != 0.0:
            self._yaw_rad += target.yaw_rate_rad_s * dt_s
        q = attitude_from_thrust_dir(body_z, self._yaw_rad)
        return AttitudeThrustCommand(
            q,
            float(thrust),
            float(target.yaw_rate_rad_s),
            np.array([horiz[0], horiz[1], acc_sp[2]]),
        )
