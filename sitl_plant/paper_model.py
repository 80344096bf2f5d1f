"""The paper's own quadrotor model (Abadi et al., eqs. 1-6), as a selectable truth model.

Paper frame: world x forward, y left, z up; body FLU; Euler angles phi (roll about x), theta
(about y, which points left, so positive theta is nose *down*), psi (about z up). Inputs: u1
the collective thrust (N), and u2, u3, u4 forces (N) that act through the arm length l:

    x''     = u1/M (cos psi sin theta cos phi + sin psi sin phi)              (1)
    y''     = u1/M (sin psi sin theta cos phi - cos psi sin phi)              (2)
    z''     = u1/M cos theta cos phi - g                                      (3)
    theta'' = phi' psi' (Iz - Ix)/Iy + (l/Iy) u2                              (4)
    phi''   = theta' psi' (Iz - Iy)/Ix + (l/Ix) u3                            (5)
    psi''   = phi' theta' (Iy - Ix)/Iz + (l/Iz) u4                            (6)

implemented exactly as printed (the Euler-angle rates play the role of body rates, and the
gyroscopic signs of (5) and (6) are the paper's: opposite to Euler's equations, immaterial
when psi' = 0 and Ix = Iy as in the paper's scenario). No motor lag, no saturation, no drag
(so wind has no effect on this model).

Conversion to/from NED/FRD (the world axes differ by a half turn about north):
    pos_ned = (x, -y, -z), vel_ned = (x', -y', -z'),
    roll = phi, pitch = -theta, yaw = -psi           (aerospace ZYX in NED/FRD),
    omega_frd from (roll', pitch', yaw') = (phi', -theta', -psi') by the exact ZYX kinematics,
    body torques: l u3 = tau_x, l u2 = -tau_y, l u4 = -tau_z, u1 = thrust.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from flightdefs.rotations import (
    omega_frd_to_euler_rates,
)
from sitl_plant.params import PlantParams

State12 = list[float]
"""[x, y, z, x', y', z', phi, theta, psi, phi', theta', psi'] in the paper frame."""


class PaperCoeffs(NamedTuple):
    mass: float
    gravity: float
    arm: float
    ix: float
    iy: float
    iz: float


def paper_coeffs(params: PlantParams) -> PaperCoeffs:
    J = params.inertia_kg_m2
    return PaperCoeffs(
        params.mass_kg,
        params.gravity_m_s2,
        params.arm_length_m,
        float(J[0]),
        float(J[1]),
        float(J[2]),
    )


def inputs_from_frd(
    thrust_n: float, tx: float, ty: float, tz: float, arm_m: float
) -> tuple[float, float, float, float]:
    """(u1, u2, u3, u4) of the paper from thrust and FRD body torques."""
    return thrust_n, -ty / arm_m, tx / arm_m, -tz / arm_m


def _deriv(s: State12, u: tuple[float, float, float, float], c: PaperCoeffs) -> State12:
    # batch_rigid_body._paper_deriv is its numpy twin (duplicates: deliberate), pinned by
    # test_sweep_batched.py::test_batched_equals_one_by_one_paper_plant.
    _, _, _, xd, yd, zd, phi, th, psi, phid, thd, psid = s
    u1, u2, u3, u4 = u
    sph, cph = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(th), math.cos(th)
    sps, cps = math.sin(psi), math.cos(psi)
    a = u1 / c.mass
    return [
        xd,
        yd,
        zd,
        a * (cps * sth * cph + sps * sph),
        a * (sps * sth * cph - cps * sph),
        a * cth * cph - c.gravity,
        phid,
        thd,
        psid,
        thd * psid * (c.iz - c.iy) / c.ix + c.arm / c.ix * u3,
        phid * psid * (c.iz - c.ix) / c.iy + c.arm / c.iy * u2,
        phid * thd * (c.iy - c.ix) / c.iz + c.arm / c.iz * u4,
    ]


def rk4_step_paper_f(
    s: State12, u: tuple[float, float, float, float], c: PaperCoeffs, dt_s: float
) -> State12:
    """One RK4 step of eqs. (1)-(6) with the inputs held.

    Classic RK4 on `_deriv`, unrolled on local floats: every stage and the final sum do the
    same floating-point operations in the same order as the loop form (see
    `tests/unit/test_fastpath_equivalence.py`, which checks the bits against it), without the
    per-stage lists. The stage positions are never formed: `_deriv` does not read them.
    """
    h, h2 = dt_s, 0.5 * dt_s
    _, _, _, xd, yd, zd, phi, th, psi, phid, thd, psid = s
    u1, u2, u3, u4 = u
    sin, cos = math.sin, math.cos
    g = c.gravity
    a = u1 / c.mass
    izy, izx, iyx = c.iz - c.iy, c.iz - c.ix, c.iy - c.ix
    ix, iy, iz = c.ix, c.iy, c.iz
    bx, by, bz = c.arm / ix * u3, c.arm / iy * u2, c.arm / iz * u4
    # The stages repeat one shape on purpose (unrolled; duplicates: deliberate), pinned to the
    # loop form by test_fastpath_equivalence.py::test_paper_model_fast_paths_are_bit_identical.
    # k1 at s (velocities and angular rates are the state's own).
    sph, cph, sth, cth, sps, cps = sin(phi), cos(phi), sin(th), cos(th), sin(psi), cos(psi)
    ax1 = a * (cps * sth * cph + sps * sph)
    ay1 = a * (sps * sth * cph - cps * sph)
    az1 = a * cth * cph - g
    pa1 = thd * psid * izy / ix + bx
    ta1 = phid * psid * izx / iy + by
    sa1 = phid * thd * iyx / iz + bz
    # k2 at s + h/2 k1.
    xd2, yd2, zd2 = xd + h2 * ax1, yd + h2 * ay1, zd + h2 * az1
    phi2, th2, psi2 = phi + h2 * phid, th + h2 * thd, psi + h2 * psid
    phid2, thd2, psid2 = phid + h2 * pa1, thd + h2 * ta1, psid + h2 * sa1
    sph, cph, sth, cth, sps, cps = sin(phi2), cos(phi2), sin(th2), cos(th2), sin(psi2), cos(psi2)
    ax2 = a * (cps * sth * cph + sps * sph)
    ay2 = a * (sps * sth * cph - cps * sph)
    az2 = a * cth * cph - g
    pa2 = thd2 * psid2 * izy / ix + bx
    ta2 = phid2 * psid2 * izx / iy + by
    sa2 = phid2 * thd2 * iyx / iz + bz
    # k3 at s + h/2 k2.
    xd3, yd3, zd3 = xd + h2 * ax2, yd + h2 * ay2, zd + h2 * az2
    phi3, th3, psi3 = phi + h2 * phid2, th + h2 * thd2, psi + h2 * psid2
    phid3, thd3, psid3 = phid + h2 * pa2, thd + h2 * ta2, psid + h2 * sa2
    sph, cph, sth, cth, sps, cps = sin(phi3), cos(phi3), sin(th3), cos(th3), sin(psi3), cos(psi3)
    ax3 = a * (cps * sth * cph + sps * sph)
    ay3 = a * (sps * sth * cph - cps * sph)
    az3 = a * cth * cph - g
    pa3 = thd3 * psid3 * izy / ix + bx
    ta3 = phid3 * psid3 * izx / iy + by
    sa3 = phid3 * thd3 * iyx / iz + bz
    # k4 at s + h k3.
    xd4, yd4, zd4 = xd + h * ax3, yd + h * ay3, zd + h * az3
    phi4, th4, psi4 = phi + h * phid3, th + h * thd3, psi + h * psid3
    phid4, thd4, psid4 = phid + h * pa3, thd + h * ta3, psid + h * sa3
    sph, cph, sth, cth, sps, cps = sin(phi4), cos(phi4), sin(th4), cos(th4), sin(psi4), cos(psi4)
    ax4 = a * (cps * sth * cph + sps * sph)
    ay4 = a * (sps * sth * cph - cps * sph)
    az4 = a * cth * cph - g
    pa4 = thd4 * psid4 * izy / ix + bx
    ta4 = phid4 * psid4 * izx / iy + by
    sa4 = phid4 * thd4 * iyx / iz + bz
    h6 = h / 6.0
    return [
        s[0] + h6 * (xd + 2.0 * (xd2 + xd3) + xd4),
        s[1] + h6 * (yd + 2.0 * (yd2 + yd3) + yd4),
        s[2] + h6 * (zd + 2.0 * (zd2 + zd3) + zd4),
        xd + h6 * (ax1 + 2.0 * (ax2 + ax3) + ax4),
        yd + h6 * (ay1 + 2.0 * (ay2 + ay3) + ay4),
        zd + h6 * (az1 + 2.0 * (az2 + az3) + az4),
        phi + h6 * (phid + 2.0 * (phid2 + phid3) + phid4),
        th + h6 * (thd + 2.0 * (thd2 + thd3) + thd4),
        psi + h6 * (psid + 2.0 * (psid2 + psid3) + psid4),
        phid + h6 * (pa1 + 2.0 * (pa2 + pa3) + pa4),
        thd + h6 * (ta1 + 2.0 * (ta2 + ta3) + ta4),
        psid + h6 * (sa1 + 2.0 * (sa2 + sa3) + sa4),
    ]


def paper_ground_contact_f(s: State12, prev: State12 | None = None) -> bool:
    """Ground at z = 0 (paper z up): same projection as the full model's. True if landed."""
    if s[2] > 0.0 or (s[2] == 0.0 and s[5] > 0.0):
        return False
    if prev is not None and prev[2] <= 0.0:
        s[0], s[1], s[8] = prev[0], prev[1], prev[8]
    s[2] = 0.0
    s[3] = s[4] = s[5] = 0.0
    s[6] = s[7] = 0.0
    s[9] = s[10] = s[11] = 0.0
    return True


