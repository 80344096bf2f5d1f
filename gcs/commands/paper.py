"""Reproduce the paper's section V in-process: every law, nominal and +-20 % on M, Ix, Iy.

Flies the paper mission (missions/paper.toml) with each control law on the emulator's truth
model (the controller keeps the nominal values), prints a metrics table and writes figures
like the paper's Figs. 3-6 for smc4, plus a comparison of every law.

example:
  gcs paper --out paper_out            # figures + table, the paper's own model (eqs. 1-6)
  gcs paper --model full --json        # full 6-DoF plant with rotors and drag, JSON only
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gcs.sim import SimResult

PERTURBATIONS = (0.0, 0.2, -0.2)
CONTROL_RATE_HZ = 250.0
PHYSICS_RATE_HZ = 1000.0
HOLD_AFTER_S = 1.0


@dataclass(frozen=True)
class Case:
    """One run of the sweep: a law (with an optional gains variant) and a perturbation."""

    law: str
    variant: str  # "default" or "sgn" (same gains, sign switching)
    perturbation: float


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=None, help="directory for the PNG figures")
    parser.add_argument("--json", action="store_true", help="print one JSON object, no table")
    parser.add_argument(
        "--model",
        choices=("paper", "full"),
        default="paper",
        help="truth model: the paper's eqs. 1-6 (default) or the full 6-DoF plant",
    )
    parser.add_argument("--gains", type=Path, default=None, help="gains TOML overlay")
    parser.add_argument(
        "--quick", action="store_true", help="smc4 and smc2 only, no figures (a smoke run)"
    )


def cases(quick: bool) -> list[Case]:
    """The sweep: every law x every perturbation, plus smc4 with sgn switching."""
    laws = ("smc4", "smc2") if quick else ("smc4", "smc2", "ff", "pid", "se3")
    out = [Case(law, "default", p) for law in laws for p in PERTURBATIONS]
    out += [Case("smc4", "sgn", p) for p in PERTURBATIONS]
    return out


def run_case(
    case: Case, plant_model: str, gains: Path | None, control_rate_hz: float = CONTROL_RATE_HZ
) -> SimResult:
    """Fly one case from rest on the ground at the origin."""
    import numpy as np

    from gcs.laws import make_law
    from gcs.mission import DEFAULT_MISSION, load_mission
    from gcs.sim import run_closed_loop
    from sitl_plant.params import load_plant_params
    from sitl_plant.simulator import Simulator

    mission = load_mission(DEFAULT_MISSION)
    overrides = {"smc4.switching": "sgn"} if case.variant == "sgn" else None
    law = make_law(case.law, mission.vehicle_model, gains, overrides=overrides)
    scale = 1.0 + case.perturbation
    params = load_plant_params(mission.vehicle).perturbed(scale, np.array([scale, scale, 1.0]))
    model: Any = plant_model
    sim = Simulator(params, model=model, physics_rate_hz=PHYSICS_RATE_HZ)
    trajectory = mission.placed(sim.measure().pos_ned_m, sim.t_ns * 1e-9)
    return run_closed_loop(
        law,
        trajectory,
        sim,
        control_rate_hz=control_rate_hz,
        duration_s=trajectory.duration_s + HOLD_AFTER_S,
    )


def metrics_row(case: Case, plant_model: str, result: SimResult) -> dict[str, Any]:
    """One row of the table / JSON."""
    from gcs.mission import DEFAULT_MISSION, load_mission
    from gcs.sim import compute_metrics

    m = compute_metrics(result, load_mission(DEFAULT_MISSION).vehicle_model)
    return {
        "law": case.law,
        "variant": case.variant,
        "perturbation": case.perturbation,
        "model": plant_model,
        **asdict(m),
        "clamped_steps": int(result.clamped.sum()),
    }


def sweep(
    plant_model: str, gains: Path | None, todo: list[Case], progress: bool = True
) -> tuple[list[dict[str, Any]], dict[Case, SimResult]]:
    """Run every case; rows for the table/JSON and the results for the figures."""
    rows: list[dict[str, Any]] = []
    results: dict[Case, SimResult] = {}
    for i, case in enumerate(todo):
        if progress:
            print(
                f"[{i + 1:2d}/{len(todo)}] {case.law} ({case.variant}) "
                f"{case.perturbation:+.0%} on M, Ix, Iy",
                file=sys.stderr,
                flush=True,
            )
        result = run_case(case, plant_model, gains)
        results[case] = result
        rows.append(metrics_row(case, plant_model, result))
    return rows, results


def format_table(rows: list[dict[str, Any]]) -> str:
    """The metrics as a fixed-width text table."""
    head = (
        f"{'law':5s} {'switch':7s} {'pert':>5s} {'rms cm':>9s} {'max cm':>9s} "
        f"{'final cm':>9s} {'effort N':>9s} {'chatter/s':>10s} {'clamps':>6s}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(
            f"{r['law']:5s} {r['variant']:7s} {r['perturbation']:+5.0%} "
            f"{100 * r['rms_pos_err_m']:9.3f} {100 * r['max_pos_err_m']:9.3f} "
            f"{100 * r['final_pos_err_m']:9.3f} {r['effort']:9.3f} {r['chattering']:10.3f} "
            f"{r['clamped_steps']:6d}"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from gcs.errors import UserError

    if args.gains is not None and not args.gains.is_file():
        raise UserError(f"{args.gains}: gains file not found")
    rows, results = sweep(args.model, args.gains, cases(args.quick), progress=True)
    figures: list[str] = []
    if args.out is not None and not args.quick:
        figures = [str(p) for p in write_figures(results, args.out, args.model)]
    if args.json:
        print(json.dumps({"model": args.model, "cases": rows, "figures": figures}))
    else:
        print(f"paper scenario, truth model = {args.model}, control {CONTROL_RATE_HZ:g} Hz")
        print(format_table(rows))
        for f in figures:
            print(f"wrote {f}")
    return 0


def write_figures(results: dict[Case, SimResult], out: Path, plant_model: str) -> list[Path]:
    """Figs. 3-6 of the paper for smc4 (nominal and +-20 % overlaid) and a law comparison."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from gcs.frames import ned_to_paper, paper_euler

    out.mkdir(parents=True, exist_ok=True)
    styles = {0.0: ("C0", "nominal"), 0.2: ("C1", "+20 %"), -0.2: ("C2", "-20 %")}
    smc4 = {p: results[Case("smc4", "default", p)] for p in PERTURBATIONS}
    paths: list[Path] = []

    def paper_pos(a: Any) -> Any:
        return np.array([ned_to_paper(v) for v in a])

    def save(fig: Any, name: str) -> None:
        path = out / name
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)

    # Fig. 3: position vs reference per axis (paper frame).
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    ref = paper_pos(smc4[0.0].ref_pos_ned_m)
    for p, r in smc4.items():
        pos = paper_pos(r.pos_ned_m)
        for k, ax in enumerate(axes):
            ax.plot(r.t_s, pos[:, k], color=styles[p][0], label=f"smc4 {styles[p][1]}")
    for k, (ax, name) in enumerate(zip(axes, "xyz", strict=True)):
        ax.plot(smc4[0.0].t_s, ref[:, k], "k--", label="reference")
        ax.set_ylabel(f"{name} (m)")
        ax.grid(True)
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"Fig. 3: position tracking, smc4 ({plant_model} model), paper frame")
    axes[-1].set_xlabel("t (s)")
    save(fig, "fig3_position.png")

    # Fig. 4: attitude (paper phi, theta, psi).
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for p, r in smc4.items():
        ang = np.array(
            [paper_euler(q, w)[0] for q, w in zip(r.q_ned_frd, r.omega_frd_rad_s, strict=True)]
        )
        for k, ax in enumerate(axes):
            ax.plot(r.t_s, np.degrees(ang[:, k]), color=styles[p][0], label=styles[p][1])
    for ax, name in zip(axes, ("phi", "theta", "psi"), strict=True):
        ax.set_ylabel(f"{name} (deg)")
        ax.grid(True)
    axes[0].legend(fontsize=8)
    axes[0].set_title("Fig. 4: attitude, smc4 (paper's Euler angles)")
    axes[-1].set_xlabel("t (s)")
    save(fig, "fig4_attitude.png")

    # Fig. 5: 3-D path.
    fig = plt.figure(figsize=(8, 7))
    ax3 = fig.add_subplot(projection="3d")
    ax3.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", label="reference")
    for p, r in smc4.items():
        pos = paper_pos(r.pos_ned_m)
        ax3.plot(pos[:, 0], pos[:, 1], pos[:, 2], color=styles[p][0], label=f"smc4 {styles[p][1]}")
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.legend(fontsize=8)
    ax3.set_title("Fig. 5: 3-D tracking, smc4 (paper frame)")
    save(fig, "fig5_path3d.png")

    # Fig. 6: control inputs u1..u4 and sliding surfaces (boundary layer vs sgn, +20 %).
    fig, axes = plt.subplots(4, 2, figsize=(11, 9), sharex=True)
    variants = [("sgn", "sgn", "C3"), ("default", "s/(|s|+tau)", "C0")]  # smooth on top
    for variant, label, color in variants:
        if Case("smc4", variant, 0.2) not in results:
            continue
        r = results[Case("smc4", variant, 0.2)]
        torque_flu = np.array([[t[0], -t[1], -t[2]] for t in r.torque_frd_nm])
        inputs = (r.thrust_n, torque_flu[:, 1], torque_flu[:, 0], torque_flu[:, 2])
        names = ("u1 (N)", "l u2 (N m)", "l u3 (N m)", "l u4 (N m)")
        surf = r.sliding_surface * np.array([1.0, -1.0, -1.0, -1.0])  # back to paper signs
        snames = ("sigma_x", "sigma_y", "sigma_z", "sigma_psi")
        for k in range(4):
            axes[k, 0].plot(r.t_s, inputs[k], color=color, lw=0.7, label=label)
            axes[k, 0].set_ylabel(names[k])
            axes[k, 1].plot(r.t_s, surf[:, k], color=color, lw=0.7, label=label)
            axes[k, 1].set_ylabel(snames[k])
    for a in axes.flat:
        a.grid(True)
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set_title("Fig. 6: smc4 inputs, +20 %")
    axes[0, 1].set_title("sliding surfaces, +20 %")
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("t (s)")
    save(fig, "fig6_inputs_surfaces.png")

    # Comparison: position error norm of every law, per case.
    laws = sorted({c.law for c in results if c.variant == "default"}, key=LAW_ORDER.index)
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.5), sharey=True)
    for ax, p in zip(axes, PERTURBATIONS, strict=True):
        for law in laws:
            r = results[Case(law, "default", p)]
            err = np.linalg.norm(r.pos_err_ned_m, axis=1)
            ax.semilogy(r.t_s, np.maximum(err, 1e-6), label=law)
        ax.set_title(f"position error, {styles[p][1]}")
        ax.set_xlabel("t (s)")
        ax.grid(True, which="both")
    axes[0].set_ylabel("|p - p_ref| (m)")
    axes[0].legend(fontsize=8)
    save(fig, "compare_laws.png")
    return paths


LAW_ORDER = ["smc4", "smc2", "ff", "pid", "se3"]
