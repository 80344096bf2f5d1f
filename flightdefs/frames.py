"""The paper's frame <-> the project's NED/FRD frames, in one place.

The paper (Abadi et al., eqs. 1-11) writes its model with the world z axis up and a body frame
x forward, y left, z up (FLU). We fix its world frame as x = north, y = west, z = up, so both
conversions are the same reflection C = diag(1, -1, -1):

    p_paper = C p_ned,        v_flu = C v_frd,       R_paper = C R_ned C.

Because C is a rotation by pi about x, angular vectors (rates, torques) convert with C too, and
the paper's ZYX Euler angles are (phi, theta, psi) = (roll, -pitch, -yaw) of the NED/FRD ones.
So the paper's positive theta (nose down about +y left) is a negative FRD pitch, and the
paper's torque (l*u3, l*u2, l*u4) about FLU (x, y, z) is (l*u3, -l*u2, -l*u4) about FRD.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from flightdefs.rotations import FloatArray, euler_from_quat, euler_rates_from_body_rates

_C = np.array([1.0, -1.0, -1.0])


def reflect_c(v: FloatArray) -> FloatArray:
    """`C v` with C = diag(1, -1, -1): world NED <-> paper (north-west-up), body FRD <-> FLU.

    One function for all four conversions (C is its own inverse); the named aliases below say
    which one a call site means.
    """
    out: FloatArray = _C * np.asarray(v, dtype=float)
    return out


ned_to_paper = reflect_c
"""A NED world vector (position, velocity, ...) in the paper's north-west-up frame."""
paper_to_ned = reflect_c
"""A paper-frame (north-west-up) world vector in NED."""
frd_to_flu = reflect_c
"""A body vector (rate, torque) from FRD to the paper's FLU body axes."""
flu_to_frd = reflect_c
"""A body vector (rate, torque) from the paper's FLU body axes to FRD."""


def reflect_c_f(x: float, y: float, z: float) -> tuple[float, float, float]:
    """`reflect_c` on plain floats (the control laws' fast path)."""
    return (x, -y, -z)


def paper_euler(
    q_ned_frd: FloatArray, omega_frd_rad_s: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The paper's (phi, theta, psi) and their time derivatives from a measured attitude.

    phi = roll, theta = -pitch, psi = -yaw (see the module docstring); rates likewise.
    """
    roll, pitch, yaw = euler_from_quat(q_ned_frd)
    rates = euler_rates_from_body_rates(roll, pitch, omega_frd_rad_s)
    angles = np.array([roll, -pitch, -yaw])
    return angles, np.array([rates[0], -rates[1], -rates[2]])


def paper_euler_f(
    q_ned_frd: Sequence[float], omega_frd_rad_s: Sequence[float]
) -> tuple[float, float, float, float, float, float]:
    """`paper_euler` on plain floats: (phi, theta, psi, phi', theta', psi')."""
    roll, pitch, yaw = euler_from_quat(q_ned_frd)
    p, q, r = omega_frd_rad_s[0], omega_frd_rad_s[1], omega_frd_rad_s[2]
    sr, cr = math.sin(roll), math.cos(roll)
    cp, tp = math.cos(pitch), math.tan(pitch)
    qr = q * sr + r * cr
    return roll, -pitch, -yaw, p + qr * tp, -(q * cr - r * sr), -(qr / cp)


def paper_torque_to_frd_f(
    u2: float, u3: float, u4: float, arm_length_m: float
) -> tuple[float, float, float]:
    """`paper_torque_to_frd` on plain floats."""
    return (arm_length_m * u3, -(arm_length_m * u2), -(arm_length_m * u4))


def paper_torque_to_frd(u2: float, u3: float, u4: float, arm_length_m: float) -> FloatArray:
    """FRD body torque of the paper's inputs: pitch l*u2, roll l*u3, yaw l*u4 (eqs. 4-6)."""
    return flu_to_frd(np.array([arm_length_m * u3, arm_length_m * u2, arm_length_m * u4]))


def wrap_angle(angle_rad: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi
