"""Plan a mission's trajectory and check that the vehicle can fly it.

Prints the duration, the number of segments, the solve time and the feasibility report: every
limit (speed, acceleration, tilt, thrust range, body rate) with the trajectory's extreme value
and the time it occurs, checked on a dense grid over the whole trajectory. Limits come from the
mission's vehicle file ([vehicle] table) tightened by the mission's [limits].

Exit status: 0 feasible, 1 infeasible, 2 bad input (malformed mission or vehicle file).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

EPILOG = """examples:
  gcs plan missions/paper.toml
  gcs plan missions/figure8.toml --plot figure8.png
  gcs plan missions/paper.toml --json | python -m json.tool
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EPILOG
    parser.add_argument("mission", type=Path, metavar="MISSION.toml", help="mission file")
    parser.add_argument(
        "--plot", type=Path, metavar="FILE.png", help="draw pos/vel/acc per axis and the 3-D path"
    )
    parser.add_argument(
        "--json", action="store_true", help="print one JSON object instead of the text report"
    )


LABELS = {
    "speed": "max speed",
    "acceleration": "max acceleration",
    "tilt": "max tilt",
    "thrust_max": "max thrust",
    "thrust_min": "min thrust",
    "body_rate": "max body rate",
}


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


def run(args: argparse.Namespace) -> int:
    from gcs.mission import load_mission

    mission = load_mission(args.mission)
    report = mission.feasibility()
    traj = mission.trajectory
    if args.plot is not None:
        _plot(mission, args.plot)
    if args.json:
        out: dict[str, Any] = {
            "mission": mission.name,
            "path": str(mission.path),
            "vehicle": mission.vehicle,
            "kind": mission.kind,
            "duration_s": traj.duration_s,
            "segments": mission.segments,
            "solve_time_s": mission.solve_time_s,
            "rescale_iterations": mission.rescale_iterations,
            "feasible": report.feasible,
            "max_speed_m_s": report.get("speed").value,
            "max_acc_m_s2": report.get("acceleration").value,
            "max_tilt_deg": report.get("tilt").value,
            "max_body_rate_rad_s": report.get("body_rate").value,
            "min_thrust_n": report.get("thrust_min").value,
            "max_thrust_n": report.get("thrust_max").value,
            "samples": report.n_samples,
            "checks": [
                {
                    "name": c.name,
                    "unit": c.unit,
                    "bound": c.bound,
                    "value": _finite_or_none(c.value),
                    "limit": c.limit,
                    "t_s": c.t_s,
                    "ok": c.ok,
                }
                for c in report.checks
            ],
        }
        if args.plot is not None:
            out["plot"] = str(args.plot)
        print(json.dumps(out, allow_nan=False, default=_finite_or_none))
    else:
        print(f"mission     {mission.name}  ({mission.path})")
        print(f"vehicle     {mission.vehicle}  (mass {mission.limits.mass_kg:g} kg)")
        print(
            f"trajectory  {mission.kind}, {mission.segments} segment"
            f"{'s' if mission.segments != 1 else ''}, {traj.duration_s:.3f} s"
        )
        rescaled = (
            f" (time rescaled {mission.rescale_iterations}x)" if mission.rescale_iterations else ""
        )
        print(f"solve time  {mission.solve_time_s * 1e3:.3f} ms{rescaled}")
        print(f"feasibility ({report.n_samples} samples over the whole trajectory):")
        for c in report.checks:
            limit = "-" if c.limit is None else f"{c.limit:.3f}"
            relation = "<=" if c.bound == "max" else ">="
            status = "ok" if c.ok else "VIOLATED"
            print(
                f"  {LABELS.get(c.name, c.name):<17} {c.value:10.3f} {c.unit:<6}"
                f" at t = {c.t_s:8.3f} s"
                f"   limit {relation} {limit:>8}   {status}"
            )
        print(f"feasible    {'yes' if report.feasible else 'NO'}")
        if args.plot is not None:
            print(f"plot        {args.plot}")
    return 0 if report.feasible else 1


def _plot(mission: Any, path: Path) -> None:
    """Position / velocity / acceleration per NED axis, and the 3-D path (up = -down)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from gcs.errors import UserError

    traj = mission.trajectory
    t = np.linspace(traj.t0_s, traj.t0_s + traj.duration_s, 1000)
    b = traj.sample_many(t)
    fig = plt.figure(figsize=(15, 8), layout="constrained")
    grid = fig.add_gridspec(3, 4)
    columns = (
        ("position [m]", b.pos_ned_m),
        ("velocity [m/s]", b.vel_ned_m_s),
        ("acceleration [m/s²]", b.acc_ned_m_s2),
    )
    for col, (label, data) in enumerate(columns):
        for row, axis in enumerate(("north", "east", "down")):
            ax = fig.add_subplot(grid[row, col])
            ax.plot(t, data[:, row])
            ax.set_ylabel(f"{axis} {label}")
            ax.grid(True, alpha=0.3)
            if row == 2:
                ax.set_xlabel("t [s]")
    ax3 = fig.add_subplot(grid[:, 3], projection="3d")
    ax3.plot(b.pos_ned_m[:, 1], b.pos_ned_m[:, 0], -b.pos_ned_m[:, 2])
    ax3.set_xlabel("east [m]")
    ax3.set_ylabel("north [m]")
    ax3.set_zlabel("up [m]")
    ax3.set_title("path")
    fig.suptitle(f"{mission.name}: {mission.kind}, {traj.duration_s:.2f} s")
    try:
        fig.savefig(path, dpi=100)
    except OSError as exc:
        raise UserError(f"{path}: cannot write plot: {exc}") from None
    finally:
        plt.close(fig)
