"""The benchmark harness: rows, statistics, warm-up and repeats, the table and the JSON report.

A benchmark (`Bench`) declares the rows it produces up front (name, unit, target, the physical
limit it is compared with), so a row whose piece of the product is missing still appears in the
report, as `{"skipped": "<reason>"}`, and the JSON keys stay the same from commit to commit.
Figures are reported, never asserted: the suite fails only when a benchmark itself breaks.
"""

from __future__ import annotations

import argparse
import fnmatch
import importlib
import json
import math
import os
import platform
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

# Seconds per unit, for the units that are durations (ratios between rows need them).
_DURATION_UNITS: dict[str, float] = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}

Op = Literal["<=", "<", ">=", ">"]


class Skip(Exception):  # noqa: N818 (a control-flow signal, like pytest's skip)
    """Raised by a benchmark whose piece of the product is missing or cannot run here."""


@dataclass(frozen=True)
class Target:
    """A figure the issue asks for, checked against one statistic of a row (default: median)."""

    op: Op
    value: float
    stat: str = "median"

    def met(self, x: float) -> bool:
        if math.isnan(x):
            return False
        if self.op == "<=":
            return x <= self.value
        if self.op == "<":
            return x < self.value
        if self.op == ">=":
            return x >= self.value
        return x > self.value

    def describe(self, unit: str) -> str:
        stat = "" if self.stat == "median" else f"{self.stat} "
        return f"{stat}{self.op} {_fmt(self.value)} {unit}".strip()


@dataclass(frozen=True)
class RowSpec:
    """A row a benchmark promises: its name, unit, optional target and physical limit.

    `limit` names another row (a `limit.*` row measured first); the report then carries
    `ratio_to_limit` = this row's median / the limit's median, in the same unit.
    """

    name: str
    unit: str
    target: Target | None = None
    limit: str | None = None
    description: str = ""


@dataclass(frozen=True)
class Stats:
    """Order statistics of a sample (linear interpolation between order statistics)."""

    median: float
    p10: float
    p90: float
    p99: float
    n: int


def summarize(samples: Sequence[float] | np.ndarray[Any, Any]) -> Stats:
    """Median, p10, p90 and p99 of `samples`; NaN for an empty sample."""
    arr = np.asarray(samples, dtype=float)
    arr = arr[np.isfinite(arr)]
    if arr.size == 0:
        nan = float("nan")
        return Stats(nan, nan, nan, nan, 0)
    p10, p50, p90, p99 = np.percentile(arr, [10.0, 50.0, 90.0, 99.0])
    return Stats(float(p50), float(p10), float(p90), float(p99), int(arr.size))


@dataclass
class Measurement:
    """What a benchmark returns for one row: samples (in the row's unit) and extra fields."""

    samples: Sequence[float] | np.ndarray[Any, Any]
    extra: dict[str, Any] = field(default_factory=dict)
    include_p99: bool = False


@dataclass
class Row:
    """One row of the report, ready for the table and the JSON."""

    spec: RowSpec
    stats: Stats | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    include_p99: bool = False
    skipped: str | None = None
    error: str | None = None
    ratio_to_limit: float | None = None

    @property
    def met(self) -> bool | None:
        if self.spec.target is None or self.stats is None:
            return None
        value = getattr(self.stats, self.spec.target.stat)
        return self.spec.target.met(float(value))

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        s = self.stats
        out["median"] = _json_float(s.median) if s else None
        out["p10"] = _json_float(s.p10) if s else None
        out["p90"] = _json_float(s.p90) if s else None
        if s is not None and self.include_p99:
            out["p99"] = _json_float(s.p99)
        out["unit"] = self.spec.unit
        out["n"] = s.n if s else 0
        if self.spec.limit is not None:
            out["limit"] = self.spec.limit
            out["ratio_to_limit"] = (
                _json_float(self.ratio_to_limit) if self.ratio_to_limit is not None else None
            )
        if self.spec.target is not None:
            out["target"] = self.spec.target.describe(self.spec.unit)
            out["met"] = self.met
        if self.skipped is not None:
            out["skipped"] = self.skipped
        if self.error is not None:
            out["error"] = self.error
        if self.spec.description:
            out["description"] = self.spec.description
        for key, value in self.extra.items():
            out.setdefault(key, value)
        return out


