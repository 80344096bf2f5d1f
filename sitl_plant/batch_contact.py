"""`ground_contact.ground_contact_f` for N vehicles at once: feet, motor tops, friction, tipping.

The scalar solver (`sitl_plant.ground_contact`) resolves one vehicle's contact after a free step:
the in-flight test, the exact static test of a vehicle parked level, then sequential impulses
over the touching points of `ContactCoeffs.points` (four feet, four motor tops), the positional
projection out of the ground, the rest snap and the settle on four feet. Here the same steps
run on (N,) arrays, with the eight contact points as eight columns: every vehicle sees the same
floating-point operations in the same order as the scalar solver gives it (a point that does not
touch, or an impulse change of exactly zero, leaves that vehicle's numbers untouched, as the
scalar loop's `continue` does; a vehicle whose impulses have converged stops iterating, as the
scalar loop's `break` does), so the results are the same bits. Python's `max`/`min` are written
as `np.where` with the same comparison, so NaN and signed zeros behave as in the scalar code.

Two functions the scalar code takes from libm through `math.hypot` are kept per vehicle: the
settle normalisation (state-changing, a handful of vehicles per step) and the friction test of
a parked vehicle when numpy's hypot lies within rounding of its limit.

Few vehicles near the ground: the scalar solver itself on each (a vectorised sweep costs the
same for 1 vehicle as for 500); many: the array solver. Both give the same bits
(tests/unit/test_batch_contact.py checks the array solver against the scalar one).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from sitl_plant.ground_contact import (
    _CONTACT_TOL,
    _REST_SPEED,
    _SEPARATING,
    _SETTLE_TILT,
    CONTACT_ITERATIONS,
    ContactCoeffs,
    ground_contact_f,
)

Arr = np.ndarray[Any, np.dtype[np.float64]]
Mask = np.ndarray[Any, np.dtype[np.bool_]]

SCALAR_BELOW = 24
"""Vehicles in the contact solver at one step below which the scalar solver runs on each (its
cost grows with them; the array solver's is nearly flat). Measured on the paper mission
(`benchmarks/bench_sweep.py`), see docs/robustness.md."""


class BatchContactCoeffs:
    """`ContactCoeffs` of N vehicles as (N,) arrays; `points` is (8, 3, N) (point, FRD axis)."""

    def __init__(self, ccs: Sequence[ContactCoeffs]) -> None:
        self.scalar = list(ccs)

        def col(name: str) -> Arr:
            return np.array([getattr(c, name) for c in ccs], dtype=float)

        self.ground_down_m = col("ground_down_m")
        self.reach_m = col("reach_m")
        self.inv_mass, self.friction = col("inv_mass"), col("friction")
        self.inv_ix, self.inv_iy, self.inv_iz = col("inv_ix"), col("inv_iy"), col("inv_iz")
        self.mass, self.ix, self.iy, self.iz = col("mass"), col("ix"), col("iy"), col("iz")
        self.half_span_m = col("half_span_m")
        self.points = np.array([c.points for c in ccs], dtype=float).transpose(1, 2, 0)
        self.n_points = self.points.shape[0]

    def take(self, idx: Any) -> _Sub:
        """The coefficients of vehicles `idx` (an index array)."""
        return _Sub(self, idx)


class _Sub:
    """A subset of `BatchContactCoeffs` (the vehicles near the ground this step)."""

    def __init__(self, cc: BatchContactCoeffs, idx: Any) -> None:
        self.ground_down_m = cc.ground_down_m[idx]
        self.inv_mass, self.friction = cc.inv_mass[idx], cc.friction[idx]
        self.inv_ix, self.inv_iy, self.inv_iz = cc.inv_ix[idx], cc.inv_iy[idx], cc.inv_iz[idx]
        self.mass, self.ix, self.iy, self.iz = cc.mass[idx], cc.ix[idx], cc.iy[idx], cc.iz[idx]
        self.half_span_m = cc.half_span_m[idx]
        self.points = cc.points[:, :, idx]


def _pmax(a: Any, b: Any) -> Any:
    """Python's `max(a, b)`: b if b > a else a."""
    return np.where(b > a, b, a)


def _pmin(a: Any, b: Any) -> Any:
    """Python's `min(a, b)`: b if b < a else a."""
    return np.where(b < a, b, a)


def ground_contact_many(
    s: Arr, cc: BatchContactCoeffs, prev: Arr | None = None, *, scalar_below: int | None = None
) -> Mask:
    """`ground_contact_f(s_i, cc_i, prev_i)` for every vehicle i: `s` (13, N) is changed in
    place; whether the ground carries each vehicle (N,). When fewer than `scalar_below` (default
    `SCALAR_BELOW`) vehicles need the impulse solver, the scalar solver runs on each of them."""
    below = SCALAR_BELOW if scalar_below is None else scalar_below
    n = s.shape[1]
    landed = np.zeros(n, dtype=bool)
    near = s[2] + cc.reach_m >= cc.ground_down_m
    if not np.count_nonzero(near):
        return landed
    idx = np.flatnonzero(near)
    sub = s[:, idx]
    todo = idx
    if prev is not None:
        p = prev[:, idx]
        parked = _parked(p)
        if np.count_nonzero(parked):
            stays = parked & _stays_parked(sub, p, cc.take(idx))
            if np.count_nonzero(stays):
                sub[0:3] = np.where(stays, p[0:3], sub[0:3])
                sub[3:6] = np.where(stays, 0.0, sub[3:6])
                sub[6:10] = np.where(stays, p[6:10], sub[6:10])
                sub[10:13] = np.where(stays, 0.0, sub[10:13])
                landed[idx[stays]] = True
                s[:, idx] = sub
                todo = idx[~stays]
    if todo.size == 0:
        return landed
    part = s[:, todo]
    hit = todo[_touching(part, cc.take(todo))]
    if hit.size < below:
        for i in hit.tolist():
            si = s[:, i].tolist()
            pi = None if prev is None else prev[:, i].tolist()
            landed[i] = ground_contact_f(si, cc.scalar[i], pi)
            s[:, i] = si
        return landed
    part = s[:, hit]
    landed[hit] = _resolve(part, cc.take(hit))
    s[:, hit] = part
    return landed


def _rotation(s: Arr) -> tuple[Arr, ...]:
    """R(q) of `ground_contact.ground_contact_f`, row by row (r00, r01, ..., r22)."""
    qw, qx, qy, qz = s[6], s[7], s[8], s[9]
    return (
        1.0 - 2.0 * (qy * qy + qz * qz),
        2.0 * (qx * qy - qw * qz),
        2.0 * (qx * qz + qw * qy),
        2.0 * (qx * qy + qw * qz),
        1.0 - 2.0 * (qx * qx + qz * qz),
        2.0 * (qy * qz - qw * qx),
        2.0 * (qx * qz - qw * qy),
        2.0 * (qy * qz + qw * qx),
        1.0 - 2.0 * (qx * qx + qy * qy),
    )


def _touching(s: Arr, cc: _Sub) -> Mask:
    """Some contact point is at or below the ground (the scalar solver's `d >= 0.0`)."""
    _, _, _, _, _, _, r20, r21, r22 = _rotation(s)
    out = np.zeros(s.shape[1], dtype=bool)
    for bx, by, bz in cc.points:
        out |= s[2] + (r20 * bx + r21 * by + r22 * bz) - cc.ground_down_m >= 0.0
    return out


def _parked(p: Arr) -> Mask:
    """`ground_contact._parked` on arrays."""
    out: Mask = (
        (p[2] == 0.0)
        & (p[3] == 0.0) & (p[4] == 0.0) & (p[5] == 0.0)
        & (p[10] == 0.0) & (p[11] == 0.0) & (p[12] == 0.0)
        & (p[7] == 0.0) & (p[8] == 0.0)
    )  # fmt: skip
    return out


def _stays_parked(s: Arr, prev: Arr, cc: _Sub) -> Mask:
    """`ground_contact._stays_parked` on arrays (same operations; hypot ties by math.hypot)."""
    qw, qz = prev[6], prev[9]
    c = 1.0 - 2.0 * qz * qz
    sn = 2.0 * qw * qz
    vn, ve, vd = s[3], s[4], s[5]
    load = cc.mass * vd
    fx = -cc.mass * (c * vn + sn * ve)
    fy = -cc.mass * (-sn * vn + c * ve)
    lx, ly, lz = -cc.ix * s[10], -cc.iy * s[11], -cc.iz * s[12]
    h, d, mu = cc.ground_down_m, cc.half_span_m, cc.friction
    with np.errstate(all="ignore"):
        px = (ly - h * fx) / load
        py = -(lx + h * fy) / load
    inside = ~((np.abs(px) > d) | (np.abs(py) > d))
    limit = mu * load
    hyp = np.hypot(fx, fy)
    slide_ok = hyp <= limit
    tie = np.flatnonzero(np.abs(hyp - limit) <= 1e-12 * np.abs(limit))
    for i in tie.tolist():
        slide_ok[i] = math.hypot(float(fx[i]), float(fy[i])) <= float(limit[i])
    out: Mask = (load > 0.0) & inside & slide_ok & (np.abs(lz) <= mu * load * d)
    return out


def _resolve(s: Arr, cc: _Sub) -> Mask:
    """The general path of `ground_contact_f` (after the in-flight and parked tests) for the
    M vehicles of `s` (13, M), in place; supported (M,)."""
    qw, qz = s[6].copy(), s[9].copy()
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation(s)
    contacts: list[tuple[Mask, Arr, Arr, Arr]] = []  # (touching, world lever arm x, y, z)
    depth = np.zeros(s.shape[1])
    count = np.zeros(s.shape[1], dtype=np.int64)
    for bx, by, bz in cc.points:
        rz = r20 * bx + r21 * by + r22 * bz
        d = s[2] + rz - cc.ground_down_m
        touch = d >= 0.0
        if not touch.any():
            continue
        rx = r00 * bx + r01 * by + r02 * bz
        ry = r10 * bx + r11 * by + r12 * bz
        contacts.append((touch, rx, ry, rz))
        depth = np.where(touch & (d > depth), d, depth)
        count += touch
    has = count > 0
    if not contacts:
        return has
    a, b, c = cc.inv_ix, cc.inv_iy, cc.inv_iz
    inv = (
        a * r00 * r00 + b * r01 * r01 + c * r02 * r02,
        a * r00 * r10 + b * r01 * r11 + c * r02 * r12,
        a * r00 * r20 + b * r01 * r21 + c * r02 * r22,
        a * r10 * r10 + b * r11 * r11 + c * r12 * r12,
        a * r10 * r20 + b * r11 * r21 + c * r12 * r22,
        a * r20 * r20 + b * r21 * r21 + c * r22 * r22,
    )
    p, q, r = s[10], s[11], s[12]
    st = np.array([s[3], s[4], s[5], r00 * p + r01 * q + r02 * r, r10 * p + r11 * q + r12 * r,
                   r20 * p + r21 * q + r22 * r])  # fmt: skip
    _solve_contacts(st, _slots(contacts, count), inv, cc, has)
    _, _, vd, wn, we, wd = st
    supported = np.zeros(s.shape[1], dtype=bool)
    for touch, rx, ry, _ in contacts:
        supported |= touch & (vd + wn * ry - we * rx >= -_SEPARATING)
    body = (
        r00 * wn + r10 * we + r20 * wd,
        r01 * wn + r11 * we + r21 * wd,
        r02 * wn + r12 * we + r22 * wd,
    )
    s[3:6] = np.where(has, st[0:3], s[3:6])
    s[10:13] = np.where(has, body, s[10:13])
    s[2] = np.where(has, s[2] - depth, s[2])
    speed = np.abs(st[0])
    for k in range(1, 6):
        speed = _pmax(speed, np.abs(st[k]))
    rest = has & (count >= 3) & (speed < _REST_SPEED)
    if rest.any():
        s[3:6] = np.where(rest, 0.0, s[3:6])
        s[10:13] = np.where(rest, 0.0, s[10:13])
        upright = (r22 > 0.0) & (np.abs(r20) < _SETTLE_TILT) & (np.abs(r21) < _SETTLE_TILT)
        for i in np.flatnonzero(rest & (count == 4) & upright).tolist():
            w, z = float(qw[i]), float(qz[i])
            nrm = math.hypot(w, z)
            s[2, i] = 0.0
            s[6:10, i] = (w / nrm, 0.0, 0.0, z / nrm)
    return supported & has


def _slots(
    contacts: list[tuple[Mask, Arr, Arr, Arr]], count: Any
) -> list[tuple[Mask, Arr, Arr, Arr]]:
    """The contacts re-packed by rank: slot j holds each vehicle's j-th touching point (the
    scalar solver's `contacts[j]`, in the same order), so a vehicle on one foot is swept once
    per axis whichever foot it is, not once per point that any vehicle touches."""
    if len(contacts) == 1:
        return contacts
    touch = np.array([c[0] for c in contacts])  # (points, M)
    arms = np.array([c[1:] for c in contacts])  # (points, 3, M)
    rank = np.cumsum(touch, axis=0) - 1
    cols = np.arange(touch.shape[1])
    out = []
    for j in range(int(count.max())):
        at = np.argmax(touch & (rank == j), axis=0)  # the point index of slot j
        r = arms[at, :, cols]  # (M, 3)
        out.append((count > j, r[:, 0], r[:, 1], r[:, 2]))
    return out


class _Slot:
    """One contact slot's solver data, for the vehicles that have that slot (`members`, indices
    into the solver's columns; all of them for slot 0): world lever arm, inverse effective
    masses, accumulated impulses, the vehicles' coefficients, and the products with the
    literal 0.0 the scalar update forms for the two zero impulse components."""

    def __init__(
        self,
        touch: Mask,
        r: tuple[Arr, Arr, Arr],
        inv: tuple[Arr, ...],
        im: Arr,
        mu: Arr,
    ) -> None:
        self.full = bool(touch.all())
        m = slice(None) if self.full else np.flatnonzero(touch)
        self.members = m
        rx, ry, rz = (x[m] for x in r)
        i00, i01, i02, i11, i12, i22 = (x[m] for x in inv)
        im = im[m]
        self.rx, self.ry, self.rz = rx, ry, rz
        kd = im + i00 * ry * ry - 2.0 * i01 * ry * rx + i11 * rx * rx
        kn = im + i11 * rz * rz - 2.0 * i12 * rz * ry + i22 * ry * ry
        ke = im + i00 * rz * rz - 2.0 * i02 * rz * rx + i22 * rx * rx
        with np.errstate(divide="ignore"):
            self.eff = (1.0 / kn, 1.0 / ke, 1.0 / kd)  # by axis: north, east, down
        self.acc = [np.zeros(rx.shape[0]) for _ in range(3)]  # by axis, updated in place
        self.rx0, self.ry0, self.rz0 = rx * 0.0, ry * 0.0, rz * 0.0
        self.im, self.imz, self.mu = im, im * 0.0, mu[m]
        # Columns of R^-1 (a torque's effect on the world rates), in the scalar's order.
        self.inv_cols = [np.array(c) for c in ((i00, i01, i02), (i01, i11, i12), (i02, i12, i22))]
        # The one torque component that has no impulse in it, times its column, per axis:
        # down: tz = rx 0 - ry 0; north: tx = ry 0 - rz 0; east: ty = rz 0 - rx 0.
        c0, c1, c2 = self.inv_cols
        self.fixed = (
            c0 * (self.ry0 - self.rz0),
            c1 * (self.rz0 - self.rx0),
            c2 * (self.rx0 - self.ry0),
        )


def _solve_contacts(
    st: Arr,
    slots: list[tuple[Mask, Arr, Arr, Arr]],
    inv: tuple[Arr, Arr, Arr, Arr, Arr, Arr],
    cc: _Sub,
    active: Mask,
) -> None:
    """`ground_contact._solve_contacts` on st = [v_ned, omega_ned] (6, M), in place (every vehicle
    has at least one contact: `active` is all true).

    Slot by slot in the scalar order, the normal impulse then the two friction impulses; a
    vehicle takes part in an update only where it has that slot, is still iterating and the
    impulse changes, and leaves the sweeps once its own convergence test passes."""
    work = [_Slot(t, (rx, ry, rz), inv, cc.inv_mass, cc.friction) for t, rx, ry, rz in slots]
    live = active.copy()
    for _ in range(CONTACT_ITERATIONS):
        change = np.zeros(st.shape[1])
        for sl in work:
            m = sl.members
            loc, lv, ch = (st, live, change) if sl.full else (st[:, m], live[m], change[m])
            if not np.count_nonzero(lv):
                continue
            for axis in (2, 0, 1):
                ch = _impulse(loc, sl, axis, lv, ch)
            if sl.full:
                change = ch
            else:
                st[:, m] = loc
                change[m] = ch
        amax = work[0].acc[2].copy()
        for sl in work[1:]:
            amax[sl.members] = _pmax(amax[sl.members], sl.acc[2])
        live &= ~(change <= _CONTACT_TOL * amax)
        if not np.count_nonzero(live):
            break


def _impulse(st: Arr, sl: _Slot, axis: int, live: Mask, change: Arr) -> Arr:
    """One impulse of the scalar sweep (normal or friction, at slot `sl`) for the vehicles
    where it applies; `st` updated in place, the new `change` returned.

    The velocity update is the scalar's `st[i] = v + im * p_i`, `st[3 + i] = w_i + I_i0 tx +
    I_i1 ty + I_i2 tz` with the torque `r x p`; for the two zero components of p the products
    with 0.0 are the precomputed `r*0`, `im*0` (the same bits as forming them)."""
    vn, ve, vd, wn, we, wd = st
    rx, ry, rz = sl.rx, sl.ry, sl.rz
    jacc = sl.acc
    if axis == 2:
        new = _pmax(0.0, jacc[2] + (vd + wn * ry - we * rx) * sl.eff[2])
    elif axis == 0:
        lim = sl.mu * jacc[2]
        new = _pmin(lim, _pmax(-lim, jacc[0] + (vn + we * rz - wd * ry) * sl.eff[0]))
    else:
        lim = sl.mu * jacc[2]
        new = _pmin(lim, _pmax(-lim, jacc[1] + (ve + wd * rx - wn * rz) * sl.eff[1]))
    dj = new - jacc[axis]
    upd = live & (dj != 0.0)
    if not np.count_nonzero(upd):
        return change
    np.copyto(jacc[axis], new, where=upd)
    adj = np.abs(dj)
    np.copyto(change, adj, where=upd & (adj > change))
    p = -dj
    im, imz = sl.im, sl.imz
    c0, c1, c2 = sl.inv_cols
    out = np.empty_like(st)
    w = out[3:6]
    if axis == 2:  # p = (0, 0, p): torque (ry p - rz 0, rz 0 - rx p, rx 0 - ry 0)
        np.add(vn, imz, out=out[0])
        np.add(ve, imz, out=out[1])
        np.add(vd, im * p, out=out[2])
        np.add(st[3:6], c0 * (ry * p - sl.rz0), out=w)
        w += c1 * (sl.rz0 - rx * p)
        w += sl.fixed[2]
    elif axis == 0:  # p = (p, 0, 0): torque (ry 0 - rz 0, rz p - rx 0, rx 0 - ry p)
        np.add(vn, im * p, out=out[0])
        np.add(ve, imz, out=out[1])
        np.add(vd, imz, out=out[2])
        np.add(st[3:6], sl.fixed[0], out=w)
        w += c1 * (rz * p - sl.rx0)
        w += c2 * (sl.rx0 - ry * p)
    else:  # p = (0, p, 0): torque (ry 0 - rz p, rz 0 - rx 0, rx p - ry 0)
        np.add(vn, imz, out=out[0])
        np.add(ve, im * p, out=out[1])
        np.add(vd, imz, out=out[2])
        np.add(st[3:6], c0 * (sl.ry0 - rz * p), out=w)
        w += sl.fixed[1]
        w += c2 * (rx * p - sl.ry0)
    np.copyto(st, out, where=upd)
    return change
