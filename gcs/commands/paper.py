"""Reproduce the paper's section V in-process: every law, nominal and +-20 % on M, Ix, Iy.

Flies the paper mission (missions/paper.toml) with each control law on the emulator's truth
model (the controller keeps the nominal values), prints a metrics table and writes figures
like the paper's Figs. 3-6 for smc4, plus a comparison of every law.

The runs are independent and deterministic, so they go to a pool of worker processes (one
per usable core by default, `--jobs`); each figure is drawn in the main process as soon as the
runs it shows are done, while the workers fly the rest. The table and JSON are the same as a
serial run's, to the bit (rows in the sweep's order, whatever order the runs finish in).

Every row has the setpoint-smoothness figures of `gcs.smoothness` (thrust and attitude total
variation per second, the share above 10 Hz); `--noise` flies with the emulator's default sensor
noise, where the chattering of issue 17 shows; `--variant` adds rows of smc2/smc4 variants.

example:
  gcs paper --out paper_out            # figures + table, the paper's own model (eqs. 1-6)
  gcs paper --model full --json        # full 6-DoF plant with rotors and drag, JSON only
  gcs paper --quick --jobs 1           # smc4 and smc2 only, serially, no figures
  gcs paper --model full --noise --variant no_filter --variant super_twisting
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gcs.sim import SimResult
    from gcs.vehicle_model import ControllerModel

PERTURBATIONS = (0.0, 0.2, -0.2)
CONTROL_RATE_HZ = 250.0
PHYSICS_RATE_HZ = 1000.0
HOLD_AFTER_S = 1.0


@dataclass(frozen=True)
class Case:
    """One run of the sweep: a law (with an optional gains variant) and a perturbation."""

    law: str
    variant: str  # a key of VARIANTS: "default", or the same gains with one option changed
    perturbation: float


VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},
    "sgn": {"smc4.switching": "sgn"},
    "super_twisting": {"smc4.switching": "super_twisting", "smc2.switching": "super_twisting"},
    "no_filter": {"smc2.xy.surface_filter_hz": 0.0, "smc2.z.surface_filter_hz": 0.0},
}
"""Gains overrides of each variant (docs/theory.md Part III sections 4.1, 7)."""
OPTIONAL_VARIANTS = {"super_twisting": ("smc4", "smc2"), "no_filter": ("smc2",)}
"""The variants `--variant` adds, and the laws they have rows for."""
NOISE_SEED = 7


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
    parser.add_argument(
        "--noise",
        action="store_true",
        help="sensor noise on (the emulator's default levels, seeded): smoothness under noise",
    )
    parser.add_argument(
        "--variant",
        action="append",
        choices=sorted(OPTIONAL_VARIANTS),
        default=[],
        help="also fly this variant (super_twisting: smc4 and smc2; no_filter: smc2); repeatable",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=None,
        metavar="N",
        help="worker processes for the runs (default: one per usable core; 1 = in-process)",
    )


def cases(quick: bool, variants: tuple[str, ...] = ()) -> list[Case]:
    """The sweep: every law x every perturbation, plus smc4 with sgn switching, plus the rows
    of the optional `variants` (OPTIONAL_VARIANTS)."""
    laws = ("smc4", "smc2") if quick else ("smc4", "smc2", "ff", "pid", "se3")
    out = [Case(law, "default", p) for law in laws for p in PERTURBATIONS]
    out += [Case("smc4", "sgn", p) for p in PERTURBATIONS]
    for v in variants:
        out += [Case(law, v, p) for law in OPTIONAL_VARIANTS[v] for p in PERTURBATIONS]
    return out


def usable_cores() -> int:
    """Cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def run_case(
    case: Case,
    plant_model: str,
    gains: Path | None,
    control_rate_hz: float = CONTROL_RATE_HZ,
    noise: bool = False,
) -> SimResult:
    """Fly one case from rest on the ground at the origin (with `noise`: the emulator's
    default sensor noise, seed NOISE_SEED)."""
    import numpy as np

    from gcs.laws import make_law
    from gcs.mission import DEFAULT_MISSION, load_mission
    from gcs.sim import run_closed_loop
    from sitl_plant.endpoint import DEFAULT_NOISE
    from sitl_plant.params import load_plant_params
    from sitl_plant.simulator import Simulator

    mission = load_mission(DEFAULT_MISSION)
    overrides = VARIANTS[case.variant] or None
    law = make_law(case.law, mission.vehicle_model, gains, overrides=overrides)
    scale = 1.0 + case.perturbation
    params = load_plant_params(mission.vehicle).perturbed(scale, np.array([scale, scale, 1.0]))
    model: Any = plant_model
    sim = Simulator(
        params,
        model=model,
        physics_rate_hz=PHYSICS_RATE_HZ,
        noise=DEFAULT_NOISE if noise else None,
        seed=NOISE_SEED,
    )
    # placed where the vehicle truly is (a noisy first measurement would put the reference,
    # and its landing, below the ground); without noise the two are the same
    trajectory = mission.placed(sim.truth.pos_ned_m, sim.t_ns * 1e-9)
    return run_closed_loop(
        law,
        trajectory,
        sim,
        control_rate_hz=control_rate_hz,
        duration_s=trajectory.duration_s + HOLD_AFTER_S,
    )


