"""Vehicle physics: one `Simulator` step, real-time factor at 1 kHz, batched vehicle-steps/s.

The vehicle is the AR.Drone (vehicles/ardrone.toml), hovering at 2 m under an attitude + thrust
setpoint, so each step runs the full model: attitude and rate loops, mixer, motor lag, RK4
rigid body, ground check. Batched simulation is measured only if `sitl_plant.batch` exists
(1,000 vehicles hovering at 2 m under held hover thrust and zero torque: no inner loops).
"""

from __future__ import annotations

import time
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
)

STEP = "physics.simulator_step"
RTF = "physics.realtime_factor_1khz"
BATCH = "physics.batched_vehicle_steps_per_s_1000"


def hovering_simulator() -> tuple[Any, float]:
    """A Simulator hovering at 2 m with a held hover attitude setpoint; and its dt (s)."""
    sim_mod = require("sitl_plant.simulator", "Simulator")
    params_mod = require("sitl_plant.params", "load_plant_params")
    physics = require("sitl_plant.physics", "RigidBodyState")
    params = params_mod.load_plant_params("ardrone")
    state = physics.RigidBodyState.hovering(params, np.array([0.0, 0.0, -2.0]))
    sim = sim_mod.Simulator(params, physics_rate_hz=1000.0, initial_state=state)
    hover_n = float(params.mass_kg) * float(params.gravity_m_s2)
    sim.command_attitude(np.array([1.0, 0.0, 0.0, 0.0]), hover_n, np.zeros(3))
    return sim, sim.dt_ns * 1e-9


def bench_physics(ctx: Context) -> Mapping[str, Measurement | str]:
    sim, dt_s = hovering_simulator()
    dt_ns = int(sim.dt_ns)
    out: dict[str, Measurement | str] = {}
    out[STEP] = Measurement(
        scale(time_calls(lambda: sim.advance(dt_ns), repeats=ctx.pick(30, 5)), 1e6),
        {"physics_rate_hz": round(1.0 / dt_s)},
    )
    flight_s = ctx.pickf(10.0, 2.0)
    rtf: list[float] = []
    for _ in range(ctx.pick(5, 1)):
        sim, _ = hovering_simulator()
        t0 = time.perf_counter()
        sim.advance(int(flight_s * 1e9))
        rtf.append(flight_s / (time.perf_counter() - t0))
    out[RTF] = Measurement(rtf, {"flight_s_per_repeat": flight_s})
    out[BATCH] = bench_batch(ctx)
    return out


def bench_batch(ctx: Context) -> Measurement | str:
    try:
        batch = require("sitl_plant.batch")
    except Skip as exc:
        return f"no batched simulation ({exc})"
    make = getattr(batch, "BatchSimulator", None) or getattr(batch, "BatchedSimulator", None)
    if make is None:
        return "sitl_plant.batch has no BatchSimulator"
    params = require("sitl_plant.params", "load_plant_params").load_plant_params("ardrone")
    n = 1000
    physics = require("sitl_plant.physics", "RigidBodyState")
    hover = physics.RigidBodyState.hovering(params, np.array([0.0, 0.0, -2.0]))
    state_cls = getattr(batch, "BatchState", None)
    if state_cls is not None and hasattr(make, "command_torque"):
        sim = make(params, n, initial_state=state_cls.from_states([hover] * n))
        sim.command_torque(np.full(n, float(params.mass_kg) * float(params.gravity_m_s2)), 0.0)
        how = "hovering at 2 m, held hover thrust, zero torque"
    else:
        sim = make(params, n)
        how = "default initial state and command"
    steps = ctx.pick(1000, 100)
    rates: list[float] = []
    for _ in range(ctx.pick(5, 1)):
        t0 = time.perf_counter()
        sim.advance(steps * int(sim.dt_ns))
        rates.append(n * steps / (time.perf_counter() - t0))
    return Measurement(rates, {"vehicles": n, "steps_per_repeat": steps, "scenario": how})


BENCHES = [
    Bench(
        "physics",
        (
            RowSpec(STEP, "us", description="one 1 kHz Simulator step (inner loops + RK4)"),
            RowSpec(
                RTF,
                "x",
                target=Target(">=", 100.0),
                description="simulated s per wall s, one vehicle at 1 kHz",
            ),
            RowSpec(BATCH, "steps/s", description="vehicle-steps per second, 1,000 vehicles"),
        ),
        bench_physics,
    ),
]
