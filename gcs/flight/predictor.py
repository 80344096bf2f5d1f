"""Delay compensation: the vehicle's state predicted to the instant a setpoint takes effect
(a Smith-predictor style forward model; pure: explicit state, no clock, no I/O).

A setpoint computed now on the vehicle clock at `t_now` acts on the vehicle at
`t_apply = t_now + d_up` (the uplink delay), on a state stamped `t_state = t_now - age` (the
downlink delay, the state's age). The law should see the vehicle as it will be at `t_apply`.
Over `[t_state, t_apply]` the vehicle flies the setpoints that were sent before: those that
reached it before `t_state` and those still in flight on the uplink. Each sent setpoint is
recorded with the vehicle time it takes effect (`t_sent + d_up`), and the state is integrated
forward through them with the flat translational model (docs/theory.md, "Delay compensation"):

    p' = v,    v' = g e3 - (T / m) z_b,    z_b' = (z_cmd - z_b) / tau_att

with `T` the commanded collective thrust (N, as the law meant it: the thrust map and its hover
estimate make T / m the vehicle's specific thrust), `z_cmd` the commanded body-down axis (the
third column of R(q_cmd), NED) and `z_b` the vehicle's, starting at the measured attitude and
following the command with the autopilot's attitude loop as a first-order lag of time constant
`tau_att` (PX4's attitude P gain MC_ROLL_P is its inverse: rate = P * angle error). A torque
setpoint carries no attitude: the body axis is then held at the measured one. Before any
recorded setpoint (or with none in effect) the acceleration is zero: constant velocity, as
before this module.

Attitude and body rate are extrapolated at the measured body rate (the attitude laws read only
the heading from them). A zero horizon returns the state unchanged, so a flight without
measured delay flies exactly as without the predictor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from flightdefs.rotations import quat_integrate
from gcs.types import VehicleState

SUBSTEP_S = 0.002  # vehicle s: the forward model's largest integration step


@dataclass(frozen=True)
class PredictorParams:
    """The forward model's constants: the controller model's mass and gravity, the assumed
    attitude-loop lag, and the longest horizon predicted over."""

    mass_kg: float
    gravity_m_s2: float
    attitude_lag_s: float
    max_horizon_s: float

    def __post_init__(self) -> None:
        for name in ("mass_kg", "gravity_m_s2", "max_horizon_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"predictor {name} {value!r}: must be finite and > 0")
        lag = self.attitude_lag_s
        if not (math.isfinite(lag) and lag >= 0.0):
            raise ValueError(f"predictor attitude_lag_s {lag!r}: must be finite and >= 0")


@dataclass(frozen=True, slots=True)
class SentSetpoint:
    """One setpoint as the vehicle will fly it: from `t_apply_s` (vehicle clock) on, thrust
    `thrust_n` along the body-down axis `z_cmd_ned` (None: a torque setpoint, no attitude)."""

    t_apply_s: float
    thrust_n: float
    z_cmd_ned: tuple[float, float, float] | None


@dataclass(frozen=True)
class PredictorState:
    """The setpoints sent recently, oldest first (their `t_apply_s` non-decreasing)."""

    sent: tuple[SentSetpoint, ...] = ()


def body_down_axis(q_ned_frd: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """The third column of R(q): the FRD body z axis in NED."""
    w, x, y, z = q_ned_frd
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))


def record(state: PredictorState, sent: SentSetpoint, oldest_needed_s: float) -> PredictorState:
    """`sent` appended; setpoints superseded before `oldest_needed_s` (vehicle clock: the
    oldest state stamp still to be predicted from) dropped, keeping the one in effect then. A
    setpoint applying before the newest one (the uplink estimate shrank) replaces the newer
    ones: a UDP uplink does not reorder what one sender sends in a row, the estimate moved."""
    kept = [s for s in state.sent if s.t_apply_s < sent.t_apply_s]
    first = 0
    while first + 1 < len(kept) and kept[first + 1].t_apply_s <= oldest_needed_s:
        first += 1
    return PredictorState((*kept[first:], sent))


def predict(
    state: PredictorState, vs: VehicleState, t_target_s: float, params: PredictorParams
) -> VehicleState:
    """`vs` moved forward to `t_target_s` (vehicle clock) through the recorded setpoints;
    the horizon is clamped to [0, max_horizon_s]. Returns `vs` itself for a zero horizon."""
    horizon_s = min(max(t_target_s - vs.t_s, 0.0), params.max_horizon_s)
    if horizon_s <= 0.0:
        return vs
    q = vs.q_ned_frd
    t0 = vs.t_s
    t1 = t0 + horizon_s
    px, py, pz = (float(c) for c in vs.pos_ned_m)
    vx, vy, vz = (float(c) for c in vs.vel_ned_m_s)
    zx, zy, zz = body_down_axis((float(q[0]), float(q[1]), float(q[2]), float(q[3])))
    g, inv_m, lag = params.gravity_m_s2, 1.0 / params.mass_kg, params.attitude_lag_s
    sent = state.sent
    i = -1  # index of the setpoint in effect at t
    while i + 1 < len(sent) and sent[i + 1].t_apply_s <= t0:
        i += 1
    t = t0
    while t < t1:
        nxt = sent[i + 1].t_apply_s if i + 1 < len(sent) else math.inf
        dt = min(SUBSTEP_S, t1 - t, nxt - t)
        if dt <= 0.0:  # the next setpoint takes effect now
            i += 1
            continue
        cur = sent[i] if i >= 0 else None
        if cur is None:
            ax = ay = az = 0.0
        else:
            if cur.z_cmd_ned is not None:
                cx, cy, cz = cur.z_cmd_ned
                keep = math.exp(-dt / lag) if lag > 0.0 else 0.0
                # the axis averaged over the step (exact for the first-order lag)
                avg = 1.0 if lag <= 0.0 else lag / dt * (1.0 - keep)
                mx, my, mz = cx + (zx - cx) * avg, cy + (zy - cy) * avg, cz + (zz - cz) * avg
                zx, zy, zz = cx + (zx - cx) * keep, cy + (zy - cy) * keep, cz + (zz - cz) * keep
            else:
                mx, my, mz = zx, zy, zz
            f = cur.thrust_n * inv_m
            ax, ay, az = -f * mx, -f * my, g - f * mz
        px += (vx + 0.5 * ax * dt) * dt
        py += (vy + 0.5 * ay * dt) * dt
        pz += (vz + 0.5 * az * dt) * dt
        vx, vy, vz = vx + ax * dt, vy + ay * dt, vz + az * dt
        t += dt
        if t >= nxt:
            i += 1
    return replace(
        vs,
        t_s=t1,
        pos_ned_m=np.array([px, py, pz]),
        vel_ned_m_s=np.array([vx, vy, vz]),
        q_ned_frd=quat_integrate(vs.q_ned_frd, vs.omega_frd_rad_s, horizon_s),
    )
