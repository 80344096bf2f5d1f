"""`gcs sweep` on dask.distributed: a 2-worker LocalCluster (processes, 127.0.0.1) gives the
same rows as the local executor for the same seed, and a worker killed (SIGKILL) in the middle
of a campaign loses no result and duplicates none (its chunks run again elsewhere)."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from typing import Any

import pytest
from mission_toml import SWEEP_HOP_TOML

from gcs.sweep.executors import Chunk, make_chunks, run_dask, run_inline
from gcs.sweep.scenario import CampaignConfig
from gcs.sweep.space import parse_space, sample_space

distributed = pytest.importorskip("distributed")
pytestmark = [pytest.mark.integration, pytest.mark.timeout(900)]

HOP = SWEEP_HOP_TOML


@pytest.fixture(scope="module")
def chunks(tmp_path_factory: pytest.TempPathFactory) -> list[Chunk]:
    mission = tmp_path_factory.mktemp("dask") / "hop.toml"
    mission.write_text(HOP)
    cfg = CampaignConfig(mission, ("smc2", "se3"), hold_after_s=0.25)
    samples = sample_space(parse_space("mass=-30%..+30%,inertia=-30%..+30%,noise=on"), 4, 7)
    return make_chunks(cfg, samples, "batched", 1)


@pytest.fixture(scope="module")
def local(chunks: list[Chunk]) -> list[dict[str, Any]]:
    return run_inline(chunks)


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster) as c,
    ):
        yield c


def _key(rows: list[dict[str, Any]]) -> list[tuple[Any, ...]]:
    """Every value but the wall time, NaN made comparable (repr keeps every bit)."""
    return [tuple((k, repr(v)) for k, v in sorted(r.items()) if k != "wall_s") for r in rows]


def test_dask_equals_local_for_the_same_seed(
    chunks: list[Chunk], local: list[dict[str, Any]], client: Any
) -> None:
    on_dask = run_dask(chunks, None, 2, client=client)
    assert len(local) == 8
    assert _key(on_dask) == _key(local)


def test_a_worker_killed_mid_campaign_loses_and_duplicates_nothing(
    chunks: list[Chunk], local: list[dict[str, Any]], client: Any
) -> None:
    pids = client.run(os.getpid)
    assert len(pids) == 2
    seen: list[str] = []
    killed: list[int] = []

    def progress(chunk: Chunk, rows: list[dict[str, Any]]) -> None:
        seen.append(chunk.key)
        if not killed:
            victim = sorted(pids.values())[0]
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

    rows = run_dask(chunks, None, 2, progress, client=client)
    assert killed, "no chunk finished"
    assert len(seen) == len(set(seen)) == len(chunks)
    assert _key(rows) == _key(local)
    assert sorted((r["law"], r["sample"]) for r in rows) == sorted(
        (law, i) for law in ("smc2", "se3") for i in range(4)
    )
    client.wait_for_workers(2, timeout=60)  # the nanny restarted the killed worker
    assert killed[0] not in client.run(os.getpid).values()
