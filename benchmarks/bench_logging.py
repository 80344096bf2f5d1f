"""MCAP logging: cost on the loop thread per control step, bytes per second of flight, and how
fast a log is read back and summarised (x real time), and how closely `gcs replay --to` keeps
the recorded timing at speed 1 (measured at a receiving socket, as a viewer would see it).

The flight is the logging helper's synthetic 250 Hz flight (`gcs.flightlog.synthetic`: the same
calls the flight loop makes per step - MAVLink frames in and out, the controller step record,
pose and reference). Steps are generated before timing; the loop-thread row then paces them at
250 Hz in real time while the writer thread runs, so GIL hand-overs to the writer are counted.
"""

from __future__ import annotations

import json
import socket
import subprocess
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.harness import Bench, Context, Measurement, RowSpec, Skip, Target, require
from benchmarks.procs import LOOPBACK, script, stop

STEP = "logging.step_cost_loop_thread"
STEP_PER_CALL = "logging.step_cost_loop_thread_per_call"
BYTES = "logging.bytes_per_s_of_flight"
READ = "logging.read_speed"
SUMMARY = "logging.replay_summary_speed"
REEMIT = "logging.reemit_timing_error_ms"
RATE_HZ = 250.0


def _summary_fn() -> Any:
    """`gcs replay`'s summary of a log file (read + summarise), or None if not there yet."""
    try:
        summary = require("gcs.flightlog.summary", "summarize")
        fl = require("gcs.flightlog", "read_log")
    except Skip:
        return None

    def summarize_file(path: Path) -> Any:
        return summary.summarize(fl.read_log(path))

    summarize_file.__qualname__ = "read_log + gcs.flightlog.summary.summarize"
    return summarize_file


def _paced_costs(fl: Any, syn: Any, steps: list[Any], path: Path,
                 batched: bool) -> tuple[list[float], Any, float]:  # fmt: skip
    """Loop-thread us of each step's log calls, paced at RATE_HZ with the writer thread
    running (batched: the step's items handed over once, that hand-over counted)."""
    period = 1.0 / RATE_HZ
    writer = fl.FlightLogWriter(path, batched=batched)
    syn.write_metadata(writer)
    costs: list[float] = []
    t_next = time.perf_counter() + period
    for step in steps:
        remaining = t_next - time.perf_counter()
        if remaining > 0:
            time.sleep(remaining)
        t_next += period
        t0 = time.perf_counter_ns()
        syn.write_step(writer, step)
        writer.handoff()
        costs.append((time.perf_counter_ns() - t0) * 1e-3)
    t_close = time.perf_counter()
    writer.close()
    return costs, writer, time.perf_counter() - t_close


def bench_logging(ctx: Context) -> Mapping[str, Measurement | str]:
    fl = require("gcs.flightlog", "FlightLogWriter", "read_log")
    syn = require("gcs.flightlog.synthetic", "synthetic_steps", "write_step", "write_metadata")
    out: dict[str, Measurement | str] = {}
    paced_s = ctx.pickf(10.0, 2.0)
    steps = list(syn.synthetic_steps(paced_s, RATE_HZ))
    with tempfile.TemporaryDirectory(prefix="flatsmc-bench-") as tmp:
        path = Path(tmp) / "paced.mcap"
        # the per-call path first (one deque put per call, the writer polling), then the
        # product's (a batch a cycle, handed over before the loop sleeps), same steps
        per_call, _, _ = _paced_costs(fl, syn, steps, Path(tmp) / "per_call.mcap", False)
        costs, writer, close_s = _paced_costs(fl, syn, steps, path, True)
        size = path.stat().st_size
        extra = {
            "steps": len(steps),
            "rate_hz": RATE_HZ,
            "dropped": writer.dropped,
            "writer_error": writer.error,
            "close_s": round(close_s, 3),
        }
        out[STEP] = Measurement(costs, {**extra, "batched": True}, include_p99=True)
        out[STEP_PER_CALL] = Measurement(per_call, {"steps": len(steps)}, include_p99=True)
        out[BYTES] = Measurement(
            [size / paced_s], {"file_bytes": size, "flight_s": paced_s, "rate_hz": RATE_HZ}
        )

        # Read back / summarise a longer flight (written unpaced with simulated timestamps).
        long_s = ctx.pickf(120.0, 10.0)
        lpath = Path(tmp) / "long.mcap"
        w2 = fl.FlightLogWriter(lpath, max_queue=10_000_000)
        syn.write_metadata(w2)
        for step in syn.synthetic_steps(long_s, RATE_HZ):
            syn.write_step(w2, step)
        w2.close()
        repeats = ctx.pick(3, 1)
        speeds: list[float] = []
        for _ in range(repeats):
            r0 = time.perf_counter()
            res = fl.read_log(lpath)
            speeds.append(long_s / (time.perf_counter() - r0))
        out[READ] = Measurement(
            speeds,
            {
                "flight_s": long_s,
                "file_bytes": lpath.stat().st_size,
                "messages": res.total_messages,
                "complete": bool(res.complete),
            },
        )
        summarize = _summary_fn()
        if summarize is None:
            out[SUMMARY] = "no replay summary function in gcs.flightlog yet"
        else:
            speeds = []
            for _ in range(repeats):
                r0 = time.perf_counter()
                summarize(lpath)
                speeds.append(long_s / (time.perf_counter() - r0))
            out[SUMMARY] = Measurement(
                speeds,
                {"flight_s": long_s, "function": summarize.__qualname__},
            )
        try:
            out[REEMIT] = _reemit_timing(ctx, Path(tmp))
        except Skip as exc:
            out[REEMIT] = str(exc)
    return out


