"""The emulator's inner loops on (N,) arrays: attitude P, rate PID and mixer of N vehicles.

Batched twins of `attitude_control.attitude_rate_setpoint_f`, `attitude_control.rate_pid_f`
and `mixer.mix_f`: the same operations in the same order, element by element, so that each
vehicle of `BatchVehicles` gets the scalar cores' floats (pinned to the bit by
tests/unit/test_sweep_batched.py and tests/slow/test_sweep_equivalence.py).
"""

from __future__ import annotations

import numpy as np

from sitl_plant.batch_contact import Arr


def batch_attitude_rate_setpoint(
    q: tuple[Arr, Arr, Arr, Arr],
    qd: tuple[Arr, Arr, Arr, Arr],
    omega_ff: tuple[Arr, Arr, Arr],
    roll_p: Arr,
    pitch_p: Arr,
    yaw_weight: Arr,
    max_rate: Arr,
) -> tuple[Arr, Arr, Arr]:
    """`attitude_control.attitude_rate_setpoint_f` on arrays (same operations, same order)."""
    # Line for line the scalar core on purpose (duplicates: deliberate), pinned to the bit by
    # tests/unit/test_sweep_batched.py (batched flights == one-by-one Simulator flights).
    w, x, y, z = q
    dw, dx, dy, dz = qd
    ezx = 2.0 * (x * z + w * y)
    ezy = 2.0 * (y * z - w * x)
    ezz = 1.0 - 2.0 * (x * x + y * y)
    edx = 2.0 * (dx * dz + dw * dy)
    edy = 2.0 * (dy * dz - dw * dx)
    edz = 1.0 - 2.0 * (dx * dx + dy * dy)
    cw = 1.0 + ezx * edx + ezy * edy + ezz * edz
    cx = ezy * edz - ezz * edy
    cy = ezz * edx - ezx * edz
    cz = ezx * edy - ezy * edx
    n2 = cw * cw + cx * cx + cy * cy + cz * cz
    flip = (cw < 1e-6) | (n2 < 1e-12)
    if np.any(flip):
        fx = 1.0 - 2.0 * (y * y + z * z)
        fy = 2.0 * (x * y + w * z)
        fz = 2.0 * (x * z - w * y)
        cw = np.where(flip, 0.0, cw)
        cx, cy, cz = np.where(flip, fx, cx), np.where(flip, fy, cy), np.where(flip, fz, cz)
        n2 = np.where(flip, cx * cx + cy * cy + cz * cz, n2)
    inv = 1.0 / np.sqrt(n2)
    cw = cw * inv
    cx = cx * inv
    cy = cy * inv
    cz = cz * inv
    rw = cw * w - cx * x - cy * y - cz * z
    rx = cw * x + cx * w + cy * z - cz * y
    ry = cw * y - cx * z + cy * w + cz * x
    rz = cw * z + cx * y - cy * x + cz * w
    mw = rw * dw + rx * dx + ry * dy + rz * dz
    mz = rw * dz - rx * dy + ry * dx - rz * dw
    neg = mw < 0.0
    mw, mz = np.where(neg, -mw, mw), np.where(neg, -mz, mz)
    mw = np.minimum(1.0, np.maximum(-1.0, mw))
    mz = np.minimum(1.0, np.maximum(-1.0, mz))
    half_w = yaw_weight * np.arccos(mw)
    half_z = yaw_weight * np.arcsin(mz)
    yw, yz = np.cos(half_w), np.sin(half_z)
    tw = rw * yw - rz * yz
    tx = rx * yw + ry * yz
    ty = ry * yw - rx * yz
    tz = rz * yw + rw * yz
    ew = w * tw + x * tx + y * ty + z * tz
    ex = w * tx - x * tw - y * tz + z * ty
    ey = w * ty + x * tz - y * tw - z * tx
    ez = w * tz - x * ty + y * tx - z * tw
    sgn = np.where(ew >= 0.0, 2.0, -2.0)
    p = sgn * ex * roll_p + omega_ff[0]
    qr = sgn * ey * pitch_p + omega_ff[1]
    r = sgn * ez * roll_p + omega_ff[2]
    lo = -max_rate
    return (
        np.minimum(max_rate, np.maximum(lo, p)),
        np.minimum(max_rate, np.maximum(lo, qr)),
        np.minimum(max_rate, np.maximum(lo, r)),
    )


