"""The benchmark harness: its statistics, its rows and the JSON it writes (never timings)."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path

import pytest

from benchmarks import all_benches
from benchmarks.__main__ import main
from benchmarks.harness import (
    Bench,
    Context,
    Measurement,
    RowSpec,
    Skip,
    Target,
    report,
    run_bench,
    run_suite,
    select,
    summarize,
    time_calls,
)


def test_summarize_gives_order_statistics() -> None:
    s = summarize([float(x) for x in range(101)])
    assert (s.median, s.p10, s.p90, s.p99, s.n) == (50.0, 10.0, 90.0, 99.0, 101)


def test_summarize_drops_non_finite_and_handles_empty() -> None:
    assert summarize([1.0, math.nan, 3.0, math.inf]).n == 2
    empty = summarize([])
    assert empty.n == 0 and math.isnan(empty.median)


@pytest.mark.parametrize(
    ("op", "value", "x", "met"),
    [
        ("<=", 20.0, 20.0, True),
        ("<=", 20.0, 20.1, False),
        (">=", 99.5, 99.6, True),
        ("<", 50.0, 50.0, False),
        (">", 100.0, math.nan, False),
    ],
)
def test_target_checks_its_bound(op: str, value: float, x: float, met: bool) -> None:
    assert Target(op, value).met(x) is met  # type: ignore[arg-type]


def _bench(fn: object, *specs: RowSpec) -> Bench:
    return Bench("t", specs, fn)  # type: ignore[arg-type]


def test_skip_marks_every_row_of_the_benchmark_with_the_reason() -> None:
    def fn(ctx: Context) -> Mapping[str, Measurement]:
        raise Skip("gcs.laws is not available")

    rows = run_bench(_bench(fn, RowSpec("a", "us"), RowSpec("b", "us")), Context(quick=True))
    assert [r.skipped for r in rows] == ["gcs.laws is not available"] * 2
    doc = rows[0].to_json()
    assert doc["skipped"] == "gcs.laws is not available"
    assert doc["median"] is None and doc["n"] == 0 and doc["unit"] == "us"


def test_rows_not_returned_or_returned_as_text_are_skipped() -> None:
    def fn(ctx: Context) -> Mapping[str, Measurement | str]:
        return {"a": Measurement([1.0, 2.0, 3.0]), "b": "no batched simulator"}

    a, b, c = run_bench(
        _bench(fn, RowSpec("a", "us"), RowSpec("b", "us"), RowSpec("c", "us")),
        Context(quick=True, verbose=False),
    )
    assert a.skipped is None and a.stats is not None and a.stats.median == 2.0
    assert b.skipped == "no batched simulator"
    assert c.skipped == "not measured"


def test_a_broken_benchmark_is_an_error_row_not_a_crash() -> None:
    def fn(ctx: Context) -> Mapping[str, Measurement]:
        raise ValueError("boom")

    (row,) = run_bench(_bench(fn, RowSpec("a", "us")), Context(quick=True, verbose=False))
    assert row.error == "ValueError: boom"
    assert row.to_json()["error"] == "ValueError: boom"


def test_target_and_ratio_to_limit_are_reported() -> None:
    def limit(ctx: Context) -> Mapping[str, Measurement]:
        return {"limit.x": Measurement([0.5, 0.5, 0.5])}  # ms

    def fn(ctx: Context) -> Mapping[str, Measurement]:
        return {"a": Measurement([100.0, 150.0, 200.0], {"note": "hi"}, include_p99=True)}  # us

    ctx = Context(quick=True, verbose=False)
    rows = run_suite(
        [
            _bench(limit, RowSpec("limit.x", "ms")),
            _bench(fn, RowSpec("a", "us", target=Target("<=", 100.0), limit="limit.x")),
        ],
        ctx,
    )
    doc = rows[1].to_json()
    assert doc["ratio_to_limit"] == pytest.approx(0.3)
    assert doc["target"] == "<= 100 us" and doc["met"] is False
    assert doc["note"] == "hi" and "p99" in doc
    assert set(doc) >= {"median", "p10", "p90", "unit", "n", "limit"}


def test_report_has_one_entry_per_row_plus_machine_and_suite() -> None:
    def fn(ctx: Context) -> Mapping[str, Measurement]:
        return {"a": Measurement([1.0])}

    rows = run_bench(_bench(fn, RowSpec("a", "us")), Context(quick=True))
    doc = report(rows, quick=True, wall_s=1.0)
    assert set(doc) == {"a", "machine", "suite"}
    assert set(doc["machine"]) >= {"cpu", "cores", "python", "numpy", "pymavlink", "mcap", "os"}
    json.dumps(doc, allow_nan=False)  # strict JSON: no NaN anywhere


def test_select_matches_globs_and_substrings_and_brings_in_limits() -> None:
    benches = all_benches()
    names = [r.name for b in select(benches, "mavlink.parse_odometry", quick=True) for r in b.rows]
    assert "mavlink.parse_odometry" in names
    assert "limit.pymavlink_parse_attitude" in names  # the limit it is compared with
    assert select(benches, "no-such-row", quick=True) == []


def test_row_names_are_unique_across_the_suite() -> None:
    names = [r.name for b in all_benches() for r in b.rows]
    assert len(names) == len(set(names))


def test_time_calls_returns_one_positive_sample_per_repeat() -> None:
    samples = time_calls(lambda: sum(range(10)), repeats=4, min_repeat_s=0.001)
    assert len(samples) == 4 and all(s > 0 for s in samples)


def test_quick_run_of_a_cheap_subset_writes_valid_json(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    code = main(["--quick", "--quiet", "--only", "mavlink.*", "--json", str(out)])
    assert code == 0
    doc = json.loads(out.read_text())
    assert doc["suite"]["quick"] is True
    for name in ("mavlink.pack_set_attitude_target", "mavlink.parse_odometry"):
        row = doc[name]
        assert row["unit"] == "us" and row["n"] > 0
        assert row["p10"] <= row["median"] <= row["p90"]
        assert row["limit"] == "limit.pymavlink_parse_attitude"
    assert "machine" in doc
