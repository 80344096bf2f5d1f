"""Running a target: budgets, genuine checks, RSS, findings, and the two input engines.

- `random`: seeded random bytes drive the structure-aware generators (deterministic: the same
  seed and budget replay the same run). Used by the test suite, and wherever atheris is missing.
- `atheris`: libFuzzer's coverage-guided mutation of those bytes (the target's modules are
  instrumented, so inputs that reach new code are kept and mutated further). libFuzzer owns
  the process, so it runs in a child (`python -m fuzz _child`) and the parent reads its
  coverage figures (`cov:` edges, `ft:` features) from libFuzzer's status lines.

Oracles, per input: no exception (warnings are errors, as under pytest -W error), no input
taking longer than `HANG_S` (wall clock); per run: the genuine checks pass, RSS after warm-up
grows less than `RSS_GROWTH_LIMIT_MIB`. A finding listed in fuzz/known.py is counted and the
run goes on; any other stops the run, saves the input under the crash directory and fails it.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import inspect
import json
import math
import os
import random
import re
import resource
import signal
import subprocess
import sys
import time
import traceback
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from fuzz.known import classify
from fuzz.registry import TARGETS, Target, TargetSpec

HANG_S = 10.0  # wall clock per input: generous for a 2-core machine shared with others
RSS_GROWTH_LIMIT_MIB = 64.0  # after warm-up (10 % of the run); figures are always reported
CHECK_EVERY = 10_000  # frames between genuine-after-hostile checks
INPUT_SIZES = (64, 256, 1024, 4096)  # random engine: bytes per input (about 1 to 60 frames)
_LIBFUZZER_STATUS = re.compile(rb"cov: (\d+) ft: (\d+).*?exec/s: (\d+) rss: (\d+)Mb")


class Hang(BaseException):
    """An input ran longer than HANG_S (a BaseException: the targets' guards must not eat it)."""


class StopRun(Exception):  # noqa: N818
    """The run stops at a finding that is not known."""


@dataclass
class Budget:
    """Stop after `count` frames/files or `seconds` of wall time, whichever comes first."""

    count: int | None = None
    seconds: float | None = None

    def done(self, count: int, elapsed_s: float) -> bool:
        return (self.count is not None and count >= self.count) or (
            self.seconds is not None and elapsed_s >= self.seconds
        )

    def warm(self, count: int, elapsed_s: float) -> bool:
        """Past the warm-up (10 % of the budget), where the RSS baseline is taken."""
        by_count = self.count is not None and count >= 0.1 * self.count
        by_time = self.seconds is not None and elapsed_s >= 0.1 * self.seconds
        return by_count or by_time


def rss_mib() -> float:
    """Resident set size now (Linux /proc), else the peak (getrusage)."""
    try:
        with open("/proc/self/statm", "rb") as fh:
            pages = int(fh.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


@dataclass
class Runner:
    """Feeds inputs to one target and keeps the figures and findings of the run."""

    spec: TargetSpec
    target: Target
    budget: Budget
    engine: str
    seed: int
    crash_dir: Path
    check_every: int = CHECK_EVERY
    count: int = 0
    inputs: int = 0
    started: float = field(default_factory=time.perf_counter)
    rss: dict[str, float] = field(default_factory=dict)
    tries: list[int] = field(default_factory=list)
    known: dict[str, int] = field(default_factory=dict)
    fatal: dict[str, Any] | None = None
    checks: int = 0
    _next_check: int = 0

    def __post_init__(self) -> None:
        self._next_check = self.check_every
        self.rss["start"] = self.rss["max"] = rss_mib()

    @property
    def elapsed_s(self) -> float:
        return time.perf_counter() - self.started

    def feed(self, data: bytes) -> bool:
        """One input; False once the budget is spent or the run stopped."""
        try:
            self.count += self.target.one_input(data)
            self.inputs += 1
            if self.spec.unit == "frames" and self.count >= self._next_check:
                self._next_check = self.count + self.check_every
                self._check()
        except StopRun:
            return False
        except (Exception, Hang) as exc:
            if not self._finding(exc, data):
                return False
        if self.inputs % 64 == 0:
            self._sample_rss()
        return not self.budget.done(self.count, self.elapsed_s)

    def _check(self) -> None:
        self.checks += 1
        try:
            result = self.target.genuine_check()
        except Exception as exc:
            if not self._finding(exc, b""):
                raise StopRun from None
            return
        if result is not None:
            self.tries.append(int(result.tries))
            if result.known is not None:
                self.known[result.known] = self.known.get(result.known, 0) + 1

    def _sample_rss(self) -> None:
        now = rss_mib()
        self.rss["max"] = max(self.rss["max"], now)
        if "warm" not in self.rss and self.budget.warm(self.count, self.elapsed_s):
            self.rss["warm"] = now

    def _finding(self, exc: BaseException, data: bytes) -> bool:
        """Count a known finding (True: go on) or record a fatal one (False)."""
        text = f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"
        known = classify(text)
        if known is not None and not isinstance(exc, Hang):
            self.known[known.id] = self.known.get(known.id, 0) + 1
            return True
        digest = hashlib.sha1(data).hexdigest()[:16]
        self.crash_dir.mkdir(parents=True, exist_ok=True)
        kind = "hang" if isinstance(exc, Hang) else "crash"
        path = self.crash_dir / f"{self.spec.name}-{kind}-{digest}.bin"
        path.write_bytes(data)
        path.with_suffix(".txt").write_text(text)
        self.fatal = {
            "kind": "hang" if isinstance(exc, Hang) else "finding",
            "error": f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"[:300],
            "input": str(path),
            "at_input": self.inputs,
            "traceback": text[-4000:],
        }
        return False

    def finish(self) -> dict[str, Any]:
        """The final genuine check, the RSS verdict and the report (JSON-ready)."""
        if self.fatal is None and self.spec.unit == "frames":
            with contextlib.suppress(StopRun):
                self._check()
        end = rss_mib()
        warm = self.rss.get("warm", self.rss["start"])
        growth = end - warm
        elapsed = self.elapsed_s
        ok = self.fatal is None and growth <= RSS_GROWTH_LIMIT_MIB
        report: dict[str, Any] = {
            "target": self.spec.name,
            "about": self.spec.about,
            "engine": self.engine,
            "seed": self.seed,
            "unit": self.spec.unit,
            "count": self.count,
            "inputs": self.inputs,
            "seconds": round(elapsed, 2),
            "exec_per_s": round(self.inputs / elapsed, 1) if elapsed > 0 else None,
            "count_per_s": round(self.count / elapsed, 1) if elapsed > 0 else None,
            "rss_mib": {k: round(v, 1) for k, v in {**self.rss, "end": end}.items()},
            "rss_growth_after_warmup_mib": round(growth, 1),
            "genuine_checks": self.checks,
            "genuine_max_tries": max(self.tries, default=0),
            "genuine_mean_tries": round(sum(self.tries) / len(self.tries), 3) if self.tries else 0,
            "known_findings": dict(self.known),
            "fatal": self.fatal,
            "ok": ok,
        }
        if growth > RSS_GROWTH_LIMIT_MIB:
            report["memory_growth"] = f"RSS grew {growth:.1f} MiB after warm-up"
        return report


@contextlib.contextmanager
def _hang_alarm() -> Iterator[None]:
    """SIGALRM raises Hang in an input running longer than HANG_S (main thread only)."""

    def on_alarm(signum: int, frame: Any) -> None:
        raise Hang(f"input still running after {HANG_S:g} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def run_random(
    name: str,
    budget: Budget,
    seed: int = 0,
    *,
    crash_dir: Path = Path("fuzz-crashes"),
    check_every: int = CHECK_EVERY,
    line_coverage: bool = False,
) -> dict[str, Any]:
    """The seeded engine, in this process. Deterministic for a given seed and count budget."""
    spec = TARGETS[name]
    cov = _start_coverage(sorted({m for m, _ in spec.measure})) if line_coverage else None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        target = spec.make(seed)
        runner = Runner(spec, target, budget, "random", seed, crash_dir, check_every)
        rng = random.Random(seed)
        with _hang_alarm():
            while True:
                data = rng.randbytes(rng.choice(INPUT_SIZES))
                signal.setitimer(signal.ITIMER_REAL, HANG_S)
                going = runner.feed(data)
                signal.setitimer(signal.ITIMER_REAL, 0)
                if not going:
                    break
        report = runner.finish()
    if cov is not None:
        cov.stop()
        report["line_coverage_pct"] = line_coverage_of(cov, spec.measure)
    return report


def _start_coverage(modules: list[str]) -> Any:
    """coverage.py measuring the top-level packages of `modules`, named as source so installed
    ones (pymavlink) count too. Located without importing anything below the top level, so
    the modules are imported, and their import-time statements counted, while it measures
    (coverage.py's usual convention)."""
    import importlib.util

    import coverage

    folders = set()
    for top in {name.partition(".")[0] for name in modules}:
        spec = importlib.util.find_spec(top)
        if spec is not None and spec.submodule_search_locations:
            folders.update(spec.submodule_search_locations)
    cov = coverage.Coverage(data_file=None, branch=False, source=sorted(folders))
    cov.start()
    return cov


def line_coverage_of(cov: Any, objects: tuple[tuple[str, str], ...]) -> dict[str, float]:
    """Percent of the statements of each (module, qualname) that ran."""
    out: dict[str, float] = {}
    for module_name, qualname in objects:
        module = importlib.import_module(module_name)
        obj: Any = module
        for part in qualname.split("."):
            obj = getattr(obj, part)
        lines, start = inspect.getsourcelines(inspect.unwrap(obj))
        end = start + len(lines)
        _, statements, _, missing, _ = cov.analysis2(module.__file__)
        inside = [n for n in statements if start <= n < end]
        missed = set(missing)
        hit = sum(1 for n in inside if n not in missed)
        out[f"{module_name}:{qualname}"] = round(100.0 * hit / max(len(inside), 1), 1)
    return out


# --------------------------------------------------------------------------- atheris
def atheris_available() -> bool:
    try:
        import atheris  # noqa: F401
    except ImportError:
        return False
    return True


def run_atheris_child(
    name: str,
    budget: Budget,
    seed: int,
    crash_dir: Path,
    report_path: Path,
    check_every: int,
    corpus: list[str],
) -> None:
    """In the child: instrument the target's modules, hand the loop to libFuzzer, and write the
    report then leave (os._exit) once the budget is spent; never returns."""
    import atheris

    spec = TARGETS[name]
    warnings.simplefilter("error")
    with atheris.instrument_imports(include=list(spec.instrument)):
        target = spec.make(seed)
    runner = Runner(spec, target, budget, "atheris", seed, crash_dir, check_every)

    def test_one_input(data: bytes) -> None:
        if not runner.feed(data):
            report = runner.finish()
            report_path.write_text(json.dumps(report))
            sys.stderr.flush()
            os._exit(0 if report["ok"] else 1)

    crash_dir.mkdir(parents=True, exist_ok=True)
    args = [
        sys.argv[0],
        f"-seed={seed + 1}",
        "-max_len=4096",
        f"-timeout={math.ceil(HANG_S)}",
        "-rss_limit_mb=4096",
        f"-artifact_prefix={crash_dir}/",
        *corpus,
    ]
    atheris.Setup(args, test_one_input)
    atheris.Fuzz()


def _follow_child(
    stream: IO[bytes], name: str, engine: str, progress: bool
) -> tuple[dict[str, int], list[bytes]]:
    """Read a child's stderr: libFuzzer's last coverage figures and the last 40 lines."""
    status: dict[str, int] = {}
    tail: list[bytes] = []
    last_print = 0.0
    for line in stream:
        tail = [*tail[-40:], line]
        m = _LIBFUZZER_STATUS.search(line)
        if m:
            status = {
                "edges": int(m[1]),
                "features": int(m[2]),
                "libfuzzer_exec_per_s": int(m[3]),
                "libfuzzer_rss_mib": int(m[4]),
            }
            if progress and time.monotonic() - last_print > 10:
                last_print = time.monotonic()
                print(
                    f"fuzz {name}: cov {m[1].decode()} ft {m[2].decode()} "
                    f"exec/s {m[3].decode()} rss {m[4].decode()} MiB",
                    file=sys.stderr,
                )
        elif engine == "random":
            sys.stderr.buffer.write(line)
    return status, tail


def run_in_child(
    name: str,
    engine: str,
    budget: Budget,
    seed: int,
    crash_dir: Path,
    check_every: int,
    corpus: list[str],
    line_coverage: bool,
    progress: bool,
) -> dict[str, Any]:
    """Run one target in a child process; for atheris, add libFuzzer's coverage figures."""
    report_path = crash_dir / f".report-{name}-{os.getpid()}.json"
    crash_dir.mkdir(parents=True, exist_ok=True)
    cmd = [
        sys.executable,
        "-m",
        "fuzz",
        "_child",
        name,
        "--engine",
        engine,
        "--seed",
        str(seed),
        "--crash-dir",
        str(crash_dir),
        "--report",
        str(report_path),
        "--check-every",
        str(check_every),
    ]
    if budget.count is not None:
        cmd += ["--count", str(budget.count)]
    if budget.seconds is not None:
        cmd += ["--seconds", str(budget.seconds)]
    if line_coverage:
        cmd.append("--line-coverage")
    for c in corpus:
        cmd += ["--corpus", c]
    with subprocess.Popen(cmd, stderr=subprocess.PIPE) as proc:
        assert proc.stderr is not None
        status, tail = _follow_child(proc.stderr, name, engine, progress)
        code = proc.wait()
    try:
        report: dict[str, Any] = json.loads(report_path.read_text())
        report_path.unlink()
    except (OSError, ValueError):
        text = b"".join(tail).decode("utf-8", "replace")
        kind = "hang" if "timeout" in text.lower() or "ALARM" in text else "crash"
        report = {
            "target": name,
            "engine": engine,
            "seed": seed,
            "ok": False,
            "fatal": {
                "kind": kind,
                "error": f"child exited with {code}",
                "traceback": text[-4000:],
            },
        }
    if status:
        report["coverage"] = status
    return report