@dataclass
class Context:
    """What every benchmark sees: quick mode, deadlines, and the limit rows measured so far."""

    quick: bool
    rows: dict[str, Row] = field(default_factory=dict)
    verbose: bool = True

    def pick(self, full: int, quick: int) -> int:
        """A count (repeats, samples, seconds...) for the current mode."""
        return quick if self.quick else full

    def pickf(self, full: float, quick: float) -> float:
        return quick if self.quick else full

    def log(self, message: str) -> None:
        if self.verbose:
            print(f"  {message}", file=sys.stderr, flush=True)


BenchFn = Callable[[Context], Mapping[str, Measurement | str]]


@dataclass(frozen=True)
class Bench:
    """A benchmark: a name, the rows it fills, and the function that measures them.

    The function returns, per row name, a `Measurement` or a string (that row is skipped with
    that reason); rows it does not return are skipped as "not measured". Raising `Skip` skips
    every row of the benchmark with the exception's message.
    """

    name: str
    rows: tuple[RowSpec, ...]
    fn: BenchFn
    quick: bool = True  # run in --quick mode too (with smaller counts)


def time_calls(
    fn: Callable[[], object],
    *,
    repeats: int,
    warmup: int = 1,
    min_repeat_s: float = 0.02,
    max_inner: int = 1_000_000,
) -> list[float]:
    """Per-call wall time in seconds, one sample per repeat, each repeat looping `fn` enough
    times to last `min_repeat_s` (calibrated during the warm-up), so timer resolution and loop
    overhead stay negligible against the call itself."""
    inner = 1
    # Calibrate: grow `inner` until one repeat lasts long enough (this also warms caches).
    while True:
        t0 = time.perf_counter_ns()
        for _ in range(inner):
            fn()
        dt = (time.perf_counter_ns() - t0) * 1e-9
        if dt >= min_repeat_s or inner >= max_inner:
            break
        inner = min(max_inner, max(inner * 2, int(inner * min_repeat_s / max(dt, 1e-9) * 1.2)))
    for _ in range(max(0, warmup - 1)):
        for _ in range(inner):
            fn()
    samples: list[float] = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        for _ in range(inner):
            fn()
        samples.append((time.perf_counter_ns() - t0) * 1e-9 / inner)
    return samples


def time_once(fn: Callable[[], object], *, repeats: int, warmup: int = 1) -> list[float]:
    """Wall time in seconds of single calls (for calls long enough to time one by one)."""
    for _ in range(warmup):
        fn()
    samples: list[float] = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        fn()
        samples.append((time.perf_counter_ns() - t0) * 1e-9)
    return samples


def scale(samples: Iterable[float], factor: float) -> list[float]:
    """Samples converted to another unit (e.g. seconds -> microseconds with 1e6)."""
    return [x * factor for x in samples]


def require(module: str, *attrs: str) -> Any:
    """Import `module` and check it has `attrs`, or raise `Skip` naming what is missing."""
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        raise Skip(f"{module} is not available ({exc})") from None
    except Exception as exc:  # a piece that is there but does not import is not usable either
        raise Skip(f"{module} failed to import ({type(exc).__name__}: {exc})") from None
    for attr in attrs:
        if not hasattr(mod, attr):
            raise Skip(f"{module}.{attr} is not available")
    return mod


def _json_float(x: float | None) -> float | None:
    if x is None or not math.isfinite(x):
        return None
    return float(f"{x:.6g}")


