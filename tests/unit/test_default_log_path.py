"""`gcs fly` without --log names its log runs/YYYYmmdd-HHMMSS.mcap; two flights started in the
same second (two terminals, or the test suite's two workers) get two files, never one shared."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.commands import fly


def test_flights_in_the_same_second_get_their_own_logs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(fly.time, "strftime", lambda fmt: "20261217-120000")
    runs = tmp_path / "runs"
    first, second, third = (fly.default_log_path(runs) for _ in range(3))
    assert [p.name for p in (first, second, third)] == [
        "20261217-120000.mcap", "20261217-120000-2.mcap", "20261217-120000-3.mcap",
    ]  # fmt: skip
    assert all(p.exists() for p in (first, second, third))


def test_an_existing_log_is_never_reused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fly.time, "strftime", lambda fmt: "20261217-120000")
    (tmp_path / "20261217-120000.mcap").write_bytes(b"an earlier flight")
    path = fly.default_log_path(tmp_path)
    assert path.name == "20261217-120000-2.mcap"
    assert (tmp_path / "20261217-120000.mcap").read_bytes() == b"an earlier flight"
