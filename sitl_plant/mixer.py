"""X-quad mixer: collective thrust + body torques -> four rotor thrust commands (N).

Unsaturated, it inverts the rotor geometry exactly (PX4 quad-X motor order):

    F_i = T/4 + sx_i tau_x / (4 d) + sy_i tau_y / (4 d) + sz_i tau_z / (4 k_m),  d = l / sqrt(2)

with sx_i = -sign(y_i) (a rotor on the right pushes the right wing up: negative roll),
sy_i = sign(x_i), sz_i = +1 for a counter-clockwise rotor.

Saturation priority (each rotor is limited to [0, F_max/4]), like PX4's mixer without airmode:
1. roll/pitch that need more than the full rotor range are scaled down to fit;
2. at the top, collective thrust is reduced so roll/pitch fit (attitude before climb);
3. at the bottom, roll/pitch are scaled down (thrust is never raised above the command);
4. yaw is added last, scaled down as much as needed so that no rotor saturates: yaw never
   costs collective, roll or pitch authority.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from flightdefs.rotations import FloatArray
from sitl_plant.params import PlantParams

_SX = (-1.0, 1.0, 1.0, -1.0)
_SY = (1.0, -1.0, 1.0, -1.0)
_SZ = (1.0, 1.0, -1.0, -1.0)


class MixerCoeffs(NamedTuple):
    """Per-unit-torque rotor thrust scales and limits of one vehicle."""

    inv_4d: float  # 1 / (4 d)
    inv_4km: float  # 1 / (4 k_m)
    max_motor_n: float


def mixer_coeffs(params: PlantParams) -> MixerCoeffs:
    if params.frame != "quad_x":  # pragma: no cover - only frame the loader accepts
        raise ValueError(f"mixer: unsupported frame {params.frame!r}")
    d = params.arm_length_m / math.sqrt(2.0)
    return MixerCoeffs(
        1.0 / (4.0 * d), 1.0 / (4.0 * params.yaw_moment_coefficient_m), params.max_motor_thrust_n
    )


def mix_f(T: float, tx: float, ty: float, tz: float, m: MixerCoeffs) -> list[float]:
    """Rotor thrust commands (N, motor order 1..4) with the saturation priority above."""
    fm = m.max_motor_n
    base = 0.25 * T
    if base > fm:
        base = fm
    elif base < 0.0:
        base = 0.0
    ax = tx * m.inv_4d
    ay = ty * m.inv_4d
    # Roll/pitch parts per rotor (signs _SX, _SY): they are +-(ax - ay), +-(ax + ay).
    d0 = ay - ax
    d1 = ax - ay
    d2 = ax + ay
    d3 = -d2
    h0, h2 = abs(d0), abs(d2)
    half = h0 if h0 > h2 else h2  # max(d) = -min(d) = half
    if 2.0 * half > fm:
        k = fm / (2.0 * half)
        d0 *= k
        d1 *= k
        d2 *= k
        d3 *= k
        half *= k
    if base + half > fm:
        base = fm - half
    if base < half:
        k = base / half
        d0 *= k
        d1 *= k
        d2 *= k
        d3 *= k
    u0, u1, u2, u3 = base + d0, base + d1, base + d2, base + d3
    az = tz * m.inv_4km
    if az == 0.0:
        return [u0, u1, u2, u3]
    # Yaw adds +az to rotors 1, 2 (CCW) and -az to 3, 4 (CW): scale it to the room left.
    room = min(fm - u0, fm - u1, u2, u3) / az if az > 0.0 else min(u0, u1, fm - u2, fm - u3) / -az
    k = 1.0 if room > 1.0 else (room if room > 0.0 else 0.0)
    y = k * az
    return [u0 + y, u1 + y, u2 - y, u3 - y]


def mix(params: PlantParams, thrust_n: float, torque_frd_nm: FloatArray) -> FloatArray:
    """Rotor thrust commands (N, (4,), PX4 quad-X order) for a thrust/torque demand."""
    t = np.asarray(torque_frd_nm, dtype=float)
    out = mix_f(float(thrust_n), float(t[0]), float(t[1]), float(t[2]), mixer_coeffs(params))
    return np.array(out)
