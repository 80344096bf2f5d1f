"""The truth models' integration steps on arrays: the full model's RK4 (13, N) and the paper's.

Batched twins of `physics.rk4_step_f` (exact rotor lag, RK4 rigid body) and of
`paper_model.rk4_step_paper_f`, `paper_ground_contact_f` and `ned_from_paper_f`: the same
operations in the same order, element by element (pinned to the bit by
tests/unit/test_sweep_batched.py and tests/slow/test_sweep_equivalence.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sitl_plant.batch_contact import Arr

_QA, _WA = [1, 0, 0, 0], [0, 0, 1, 2]  # q' = (L1 + S L2 - L3) / 2, the terms of rk4_step_f
_QB, _WB = [2, 2, 3, 1], [1, 2, 0, 1]
_QC, _WC = [3, 3, 1, 2], [2, 1, 2, 0]
_S1 = np.array([-1.0, 1.0, 1.0, 1.0])[:, None]
_WX, _WY = [1, 2, 0], [2, 0, 1]  # gyroscopic term (I_j - I_k) w_j w_k per axis


def _stage(
    Q: Arr, W: Arr, V: Arr, T: Arr, TQ: Arr, c: dict[str, Any], wind: Any
) -> tuple[Arr, Arr, Arr]:
    """One RK4 stage of `physics.rk4_step_f` on stacked rows: (v' (3,N), 2q' (4,N), w' (3,N)).

    Every element is computed with the scalar core's operations in its order (rows of the
    same shape are just done in one numpy call)."""
    qw, qx, qy, qz = Q[0], Q[1], Q[2], Q[3]
    D = c["drag_per_mass"] * (V - wind)
    tt = -T * 2.0
    acc = np.empty_like(V)
    acc[0] = tt * (qx * qz + qw * qy) - D[0]
    acc[1] = tt * (qy * qz - qw * qx) - D[1]
    acc[2] = c["gravity"] - T * (1.0 - 2.0 * (qx * qx + qy * qy)) - D[2]
    dq = ((Q[_QA] * _S1) * W[_WA] + _S1 * (Q[_QB] * W[_WB])) - Q[_QC] * W[_WC]
    dw = (TQ - (c["gyro"] * W[_WX]) * W[_WY] - c["ang_drag"] * W) / c["inertia"]
    return acc, dq, dw


def _wrench3(M: Arr, c: dict[str, Any]) -> tuple[Arr, Arr]:
    """Thrust per unit mass (3, N) and torques (3, 3, N) of the rotor thrusts M (3 stages, 4, N)."""
    T = (M[:, 0] + M[:, 1] + M[:, 2] + M[:, 3]) * c["inv_mass"]
    P = c["tq"][None] * M[:, None]  # (stage, axis, motor, N)
    return T, P[:, :, 0] + P[:, :, 1] + P[:, :, 2] + P[:, :, 3]


def batch_rk4_f(
    s: Arr, motors: Arr, cmd: Arr, c: dict[str, Any], dt_s: float, wind: Any
) -> tuple[Arr, Arr]:
    """`physics.rk4_step_f` for N vehicles: state (13, N), rotors (4, N), commands (4, N);
    exact rotor lag, RK4 rigid body, the same operations element by element."""
    cm = np.minimum(np.maximum(cmd, 0.0), c["max_motor_n"])
    d = motors - cm
    M = np.stack((motors, cm + d * c["eh"], cm + d * c["ef"]))
    T, TQ = _wrench3(M, c)
    P, V, Q, W = s[0:3], s[3:6], s[6:10], s[10:13]
    h = dt_s
    hh = 0.5 * h
    hq = 0.5 * hh
    a1, q1, w1 = _stage(Q, W, V, T[0], TQ[0], c, wind)
    V2, Q2, W2 = V + hh * a1, Q + hq * q1, W + hh * w1
    a2, q2, w2 = _stage(Q2, W2, V2, T[1], TQ[1], c, wind)
    V3, Q3, W3 = V + hh * a2, Q + hq * q2, W + hh * w2
    a3, q3, w3 = _stage(Q3, W3, V3, T[1], TQ[1], c, wind)
    V4, Q4, W4 = V + h * a3, Q + hh * q3, W + h * w3
    a4, q4, w4 = _stage(Q4, W4, V4, T[2], TQ[2], c, wind)
    h6 = h / 6.0
    h12 = 0.5 * h6
    out = np.empty_like(s)
    out[0:3] = P + h6 * (V + 2.0 * (V2 + V3) + V4)
    out[3:6] = V + h6 * (a1 + 2.0 * (a2 + a3) + a4)
    qn = Q + h12 * (q1 + 2.0 * (q2 + q3) + q4)
    inv = 1.0 / np.sqrt(qn[0] * qn[0] + qn[1] * qn[1] + qn[2] * qn[2] + qn[3] * qn[3])
    inv = np.where(qn[0] < 0.0, -inv, inv)
    out[6:10] = qn * inv
    out[10:13] = W + h6 * (w1 + 2.0 * (w2 + w3) + w4)
    return out, M[2]


def _paper_deriv(s: list[Arr], u: tuple[Arr, Arr, Arr, Arr], c: dict[str, Any]) -> list[Arr]:
    """`paper_model._deriv` on arrays."""
    # The scalar `_deriv` line for line on purpose (duplicates: deliberate; numpy's sin/cos
    # here), pinned by test_sweep_batched.py::test_batched_equals_one_by_one_paper_plant.
    _, _, _, xd, yd, zd, phi, th, psi, phid, thd, psid = s
    u1, u2, u3, u4 = u
    sph, cph = np.sin(phi), np.cos(phi)
    sth, cth = np.sin(th), np.cos(th)
    sps, cps = np.sin(psi), np.cos(psi)
    a = u1 / c["paper_mass"]
    ix, iy, iz, arm = c["paper_ix"], c["paper_iy"], c["paper_iz"], c["arm"]
    return [
        xd,
        yd,
        zd,
        a * (cps * sth * cph + sps * sph),
        a * (sps * sth * cph - cps * sph),
        a * cth * cph - c["gravity"],
        phid,
        thd,
        psid,
        thd * psid * (iz - iy) / ix + arm / ix * u3,
        phid * psid * (iz - ix) / iy + arm / iy * u2,
        phid * thd * (iy - ix) / iz + arm / iz * u4,
    ]


def batch_rk4_paper(
    s: list[Arr], u: tuple[Arr, Arr, Arr, Arr], c: dict[str, Any], dt_s: float
) -> list[Arr]:
    """`paper_model.rk4_step_paper_f` on arrays."""
    # The loop form of RK4, as test_fastpath_equivalence.py's ref_rk4_paper writes it for the
    # scalar core (duplicates: the same shape on purpose, both are that loop).
    h, h2 = dt_s, 0.5 * dt_s
    k1 = _paper_deriv(s, u, c)
    k2 = _paper_deriv([s[i] + h2 * k1[i] for i in range(12)], u, c)
    k3 = _paper_deriv([s[i] + h2 * k2[i] for i in range(12)], u, c)
    k4 = _paper_deriv([s[i] + h * k3[i] for i in range(12)], u, c)
    h6 = h / 6.0
    return [s[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) for i in range(12)]


def batch_paper_ground_contact(s: list[Arr], prev: list[Arr] | None) -> Any:
    """`paper_model.paper_ground_contact_f(s, prev)` on arrays, in place; landed (N,)."""
    z, zd = s[2], s[5]
    hit = ~((z > 0.0) | ((z == 0.0) & (zd > 0.0)))
    if not np.any(hit):
        return hit
    if prev is not None:
        resting = hit & (prev[2] <= 0.0)
        for i in (0, 1, 8):
            s[i] = np.where(resting, prev[i], s[i])
    for i in (2, 3, 4, 5, 6, 7, 9, 10, 11):
        s[i] = np.where(hit, 0.0, s[i])
    return hit


def batch_ned_from_paper(s: list[Arr]) -> list[Arr]:
    """`paper_model.ned_from_paper_f` on arrays: the 13 NED/FRD floats of the paper state."""
    # Euler -> quaternion as flightdefs/rotations.py writes it for floats (duplicates: same
    # shape on purpose, here on arrays), pinned by the paper-plant test of test_sweep_batched.py.
    x, y, z, xd, yd, zd, phi, th, psi, phid, thd, psid = s
    roll, pitch, yaw = phi, -th, -psi
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    w = cr * cp * cy + sr * sp * sy
    qx = sr * cp * cy - cr * sp * sy
    qy = cr * sp * cy + sr * cp * sy
    qz = cr * cp * sy - sr * sp * cy
    neg = w < 0.0
    w, qx, qy, qz = (
        np.where(neg, -w, w),
        np.where(neg, -qx, qx),
        np.where(neg, -qy, qy),
        np.where(neg, -qz, qz),
    )
    droll, dpitch, dyaw = phid, -thd, -psid
    s_r, c_r = np.sin(roll), np.cos(roll)
    s_p, c_p = np.sin(pitch), np.cos(pitch)
    p = droll - dyaw * s_p
    q = dpitch * c_r + dyaw * s_r * c_p
    r = -dpitch * s_r + dyaw * c_r * c_p
    return [x, -y, -z, xd, -yd, -zd, w, qx, qy, qz, p, q, r]
