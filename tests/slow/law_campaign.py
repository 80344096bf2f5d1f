"""A paired robustness and smoothness campaign over `gcs.sim` (issues 12 item 8 and 17).

Every law variant flies the SAME samples: mass and inertia (all three axes) scaled by factors
drawn by a Latin hypercube in [1 - spread, 1 + spread] (seeded), sensor noise on at the
emulator's default levels (`sitl_plant.endpoint.DEFAULT_NOISE`) with one noise seed per sample,
the controller on the nominal model ("hover nominal": the thrust map believes the nominal mass).
The full 6-DoF plant, 250 Hz control, 1 kHz physics; the trajectory plus 1 s of hold. A mission
with `takeoff_altitude_m = 0` starts on the ground at rest (the hardened ground contact); one
with a takeoff altitude starts hovering there, rotors at the true vehicle's hover thrust.

Per flight: RMS / max error of the TRUE position (completed = never 1 m off, as `gcs fly`'s
abort), and the setpoint smoothness of `gcs.smoothness` (thrust normalised by F_max, i.e. PX4's
normalised thrust for a vehicle hovering at 0.5).

    python tests/slow/law_campaign.py --n 60 --seed 7 --jobs 2 [--variants a,b] [--json]

prints the table of docs/theory.md Part III section 8 (the variants are in `VARIANTS`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
MISSIONS = {
    "paper": ROOT / "missions" / "paper.toml",
    "aggressive": ROOT / "missions" / "aggressive.toml",
}
E7561B0 = ROOT / "tests" / "data" / "gains_e7561b0.toml"
CONTROL_RATE_HZ = 250.0
HOLD_AFTER_S = 1.0
ABORT_M = 1.0


@dataclass(frozen=True)
class Variant:
    """A law with a gains overlay and single-key overrides (dotted keys)."""

    name: str
    law: str
    overrides: tuple[tuple[str, Any], ...] = ()
    gains_file: Path | None = None


@dataclass(frozen=True)
class Sample:
    index: int
    mass_scale: float
    inertia_scale: float
    seed: int


@dataclass(frozen=True)
class FlightRow:
    variant: str
    mission: str
    index: int
    mass_scale: float
    inertia_scale: float
    completed: bool
    rms_truth_m: float
    max_truth_m: float
    thrust_tv_per_s: float
    attitude_tv_rad_per_s: float
    high_freq_share: float


def _v(name: str, law: str, gains: Path | None = None, **overrides: Any) -> Variant:
    return Variant(name, law, tuple((k.replace("__", "."), v) for k, v in overrides.items()), gains)


NO_FILTER = {"smc2__xy__surface_filter_hz": 0.0, "smc2__z__surface_filter_hz": 0.0}
VARIANTS: dict[str, Variant] = {
    v.name: v
    for v in (
        # the bundled defaults (the equal-bandwidth rule; smc2 with its default options)
        _v("smc2", "smc2"),
        _v("pid", "pid"),
        _v("se3", "se3"),
        _v("smc4", "smc4"),
        # smc2's anti-chattering candidates, each from the default by one change
        _v("smc2/no-filter", "smc2", **NO_FILTER),
        _v("smc2/gravity=command", "smc2", smc2__gravity_term="command"),
        _v("smc2/adaptive", "smc2", smc2__boundary="adaptive"),
        _v("smc2/adaptive+no-filter", "smc2", smc2__boundary="adaptive", **NO_FILTER),
        _v("smc2/super-twisting", "smc2", smc2__switching="super_twisting"),
        _v("smc2/super-twisting+no-filter", "smc2", smc2__switching="super_twisting", **NO_FILTER),
        _v("smc4/super-twisting", "smc4", smc4__switching="super_twisting"),
        # the defaults of e7561b0 (before the rule): the "today"
        _v("smc2@e7561b0", "smc2", E7561B0),
        _v("se3@e7561b0", "se3", E7561B0),
        _v("pid@e7561b0", "pid", E7561B0),
    )
}


def samples(n: int, seed: int, spread: float = 0.3) -> list[Sample]:
    """n Latin-hypercube samples of (mass, inertia) scale in [1 - spread, 1 + spread] and a
    noise seed each; a function of (n, seed, spread) only."""
    rng = np.random.default_rng(seed)
    cols = []
    for _ in range(2):
        u = (rng.permutation(n) + rng.random(n)) / n
        cols.append(1.0 - spread + 2.0 * spread * u)
    seeds = rng.integers(0, 2**31 - 1, n)
    return [Sample(i, float(cols[0][i]), float(cols[1][i]), int(seeds[i])) for i in range(n)]


def fly(variant: Variant, mission_name: str, sample: Sample) -> FlightRow:
    """One flight of the campaign (see the module docstring)."""
    from gcs.laws import make_law
    from gcs.mission import load_mission
    from gcs.sim import run_closed_loop
    from gcs.smoothness import smoothness
    from sitl_plant.endpoint import DEFAULT_NOISE
    from sitl_plant.params import load_plant_params
    from sitl_plant.physics import RigidBodyState
    from sitl_plant.simulator import Simulator

    mission = load_mission(MISSIONS[mission_name])
    model = mission.vehicle_model
    law = make_law(variant.law, model, variant.gains_file, overrides=dict(variant.overrides))
    k_i = sample.inertia_scale
    params = load_plant_params(mission.vehicle).perturbed(sample.mass_scale, np.array([k_i] * 3))
    alt = mission.takeoff_altitude_m
    start = np.array([0.0, 0.0, -alt])
    initial = RigidBodyState.hovering(params, start, mission.yaw_rad or 0.0) if alt > 0 else None
    sim = Simulator(params, initial_state=initial, noise=DEFAULT_NOISE, seed=sample.seed)
    trajectory = mission.placed(start, sim.t_ns * 1e-9)
    result = run_closed_loop(
        law,
        trajectory,
        sim,
        control_rate_hz=CONTROL_RATE_HZ,
        duration_s=trajectory.duration_s + HOLD_AFTER_S,
    )
    assert result.pos_err_truth_ned_m is not None
    err = np.linalg.norm(result.pos_err_truth_ned_m, axis=1)
    q_sp = None if result.output_kind == "torque" else result.q_sp_ned_frd
    sm = smoothness(result.t_s, result.thrust_n / model.max_collective_thrust_n, q_sp)
    return FlightRow(
        variant.name,
        mission_name,
        sample.index,
        sample.mass_scale,
        sample.inertia_scale,
        bool(np.max(err) < ABORT_M),
        float(np.sqrt(np.mean(err**2))),
        float(np.max(err)),
        sm.thrust_tv_per_s,
        sm.attitude_tv_rad_per_s,
        sm.high_freq_share,
    )


def _fly_args(args: tuple[Variant, str, Sample]) -> FlightRow:
    return fly(*args)


def campaign(
    variants: Sequence[Variant], missions: Sequence[str], todo: Sequence[Sample], jobs: int = 1
) -> list[FlightRow]:
    """Every variant on every mission on every sample (rows in that order)."""
    tasks = [(v, m, s) for m in missions for v in variants for s in todo]
    if jobs <= 1:
        return [fly(*t) for t in tasks]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(_fly_args, tasks, chunksize=4))


def summarize(rows: Iterable[FlightRow]) -> list[dict[str, Any]]:
    """Per (mission, variant): completion, median / p95 / max RMS truth error, and the medians
    of the three smoothness figures."""
    groups: dict[tuple[str, str], list[FlightRow]] = {}
    for r in rows:
        groups.setdefault((r.mission, r.variant), []).append(r)
    out = []
    for (mission, variant), rs in groups.items():
        rms = np.array([r.rms_truth_m for r in rs])
        out.append(
            {
                "mission": mission,
                "variant": variant,
                "flights": len(rs),
                "completed": float(np.mean([r.completed for r in rs])),
                "rms_median_m": float(np.median(rms)),
                "rms_p95_m": float(np.percentile(rms, 95)),
                "rms_max_m": float(np.max(rms)),
                "thrust_tv_per_s": float(np.median([r.thrust_tv_per_s for r in rs])),
                "attitude_tv_rad_per_s": float(np.median([r.attitude_tv_rad_per_s for r in rs])),
                "high_freq_share": float(np.median([r.high_freq_share for r in rs])),
            }
        )
    return out


def format_table(summary: list[dict[str, Any]]) -> str:
    head = (
        "| mission | variant | completed | RMS median cm | RMS p95 cm | RMS max cm "
        "| thrust TV /s | attitude TV rad/s | share > 10 Hz |"
    )
    lines = [head, "|" + "---|" * 10]
    for s in summary:
        att = s["attitude_tv_rad_per_s"]
        lines.append(
            f"| {s['mission']} | {s['variant']} | {100 * s['completed']:.0f} % "
            f"| {100 * s['rms_median_m']:.2f} | {100 * s['rms_p95_m']:.2f} "
            f"| {100 * s['rms_max_m']:.2f} | {s['thrust_tv_per_s']:.3f} "
            f"| {'-' if math.isnan(att) else f'{att:.3f}'} | {s['high_freq_share']:.3f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=60)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--variants", default=",".join(VARIANTS))
    parser.add_argument("--missions", default=",".join(MISSIONS))
    parser.add_argument("--json", type=Path, default=None, help="write every row here")
    args = parser.parse_args(argv)
    variants = [VARIANTS[v] for v in args.variants.split(",")]
    missions = args.missions.split(",")
    rows = campaign(variants, missions, samples(args.n, args.seed), args.jobs)
    summary = summarize(rows)
    if args.json is not None:
        args.json.write_text(json.dumps({"rows": [asdict(r) for r in rows], "summary": summary}))
    print(format_table(summary))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
