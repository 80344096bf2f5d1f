"""Where the flights run: in this process, over a local process pool, or on `dask.distributed`.

The campaign is cut into chunks, each one law on a run of consecutive samples. A chunk is a pure
function of its description (configuration, law, samples with their seeds, engine): whoever
runs it, whenever, the rows are the same, so
- the results of a campaign do not depend on the executor or the number of workers (rows are
  put back in (law, sample) order);
- on Dask a worker lost mid-campaign only costs its chunks, which the scheduler runs again
  elsewhere: each chunk is one task whose key is derived from the chunk itself, its result is
  kept once per key, so nothing is lost and nothing duplicated.

`dask` and `distributed` are an extra (`pip install flatsmc[cluster]`); without them
`--executor dask` is a one-line error saying so.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing import get_context
from typing import Any, Literal

from gcs.errors import UserError
from gcs.sweep.scenario import CampaignConfig
from gcs.sweep.space import Sample

Engine = Literal["batched", "single", "wire"]
ENGINES: tuple[str, ...] = ("batched", "single", "wire")
Row = dict[str, Any]
Progress = Callable[["Chunk", list[Row]], None]


@dataclass(frozen=True)
class Chunk:
    """One law on consecutive samples: the unit of work (and of loss on a cluster)."""

    cfg: CampaignConfig
    law: str
    samples: tuple[Sample, ...]
    engine: Engine

    @property
    def key(self) -> str:
        """A name unique to the chunk's content (the Dask task key)."""
        text = repr(
            (
                self.cfg,
                self.law,
                [(s.index, s.seed, sorted(s.values.items())) for s in self.samples],
                self.engine,
            )
        )
        digest = hashlib.sha1(text.encode()).hexdigest()[:16]
        return f"flatsmc-sweep-{self.law}-{self.samples[0].index}-{digest}"


def run_chunk(chunk: Chunk) -> list[Row]:
    """Fly every sample of the chunk; one row per flight, in sample order.

    The batched engine flies what it has a batched form for (`gcs.sweep.laws.batchable`),
    validation included: a setpoint outside the tilt/thrust bounds is rebuilt from the law's
    thrust vector exactly as the scalar law does (docs/theory.md Part III section 6), so a
    clamped flight is the same flight on both paths (tests/slow/test_sweep_equivalence.py)."""
    from gcs.sweep.laws import batchable
    from gcs.sweep.scenario import build_setup

    if chunk.engine == "wire":
        return [_fly_wire(chunk, s) for s in chunk.samples]
    setups = [build_setup(chunk.cfg, chunk.law, s) for s in chunk.samples]
    if chunk.engine == "single" or not all(batchable(s.law) for s in setups):
        # the reference path; also any law (or law option) that has no batched form yet
        return [_fly_one(chunk, s) for s in chunk.samples]
    from gcs.sweep.engine import fly_setups

    t0 = time.perf_counter()
    metrics = fly_setups(chunk.cfg, setups)
    wall = (time.perf_counter() - t0) / len(chunk.samples)
    return [_row(chunk.law, s, m, wall) for s, m in zip(chunk.samples, metrics, strict=True)]


def _fly_one(chunk: Chunk, s: Sample) -> Row:
    """One flight on the one-by-one reference path (`gcs.sweep.single`)."""
    from gcs.sweep.scenario import build_setup
    from gcs.sweep.single import fly_single, single_metrics

    flight = fly_single(chunk.cfg, build_setup(chunk.cfg, chunk.law, s))
    return _row(chunk.law, s, single_metrics(chunk.cfg, flight), flight.wall_s)


def _fly_wire(chunk: Chunk, s: Sample) -> Row:
    """One flight over real MAVLink against a lockstep `sitl-plant` (`gcs.sweep.wire`)."""
    from gcs.sweep.wire import fly_wire, wire_metrics

    t0 = time.perf_counter()
    summary = fly_wire(chunk.cfg, chunk.law, s)
    return _row(chunk.law, s, wire_metrics(summary), time.perf_counter() - t0)


def _row(law: str, s: Sample, metrics: dict[str, float], wall_s: float) -> Row:
    return {"law": law, "sample": s.index, "seed": s.seed, **s.values, **metrics, "wall_s": wall_s}


def make_chunks(
    cfg: CampaignConfig, samples: Sequence[Sample], engine: Engine, chunk_size: int
) -> list[Chunk]:
    """Every (law, run of samples) chunk, laws in the configured order."""
    if engine not in ENGINES:
        raise UserError(f"--engine {engine!r}: expected one of {', '.join(ENGINES)}")
    if chunk_size < 1:
        raise UserError(f"--chunk {chunk_size}: must be >= 1")
    out: list[Chunk] = []
    for law in cfg.laws:
        for i in range(0, len(samples), chunk_size):
            out.append(Chunk(cfg, law, tuple(samples[i : i + chunk_size]), engine))
    return out


def _ordered(chunks: Sequence[Chunk], done: dict[str, list[Row]]) -> list[Row]:
    return [row for c in chunks for row in done[c.key]]


def run_inline(chunks: Sequence[Chunk], progress: Progress | None = None) -> list[Row]:
    """Every chunk in this process, in order."""
    done: dict[str, list[Row]] = {}
    for c in chunks:
        done[c.key] = run_chunk(c)
        if progress is not None:
            progress(c, done[c.key])
    return _ordered(chunks, done)