@cache
def _nominal_model() -> ControllerModel:
    from gcs.mission import DEFAULT_MISSION, load_mission

    return load_mission(DEFAULT_MISSION).vehicle_model


def metrics_row(case: Case, plant_model: str, result: SimResult) -> dict[str, Any]:
    """One row of the table / JSON (tracking errors against the estimate and the truth, the
    setpoint smoothness)."""
    from gcs.sim import compute_metrics, setpoint_smoothness

    m = compute_metrics(result, _nominal_model())
    return {
        "law": case.law,
        "variant": case.variant,
        "perturbation": case.perturbation,
        "model": plant_model,
        **asdict(m),
        **setpoint_smoothness(result, _nominal_model()).as_dict(),
        "clamped_steps": int(result.clamped.sum()),
    }


def _announce(i: int, n: int, case: Case) -> None:
    print(
        f"[{i:2d}/{n}] {case.law} ({case.variant}) {case.perturbation:+.0%} on M, Ix, Iy",
        file=sys.stderr,
        flush=True,
    )


def _run_in_worker(
    case: Case, plant_model: str, gains: Path | None, noise: bool
) -> tuple[Case, SimResult]:
    """A pool task (module level, so it pickles by name)."""
    return case, run_case(case, plant_model, gains, noise=noise)


def _pool_context() -> Any:
    """fork where it is safe (Linux, no other thread yet: the workers inherit the imports),
    else spawn."""
    import multiprocessing
    import threading

    if sys.platform.startswith("linux") and threading.active_count() == 1:
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("spawn")


def sweep(
    plant_model: str,
    gains: Path | None,
    todo: list[Case],
    progress: bool = True,
    *,
    jobs: int = 1,
    out: Path | None = None,
    noise: bool = False,
) -> tuple[list[dict[str, Any]], dict[Case, SimResult], list[Path]]:
    """Run every case on `jobs` processes (1: in this one) and, with `out`, draw the figures.

    Returns the rows for the table/JSON (in `todo`'s order), the results and the figures.
    """
    # Imported here, before any worker exists: a forked worker then inherits them.
    import gcs.laws
    import gcs.mission
    import gcs.sim  # noqa: F401
    import sitl_plant.simulator  # noqa: F401

    plans = figure_plans(todo) if out is not None else []
    results: dict[Case, SimResult] = {}
    drawn: dict[str, Path] = {}

    def draw_ready() -> None:
        for name, needed, draw in plans:
            if out is not None and name not in drawn and needed <= results.keys():
                drawn[name] = draw({c: results[c] for c in needed}, out, plant_model)

    if jobs <= 1:
        for i, case in enumerate(todo):
            if progress:
                _announce(i + 1, len(todo), case)
            results[case] = run_case(case, plant_model, gains, noise=noise)
    else:
        order = schedule_order(todo, plans)
        _run_pool(plant_model, gains, noise, order, jobs, progress, results, draw_ready)
    draw_ready()
    rows = [metrics_row(case, plant_model, results[case]) for case in todo]
    return rows, results, [drawn[name] for name, _, _ in plans]


