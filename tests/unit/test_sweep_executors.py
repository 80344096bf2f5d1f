"""Chunking and executor selection (gcs/sweep/executors.py): chunks are content-keyed and
ordered, executor strings parse or fail in one line, a missing Dask says how to install it."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from gcs.errors import UserError
from gcs.mission import DEFAULT_MISSION
from gcs.sweep.executors import make_chunks, parse_executor, run_dask
from gcs.sweep.scenario import CampaignConfig
from gcs.sweep.space import parse_space, sample_space


def test_executor_strings() -> None:
    assert parse_executor("local") == ("local", None)
    assert parse_executor("dask") == ("dask", None)
    assert parse_executor("dask://10.0.0.5:8786") == ("dask", "tcp://10.0.0.5:8786")
    for bad in ("dask://host", "dask://:8786", "ray", "dask://h:port"):
        with pytest.raises(UserError, match="--executor"):
            parse_executor(bad)


def test_chunks_cover_every_law_and_sample_once_with_stable_keys() -> None:
    cfg = CampaignConfig(Path(DEFAULT_MISSION), ("smc2", "se3"))
    samples = sample_space(parse_space("mass=-30%..+30%"), 10, 3)
    chunks = make_chunks(cfg, samples, "batched", 4)
    assert [(c.law, [s.index for s in c.samples]) for c in chunks] == [
        ("smc2", [0, 1, 2, 3]), ("smc2", [4, 5, 6, 7]), ("smc2", [8, 9]),
        ("se3", [0, 1, 2, 3]), ("se3", [4, 5, 6, 7]), ("se3", [8, 9]),
    ]  # fmt: skip
    again = make_chunks(cfg, sample_space(parse_space("mass=-30%..+30%"), 10, 3), "batched", 4)
    assert [c.key for c in chunks] == [c.key for c in again]
    assert len({c.key for c in chunks}) == len(chunks)
    other = make_chunks(cfg, sample_space(parse_space("mass=-30%..+30%"), 10, 4), "batched", 4)
    assert not {c.key for c in chunks} & {c.key for c in other}
    with pytest.raises(UserError, match="--engine"):
        make_chunks(cfg, samples, "quantum", 4)  # type: ignore[arg-type]


def test_missing_dask_is_a_one_line_hint(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(UserError, match=r"pip install 'flatsmc\[cluster\]'"):
        run_dask([], None, 2)