def _fmt(x: float | None) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    ax = abs(x)
    if ax == 0:
        return "0"
    if ax >= 1e5 or ax < 1e-3:
        return f"{x:.3g}"
    if ax >= 100:
        return f"{x:.0f}"
    if ax >= 10:
        return f"{x:.1f}"
    return f"{x:.3g}" if ax >= 1 else f"{x:.3f}"


def _ratio(row: Row, limit: Row | None) -> float | None:
    if row.stats is None or limit is None or limit.stats is None:
        return None
    a, b = row.stats.median, limit.stats.median
    ua, ub = row.spec.unit, limit.spec.unit
    if ua != ub:
        if ua in _DURATION_UNITS and ub in _DURATION_UNITS:
            a *= _DURATION_UNITS[ua]
            b *= _DURATION_UNITS[ub]
        else:
            return None
    if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return None
    return a / b


def run_bench(bench: Bench, ctx: Context) -> list[Row]:
    """Run one benchmark and turn its output into rows (skipped / error rows included)."""
    rows = [Row(spec) for spec in bench.rows]
    try:
        result = bench.fn(ctx)
    except Skip as exc:
        for row in rows:
            row.skipped = str(exc)
        return rows
    except Exception as exc:  # a broken benchmark is reported, the suite goes on
        message = f"{type(exc).__name__}: {exc}"
        if ctx.verbose:
            traceback.print_exc(file=sys.stderr)
        for row in rows:
            row.error = message
        return rows
    for row in rows:
        got = result.get(row.spec.name)
        if got is None:
            row.skipped = "not measured"
        elif isinstance(got, str):
            row.skipped = got
        else:
            row.stats = summarize(got.samples)
            row.extra = dict(got.extra)
            row.include_p99 = got.include_p99
            if row.stats.n == 0:
                row.skipped = row.extra.pop("skip_reason", "no samples")
                row.stats = None
    for row in rows:
        if row.spec.limit is not None:
            row.ratio_to_limit = _ratio(row, ctx.rows.get(row.spec.limit))
    return rows


def machine_info() -> dict[str, Any]:
    """CPU model, cores, OS and the versions that move the figures."""

    def version(dist: str) -> str | None:
        try:
            from importlib import metadata

            return metadata.version(dist)
        except Exception:
            return None

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "os": platform.platform(),
        "python": platform.python_version(),
        "python_implementation": platform.python_implementation(),
        "numpy": np.__version__,
        "pymavlink": version("pymavlink"),
        "mcap": version("mcap"),
        "mavsdk": version("mavsdk"),
        "flatsmc": version("flatsmc"),
    }


def format_table(rows: Sequence[Row]) -> str:
    """The human-readable table: one line per row."""
    header = ("benchmark", "median", "p10", "p90", "unit", "n", "x limit", "target", "met")
    lines: list[tuple[str, ...]] = [header]
    for row in rows:
        s = row.stats
        if row.skipped is not None or row.error is not None:
            why = f"skipped: {row.skipped}" if row.skipped is not None else f"ERROR: {row.error}"
            lines.append((row.spec.name, why))
            continue
        assert s is not None
        median = _fmt(s.median)
        if row.include_p99:
            median = f"{median} (p99 {_fmt(s.p99)})"
        target = row.spec.target.describe(row.spec.unit) if row.spec.target else ""
        met = "" if row.met is None else ("yes" if row.met else "NO")
        ratio = "" if row.ratio_to_limit is None else f"{_fmt(row.ratio_to_limit)}x"
        lines.append(
            (
                row.spec.name,
                median,
                _fmt(s.p10),
                _fmt(s.p90),
                row.spec.unit,
                str(s.n),
                ratio,
                target,
                met,
            )
        )
    widths = [
        max(len(line[i]) for line in lines if len(line) > 2 and i < len(line)) for i in range(9)
    ]
    out: list[str] = []
    for line in lines:
        if len(line) == 2:
            out.append(f"{line[0]:<{widths[0]}}  {line[1]}")
        else:
            cells = [line[0].ljust(widths[0])] + [
                c.rjust(w) for c, w in zip(line[1:], widths[1:], strict=True)
            ]
            out.append("  ".join(cells).rstrip())
    return "\n".join(out)