def batch_rate_pid(
    mem: list[Arr],
    sp: tuple[Arr, Arr, Arr],
    omega: tuple[Arr, Arr, Arr],
    kp: tuple[Arr, ...],
    ki: tuple[Arr, ...],
    kd: tuple[Arr, ...],
    ilim: tuple[Arr, ...],
    d_alpha: Arr,
    dt_s: float,
) -> tuple[Arr, Arr, Arr]:
    """`attitude_control.rate_pid_f` on arrays; `mem` (10 arrays) is updated in place."""
    first = mem[9] == 0.0
    if np.any(first):
        for i in range(3):
            mem[3 + i] = np.where(first, omega[i], mem[3 + i])
        mem[9] = np.where(first, 1.0, mem[9])
    inv_dt = 1.0 / dt_s
    out = []
    for i in range(3):
        e = sp[i] - omega[i]
        f = mem[6 + i] + d_alpha * ((omega[i] - mem[3 + i]) * inv_dt - mem[6 + i])
        out.append(kp[i] * e + mem[i] - kd[i] * f)
        ii = mem[i] + ki[i] * e * dt_s
        lim = ilim[i]
        mem[i] = np.minimum(np.maximum(ii, -lim), lim)
        mem[3 + i] = omega[i]
        mem[6 + i] = f
    return out[0], out[1], out[2]


def batch_mix_f(T: Arr, tx: Arr, ty: Arr, tz: Arr, inv_4d: Arr, inv_4km: Arr, fm: Arr) -> Arr:
    """`mixer.mix_f` on arrays: rotor commands (4, N), same saturation priority and operations."""
    base = np.minimum(np.maximum(0.25 * T, 0.0), fm)
    ax = tx * inv_4d
    ay = ty * inv_4d
    d0 = ay - ax
    d1 = ax - ay
    d2 = ax + ay
    half = np.maximum(np.abs(d0), np.abs(d2))
    big = 2.0 * half > fm
    if np.any(big):
        k = np.where(big, fm / (2.0 * half), 1.0)
        d0, d1, d2 = np.where(big, d0 * k, d0), np.where(big, d1 * k, d1), np.where(big, d2 * k, d2)
        half = np.where(big, half * k, half)
    d3 = -d2
    base = np.where(base + half > fm, fm - half, base)
    low = base < half
    if np.any(low):
        k = np.where(low, base / half, 1.0)
        d0, d1 = np.where(low, d0 * k, d0), np.where(low, d1 * k, d1)
        d2, d3 = np.where(low, d2 * k, d2), np.where(low, d3 * k, d3)
    u0, u1, u2, u3 = base + d0, base + d1, base + d2, base + d3
    az = tz * inv_4km
    pos = az > 0.0
    up = np.minimum(np.minimum(fm - u0, fm - u1), np.minimum(u2, u3))
    down = np.minimum(np.minimum(u0, u1), np.minimum(fm - u2, fm - u3))
    with np.errstate(divide="ignore", invalid="ignore"):  # az == 0: y = 0 below, room unused
        room = np.where(pos, up / az, down / -az)
    k = np.where(room > 1.0, 1.0, np.where(room > 0.0, room, 0.0))
    y = np.where(az == 0.0, 0.0, k * az)
    nz = az != 0.0
    return np.stack(
        (
            np.where(nz, u0 + y, u0),
            np.where(nz, u1 + y, u1),
            np.where(nz, u2 - y, u2),
            np.where(nz, u3 - y, u3),
        )
    )
