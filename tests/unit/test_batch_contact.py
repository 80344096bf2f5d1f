"""The array contact solver (`sitl_plant.batch_contact`) against the scalar one
(`sitl_plant.ground_contact.ground_contact_f`), state for state, to the bit.

The states cover every branch of the scalar solver: in flight, parked and held (the exact static
test), parked and pushed off (sliding, pivoting), touching down tilted, pivoting on two feet,
lying on the side or on the back, resting (the snap) and settling level (the hypot
normalisation); with per-vehicle mass, inertia and a centre-of-mass offset (different contact
points per vehicle). Each branch's count is asserted, so the test cannot pass vacuously.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import sitl_plant.ground_contact as contact
import sitl_plant.physics as physics
from sitl_plant.batch_contact import BatchContactCoeffs, ground_contact_many
from sitl_plant.ground_contact import contact_coeffs, ground_contact_f
from sitl_plant.params import load_plant_params


def _quat(rng: np.random.Generator, max_tilt_rad: float) -> list[float]:
    yaw = rng.uniform(-math.pi, math.pi)
    axis_angle = rng.uniform(0.0, 2 * math.pi)
    tilt = rng.uniform(0.0, max_tilt_rad)
    ax, ay = math.cos(axis_angle), math.sin(axis_angle)
    qt = [math.cos(tilt / 2), ax * math.sin(tilt / 2), ay * math.sin(tilt / 2), 0.0]
    qy = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    w = qy[0] * qt[0] - qy[3] * qt[3]
    x = qy[0] * qt[1] - qy[3] * qt[2]
    y = qy[0] * qt[2] + qy[3] * qt[1]
    z = qy[0] * qt[3] + qy[3] * qt[0]
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return [w / n, x / n, y / n, z / n]


def _cases(
    rng: np.random.Generator, n: int, h: float
) -> tuple[list[list[float]], list[list[float]]]:
    """(states after a free step, states before it): a mix of every situation."""
    states, prevs = [], []
    for k in range(n):
        kind = k % 6
        speed = 10.0 ** rng.uniform(-5, 0.3)
        if kind == 0:  # parked level before the step, a small push during it
            yaw = rng.uniform(-math.pi, math.pi)
            prev = [0.0, 0.0, 0.0, 0, 0, 0, math.cos(yaw / 2), 0, 0, math.sin(yaw / 2), 0, 0, 0]
            prev = [float(x) for x in prev]
            s = list(prev)
            s[3:6] = (
                rng.normal(0, 1e-3, 3) * [1, 1, 3] + [0, 0, rng.uniform(-2e-3, 5e-3)]
            ).tolist()
            s[10:13] = rng.normal(0, 10.0 ** rng.uniform(-5, -1), 3).tolist()
            s[2] = s[5] * 1e-3
        else:
            tilt = (0.3, 1.2, 1.75, 3.1, 1e-5)[kind - 1]
            q = _quat(rng, tilt)
            s = [*rng.normal(0, 0.5, 2).tolist(), 0.0, *rng.normal(0, speed, 3).tolist(), *q,
                 *rng.normal(0, speed, 3).tolist()]  # fmt: skip
            # depth: the lowest point just below (or above) the ground
            r = contact.contact_coeffs(PARAMS)
            low = max(_point_down(q, p) for p in r.points)
            s[2] = h - low + rng.uniform(-2e-3, 1e-3)
            prev = list(s)
            prev[2] -= s[5] * 1e-3
        states.append(s)
        prevs.append(prev)
    return states, prevs


def _point_down(q: list[float], p: tuple[float, float, float]) -> float:
    w, x, y, z = q
    return (
        2.0 * (x * z - w * y) * p[0]
        + 2.0 * (y * z + w * x) * p[1]
        + (1 - 2 * (x * x + y * y)) * p[2]
    )


PARAMS = load_plant_params("ardrone")


def _vehicles(n: int) -> list[contact.ContactCoeffs]:
    rng = np.random.default_rng(3)
    out = []
    for _ in range(n):
        p = PARAMS.perturbed(rng.uniform(0.7, 1.3), rng.uniform(0.7, 1.3, 3))
        p = replace(p, ground_friction=rng.uniform(0.3, 1.0))
        cc = contact_coeffs(p)
        dx, dy = rng.normal(0, 0.005, 2)
        pts = tuple((x - dx, y - dy, z) for x, y, z in cc.points)  # a centre-of-mass offset
        out.append(cc._replace(points=pts))
    return out


@pytest.mark.parametrize("with_prev", [True, False])
def test_array_solver_is_the_scalar_solver_to_the_bit(with_prev: bool) -> None:
    n = 600
    ccs = _vehicles(n)
    states, prevs = _cases(np.random.default_rng(11), n, PARAMS.contact_height_m)
    expected, landed = [], []
    counts = {"parked": 0, "settled": 0, "rest": 0, "solver": 0, "free": 0}
    calls = {"solve": 0}
    real_solve = contact._solve_contacts

    def counting(*a: object) -> None:
        calls["solve"] += 1
        real_solve(*a)  # type: ignore[arg-type]

    contact._solve_contacts = counting  # type: ignore[assignment]
    try:
        for s, p, cc in zip(states, prevs, ccs, strict=True):
            e = list(s)
            before = calls["solve"]
            landed.append(ground_contact_f(e, cc, p if with_prev else None))
            expected.append(e)
            solved = calls["solve"] > before
            counts["solver"] += solved
            counts["parked"] += (not solved) and landed[-1]
            counts["free"] += (not solved) and not landed[-1]
            counts["rest"] += solved and e[3:6] == [0.0, 0.0, 0.0] and e[10:13] == [0.0] * 3
            counts["settled"] += solved and e[2] == 0.0 and e[7] == 0.0 and e[8] == 0.0
    finally:
        contact._solve_contacts = real_solve
    assert counts["solver"] > 200 and counts["rest"] > 20 and counts["settled"] > 5, counts
    assert counts["free"] > 10 and (counts["parked"] > 20 or not with_prev), counts
    assert 50 < sum(landed) < n - 50
    s = np.array(states).T.copy()
    prev = np.array(prevs).T.copy() if with_prev else None
    got = ground_contact_many(s, BatchContactCoeffs(ccs), prev, scalar_below=0)
    assert got.tolist() == landed
    want = np.array(expected).T
    bad = np.flatnonzero(np.any(want.view(np.int64) != s.view(np.int64), axis=0))
    assert bad.size == 0, (bad[:5], want[:, bad[:1]].ravel(), s[:, bad[:1]].ravel())


def _falls(n_runs: int, steps: int) -> tuple[list[list[float]], list[list[float]]]:
    """(state after each free step, state before it) of vehicles dropped tilted and spinning,
    some with a constant lopsided rotor thrust: touchdowns, bounces, pivoting, tipping over,
    coming to rest on the side or on the back, settling on four feet."""
    rng = np.random.default_rng(2)
    c = physics.physics_coeffs(PARAMS)
    cc = contact_coeffs(PARAMS)
    lag = physics.motor_lag(c, 1e-3)
    states, prevs = [], []
    for run in range(n_runs):
        q = _quat(rng, (0.2, 1.5, 2.8)[run % 3])
        s = [0.0, 0.0, -0.3, *rng.normal(0, 0.5, 3).tolist(), *q, *rng.normal(0, 3, 3).tolist()]
        f = [0.0] * 4
        hover = PARAMS.hover_thrust_n / 4
        cmd = [0.0] * 4 if run % 2 == 0 else [hover * 0.9, hover * 0.2, hover * 0.9, hover * 0.2]
        for _ in range(steps):
            new, f = physics.rk4_step_f(s, f, cmd, c, lag, 1e-3, 0.0, 0.0, 0.0)
            states.append(list(new))
            prevs.append(list(s))
            ground_contact_f(new, cc, s)
            s = new
    return states, prevs


def test_array_solver_on_falling_vehicles() -> None:
    states, prevs = _falls(6, 1500)
    expected = [list(s) for s in states]
    landed = [
        ground_contact_f(e, contact_coeffs(PARAMS), p) for e, p in zip(expected, prevs, strict=True)
    ]
    on_side = sum(1 for e in expected if e[3:6] == [0.0] * 3 and abs(e[7]) + abs(e[8]) > 0.5)
    settled = sum(1 for e in expected if e[2] == 0.0 and e[7] == 0.0 and e[8] == 0.0)
    assert on_side > 100 and settled > 100 and 1000 < sum(landed) < len(states), (on_side, settled)
    s = np.array(states).T.copy()
    cc = BatchContactCoeffs([contact_coeffs(PARAMS)] * len(states))
    got = ground_contact_many(s, cc, np.array(prevs).T.copy(), scalar_below=0)
    assert got.tolist() == landed
    assert np.array_equal(np.array(expected).T.view(np.int64), s.view(np.int64))


def test_small_batches_take_the_scalar_solver() -> None:
    ccs = _vehicles(40)
    states, prevs = _cases(np.random.default_rng(5), 40, PARAMS.contact_height_m)
    a, b = np.array(states).T.copy(), np.array(states).T.copy()
    p = np.array(prevs).T.copy()
    cc = BatchContactCoeffs(ccs)
    la = ground_contact_many(a, cc, p, scalar_below=1000)
    lb = ground_contact_many(b, cc, p, scalar_below=0)
    assert la.tolist() == lb.tolist() and np.array_equal(a.view(np.int64), b.view(np.int64))
