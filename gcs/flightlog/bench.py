"""Measurements of the logging path, for the benchmark suite and docs/logging.md.

- `measure_loop_cost`: what logging costs the control loop per step at a real-time rate (one
  controller step, ~3 MAVLink frames, one pose, one reference point), with the writer thread
  running concurrently, and the resulting bytes per second of flight.
- `measure_replay_summary`: time to read and summarise a long synthetic flight.
"""

from __future__ import annotations

import io
import statistics
import time
from pathlib import Path
from typing import Any

from gcs.flightlog.synthetic import synthetic_steps, write_metadata, write_step
from gcs.flightlog.writer import Compression, FlightLogWriter


def _pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(q * len(s)))]


def measure_loop_cost(
    duration_s: float = 4.0, rate_hz: float = 250.0, compression: Compression = "zstd"
) -> dict[str, Any]:
    """Log a paced synthetic flight; per-step loop-thread cost in microseconds and log size.

    Steps are generated beforehand, so only the FlightLogWriter calls are timed.
    """
    steps = list(synthetic_steps(duration_s, rate_hz))
    buf = io.BytesIO()
    writer = FlightLogWriter(buf, compression=compression)
    write_metadata(writer)
    period = 1.0 / rate_hz
    costs: list[float] = []
    calls = 0
    t_next = time.perf_counter()
    for step in steps:
        while True:  # pace like the control loop: sleep, then spin the last 0.2 ms
            remaining = t_next - time.perf_counter()
            if remaining <= 0:
                break
            if remaining > 2e-4:
                time.sleep(remaining - 2e-4)
        t_next += period
        t0 = time.perf_counter_ns()
        write_step(writer, step)
        costs.append((time.perf_counter_ns() - t0) / 1e3)
        calls += len(step.frames) + 3
    t_close = time.perf_counter()
    writer.close()
    close_s = time.perf_counter() - t_close
    size = len(buf.getvalue())
    return {
        "rate_hz": rate_hz,
        "steps": len(steps),
        "calls_per_step": calls / max(len(steps), 1),
        "loop_cost_us_mean": statistics.fmean(costs),
        "loop_cost_us_p50": _pct(costs, 0.5),
        "loop_cost_us_p99": _pct(costs, 0.99),
        "loop_cost_us_max": max(costs),
        "close_s": close_s,
        "bytes": size,
        "bytes_per_s_of_flight": size / duration_s,
        "compression": compression,
        "dropped": writer.dropped,
        "error": writer.error,
    }


def write_long_log(path: Path, duration_s: float, rate_hz: float = 250.0) -> int:
    """A synthetic flight of `duration_s` written as fast as possible (not paced)."""
    with FlightLogWriter(path, max_queue=10**9) as writer:
        write_metadata(writer)
        n = 0
        for step in synthetic_steps(duration_s, rate_hz):
            write_step(writer, step)
            n += 1
    return n


def measure_replay_summary(path: Path) -> dict[str, Any]:
    """Time `gcs replay LOG` (read + summary) on an existing log."""
    from gcs.flightlog.reader import read_log
    from gcs.flightlog.summary import SUMMARY_TOPICS, summarize

    t0 = time.perf_counter()
    result = read_log(path, topics=SUMMARY_TOPICS)
    t1 = time.perf_counter()
    summary = summarize(result)
    t2 = time.perf_counter()
    return {
        "file_bytes": path.stat().st_size,
        "flight_s": summary["duration_s"],
        "read_s": t1 - t0,
        "summary_s": t2 - t1,
        "total_s": t2 - t0,
    }
