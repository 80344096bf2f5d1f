"""Controller step per law, including the trajectory sample, on the paper mission; and the
in-process paper sweep (`gcs paper`): its wall time, one run, the paper model's RK4 step and
the tracking it reports against the estimate and the truth.

Each control call samples the reference at the next control time (250 Hz) and steps the law
once on a vehicle state 1 cm/1 cm/s off that reference, as the flight loop does every cycle.
States are built before timing; the law state threads through the calls. Compared with one
pymavlink parse (the unit of MAVLink work), so "2x limit" reads "costs two ATTITUDE parses".
"""

from __future__ import annotations

import json
import subprocess
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.bench_limits import PARSE
from benchmarks.bench_trajectories import paper_trajectory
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
from benchmarks.procs import script

LAWS = ("smc2", "smc4", "pid", "se3", "ff")
STEP_TARGET_US = {"smc2": 15.0, "se3": 15.0, "pid": 15.0}  # issue 18
RATE_HZ = 250.0

PAPER_WALL = "paper.sweep_wall"
PAPER_QUICK_WALL = "paper.quick_sweep_wall"
PAPER_CASE_WALL = "paper.one_run_wall"
PAPER_RK4 = "paper.rk4_step"
TRACKING_CASES = (("smc4", 0.2), ("smc2", 0.2))  # the paper's robustness case, per law


def tracking_row(law: str, perturbation: float, against: str) -> str:
    pert = "nominal" if perturbation == 0.0 else f"{'plus' if perturbation > 0 else 'minus'}"
    pert += f"{abs(perturbation):.0%}".rstrip("%") if perturbation else ""
    return f"paper.{law}_{pert}_rms_pos_err_{against}"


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


def _paper_command(args: list[str], out_dir: Path) -> tuple[float, dict[str, Any]]:
    """Wall time of one whole `gcs paper` command (process start included) and its JSON."""
    t0 = time.perf_counter()
    proc = subprocess.run(
        [*script("gcs"), "paper", "--json", *args],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
        cwd=out_dir,
    )
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:]
        raise Skip(f"`gcs paper {' '.join(args)}` exited {proc.returncode}: {' '.join(tail)}")
    doc: dict[str, Any] = json.loads(proc.stdout)
    return wall, doc


def bench_paper(ctx: Context) -> Mapping[str, Measurement | str]:
    paper = require("gcs.commands.paper", "run_case", "Case", "usable_cores")
    pm = require("sitl_plant.paper_model", "rk4_step_paper_f", "paper_coeffs")
    params = require("sitl_plant.params", "load_plant_params")
    out: dict[str, Measurement | str] = {}
    c = pm.paper_coeffs(params.load_plant_params("ardrone"))
    s, u = (
        [0.1, -0.2, 1.5, 0.3, 0.2, -0.1, 0.05, -0.04, 0.3, 0.2, -0.1, 0.05],
        (5.2, 1e-3, -2e-3, 0.0),
    )
    rk4 = time_calls(lambda: pm.rk4_step_paper_f(s, u, c, 1e-3), repeats=ctx.pick(30, 5))
    out[PAPER_RK4] = Measurement(scale(rk4, 1e6), {"physics_rate_hz": 1000})
    case = paper.Case("smc2", "default", 0.2)
    one = time_once(lambda: paper.run_case(case, "paper", None), repeats=ctx.pick(3, 1))
    out[PAPER_CASE_WALL] = Measurement(one, {"case": "smc2 +20 %", "simulated_s": 11.0})
    cores = paper.usable_cores()
    walls: dict[str, list[float]] = {PAPER_WALL: [], PAPER_QUICK_WALL: []}
    docs: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="flatsmc-bench-paper-") as tmp:
        for _ in range(ctx.pick(3, 1)):
            wall, doc = _paper_command(["--quick"], Path(tmp))
            walls[PAPER_QUICK_WALL].append(wall)
        if not ctx.quick:
            for i in range(3):
                wall, doc = _paper_command(["--out", f"figs{i}"], Path(tmp))
                walls[PAPER_WALL].append(wall)
                docs.append(doc)
    extra = {"jobs": cores, "note": "whole command, process start included"}
    out[PAPER_QUICK_WALL] = Measurement(walls[PAPER_QUICK_WALL], {**extra, "runs": 9})
    if ctx.quick:
        out[PAPER_WALL] = "full mode only (three full sweeps with figures)"
    else:
        figs = len(docs[-1]["figures"])
        out[PAPER_WALL] = Measurement(walls[PAPER_WALL], {**extra, "runs": 18, "figures": figs})
    rows = docs[-1]["cases"] if docs else doc["cases"]
    for law, pert in TRACKING_CASES:
        row = next(
            r for r in rows if (r["law"], r["variant"], r["perturbation"]) == (law, "default", pert)
        )
        for against in ("est", "truth"):
            out[tracking_row(law, pert, against)] = Measurement(
                [row[f"rms_pos_err_{against}_m"]], {"model": row["model"]}
            )
    return out


BENCHES = [
    Bench(
        "control",
        tuple(
            RowSpec(
                step_row(name),
                "us",
                target=Target("<=", STEP_TARGET_US[name]) if name in STEP_TARGET_US else None,
                limit=PARSE,
                description=f"trajectory sample + {name} step (paper mission, 250 Hz)",
            )
            for name in LAWS
        ),
        bench_control,
    ),
    Bench(
        "paper",
        (
            RowSpec(
                PAPER_WALL,
                "s",
                target=Target("<=", 6.0),
                description="`gcs paper --out DIR --json`: 18 runs of 11 s + 5 figures",
            ),
            RowSpec(PAPER_QUICK_WALL, "s", description="`gcs paper --quick --json`: 9 runs"),
            RowSpec(PAPER_CASE_WALL, "s", description="one in-process run (smc2 +20 %, 11 s)"),
            RowSpec(PAPER_RK4, "us", description="one RK4 step of the paper model (eqs. 1-6)"),
            *(
                RowSpec(
                    tracking_row(law, pert, against),
                    "m",
                    description=f"{law} {pert:+.0%}: RMS position error against the "
                    + ("estimate (what the law saw)" if against == "est" else "true state"),
                )
                for law, pert in TRACKING_CASES
                for against in ("est", "truth")
            ),
        ),
        bench_paper,
    ),
]
