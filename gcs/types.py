"""Values passed between the controller, the supervisor and the link (frozen dataclasses).

Frames: NED world, FRD body, quaternions scalar-first [w, x, y, z] rotating FRD vectors into NED
(`q_ned_frd`). Units are in the names.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class VehicleState:
    """Estimated rigid-body state of the vehicle at vehicle time `t_s`."""

    t_s: float
    pos_ned_m: FloatArray
    vel_ned_m_s: FloatArray
    q_ned_frd: FloatArray
    omega_frd_rad_s: FloatArray

    @classmethod
    def of(
        cls,
        t_s: float,
        pos_ned_m: FloatArray,
        vel_ned_m_s: FloatArray,
        q_ned_frd: FloatArray,
        omega_frd_rad_s: FloatArray,
    ) -> VehicleState:
        """The same object as the constructor builds, without the frozen dataclass's one
        `object.__setattr__` per field (the per-step path: `dataclasses.replace` of a state
        costs ~3 us on this machine, this ~1 us). Nothing is converted, as in the
        constructor."""
        out = object.__new__(cls)
        d = out.__dict__
        d["t_s"] = t_s
        d["pos_ned_m"] = pos_ned_m
        d["vel_ned_m_s"] = vel_ned_m_s
        d["q_ned_frd"] = q_ned_frd
        d["omega_frd_rad_s"] = omega_frd_rad_s
        return out


@dataclass(frozen=True, eq=False)
class AttitudeThrustSetpoint:
    """What an autopilot's attitude loop takes: attitude, body-rate feed-forward, thrust force.

    `thrust_n` is the collective thrust magnitude along body -z (FRD); the link adapter turns it
    into the autopilot's normalised command using the vehicle's hover thrust.
    """

    q_ned_frd: FloatArray
    omega_ff_frd_rad_s: FloatArray
    thrust_n: float


@dataclass(frozen=True, eq=False)
class TorqueThrustSetpoint:
    """Torque-level command (the paper's u1..u4): collective thrust and body torques (FRD)."""

    thrust_n: float
    torque_frd_nm: FloatArray


Setpoint = AttitudeThrustSetpoint | TorqueThrustSetpoint
