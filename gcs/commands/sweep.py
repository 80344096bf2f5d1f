"""Robustness campaigns: the same mission flown thousands of times, as distributions.

Every law flies the SAME samples of the truth model, environment and link (a paired
comparison), in-process: the laws and the emulator's truth model at the mission's control rate
and 1 kHz physics, batched over vehicles (numpy) and over cores (a process pool), or on a Dask
cluster. Output in --out: results.csv (one row per flight), summary.json, PNG figures and
MCAP logs of each law's worst flights (open them with `gcs replay` or Foxglove).
See docs/robustness.md for every parameter, the models and the figures.

examples:
  gcs sweep --laws smc2,se3 --n 200 --vary mass=-30%..+30%,inertia=-30%..+30%,noise=on
  gcs sweep --laws smc2,smc4,se3,pid --grid mass=-40%..+40%:17,inertia=-40%..+40%:17
  gcs sweep --n 2000 --vary mass=-30%..+30%,wind=0..6,gust=0..1.5,delay_ms=0..40 \\
      --executor dask://10.0.0.5:8786 --out campaign

exit status: 0 campaign done, 2 bad input (one line naming the bad term).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

DEFAULT_VARY = "mass=-30%..+30%,inertia=-30%..+30%,hover=nominal,noise=on"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("mission", nargs="?", type=Path, help="mission TOML (default: paper)")
    p.add_argument("--laws", default="smc2,smc4,se3,pid,ff", help="comma-separated laws")
    p.add_argument("--n", type=int, default=200, help="samples (default 200; --grid sets its own)")
    p.add_argument(
        "--vary",
        default=None,
        metavar="TERMS",
        help="parameters to draw, NAME=LO..HI or NAME=VALUE (default "
        + DEFAULT_VARY.replace("%", "%%")
        + ")",
    )
    p.add_argument(
        "--grid",
        default=None,
        metavar="AXES",
        help="two axes NAME=LO..HI:COUNT: a robustness map instead of samples",
    )
    p.add_argument("--seed", type=int, default=7, help="campaign seed (default 7)")
    p.add_argument("--sampler", default="lhs", help="lhs (Latin hypercube, default) or uniform")
    p.add_argument("--plant", default="full", help="truth model: full (default) or paper")
    p.add_argument("--gains", type=Path, default=None, metavar="FILE", help="gains TOML overlay")
    p.add_argument("--executor", default="local", help="local (default), dask or dask://HOST:PORT")
    p.add_argument("--workers", type=int, default=None, help="processes (default: the cores)")
    p.add_argument(
        "--engine",
        default="batched",
        help="batched (default), single (one by one, in process) or wire (as --wire)",
    )
    p.add_argument(
        "--wire",
        action="store_true",
        help="fly every sample over real MAVLink: a lockstep sitl-plant and gcs fly per flight "
        "(slow; a spot check of the in-process figures, see docs/robustness.md)",
    )
    p.add_argument("--chunk", type=int, default=None, help="samples per chunk (default: auto)")
    p.add_argument("--rate", type=float, default=250.0, help="control rate, Hz (default 250)")
    p.add_argument(
        "--fail-error",
        type=float,
        default=1.0,
        metavar="M",
        help="a flight fails when its true error exceeds M metres (default 1)",
    )
    p.add_argument(
        "--worst",
        type=int,
        default=3,
        metavar="K",
        help="re-fly each law's K worst flights with full MCAP logs (default 3)",
    )
    p.add_argument("--out", type=Path, default=Path("sweep-out"), help="output directory")
    p.add_argument("--no-figures", action="store_true", help="no PNG figures")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _check(args: argparse.Namespace) -> None:
    import math

    from gcs.errors import UserError

    if not (math.isfinite(args.rate) and 0.0 < args.rate <= 1000.0):
        raise UserError(f"--rate {args.rate:g}: must be in (0, 1000] Hz")
    if not (math.isfinite(args.fail_error) and args.fail_error > 0.0):
        raise UserError(f"--fail-error {args.fail_error:g}: must be a positive number of metres")
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers {args.workers}: must be >= 1")
    if args.worst < 0:
        raise UserError(f"--worst {args.worst}: must be >= 0")
    if args.gains is not None and not args.gains.is_file():
        raise UserError(f"{args.gains}: gains file not found")
    if args.mission is not None and not args.mission.is_file():
        raise UserError(f"{args.mission}: mission file not found")
    if (args.out / "results.csv").exists():
        raise UserError(f"{args.out}/results.csv exists: choose another --out (nothing written)")


def _validate_flights(cfg: Any, space: Any, samples: list[Any]) -> None:
    """Build every law on the first sample and with every term at its low and its high end
    (a bad gains value or an impossible combination fails here, before anything flies)."""
    from dataclasses import replace

    from gcs.sweep.scenario import build_setup

    first = samples[0]
    ends = [
        replace(
            first,
            values={
                **first.values,
                **{t.name: getattr(t, end) for t in (*space.terms, *space.grid)},
            },
        )
        for end in ("lo", "hi")
    ]
    from gcs.errors import UserError

    for law in cfg.laws:
        for s in (first, *ends):
            try:
                build_setup(cfg, law, s)
            except UserError as exc:
                if str(exc).startswith("<override>: "):  # a gains.LAW.KEY term
                    key = str(exc)[len("<override>: ") :]
                    raise UserError(f"--vary gains.{key}") from None
                raise


def run(args: argparse.Namespace) -> int:
    from gcs.errors import UserError
    from gcs.mission import DEFAULT_MISSION
    from gcs.sweep import executors as ex
    from gcs.sweep.results import ERRORS_NOTE, ProgressBar, ResultJournal, format_table, summarize
    from gcs.sweep.scenario import CampaignConfig
    from gcs.sweep.space import parse_space, sample_space

    _check(args)
    if args.wire:
        if args.engine not in ("batched", "wire"):
            raise UserError(f"--wire with --engine {args.engine}: choose one")
        args.engine = "wire"
    laws = tuple(x.strip() for x in args.laws.split(",") if x.strip())
    vary = args.vary if args.vary is not None else (None if args.grid else DEFAULT_VARY)
    space = parse_space(vary, args.grid)
    if args.engine == "wire":
        from gcs.sweep.wire import check_wire_space

        check_wire_space(space)
    kind, address = ex.parse_executor(args.executor)
    cfg = CampaignConfig(
        mission_path=args.mission if args.mission is not None else DEFAULT_MISSION,
        laws=laws,
        plant=args.plant,
        gains_file=args.gains,
        control_rate_hz=args.rate,
        fail_error_m=args.fail_error,
    )
    samples = sample_space(space, args.n, args.seed, args.sampler)
    _validate_flights(cfg, space, samples)
    workers = args.workers or ex.default_workers()
    chunk = args.chunk or _auto_chunk(len(samples), workers, args.engine)
    chunks = ex.make_chunks(cfg, samples, args.engine, chunk)
    total = len(samples) * len(laws)
    bar = None if args.no_progress else ProgressBar(total, laws)
    args.out.mkdir(parents=True, exist_ok=True)
    journal = ResultJournal(args.out / "results.csv", space.names)

    def progress(c: Any, chunk_rows: list[dict[str, Any]]) -> None:
        journal.add(chunk_rows)
        if bar is not None:
            bar(c, chunk_rows)

    t0 = time.monotonic()
    try:
        if kind == "dask":
            ex.run_dask(chunks, address, workers, progress)
        else:
            ex.run_local(chunks, workers, progress)
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM/SIGHUP as gcs.interrupts.Terminated
        return _interrupted(args, journal, laws, total, time.monotonic() - t0, exc)
    wall = time.monotonic() - t0
    rows = journal.finish(laws)
    summary = summarize(rows, laws)
    files: dict[str, Any] = {"results": str(args.out / "results.csv")}
    files.update(_outputs(args, cfg, space, samples, rows))
    doc = {
        "campaign": _meta(args, cfg, space, samples, kind, workers, chunk, wall, total),
        "errors": ERRORS_NOTE,
        "laws": summary,
        "files": files,
    }
    (args.out / "summary.json").write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
    if args.json:
        print(json.dumps(doc, allow_nan=False))
    else:
        print(format_table(summary))
        print(
            f"{total} flights in {wall:.1f} s ({60.0 * total / max(wall, 1e-9):.0f}/min); "
            f"wrote {args.out}/results.csv, summary.json"
        )
    return 0


def _interrupted(
    args: argparse.Namespace,
    journal: Any,
    laws: tuple[str, ...],
    total: int,
    wall_s: float,
    exc: KeyboardInterrupt,
) -> int:
    """The campaign was stopped (workers already stopped by the executor): keep the finished
    flights in results.csv, in order, say so on one line, exit 128 + the signal (130 for
    Ctrl-C) as a shell reports it. No summary, figures or worst-case logs: the sample is
    incomplete and its percentiles would not be the campaign's."""
    from gcs.interrupts import Terminated

    rows = journal.finish(laws)
    what, code = (str(exc), exc.exit_code) if isinstance(exc, Terminated) else ("Ctrl-C", 130)
    print(
        f"gcs sweep: stopped by {what} after {wall_s:.1f} s: {len(rows)} of {total} flights "
        f"finished, kept in {args.out}/results.csv (no summary)",
        file=sys.stderr,
    )
    return code