def _run_pool(
    plant_model: str,
    gains: Path | None,
    noise: bool,
    order: list[Case],
    jobs: int,
    progress: bool,
    results: dict[Case, SimResult],
    on_result: Callable[[], None],
) -> None:
    """Fly `order` on a process pool, filling `results`; `on_result` after each run."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    workers = max(1, min(jobs, len(order)))
    from sitl_plant.lifecycle import pool_worker_dies_with

    # the workers die with this process, however it ends (SIGKILL included): issue 14
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=_pool_context(),
        initializer=pool_worker_dies_with,
        initargs=(os.getpid(),),
    )
    try:
        pending = {pool.submit(_run_in_worker, c, plant_model, gains, noise) for c in order}
        done_count = 0
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                case, result = future.result()  # a run's error is raised here, in this process
                results[case] = result
                done_count += 1
                if progress:
                    _announce(done_count, len(order), case)
            on_result()
    except BaseException:
        # an error or Ctrl-C: drop the runs not started instead of waiting for all of them
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def schedule_order(todo: list[Case], plans: list[FigurePlan]) -> list[Case]:
    """The runs in the order that lets figures start earliest: those the first figures need
    first, runs no figure needs last (the rows keep `todo`'s order regardless)."""
    order: list[Case] = []
    for _, needed, _ in plans:
        order += [c for c in todo if c in needed and c not in order]
    return order + [c for c in todo if c not in order]


def format_table(rows: list[dict[str, Any]]) -> str:
    """The metrics as a fixed-width text table (RMS against the estimate and the truth)."""
    head = (
        f"{'law':5s} {'variant':9s} {'pert':>5s} {'rms cm':>9s} {'rms tru':>9s} {'max cm':>9s} "
        f"{'final cm':>9s} {'effort N':>9s} {'chatter/s':>10s} {'thrTV/s':>8s} "
        f"{'attTV':>7s} {'>10Hz':>6s} {'clamps':>6s}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        att = r["attitude_tv_rad_per_s"]
        lines.append(
            f"{r['law']:5s} {r['variant'][:9]:9s} {r['perturbation']:+5.0%} "
            f"{100 * r['rms_pos_err_est_m']:9.3f} {100 * r['rms_pos_err_truth_m']:9.3f} "
            f"{100 * r['max_pos_err_m']:9.3f} "
            f"{100 * r['final_pos_err_m']:9.3f} {r['effort']:9.3f} {r['chattering']:10.3f} "
            f"{r['thrust_tv_per_s']:8.3f} {'-' if att != att else f'{att:.3f}':>7s} "
            f"{r['high_freq_share']:6.3f} {r['clamped_steps']:6d}"
        )
    lines.append("rms cm: against the estimate (what the law saw); rms tru: against the truth")
    lines.append(
        "thrTV/s: total variation of thrust/F_max per s; attTV: rotation of the attitude "
        "setpoint, rad/s; >10Hz: share of the setpoints' power above 10 Hz (gcs.smoothness)"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from gcs.errors import UserError

    if args.gains is not None and not args.gains.is_file():
        raise UserError(f"{args.gains}: gains file not found")
    jobs = usable_cores() if args.jobs is None else args.jobs
    if jobs < 1:
        raise UserError(f"--jobs {jobs}: must be >= 1")
    out = args.out if not args.quick else None
    todo = cases(args.quick, tuple(dict.fromkeys(args.variant)))
    rows, _, paths = sweep(args.model, args.gains, todo, True, jobs=jobs, out=out, noise=args.noise)
    figures = [str(p) for p in paths]
    if args.json:
        doc = {"model": args.model, "noise": args.noise, "cases": rows, "figures": figures}
        print(json.dumps(doc))
    else:
        noise = ", sensor noise on" if args.noise else ""
        print(f"paper scenario, truth model = {args.model}, control {CONTROL_RATE_HZ:g} Hz{noise}")
        print(format_table(rows))
        for f in figures:
            print(f"wrote {f}")
    return 0


# ----------------------------------------------------------------------------- figures
# Drawn with matplotlib's object API (no pyplot state) and a layout fixed once per figure
# (`subplots_adjust` margins measured from tight_layout on these figures), so saving a figure
# does not re-flow it.

STYLES = {0.0: ("C0", "nominal"), 0.2: ("C1", "+20 %"), -0.2: ("C2", "-20 %")}
LAW_ORDER = ["smc4", "smc2", "ff", "pid", "se3"]
DPI = 110

Draw = Callable[[Mapping[Case, "SimResult"], Path, str], Path]
FigurePlan = tuple[str, frozenset[Case], Draw]
"""(file name, the runs it shows, the function that draws it)."""


def figure_plans(todo: list[Case]) -> list[FigurePlan]:
    """The figures of a sweep and the runs each needs (only figures whose runs are swept)."""
    smc4 = frozenset(Case("smc4", "default", p) for p in PERTURBATIONS)
    fig6 = frozenset((Case("smc4", "default", 0.2), Case("smc4", "sgn", 0.2)))
    defaults = frozenset(c for c in todo if c.variant == "default")
    plans: list[FigurePlan] = [
        ("fig3_position.png", smc4, fig3_position),
        ("fig4_attitude.png", smc4, fig4_attitude),
        ("fig5_path3d.png", smc4, fig5_path3d),
        ("fig6_inputs_surfaces.png", fig6, fig6_inputs_surfaces),
        ("compare_laws.png", defaults, compare_laws),
    ]
    return [p for p in plans if p[1] <= set(todo)]


def _figure(width_in: float, height_in: float, **margins: float) -> Any:
    """A Figure on the Agg canvas with its subplot margins fixed."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in))
    FigureCanvasAgg(fig)
    fig.subplots_adjust(**margins)
    return fig


def _save(fig: Any, out: Path, name: str) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    path = out / name
    fig.savefig(path, dpi=DPI)
    return path


def _paper_xyz(pos_ned_m: Any) -> Any:
    """NED positions (n, 3) in the paper's north-west-up frame (flightdefs.frames.ned_to_paper)."""
    import numpy as np

    return np.asarray(pos_ned_m) * np.array([1.0, -1.0, -1.0])


def _paper_angles(q_ned_frd: Any) -> Any:
    """The paper's (phi, theta, psi) = (roll, -pitch, -yaw) of quaternions (n, 4), in rad."""
    import numpy as np

    w, x, y, z = np.asarray(q_ned_frd).T
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.column_stack((roll, -pitch, -yaw))


def _smc4(results: Mapping[Case, SimResult]) -> dict[float, SimResult]:
    return {p: results[Case("smc4", "default", p)] for p in PERTURBATIONS}


def fig3_position(results: Mapping[Case, SimResult], out: Path, plant_model: str) -> Path:
    """Fig. 3: position vs reference per axis (paper frame), smc4 nominal and +-20 %."""
    fig = _figure(8, 8, left=0.085, right=0.98, bottom=0.075, top=0.955, hspace=0.09)
    axes = fig.subplots(3, 1, sharex=True)
    smc4 = _smc4(results)
    for p, r in smc4.items():
        pos = _paper_xyz(r.pos_ned_m)
        for k, ax in enumerate(axes):
            ax.plot(r.t_s, pos[:, k], color=STYLES[p][0], label=f"smc4 {STYLES[p][1]}")
    ref = _paper_xyz(smc4[0.0].ref_pos_ned_m)
    for k, (ax, name) in enumerate(zip(axes, "xyz", strict=True)):
        ax.plot(smc4[0.0].t_s, ref[:, k], "k--", label="reference")
        ax.set_ylabel(f"{name} (m)")
        ax.grid(True)
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"Fig. 3: position tracking, smc4 ({plant_model} model), paper frame")
    axes[-1].set_xlabel("t (s)")
    return _save(fig, out, "fig3_position.png")


def fig4_attitude(results: Mapping[Case, SimResult], out: Path, plant_model: str) -> Path:
    """Fig. 4: attitude (the paper's phi, theta, psi), smc4 nominal and +-20 %."""
    import numpy as np

    fig = _figure(8, 8, left=0.11, right=0.98, bottom=0.075, top=0.955, hspace=0.165)
    axes = fig.subplots(3, 1, sharex=True)
    for p, r in _smc4(results).items():
        ang = np.degrees(_paper_angles(r.q_ned_frd))
        for k, ax in enumerate(axes):
            ax.plot(r.t_s, ang[:, k], color=STYLES[p][0], label=STYLES[p][1])
    for ax, name in zip(axes, ("phi", "theta", "psi"), strict=True):
        ax.set_ylabel(f"{name} (deg)")
        ax.grid(True)
    axes[0].legend(fontsize=8)
    axes[0].set_title("Fig. 4: attitude, smc4 (paper's Euler angles)")
    axes[-1].set_xlabel("t (s)")
    return _save(fig, out, "fig4_attitude.png")


def fig5_path3d(results: Mapping[Case, SimResult], out: Path, plant_model: str) -> Path:
    """Fig. 5: the 3-D path (paper frame), smc4 nominal and +-20 %."""
    fig = _figure(8, 7, left=0.02, right=0.98, bottom=0.02, top=0.95)
    ax3 = fig.add_subplot(projection="3d")
    smc4 = _smc4(results)
    ref = _paper_xyz(smc4[0.0].ref_pos_ned_m)
    ax3.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", label="reference")
    for p, r in smc4.items():
        pos = _paper_xyz(r.pos_ned_m)
        ax3.plot(pos[:, 0], pos[:, 1], pos[:, 2], color=STYLES[p][0], label=f"smc4 {STYLES[p][1]}")
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.legend(fontsize=8)
    ax3.set_title("Fig. 5: 3-D tracking, smc4 (paper frame)")
    return _save(fig, out, "fig5_path3d.png")


def fig6_inputs_surfaces(results: Mapping[Case, SimResult], out: Path, plant_model: str) -> Path:
    """Fig. 6: smc4 inputs u1..u4 and sliding surfaces at +20 %, boundary layer vs sgn."""
    import numpy as np

    fig = _figure(11, 9, left=0.09, right=0.985, bottom=0.065, top=0.96, wspace=0.22, hspace=0.11)
    axes = fig.subplots(4, 2, sharex=True)
    # smooth on top; the chattering sgn curves fill a band: drawn without antialiasing, which
    # looks the same there and costs Agg a fraction of the time
    variants = [("sgn", "sgn", "C3", False), ("default", "s/(|s|+tau)", "C0", True)]
    names = ("u1 (N)", "l u2 (N m)", "l u3 (N m)", "l u4 (N m)")
    snames = ("sigma_x", "sigma_y", "sigma_z", "sigma_psi")
    for variant, label, color, smooth in variants:
        r = results[Case("smc4", variant, 0.2)]
        torque_flu = r.torque_frd_nm * np.array([1.0, -1.0, -1.0])
        inputs = (r.thrust_n, torque_flu[:, 1], torque_flu[:, 0], torque_flu[:, 2])
        surf = r.sliding_surface * np.array([1.0, -1.0, -1.0, -1.0])  # back to paper signs
        for k in range(4):
            style = {"color": color, "lw": 0.7, "label": label, "antialiased": smooth}
            axes[k, 0].plot(r.t_s, inputs[k], **style)
            axes[k, 0].set_ylabel(names[k])
            axes[k, 1].plot(r.t_s, surf[:, k], **style)
            axes[k, 1].set_ylabel(snames[k])
    for a in axes.flat:
        a.grid(True)
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set_title("Fig. 6: smc4 inputs, +20 %")
    axes[0, 1].set_title("sliding surfaces, +20 %")
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("t (s)")
    return _save(fig, out, "fig6_inputs_surfaces.png")


def compare_laws(results: Mapping[Case, SimResult], out: Path, plant_model: str) -> Path:
    """Position error norm of every law per perturbation: against the estimate (solid) and,
    where it differs, against the truth (dashed)."""
    import numpy as np
    from matplotlib.ticker import LogLocator

    fig = _figure(14, 4.5, left=0.055, right=0.99, bottom=0.13, top=0.92, wspace=0.05)
    axes = fig.subplots(1, 3, sharey=True)
    laws = sorted({c.law for c in results}, key=LAW_ORDER.index)
    for ax, p in zip(axes, PERTURBATIONS, strict=True):
        for k, law in enumerate(laws):
            r = results[Case(law, "default", p)]
            err = np.linalg.norm(r.pos_err_ned_m, axis=1)
            ax.semilogy(r.t_s, np.maximum(err, 1e-6), color=f"C{k}", label=law)
            truth = r.pos_err_truth_ned_m
            if truth is not None and not np.array_equal(truth, r.pos_err_ned_m):
                err_t = np.linalg.norm(truth, axis=1)
                ax.semilogy(r.t_s, np.maximum(err_t, 1e-6), "--", color=f"C{k}", lw=0.8)
        ax.set_title(f"position error, {STYLES[p][1]}")
        ax.set_xlabel("t (s)")
        # minor ticks at 2 and 5 per decade (not 2..9): each tick is a costly artist
        ax.yaxis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
        ax.grid(True, which="both")
    axes[0].set_ylabel("|p - p_ref| (m); dashed: truth, where it differs")
    axes[0].legend(fontsize=8)
    return _save(fig, out, "compare_laws.png")
