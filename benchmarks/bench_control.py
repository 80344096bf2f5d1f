"""Controller step per law, including the trajectory sample, on the paper mission.

Each call samples the reference at the next control time (250 Hz) and steps the law once on a
vehicle state 1 cm/1 cm/s off that reference, as the flight loop does every cycle. States are
built before timing; the law state threads through the calls. Compared with one pymavlink
parse (the unit of MAVLink work), so "2x limit" reads "costs two ATTITUDE parses".
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from benchmarks.bench_limits import PARSE
from benchmarks.bench_trajectories import paper_trajectory
from benchmarks.harness import Bench, Context, Measurement, RowSpec, Target, require

LAWS = ("smc2", "smc4", "pid", "se3", "ff")
RATE_HZ = 250.0


def step_row(law: str) -> str:
    return f"control.step_{law}"


def make_states(traj: Any, n: int, t_start: float) -> list[Any]:
    """`n` vehicle states at 250 Hz from `t_start`, slightly off the reference."""
    from gcs.types import VehicleState

    q = np.array([1.0, 0.0, 0.0, 0.0])
    omega = np.zeros(3)
    states = []
    for k in range(n):
        t = t_start + k / RATE_HZ
        ref = traj.sample(t)
        states.append(
            VehicleState(t, ref.pos_ned_m + 0.01, ref.vel_ned_m_s + 0.01, q, omega.copy())
        )
    return states


def time_law(law: Any, traj: Any, states: list[Any], repeats: int) -> list[float]:
    """Per-step time in us: sample + law.step over the precomputed states, `repeats` times."""
    import time

    samples: list[float] = []
    for rep in range(repeats + 1):  # the first pass is the warm-up
        ls = law.initial_state()
        t0 = time.perf_counter_ns()
        for st in states:
            ls = law.step(ls, st, traj.sample(st.t_s)).law_state
        dt = (time.perf_counter_ns() - t0) * 1e-3 / len(states)
        if rep:
            samples.append(dt)
    return samples


def bench_control(ctx: Context) -> Mapping[str, Measurement | str]:
    laws = require("gcs.laws", "make_law")
    vm = require("gcs.vehicle_model", "load_controller_model")
    model = vm.load_controller_model("ardrone")
    traj, source = paper_trajectory()
    states = make_states(traj, ctx.pick(2500, 500), float(traj.t0_s))  # 10 s / 2 s of flight
    out: dict[str, Measurement | str] = {}
    for name in LAWS:
        try:
            law = laws.make_law(name, model)
        except Exception as exc:  # a law not there yet: that row only is skipped
            out[step_row(name)] = f"make_law({name!r}) failed: {type(exc).__name__}: {exc}"
            continue
        samples = time_law(law, traj, states, ctx.pick(10, 3))
        out[step_row(name)] = Measurement(
            samples, {"trajectory": source, "steps_per_repeat": len(states)}
        )
    return out


BENCHES = [
    Bench(
        "control",
        tuple(
            RowSpec(
                step_row(name),
                "us",
                target=Target("<=", 20.0) if name == "smc2" else None,
                limit=PARSE,
                description=f"trajectory sample + {name} step (paper mission, 250 Hz)",
            )
            for name in LAWS
        ),
        bench_control,
    ),
]