def paper_accel_ned(
    s: State12, u: tuple[float, float, float, float], c: PaperCoeffs
) -> tuple[float, float, float]:
    """Linear acceleration in NED (m/s^2) from eqs. (1)-(3)."""
    d = _deriv(s, u, c)
    return d[3], -d[4], -d[5]


# ----------------------------------------------------------------------------- conversions


def ned_from_paper_f(s: State12) -> list[float]:
    """The full model's 13 rigid-body floats from the paper state.

    `quat_from_euler_f` and `euler_rates_to_omega_frd` written out in place (the emulator's
    attitude loop calls this every physics step): the same operations, so the same bits.
    """
    x, y, z, xd, yd, zd, phi, th, psi, phid, thd, psid = s
    roll, pitch, yaw = phi, -th, -psi
    sin, cos = math.sin, math.cos
    cr, sr = cos(roll / 2), sin(roll / 2)
    cp, sp = cos(pitch / 2), sin(pitch / 2)
    cy, sy = cos(yaw / 2), sin(yaw / 2)
    qw = cr * cp * cy + sr * sp * sy
    qx = sr * cp * cy - cr * sp * sy
    qy = cr * sp * cy + sr * cp * sy
    qz = cr * cp * sy - sr * sp * cy
    if not qw >= 0.0:  # as quat_from_euler_f (a NaN flips too)
        qw, qx, qy, qz = -qw, -qx, -qy, -qz
    dpitch, dyaw = -thd, -psid
    sr, cr = sin(roll), cos(roll)
    sp, cp = sin(pitch), cos(pitch)
    p = phid - dyaw * sp
    q = dpitch * cr + dyaw * sr * cp
    r = -dpitch * sr + dyaw * cr * cp
    return [x, -y, -z, xd, -yd, -zd, qw, qx, qy, qz, p, q, r]


def paper_from_ned_f(s: list[float]) -> State12:
    """The paper state from the full model's 13 rigid-body floats."""
    pn, pe, pd, vn, ve, vd, qw, qx, qy, qz, p, q, r = s
    roll = math.atan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (qw * qy - qz * qx))))
    yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    droll, dpitch, dyaw = omega_frd_to_euler_rates(roll, pitch, p, q, r)
    return [pn, -pe, -pd, vn, -ve, -vd, roll, -pitch, -yaw, droll, -dpitch, -dyaw]
