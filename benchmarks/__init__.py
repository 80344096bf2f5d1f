"""flatsmc's performance suite: `python -m benchmarks [--quick] [--json FILE] [--only PATTERN]`.

Every performance figure of the product in one report, physical limits first (OS timer, loopback
UDP round trip, one pymavlink parse), so each figure reads as a ratio to what the machine allows.
Rows whose piece of the product is missing are reported as skipped, never faked.
"""

from __future__ import annotations

import importlib

from benchmarks.harness import Bench

# Order matters: limits first, so later rows can be reported as ratios to them.
MODULES: tuple[str, ...] = (
    "benchmarks.bench_limits",
    "benchmarks.bench_trajectories",
    "benchmarks.bench_control",
    "benchmarks.bench_physics",
    "benchmarks.bench_mavlink",
    "benchmarks.bench_logging",
    "benchmarks.bench_loop",
    "benchmarks.bench_peers",
    "benchmarks.bench_sweep",
)


def all_benches() -> list[Bench]:
    """Every benchmark of the suite, in report order."""
    benches: list[Bench] = []
    for name in MODULES:
        module = importlib.import_module(name)
        benches.extend(module.BENCHES)
    return benches


__all__ = ["MODULES", "all_benches"]