def _reemit_timing(ctx: Context, tmp: Path) -> Measurement:
    """`gcs replay LOG --to udpout:...` at speed 1 against a plain socket on 127.0.0.1.

    Each datagram is time-stamped on arrival; its error is (arrival - log time) minus the median
    of that difference (the constant transport latency), in ms.
    """
    fl = require("gcs.flightlog", "FlightLogWriter", "read_log")
    syn = require("gcs.flightlog.synthetic", "write_synthetic_flight")
    rp = require("gcs.flightlog.replay", "vehicle_frames")
    flight_s = ctx.pickf(10.0, 2.0)
    path = tmp / "reemit.mcap"
    with fl.FlightLogWriter(path) as writer:
        syn.write_synthetic_flight(writer, flight_s, RATE_HZ)
    frames = rp.vehicle_frames(fl.read_log(path))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    sock.bind((LOOPBACK, 0))
    sock.settimeout(0.5)
    port = int(sock.getsockname()[1])
    argv = [*script("gcs"), "replay", str(path), "--to", f"udpout:{LOOPBACK}:{port}", "--json"]
    proc = subprocess.Popen(
        argv,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    arrivals: list[int] = []
    datagrams: list[bytes] = []
    deadline = time.monotonic() + flight_s + 60.0
    try:
        while len(arrivals) < len(frames) and time.monotonic() < deadline:
            try:
                data = sock.recv(65535)
            except TimeoutError:
                if proc.poll() is not None:
                    break
                continue
            arrivals.append(time.perf_counter_ns())
            datagrams.append(data)
        out, err = proc.communicate(timeout=30.0)
    finally:
        stop(proc)
        sock.close()
    if proc.returncode != 0:
        raise RuntimeError(f"gcs replay --to exited {proc.returncode}: {err.decode().strip()}")
    n = min(len(arrivals), len(frames))
    lag = np.array([arrivals[i] - frames[i][0] for i in range(n)], dtype=np.int64)
    err_ms = np.abs(lag - np.median(lag)) * 1e-6
    reemit = json.loads(out)["reemit"]
    return Measurement(
        err_ms,
        {
            "flight_s": flight_s,
            "frames_sent": len(frames),
            "frames_received": len(arrivals),
            "in_order_byte_identical": datagrams == [raw for _t, raw in frames],
            "max_ms": round(float(err_ms.max()), 3) if n else None,
            "sender_max_late_ms": reemit["max_late_ms"],
        },
        include_p99=True,
    )


BENCHES = [
    Bench(
        "logging",
        (
            RowSpec(
                STEP,
                "us",
                target=Target("<=", 20.0),
                description="loop-thread time of one step's log calls + its batch hand-over, "
                "paced at 250 Hz",
            ),
            RowSpec(
                STEP_PER_CALL,
                "us",
                description="the same with one queue put per call (the path before issue 18)",
            ),
            RowSpec(BYTES, "B/s", description="MCAP file size per second of 250 Hz flight"),
            RowSpec(READ, "x", description="read_log of a 250 Hz flight, x real time"),
            RowSpec(SUMMARY, "x", description="replay summary of a 250 Hz flight, x real time"),
            RowSpec(
                REEMIT,
                "ms",
                target=Target("<=", 5.0, stat="p99"),  # issue 6: within 5 ms at speed 1
                description="gcs replay --to at speed 1: arrival minus log time, minus its median",
            ),
        ),
        bench_logging,
    ),
]