def run_local(chunks: Sequence[Chunk], workers: int, progress: Progress | None = None) -> list[Row]:
    """Chunks over a pool of `workers` processes (spawned: no fork of a threaded parent).

    An exception here (Ctrl-C, SIGTERM as `gcs.interrupts.Terminated`, an error) stops the
    pool at once: pending chunks are cancelled and the workers terminated (`_stop_pool`),
    not waited for; what `progress` was given is all that finished."""
    if workers <= 1 or len(chunks) == 1:
        return run_inline(chunks, progress)
    done: dict[str, list[Row]] = {}
    pool = ProcessPoolExecutor(
        max_workers=workers, mp_context=get_context("spawn"), initializer=_worker_init
    )
    try:
        pending = {pool.submit(run_chunk, c): c for c in chunks}
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                c = pending.pop(fut)
                done[c.key] = fut.result()
                if progress is not None:
                    progress(c, done[c.key])
    except BaseException:
        _stop_pool(pool)
        raise
    pool.shutdown(wait=True)
    return _ordered(chunks, done)


def _worker_init() -> None:
    """In a pool worker: ignore SIGINT (a Ctrl-C reaches the whole process group; the parent
    decides, it terminates the workers) and on SIGTERM kill the worker's own child processes
    (`--wire`: the emulator and `gcs fly`) and exit at once, without a traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _worker_terminated)


def _worker_terminated(signum: int, frame: Any) -> None:
    wire = sys.modules.get("gcs.sweep.wire")
    if wire is not None:
        wire.kill_live()
    os._exit(128 + signum)


STOP_GRACE_S = 2.0
"""Wall-clock seconds a terminated worker gets to exit before it is killed."""


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started, SIGTERM every worker, SIGKILL any still alive after
    `STOP_GRACE_S` (wall clock), then let the executor's threads go."""
    # the executor's own table of worker processes (no public accessor; a copy, it shrinks)
    procs = list(dict(getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)  # shutdown forgets it
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        with contextlib.suppress(OSError, ValueError):
            proc.terminate()
    deadline = time.monotonic() + STOP_GRACE_S
    for proc in procs:
        with contextlib.suppress(OSError, ValueError):
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.kill()
                proc.join(1.0)
    # Wait for the executor's manager thread to see the workers gone and close its wake-up
    # pipe now: left running, it closes that pipe while the interpreter's exit hook
    # (concurrent.futures.process._python_exit) writes to it, and CPython 3.11 prints an
    # "OSError: [Errno 9] Bad file descriptor" traceback after the stop message.
    if manager is not None:
        manager.join(STOP_GRACE_S)


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)))


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise UserError(
            "--executor dask needs dask and distributed: pip install 'flatsmc[cluster]'"
        ) from None
    return distributed


def parse_executor(text: str) -> tuple[str, str | None]:
    """('local'|'dask', scheduler address or None) from `local`, `dask` or `dask://HOST:PORT`."""
    if text in ("local", "dask"):
        return text, None
    if text.startswith("dask://"):
        addr = text[len("dask://") :]
        host, colon, port = addr.rpartition(":")
        if not colon or not host or not port.isdigit():
            raise UserError(f"--executor {text!r}: expected dask://HOST:PORT")
        return "dask", f"tcp://{addr}"
    raise UserError(f"--executor {text!r}: expected local, dask or dask://HOST:PORT")


def run_dask(
    chunks: Sequence[Chunk],
    address: str | None,
    workers: int,
    progress: Progress | None = None,
    client: Any = None,
) -> list[Row]:
    """Chunks as Dask tasks: on `client` if given, else on the scheduler at `address`, else on
    a `LocalCluster` of `workers` processes on 127.0.0.1 started (and stopped) here."""
    distributed = _import_distributed()
    if client is not None:
        return _gather(client, chunks, progress, distributed)
    if address is not None:
        try:
            with distributed.Client(address, timeout="10s") as c:
                return _gather(c, chunks, progress, distributed)
        except OSError as exc:
            raise UserError(f"dask scheduler {address}: cannot connect ({exc})") from None
    with (
        distributed.LocalCluster(
            n_workers=max(1, workers),
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster) as c,
    ):
        return _gather(c, chunks, progress, distributed)


def _gather(
    client: Any, chunks: Sequence[Chunk], progress: Progress | None, distributed: Any
) -> list[Row]:
    by_key = {c.key: c for c in chunks}
    futures = [client.submit(run_chunk, c, key=c.key, pure=False, retries=2) for c in chunks]
    done: dict[str, list[Row]] = {}
    try:
        for fut, rows in _as_completed(distributed, futures):
            c = by_key[fut.key]
            if c.key in done:  # pragma: no cover - a key's result arrives once
                continue
            done[c.key] = rows
            if progress is not None:
                progress(c, rows)
    except BaseException:
        # Ctrl-C / SIGTERM: what is queued or running on the cluster is not ours any more
        with contextlib.suppress(Exception):
            client.cancel(futures)
        raise
    return _ordered(chunks, done)


def _as_completed(distributed: Any, futures: list[Any]) -> Iterator[tuple[Any, Any]]:
    yield from distributed.as_completed(futures, with_results=True)