def _auto_chunk(n: int, workers: int, engine: str) -> int:
    """Batched chunks large enough to amortise numpy's per-call cost, small enough to spread
    over the workers (and to lose little when a cluster worker dies)."""
    if engine == "wire":
        return 1  # one flight per chunk: two processes each, tens of seconds
    if engine == "single":
        return max(1, min(8, n // (4 * workers) or 1))
    return max(1, min(1024, -(-n // workers)))


def _meta(
    args: argparse.Namespace,
    cfg: Any,
    space: Any,
    samples: list[Any],
    kind: str,
    workers: int,
    chunk: int,
    wall: float,
    total: int,
) -> dict[str, Any]:
    return {
        "mission": str(cfg.mission_path),
        "laws": list(cfg.laws),
        "plant": cfg.plant,
        "gains": None if cfg.gains_file is None else str(cfg.gains_file),
        "vary": [f"{t.name}={t.lo}..{t.hi}" for t in space.terms],
        "grid": [f"{t.name}={t.lo}..{t.hi}:{t.count}" for t in space.grid],
        "samples": len(samples),
        "seed": args.seed,
        "sampler": args.sampler,
        "engine": args.engine,
        "executor": args.executor,
        "workers": workers,
        "chunk": chunk,
        "control_rate_hz": cfg.control_rate_hz,
        "physics_rate_hz": cfg.physics_rate_hz,
        "fail_error_m": cfg.fail_error_m,
        "flights": total,
        "wall_s": round(wall, 3),
        "flights_per_min": round(60.0 * total / max(wall, 1e-9), 1),
        "argv": sys.argv[1:],
    }


def _outputs(
    args: argparse.Namespace, cfg: Any, space: Any, samples: list[Any], rows: list[dict[str, Any]]
) -> dict[str, Any]:
    files: dict[str, Any] = {}
    if not args.no_figures:
        from gcs.sweep.figures import write_figures

        files["figures"] = [str(p) for p in write_figures(rows, cfg, space, args.out)]
    if args.worst > 0 and args.engine != "wire":  # the worst flights re-fly in process
        from gcs.sweep.worst import write_worst

        files["worst"] = [str(p) for p in write_worst(rows, cfg, samples, args.worst, args.out)]
    return files
