"""`python -m fuzz`: the long-run fuzz harness (see docs/reliability.md, "Fuzzing").

  python -m fuzz run all --frames 1000000 --files 20000 --json fuzz.json
  python -m fuzz run gcs-link --seconds 600
  python -m fuzz run emulator-px4 --engine random --seed 3 --frames 200000 --line-coverage
  python -m fuzz repro emulator-px4 fuzz-crashes/emulator-px4-crash-0123abcd.bin
  python -m fuzz list

Exit status: 0 every target passed, 1 a finding (crash, hang, lost genuine frame, memory
growth; the input is saved under --crash-dir), 2 bad arguments.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fuzz.engine import (
    CHECK_EVERY,
    Budget,
    Runner,
    atheris_available,
    run_atheris_child,
    run_in_child,
    run_random,
)
from fuzz.registry import TARGETS


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m fuzz",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    run = sub.add_parser("run", help="fuzz one or more targets (or 'all')")
    run.add_argument("targets", nargs="+", metavar="TARGET", help=f"{', '.join(TARGETS)} or all")
    run.add_argument("--frames", type=int, default=None, help="MAVLink frames per link target")
    run.add_argument("--files", type=int, default=None, help="files per file target")
    run.add_argument("--seconds", type=float, default=None, help="wall-time limit per target")
    _common(run)
    run.add_argument("--json", type=Path, metavar="FILE", help="write the reports as JSON")
    child = sub.add_parser("_child", help=argparse.SUPPRESS)
    child.add_argument("target", choices=sorted(TARGETS))
    child.add_argument("--count", type=int, default=None)
    child.add_argument("--seconds", type=float, default=None)
    child.add_argument("--report", type=Path, required=True)
    _common(child)
    repro = sub.add_parser("repro", help="feed saved inputs to a fresh target")
    repro.add_argument("target", choices=sorted(TARGETS))
    repro.add_argument("inputs", nargs="+", type=Path)
    sub.add_parser("list", help="the targets")
    return parser


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--engine",
        choices=("auto", "atheris", "random"),
        default="auto",
        help="auto: atheris where installed, else the seeded random engine",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--crash-dir", type=Path, default=Path("fuzz-crashes"))
    p.add_argument(
        "--check-every",
        type=int,
        default=CHECK_EVERY,
        help="frames between genuine-after-hostile checks",
    )
    p.add_argument("--corpus", action="append", default=[], help="libFuzzer corpus directory")
    p.add_argument(
        "--line-coverage",
        action="store_true",
        help="random engine: report line coverage of the target code (slower)",
    )


def _summary_line(r: dict[str, Any]) -> str:
    if "count" not in r:
        return f"{r['target']:<19} FAILED  {r['fatal']['error']}"
    cov = r.get("coverage", {})
    cov_s = f" cov {cov['edges']} edges/{cov['features']} ft" if cov else ""
    known = "".join(f" known:{k}x{v}" for k, v in r.get("known_findings", {}).items())
    verdict = "ok" if r["ok"] else "FAILED"
    return (
        f"{r['target']:<19} {verdict:<6} {r['count']:>9} {r['unit']:<6} {r['seconds']:>8.1f} s "
        f"{r['exec_per_s']:>8.1f} exec/s {r['count_per_s']:>8.1f} {r['unit']}/s "
        f"rss {r['rss_mib']['warm' if 'warm' in r['rss_mib'] else 'start']:.0f}->"
        f"{r['rss_mib']['end']:.0f} MiB genuine {r['genuine_checks']} checks "
        f"(max {r['genuine_max_tries']} tries){cov_s}{known}"
    )


def _run(args: argparse.Namespace) -> int:
    names = list(TARGETS) if args.targets == ["all"] else args.targets
    for name in names:
        if name not in TARGETS:
            print(
                f"python -m fuzz: unknown target {name!r} (see: python -m fuzz list)",
                file=sys.stderr,
            )
            return 2
    if args.frames is None and args.files is None and args.seconds is None:
        print("python -m fuzz: give --frames, --files or --seconds", file=sys.stderr)
        return 2
    engine = args.engine
    if engine == "auto":
        engine = "atheris" if atheris_available() else "random"
    elif engine == "atheris" and not atheris_available():
        print("python -m fuzz: atheris is not installed (pip install atheris)", file=sys.stderr)
        return 2
    reports = []
    for name in names:
        unit = TARGETS[name].unit
        count = args.frames if unit == "frames" else args.files
        if count is None and args.seconds is None:
            print(f"fuzz {name}: skipped (no --{unit} and no --seconds)", file=sys.stderr)
            continue
        budget = Budget(count, args.seconds)
        print(
            f"fuzz {name}: {engine} engine, seed {args.seed}, "
            f"{count if count is not None else '-'} {unit}, "
            f"{args.seconds if args.seconds is not None else '-'} s",
            file=sys.stderr,
        )
        report = run_in_child(
            name,
            engine,
            budget,
            args.seed,
            args.crash_dir,
            args.check_every,
            args.corpus,
            args.line_coverage,
            progress=True,
        )
        print(_summary_line(report), flush=True)
        if report.get("fatal"):
            print(f"  {report['fatal'].get('error')}  input: {report['fatal'].get('input', '-')}")
        reports.append(report)
    if args.json is not None:
        args.json.write_text(json.dumps(reports, indent=2) + "\n")
    return 0 if all(r["ok"] for r in reports) else 1


def _child(args: argparse.Namespace) -> int:
    budget = Budget(args.count, args.seconds)
    if args.engine == "atheris":
        run_atheris_child(
            args.target,
            budget,
            args.seed,
            args.crash_dir,
            args.report,
            args.check_every,
            args.corpus,
        )
        return 1  # not reached: libFuzzer exits the process
    report = run_random(
        args.target,
        budget,
        args.seed,
        crash_dir=args.crash_dir,
        check_every=args.check_every,
        line_coverage=args.line_coverage,
    )
    args.report.write_text(json.dumps(report))
    return 0 if report["ok"] else 1


def _repro(args: argparse.Namespace) -> int:
    import warnings

    spec = TARGETS[args.target]
    warnings.simplefilter("error")
    target = spec.make(0)
    runner = Runner(spec, target, Budget(None, None), "repro", 0, Path("fuzz-crashes"))
    for path in args.inputs:
        runner.feed(path.read_bytes())
        if runner.fatal is not None:
            print(runner.fatal["traceback"], file=sys.stderr)
            return 1
    print(
        f"{len(args.inputs)} inputs, {runner.count} {spec.unit}: no finding "
        f"(known: {runner.known or 'none'})"
    )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "list":
        for spec in TARGETS.values():
            print(f"{spec.name:<19} {spec.unit:<6} {spec.about}")
        return 0
    if args.command == "repro":
        return _repro(args)
    if args.command == "_child":
        return _child(args)
    return _run(args)


if __name__ == "__main__":
    sys.exit(main())