def select(benches: Sequence[Bench], only: str | None, quick: bool) -> list[Bench]:
    """Benchmarks matching `only` (a glob or substring of a bench or row name), in order."""
    chosen: list[Bench] = []
    for bench in benches:
        if quick and not bench.quick:
            continue
        if only:
            names = [bench.name, *(r.name for r in bench.rows)]
            pattern = only if any(c in only for c in "*?[") else f"*{only}*"
            if not any(fnmatch.fnmatchcase(n, pattern) for n in names):
                continue
        chosen.append(bench)
    # Bring in the limit rows the chosen rows are compared with (they are cheap).
    wanted = {r.limit for b in chosen for r in b.rows if r.limit is not None}
    have = {r.name for b in chosen for r in b.rows}
    missing = wanted - have
    if missing:
        extra = [b for b in benches if b not in chosen and any(r.name in missing for r in b.rows)]
        chosen = extra + chosen
    return chosen


def run_suite(benches: Sequence[Bench], ctx: Context) -> list[Row]:
    """Run `benches` in order (limits first, as listed), printing progress to stderr."""
    rows: list[Row] = []
    for bench in benches:
        if ctx.verbose:
            print(f"[bench] {bench.name} ...", file=sys.stderr, flush=True)
        t0 = time.monotonic()
        got = run_bench(bench, ctx)
        for row in got:
            ctx.rows[row.spec.name] = row
        rows.extend(got)
        if ctx.verbose:
            print(f"[bench] {bench.name} done in {time.monotonic() - t0:.1f} s", file=sys.stderr)
    return rows


def report(rows: Sequence[Row], *, quick: bool, wall_s: float) -> dict[str, Any]:
    """The JSON object: one entry per row, plus `machine` and `suite`."""
    out: dict[str, Any] = {row.spec.name: row.to_json() for row in rows}
    out["machine"] = machine_info()
    out["suite"] = {
        "quick": quick,
        "wall_s": round(wall_s, 2),
        "rows": len(rows),
        "skipped": sum(1 for r in rows if r.skipped is not None),
        "errors": sum(1 for r in rows if r.error is not None),
        "targets_met": sum(1 for r in rows if r.met is True),
        "targets_missed": sum(1 for r in rows if r.met is False),
    }
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The suite's options (shared by `python -m benchmarks` and `gcs bench`)."""
    parser.add_argument(
        "--quick", action="store_true", help="small counts, under 60 s (CI proves it runs)"
    )
    parser.add_argument("--json", metavar="FILE", help="write the report as one JSON object")
    parser.add_argument(
        "--only",
        metavar="PATTERN",
        help="run only benchmarks whose name or a row name matches (glob, or substring)",
    )
    parser.add_argument("--list", action="store_true", help="list the rows and exit")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")


def run(args: argparse.Namespace, benches: Sequence[Bench]) -> int:
    """Run the suite for parsed `args`; exit code 1 if a benchmark broke, else 0."""
    chosen = select(benches, args.only, args.quick)
    if args.list:
        for bench in chosen:
            for spec in bench.rows:
                print(f"{spec.name:<44} {spec.unit:<6} {bench.name}")
        return 0
    if not chosen:
        print(f"benchmarks: no benchmark matches {args.only!r}", file=sys.stderr)
        return 2
    ctx = Context(quick=args.quick, verbose=not args.quiet)
    t0 = time.monotonic()
    rows = run_suite(chosen, ctx)
    wall = time.monotonic() - t0
    print(format_table(rows))
    print(f"\n{len(rows)} rows in {wall:.1f} s ({'quick' if args.quick else 'full'} mode)")
    doc = report(rows, quick=args.quick, wall_s=wall)
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(doc, indent=2, sort_keys=False) + "\n")
        print(f"wrote {path}")
    return 1 if doc["suite"]["errors"] else 0
