"""pid: a PX4-style cascaded position controller (like PX4's PositionControl).

Position P -> velocity setpoint (plus the reference velocity), velocity PID with the
reference acceleration as feed-forward -> acceleration setpoint; the D term acts on the
measured acceleration (here the finite difference of the measured velocity), as PX4's does.
The acceleration goes to a thrust direction the PX4 way (body z from (-ax, -ay, g)) and a
collective thrust scaled by the nominal hover thrust, then to an attitude with the reference
yaw. Only the yaw rate is fed forward, as PX4 sends it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from flightdefs.rotations import quat_from_rotmat_f
from gcs.flatness import attitude_from_thrust_axis_f
from gcs.laws.base import LawStep
from gcs.laws.common import (
    GainedLaw,
    build,
    finish_attitude,
    floats,
    law_inputs,
    time_step,
)
from gcs.laws.gains import GainsDoc
from gcs.laws.validation import ThrustIntent
from gcs.types import FloatArray, VehicleState
from trajectories import FlatOutput


@dataclass(frozen=True, eq=False)
class PidState:
    """Last time, velocity integrator (m/s^2) and last measured velocity."""

    t_s: float | None = None
    integral_m_s2: FloatArray = field(default_factory=lambda: np.zeros(3))
    prev_vel_ned_m_s: FloatArray | None = None


@dataclass(frozen=True, eq=False)
class PidGains:
    """Per NED axis (x, y, z)."""

    p: FloatArray
    vel_p: FloatArray
    vel_i: FloatArray
    vel_d: FloatArray
    max_integral_m_s2: float

    @staticmethod
    def from_doc(doc: GainsDoc) -> PidGains:
        def axes(name: str) -> FloatArray:
            xy = doc.number(f"pid.xy_{name}", allow_zero=True)
            return np.array([xy, xy, doc.number(f"pid.z_{name}", allow_zero=True)])

        return PidGains(
            axes("p"),
            axes("vel_p"),
            axes("vel_i"),
            axes("vel_d"),
            doc.number("pid.max_integral_m_s2"),
        )


@dataclass(frozen=True)
class Pid(GainedLaw[PidGains]):
    """PX4-style cascaded P / PID position control."""

    name: str = "pid"
    gains_type = PidGains

    def initial_state(self) -> PidState:
        return PidState()

    @cached_property
    def _per_axis(self) -> tuple[tuple[float, float, float, float], ...]:
        """(p, vel_p, vel_i, vel_d) per NED axis as plain floats, built once."""
        gk = self.gains
        return tuple(
            zip(gk.p.tolist(), gk.vel_p.tolist(), gk.vel_i.tolist(), gk.vel_d.tolist(), strict=True)
        )

    def step(self, law_state: PidState, state: VehicleState, ref: FlatOutput) -> LawStep:
        g, lim = self.model.gravity_m_s2, self.gains.max_integral_m_s2
        dt = time_step(law_state.t_s, state.t_s)
        prev = law_state.prev_vel_ned_m_s
        use_d = dt > 0.0 and prev is not None
        v0x, v0y, v0z = floats(prev) if prev is not None else (0.0, 0.0, 0.0)
        pos, vel, _, rpos, rvel, racc, _ = law_inputs(state, ref)
        (px, py, pz), (vx, vy, vz), (rpx, rpy, rpz), (rvx, rvy, rvz) = pos, vel, rpos, rvel
        (rax, ray, raz), (i0x, i0y, i0z) = racc, floats(law_state.integral_m_s2)
        (kpx, kvpx, kvix, kvdx), (kpy, kvpy, kviy, kvdy), (kpz, kvpz, kviz, kvdz) = self._per_axis
        # Per NED axis, written out (the same expressions in the same order as a loop): velocity
        # setpoint from the position P, PID on the velocity error with the D term on the
        # measured acceleration, reference acceleration as feed-forward.
        ex, ey, ez = px - rpx, py - rpy, pz - rpz
        vex, vey, vez = (rvx - kpx * ex) - vx, (rvy - kpy * ey) - vy, (rvz - kpz * ez) - vz
        if use_d:
            amx, amy, amz = (vx - v0x) / dt, (vy - v0y) / dt, (vz - v0z) / dt
        else:
            amx = amy = amz = 0.0
        ix, iy, iz = i0x + kvix * vex * dt, i0y + kviy * vey * dt, i0z + kviz * vez * dt
        nlim = -lim  # min(max(i, -lim), lim) without the builtin calls (the same values)
        ix, iy, iz = nlim if nlim > ix else ix, nlim if nlim > iy else iy, nlim if nlim > iz else iz
        ix, iy, iz = lim if lim < ix else ix, lim if lim < iy else iy, lim if lim < iz else iz
        e, ed, integral = (ex, ey, ez), (vx - rvx, vy - rvy, vz - rvz), (ix, iy, iz)
        acc = (
            rax + kvpx * vex + ix - kvdx * amx,
            ray + kvpy * vey + iy - kvdy * amy,
            raz + kvpz * vez + iz - kvdz * amz,
        )
        # Thrust direction the PX4 way: body z along (-ax, -ay, g).
        zx, zy, zz = -acc[0], -acc[1], g
        n = math.sqrt(zx * zx + zy * zy + zz * zz)
        zx, zy, zz = zx / n, zy / n, zz / n
        thrust = self.model.mass_kg * (g - acc[2]) / zz
        q = quat_from_rotmat_f(*attitude_from_thrust_axis_f(zx, zy, zz, ref.yaw_rad))
        # The thrust vector PX4 bounds: along body z, the collective at least the minimum
        # (PositionControl: min(thrust_ned_z / cos, -MPC_THR_MIN)), so it never reverses.
        t_min = self.limits.min_thrust_n  # max(thrust, t_min), without the builtin call
        t = t_min if t_min > thrust else thrust
        intent = ThrustIntent((t * zx, t * zy, t * zz), ref.yaw_rad, ref.yaw_rate_rad_s)
        return finish_attitude(
            q,
            (0.0, 0.0, ref.yaw_rate_rad_s),
            thrust,
            self.limits,
            state,
            build(
                PidState,
                t_s=state.t_s,
                integral_m_s2=np.array(integral),
                prev_vel_ned_m_s=np.array(vel),  # floats from law_inputs: float64
            ),
            (e, ed, (math.nan,) * 4, (*acc, math.nan)),
            intent,
        )
