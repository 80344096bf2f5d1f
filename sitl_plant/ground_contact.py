"""Ground contact of the full truth model: rigid feet and motor tops, friction, tipping.

A separate, non-smooth step applied after each free integration step of the rigid body
(`sitl_plant.physics.rk4_step_f`): sequential impulses at the contact points that touch the
ground, a positional projection out of it, and the exact static test for a vehicle parked level.
`ground_contact_f` is the float-only core (pure, in place on the 13 rigid-body floats);
`ground_contact` wraps it for `RigidBodyState`; `sitl_plant.batch_contact` is its batched twin.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from sitl_plant.params import PlantParams
from sitl_plant.physics import RigidBodyState, State13, state_from_floats, state_to_floats


class ContactCoeffs(NamedTuple):
    """What the ground-contact solver needs, precomputed from `PlantParams`.

    The vehicle stands on four feet `contact_height_m` below the centre of mass under the rotor
    hubs; the tops of the four motors, half that height above the centre of mass (our choice),
    are contact points too, so a vehicle on its side rests on a foot and a motor on each of two
    arms (stable: the centre of mass lies between them) and one on its back rests on its motors.
    The world frame has its origin where the centre of mass rests when the vehicle stands
    level, so the ground plane is at down = contact_height_m.
    """

    points: tuple[tuple[float, float, float], ...]  # body FRD contact points (m)
    ground_down_m: float
    reach_m: float  # farthest contact point from the centre of mass (m)
    inv_mass: float
    inv_ix: float
    inv_iy: float
    inv_iz: float
    friction: float
    mass: float
    ix: float
    iy: float
    iz: float
    half_span_m: float  # feet at (+-half_span, +-half_span) in body x, y


def contact_coeffs(params: PlantParams) -> ContactCoeffs:
    """Contact geometry of a vehicle (call once per parameter set)."""
    h = params.contact_height_m
    xy = [(float(r[0]), float(r[1])) for r in params.rotor_positions_frd_m]
    feet = [(x, y, h) for x, y in xy]
    tops = [(x, y, -0.5 * h) for x, y in xy]
    J = params.inertia_kg_m2
    return ContactCoeffs(
        points=tuple(feet + tops),
        ground_down_m=h,
        reach_m=math.hypot(params.arm_length_m, h),
        inv_mass=1.0 / params.mass_kg,
        inv_ix=1.0 / float(J[0]),
        inv_iy=1.0 / float(J[1]),
        inv_iz=1.0 / float(J[2]),
        friction=params.ground_friction,
        mass=params.mass_kg,
        ix=float(J[0]),
        iy=float(J[1]),
        iz=float(J[2]),
        half_span_m=params.arm_length_m / math.sqrt(2.0),
    )


CONTACT_ITERATIONS = 8
"""Sequential-impulse sweeps over the contact points per physics step (they stop earlier once no
impulse changes by more than `_CONTACT_TOL` of the largest)."""
_CONTACT_TOL = 1e-6  # relative change of the largest impulse that ends the sweeps
_REST_SPEED = 1e-3  # m/s and rad/s: below this a vehicle on >= 3 points is at rest (snapped)
_SETTLE_TILT = 1e-4  # rad: at rest on four feet within this of level, it is level
_SEPARATING = 1e-9  # m/s: a touching point moving up faster than this is leaving the ground


def ground_contact_f(s: State13, cc: ContactCoeffs, prev: State13 | None = None) -> bool:
    """Resolve ground contact after a free step, in place; True when the ground carries it.

    Rigid, inelastic contact at the points of `cc` with Coulomb friction, solved by sequential
    impulses (velocity level) and a positional projection out of the ground: the vehicle can
    rest level, pivot on two feet when the rotors push it over, tip and lie on its side. At
    rest on three or more points with speeds below `_REST_SPEED` the velocities are snapped to
    zero, so a parked vehicle does not creep. `prev` (the state before the step) allows the
    exact static test for a vehicle parked level on its four feet (`_stays_parked`): if the
    ground can hold it (pressure centre inside the feet, friction enough) it keeps its pose.
    """
    if s[2] + cc.reach_m < cc.ground_down_m:
        return False  # no point can touch: the in-flight fast path
    if prev is not None and _parked(prev) and _stays_parked(s, prev, cc):
        s[0:3] = prev[0:3]
        s[3] = s[4] = s[5] = 0.0
        s[6:10] = prev[6:10]
        s[10] = s[11] = s[12] = 0.0
        return True
    qw, qx, qy, qz = s[6], s[7], s[8], s[9]
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    contacts: list[tuple[float, float, float]] = []  # world lever arms of touching points
    depth = 0.0
    for bx, by, bz in cc.points:
        rz = r20 * bx + r21 * by + r22 * bz
        d = s[2] + rz - cc.ground_down_m
        if d >= 0.0:
            contacts.append((r00 * bx + r01 * by + r02 * bz, r10 * bx + r11 * by + r12 * bz, rz))
            depth = max(depth, d)
    if not contacts:
        return False
    # World-frame inverse inertia R diag(1/J) R^T (symmetric).
    a, b, c = cc.inv_ix, cc.inv_iy, cc.inv_iz
    i00 = a * r00 * r00 + b * r01 * r01 + c * r02 * r02
    i01 = a * r00 * r10 + b * r01 * r11 + c * r02 * r12
    i02 = a * r00 * r20 + b * r01 * r21 + c * r02 * r22
    i11 = a * r10 * r10 + b * r11 * r11 + c * r12 * r12
    i12 = a * r10 * r20 + b * r11 * r21 + c * r12 * r22
    i22 = a * r20 * r20 + b * r21 * r21 + c * r22 * r22
    inv = (i00, i01, i02, i11, i12, i22)
    p, q, r = s[10], s[11], s[12]
    state = [s[3], s[4], s[5], r00 * p + r01 * q + r02 * r, r10 * p + r11 * q + r12 * r,
             r20 * p + r21 * q + r22 * r]  # fmt: skip
    _solve_contacts(state, contacts, inv, cc)
    vn, ve, vd, wn, we, wd = state
    # On the ground: some touching point is not moving away from it.
    supported = any(vd + wn * ry - we * rx >= -_SEPARATING for rx, ry, _ in contacts)
    s[3], s[4], s[5] = vn, ve, vd
    s[10] = r00 * wn + r10 * we + r20 * wd
    s[11] = r01 * wn + r11 * we + r21 * wd
    s[12] = r02 * wn + r12 * we + r22 * wd
    s[2] -= depth
    if len(contacts) >= 3 and max(abs(x) for x in state) < _REST_SPEED:
        s[3] = s[4] = s[5] = 0.0
        s[10] = s[11] = s[12] = 0.0
        upright = r22 > 0.0 and abs(r20) < _SETTLE_TILT and abs(r21) < _SETTLE_TILT
        if len(contacts) == 4 and upright:
            # Settled on its four feet: exactly level at its rest height (then `_stays_parked`).
            n = math.hypot(qw, qz)
            s[2] = 0.0
            s[6], s[7], s[8], s[9] = qw / n, 0.0, 0.0, qz / n
    return supported


def _parked(p: State13) -> bool:
    """Standing level on its four feet (centre of mass at its rest height 0), not moving."""
    return (
        p[2] == 0.0
        and p[3] == 0.0 and p[4] == 0.0 and p[5] == 0.0
        and p[10] == 0.0 and p[11] == 0.0 and p[12] == 0.0
        and p[7] == 0.0 and p[8] == 0.0
    )  # fmt: skip


def _stays_parked(s: State13, prev: State13, cc: ContactCoeffs) -> bool:
    """Can the ground stop, within this step, what the step did to a vehicle parked level?

    The impulse that undoes the step's motion is P = -m v and, about the centre of mass,
    L = -J omega (body axes = heading axes: the vehicle is level). The feet supply it with
    normal impulses (sum = m v_down >= 0, i.e. the rotors do not lift it) whose pressure centre
    must lie inside the square of feet, and friction for the horizontal part and the yaw part.
    """
    qw, qz = prev[6], prev[9]
    c = 1.0 - 2.0 * qz * qz
    sn = 2.0 * qw * qz
    vn, ve, vd = s[3], s[4], s[5]
    load = cc.mass * vd  # total normal impulse (N s)
    if load <= 0.0:
        return False
    # Horizontal impulse in heading axes, and the angular impulse about the centre of mass.
    fx = -cc.mass * (c * vn + sn * ve)
    fy = -cc.mass * (-sn * vn + c * ve)
    lx, ly, lz = -cc.ix * s[10], -cc.iy * s[11], -cc.iz * s[12]
    h, d, mu = cc.ground_down_m, cc.half_span_m, cc.friction
    # Normal impulses up at (x, y, h): moments (-lambda y, lambda x); friction (fx, fy) at depth
    # h below the centre adds (-h fy, h fx). Pressure centre = required normal moments / load.
    px = (ly - h * fx) / load
    py = -(lx + h * fy) / load
    if abs(px) > d or abs(py) > d:
        return False
    return math.hypot(fx, fy) <= mu * load and abs(lz) <= mu * load * d


def _solve_contacts(
    st: list[float],
    contacts: list[tuple[float, float, float]],
    inv: tuple[float, float, float, float, float, float],
    cc: ContactCoeffs,
) -> None:
    """Sequential impulses on st = [v_ned, omega_ned] (in place).

    Per point: a normal impulse (up, accumulated >= 0) that stops the point moving into the
    ground, then friction impulses along north and east, each clamped to +-mu times the
    accumulated normal impulse (a box approximation of the friction cone).
    """
    i00, i01, i02, i11, i12, i22 = inv
    im, mu = cc.inv_mass, cc.friction
    acc = [[0.0, 0.0, 0.0] for _ in contacts]
    # Inverse effective masses per point, direction d = down, north, east: 1 / k with
    # k = 1/m + (r x d) . I^-1 (r x d).
    eff = []
    for rx, ry, rz in contacts:
        # r x (0,0,1) = (ry, -rx, 0); r x (1,0,0) = (0, rz, -ry); r x (0,1,0) = (-rz, 0, rx)
        kd = im + i00 * ry * ry - 2.0 * i01 * ry * rx + i11 * rx * rx
        kn = im + i11 * rz * rz - 2.0 * i12 * rz * ry + i22 * ry * ry
        ke = im + i00 * rz * rz - 2.0 * i02 * rz * rx + i22 * rx * rx
        eff.append((1.0 / kd, 1.0 / kn, 1.0 / ke))
    for _ in range(CONTACT_ITERATIONS):
        change = 0.0
        for k, (rx, ry, rz) in enumerate(contacts):
            jacc = acc[k]
            md, mn, me = eff[k]
            for axis in (2, 0, 1):  # normal first, then friction (needs the normal impulse)
                vn, ve, vd, wn, we, wd = st
                # Point velocity v + w x r, component along the axis.
                if axis == 2:
                    u = vd + wn * ry - we * rx
                    new = max(0.0, jacc[2] + u * md)  # push up (-down) until it stops sinking
                elif axis == 0:
                    u = vn + we * rz - wd * ry
                    lim = mu * jacc[2]
                    new = min(lim, max(-lim, jacc[0] + u * mn))
                else:
                    u = ve + wd * rx - wn * rz
                    lim = mu * jacc[2]
                    new = min(lim, max(-lim, jacc[1] + u * me))
                dj = new - jacc[axis]
                if dj == 0.0:
                    continue
                jacc[axis] = new
                change = max(change, abs(dj))
                # Impulse P = -dj along the axis (it opposes the point's motion).
                px = -dj if axis == 0 else 0.0
                py = -dj if axis == 1 else 0.0
                pz = -dj if axis == 2 else 0.0
                tx = ry * pz - rz * py
                ty = rz * px - rx * pz
                tz = rx * py - ry * px
                st[0] = vn + im * px
                st[1] = ve + im * py
                st[2] = vd + im * pz
                st[3] = wn + i00 * tx + i01 * ty + i02 * tz
                st[4] = we + i01 * tx + i11 * ty + i12 * tz
                st[5] = wd + i02 * tx + i12 * ty + i22 * tz
        if change <= _CONTACT_TOL * max(j[2] for j in acc):
            break


def ground_contact(
    state: RigidBodyState, params: PlantParams, prev: RigidBodyState | None = None
) -> tuple[RigidBodyState, bool]:
    """(state with ground contact resolved, whether the ground carries it): `ground_contact_f`
    on arrays, for one step's end `state` of the free rigid body (`prev`: before the step)."""
    s, f = state_to_floats(state)
    p = None if prev is None else state_to_floats(prev)[0]
    landed = ground_contact_f(s, contact_coeffs(params), p)
    return state_from_floats(s, f), landed
