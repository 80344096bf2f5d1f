"""The K worst flights of each law, re-flown one by one with full logging.

"Worst" = largest RMS true error (a diverged flight first). Each is flown again on the
one-by-one path (`gcs.sweep.single`, today's `gcs.sim`) with a law wrapper that keeps every
step, and written as an MCAP flight log (`worst/<law>_sample<i>.mcap`) with the controller
steps, poses, reference and planned path, plus the vehicle, mission and gains (the merged
gains, the sample's gains terms included) as metadata: `gcs replay LOG --verify` re-runs the
law on it bit for bit, Foxglove opens it. A figure shows their trajectories against the plan.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gcs.sweep.scenario import CampaignConfig, FlightSetup, build_setup, mission_of
from gcs.sweep.single import SingleFlight, fly_single
from gcs.sweep.space import Sample

Row = dict[str, Any]


def worst_rows(rows: Sequence[Row], law: str, k: int) -> list[Row]:
    """The law's k worst flights, worst first (non-finite errors count as worst)."""
    mine = [r for r in rows if r["law"] == law]

    def badness(r: Row) -> float:
        v = float(r["err_truth_rms_m"])
        return math.inf if not math.isfinite(v) else v

    return sorted(mine, key=lambda r: (-badness(r), r["sample"]))[:k]


def toml_text(tables: dict[str, Any], prefix: str = "") -> str:
    """A TOML document for nested tables of numbers, strings, booleans and lists of numbers."""
    lines: list[str] = []
    subs: list[tuple[str, dict[str, Any]]] = []
    for key, value in tables.items():
        if isinstance(value, dict):
            subs.append((key, value))
        else:
            lines.append(f"{key} = {_toml_value(value)}")
    out = ""
    if lines:
        out += (f"[{prefix}]\n" if prefix else "") + "\n".join(lines) + "\n\n"
    for key, sub in subs:
        out += toml_text(sub, f"{prefix}.{key}" if prefix else key)
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def write_log(cfg: CampaignConfig, flight: SingleFlight, path: Path) -> Path:
    """The flight as an MCAP log that `gcs replay --verify` reproduces."""
    from flightdefs.paths import resolve_vehicle_path
    from gcs.flightlog import ControllerStepRecord, FlightLogWriter, toml_metadata
    from gcs.laws.gains import load_gains

    setup = flight.setup
    mission = mission_of(cfg)
    gains = load_gains(cfg.gains_file, setup.gains_overrides or None)
    assert flight.steps is not None
    with FlightLogWriter(path) as log:
        log.metadata("mission", toml_metadata(mission.path))
        log.metadata("vehicle", toml_metadata(resolve_vehicle_path(mission.vehicle)))
        log.metadata("law", {"name": setup.law_name})
        log.metadata("gains", {"path": "<sweep: merged gains>", "toml": toml_text(gains.tables)})
        log.metadata(
            "sweep_sample",
            {
                "index": str(setup.sample.index),
                "seed": str(setup.sample.seed),
                "plant": cfg.plant,
                **{k: repr(v) for k, v in setup.sample.values.items()},
            },
        )
        t_ns0 = round(flight.steps[0][0].t_s * 1e9)
        plan_t = np.linspace(0.0, setup.trajectory.duration_s, 200)
        log.planned_path(t_ns0, setup.trajectory.sample_many(plan_t).pos_ned_m)
        log.phase(t_ns0, "track")
        for state, ref, out in flight.steps:
            t_ns = round(state.t_s * 1e9)
            log.controller_step(
                t_ns,
                ControllerStepRecord(
                    t_vehicle_s=state.t_s,
                    law=setup.law_name,
                    phase="track",
                    state=state,
                    reference=ref,
                    raw_setpoint=out.raw_setpoint,
                    setpoint=out.setpoint,
                    diagnostics=out.diagnostics,
                    deadline_lateness_s=0.0,
                    compute_time_s=0.0,
                ),
            )
            log.vehicle_pose(t_ns, state.pos_ned_m, state.q_ned_frd)
            log.reference_point(t_ns, ref.pos_ned_m)
    return path


def write_worst(
    rows: Sequence[Row], cfg: CampaignConfig, samples: Sequence[Sample], k: int, out: Path
) -> list[Path]:
    """Re-fly and log each law's k worst flights; a figure of their trajectories."""
    by_index = {s.index: s for s in samples}
    folder = out / "worst"
    folder.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    flights: dict[str, list[SingleFlight]] = {}
    for law in cfg.laws:
        for r in worst_rows(rows, law, k):
            setup: FlightSetup = build_setup(cfg, law, by_index[int(r["sample"])])
            flight = fly_single(cfg, setup, record=True)
            flights.setdefault(law, []).append(flight)
            paths.append(write_log(cfg, flight, folder / f"{law}_sample{setup.sample.index}.mcap"))
    if flights:
        paths.append(_figure(flights, folder / "worst_trajectories.png"))
    return paths


def _figure(flights: dict[str, list[SingleFlight]], path: Path) -> Path:
    from gcs.sweep.figures import _plt, _save

    plt = _plt()
    laws = list(flights)
    fig, axes = plt.subplots(2, len(laws), figsize=(4.2 * len(laws), 7.5), squeeze=False)
    for j, law in enumerate(laws):
        top, bottom = axes[0, j], axes[1, j]
        for f in flights[law]:
            r = f.result
            label = f"sample {f.setup.sample.index}"
            top.plot(f.truth_pos_ned_m[:, 1], f.truth_pos_ned_m[:, 0], lw=0.9, label=label)
            err = np.linalg.norm(f.truth_pos_ned_m - r.ref_pos_ned_m, axis=1)
            bottom.semilogy(r.t_s, np.maximum(err, 1e-5) * 100.0, lw=0.9, label=label)
        ref = flights[law][0].result.ref_pos_ned_m
        top.plot(ref[:, 1], ref[:, 0], "k--", lw=1.0, label="plan")
        top.set_title(f"{law}: worst flights")
        top.set_xlabel("east (m)")
        top.set_ylabel("north (m)")
        top.axis("equal")
        top.legend(fontsize=7)
        bottom.set_xlabel("t (s)")
        bottom.set_ylabel("true error (cm)")
        bottom.grid(True, which="both", alpha=0.3)
    return _save(plt, fig, path)
