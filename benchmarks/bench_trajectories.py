"""Trajectory costs: sampling the paper's 8th-order Bezier, and minimum-snap solves vs N.

The min-snap rows solve through N random waypoints (fixed seed, 1 s per segment, rest at both
ends, yaw included) with `trajectories.min_snap.min_snap`; the growth row is the 2,000-waypoint
median over the 1,000-waypoint median (2.0 is linear; issue 2 allows about 2.5).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from benchmarks.harness import (
    Bench,
    Context,
    Measurement,
    RowSpec,
    Skip,
    Target,
    require,
    scale,
    time_calls,
    time_once,
)

SAMPLE = "trajectory.bezier_sample"
SAMPLE_EXACT = "trajectory.bezier_sample_exact"
SAMPLE_PLACED = "trajectory.placed_sample"
SAMPLE_MANY = "trajectory.bezier_sample_many_1000"
SIZES = (10, 100, 1000, 2000)
GROWTH = "trajectory.minsnap_growth_2000_over_1000"


def minsnap_row(n: int) -> str:
    return f"trajectory.minsnap_solve_{n}"


def paper_trajectory() -> tuple[Any, str]:
    """The paper mission's trajectory from `gcs.mission`, or the same kind of curve built with
    `trajectories.bezier` when the mission loader is not there yet (said in the row)."""
    try:
        mission = require("gcs.mission", "load_mission", "DEFAULT_MISSION")
        return mission.load_mission(mission.DEFAULT_MISSION).trajectory, "paper mission"
    except Skip:
        pass
    bezier = require("trajectories.bezier", "Bezier", "BezierTrajectory")
    z3 = np.zeros(3)
    free = [[0.5, 2.0, -1.5], [1.0, 4.0, -2.0], [1.5, 6.0, -1.5]]  # order 8: 3 + 3 + 3 points
    curve = bezier.Bezier.from_boundary_conditions(
        [z3, z3, z3], [np.array([2.0, 8.0, 0.0]), z3, z3], free, 10.0
    )
    return bezier.BezierTrajectory(curve), "order-8 Bezier, 10 s (gcs.mission not available)"


def placed_trajectory() -> Any:
    """The paper mission as flown (`Mission.placed`: translated and re-timed, a `Shifted`), as
    `gcs paper` and the in-process runs sample it; None without the mission loader."""
    try:
        mission = require("gcs.mission", "load_mission", "DEFAULT_MISSION")
    except Skip:
        return None
    return mission.load_mission(mission.DEFAULT_MISSION).placed([0.0, 0.0, 0.0], 0.0)


def bench_sample(ctx: Context) -> Mapping[str, Measurement | str]:
    traj, source = paper_trajectory()
    duration = float(traj.duration_s)
    times = np.linspace(traj.t0_s, traj.t0_s + duration, 997)
    i = 0

    def one() -> object:
        nonlocal i
        i = (i + 1) % 997
        return traj.sample(float(times[i]))

    batch = np.linspace(traj.t0_s, traj.t0_s + duration, 1000)
    repeats = ctx.pick(30, 5)
    out: dict[str, Measurement | str] = {}
    exact = getattr(traj, "sample_exact", None)
    placed = placed_trajectory()
    for row, fn in ((SAMPLE_EXACT, exact), (SAMPLE_PLACED, placed.sample if placed else None)):
        if fn is None:
            out[row] = "no such single-point path in this build"
            continue

        def call(fn: Any = fn) -> object:
            nonlocal i
            i = (i + 1) % 997
            return fn(float(times[i]))

        out[row] = Measurement(scale(time_calls(call, repeats=repeats), 1e6), {"source": source})
    return {
        **out,
        SAMPLE: Measurement(scale(time_calls(one, repeats=repeats), 1e6), {"source": source}),
        SAMPLE_MANY: Measurement(
            scale(time_calls(lambda: traj.sample_many(batch), repeats=repeats), 1e3),
            {"source": source, "samples_per_call": 1000},
        ),
    }


def bench_minsnap(ctx: Context) -> Mapping[str, Measurement | str]:
    ms = require("trajectories.min_snap", "min_snap")
    rng = np.random.default_rng(7)
    out: dict[str, Measurement | str] = {}
    medians: dict[int, float] = {}
    for n in SIZES:
        wp = np.cumsum(rng.uniform(-2.0, 2.0, size=(n, 3)), axis=0)
        durations = np.ones(n - 1)
        yaw = np.cumsum(rng.uniform(-0.3, 0.3, size=n))
        repeats = ctx.pick(15 if n >= 1000 else 30, 3)

        def solve(wp: Any = wp, durations: Any = durations, yaw: Any = yaw) -> object:
            return ms.min_snap(wp, durations, yaw_rad=yaw)

        if n <= 100:
            samples = time_calls(solve, repeats=repeats, min_repeat_s=0.01)
        else:
            samples = time_once(solve, repeats=repeats)
        ms_samples = scale(samples, 1e3)
        medians[n] = float(np.median(ms_samples))
        out[minsnap_row(n)] = Measurement(ms_samples, {"waypoints": n, "segments": n - 1})
    # Growth: ratio of medians; its spread from pairing the repeats of both sizes.
    a = np.asarray(out_samples(out, 2000))
    b = np.asarray(out_samples(out, 1000))
    k = min(a.size, b.size)
    ratios = a[:k] / b[:k] if k else np.array([medians[2000] / medians[1000]])
    out[GROWTH] = Measurement(
        list(ratios), {"median_ratio_of_medians": round(medians[2000] / medians[1000], 3)}
    )
    return out


def out_samples(out: Mapping[str, Measurement | str], n: int) -> list[float]:
    got = out[minsnap_row(n)]
    assert isinstance(got, Measurement)
    return sorted(float(x) for x in got.samples)


BENCHES = [
    Bench(
        "trajectory.bezier",
        (
            RowSpec(SAMPLE, "us", description="one flat-output sample (pos..snap, yaw) at time t"),
            RowSpec(
                SAMPLE_EXACT,
                "us",
                description="the same, bit-identical to sample_many (sample_exact, Horner)",
            ),
            RowSpec(
                SAMPLE_PLACED,
                "us",
                description="one sample of the placed mission (Shifted, as gcs paper flies it)",
            ),
            RowSpec(SAMPLE_MANY, "ms", description="sample_many of 1,000 times"),
        ),
        bench_sample,
    ),
    Bench(
        "trajectory.minsnap",
        (
            *(
                RowSpec(
                    minsnap_row(n),
                    "ms",
                    target=Target("<", 50.0) if n == 1000 else None,
                    description=f"minimum-snap solve through {n} waypoints (3-D + yaw)",
                )
                for n in SIZES
            ),
            RowSpec(
                GROWTH,
                "x",
                target=Target("<=", 2.5),
                description="solve time at 2,000 over 1,000 waypoints (2 = linear)",
            ),
        ),
        bench_minsnap,
    ),
]
