"""Campaign throughput (`gcs sweep`): flights per minute of the paper mission (10 s + 1 s hold,
250 Hz control, 1 kHz physics, full plant, smc2) with mass/inertia +-30 %, sensor noise, wind
0..6 m/s with 1.5 m/s turbulence and 0..40 ms link delay, on

- the local executor (batched engine, a process pool over every core),
- the same flights one by one with `gcs.sim.run_closed_loop` in one process (the reference),
- dask.distributed on a 2-worker LocalCluster (127.0.0.1, processes), started before timing
  (its start-up is its own row), with the same chunks.

The ratios are rows too: batched over one-by-one (target >= 10x), local over Dask (target
<= 1.5; what is above 1 is Dask's scheduling and transfer overhead, measured, not guessed).
"""

from __future__ import annotations

import importlib
import resource
import time
from collections.abc import Mapping
from typing import Any

from benchmarks.harness import Bench, Context, Measurement, RowSpec, Target, require

LOCAL = "sweep.local_flights_per_min"
SINGLE = "sweep.one_by_one_flights_per_min"
SPEEDUP = "sweep.local_over_one_by_one"
DASK = "sweep.dask_localcluster_flights_per_min"
DASK_RATIO = "sweep.local_over_dask"
DASK_START = "sweep.dask_localcluster_start_s"
VARY = "mass=-30%..+30%,inertia=-30%..+30%,noise=on,wind=0..6,gust=0..1.5,delay_ms=0..40"


def _campaign(n: int) -> tuple[Any, list[Any]]:
    scenario = require("gcs.sweep.scenario", "CampaignConfig")
    space = require("gcs.sweep.space", "parse_space", "sample_space")
    mission = require("gcs.mission", "DEFAULT_MISSION")
    cfg = scenario.CampaignConfig(mission.DEFAULT_MISSION, ("smc2",))
    return cfg, space.sample_space(space.parse_space(VARY), n, 7)


def bench_sweep(ctx: Context) -> Mapping[str, Measurement | str]:
    ex = require("gcs.sweep.executors", "make_chunks", "run_local", "run_dask")
    workers = ex.default_workers()
    n = ctx.pick(2048, 256)
    cfg, samples = _campaign(n)
    chunk = -(-n // workers)  # one chunk per worker: the largest batches
    chunks = ex.make_chunks(cfg, samples, "batched", chunk)
    out: dict[str, Measurement | str] = {}
    ctx.log(f"local executor: {n} flights, {workers} workers, chunks of {chunk}")
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    ex.run_local(chunks, workers)
    wall = time.perf_counter() - t0
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime)
    local = 60.0 * n / wall
    extra = {
        "flights": n,
        "workers": workers,
        "chunk": chunk,
        "mission": "paper",
        "vary": VARY,
        "wall_s": round(wall, 2),
        "worker_cpu_s": round(cpu, 2),
        "flights_per_cpu_min": round(60.0 * n / cpu, 1) if cpu > 0 else None,
    }
    out[LOCAL] = Measurement([local], extra)

    k = ctx.pick(6, 2)
    ctx.log(f"one by one: {k} flights with gcs.sim")
    single = ex.make_chunks(cfg, samples[:k], "single", k)
    c0, t0 = time.process_time(), time.perf_counter()
    ex.run_inline(single)
    wall1, cpu1s = time.perf_counter() - t0, time.process_time() - c0
    one = 60.0 * k / wall1
    out[SINGLE] = Measurement(
        [one], {"flights": k, "processes": 1, "flights_per_cpu_min": round(60.0 * k / cpu1s, 1)}
    )
    out[SPEEDUP] = Measurement([local / one], {"what": f"{LOCAL} / {SINGLE}"})
    out.update(_dask(ctx, ex, chunks, n, local))
    return out


def _dask(
    ctx: Context, ex: Any, chunks: list[Any], n: int, local: float
) -> dict[str, Measurement | str]:
    try:
        distributed: Any = importlib.import_module("distributed")
    except ImportError:
        why = "dask/distributed not installed (pip install 'flatsmc[cluster]')"
        return {DASK: why, DASK_RATIO: why, DASK_START: why}
    t0 = time.perf_counter()
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        client.wait_for_workers(2)
        start = time.perf_counter() - t0
        ctx.log(f"dask LocalCluster up in {start:.1f} s; {n} flights")
        t0 = time.perf_counter()
        ex.run_dask(chunks, None, 2, client=client)
        rate = 60.0 * n / (time.perf_counter() - t0)
    return {
        DASK: Measurement([rate], {"flights": n, "workers": 2, "chunks": len(chunks)}),
        DASK_RATIO: Measurement([local / rate], {"what": f"{LOCAL} / {DASK}"}),
        DASK_START: Measurement([start], {"workers": 2}),
    }


BENCHES = [
    Bench(
        "sweep",
        (
            RowSpec(
                LOCAL,
                "flights/min",
                target=Target(">=", 3000.0),
                description="gcs sweep local executor, paper mission, noise+wind+delay",
            ),
            RowSpec(
                SINGLE,
                "flights/min",
                description="the same flights one by one with gcs.sim, one process",
            ),
            RowSpec(
                SPEEDUP,
                "x",
                target=Target(">=", 10.0),
                description="local executor over one-by-one",
            ),
            RowSpec(DASK, "flights/min", description="the same chunks on a 2-worker LocalCluster"),
            RowSpec(
                DASK_RATIO,
                "x",
                target=Target("<=", 1.5),
                description="local executor over Dask (1 = no overhead)",
            ),
            RowSpec(DASK_START, "s", description="LocalCluster start-up (not in the Dask row)"),
        ),
        bench_sweep,
    ),
]
