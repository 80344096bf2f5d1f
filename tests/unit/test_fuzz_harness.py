"""The harness's oracles work: a crash, a hang, a lost genuine frame and memory growth fail the
run and save the input; a known finding is counted and the run goes on."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pytest

from fuzz import engine
from fuzz.engine import Budget, run_random
from fuzz.link_targets import CheckResult, Finding
from fuzz.registry import TARGETS, TargetSpec


class _Planted:
    """A target that misbehaves on inputs whose first byte is `bad`."""

    def __init__(self, bad: int, how: str) -> None:
        self.bad, self.how = bad, how
        self.hoard: list[bytes] = []

    def one_input(self, data: bytes) -> int:
        if data[0] == self.bad:
            if self.how == "crash":
                raise ZeroDivisionError("planted")
            if self.how == "hang":
                time.sleep(2.0)
            if self.how == "known":
                raise Finding("odometry-future-timestamp-latch: planted")
        if self.how == "leak":
            self.hoard.append(b"\x01" * (1 << 19))  # 512 KiB per input, kept (pages touched)
        return 10

    def genuine_check(self) -> CheckResult:
        if self.how == "lost":
            raise Finding("genuine frame not taken (planted)")
        return CheckResult(1)


@pytest.fixture
def planted(monkeypatch: pytest.MonkeyPatch) -> Any:
    def register(how: str, bad: int = 7) -> str:
        spec = TargetSpec("planted", "frames", lambda seed: _Planted(bad, how), (), (), "test")
        monkeypatch.setitem(TARGETS, "planted", spec)
        return "planted"

    return register


def test_a_crash_stops_the_run_and_saves_the_input(planted: Any, tmp_path: Path) -> None:
    report = run_random(planted("crash"), Budget(count=100_000), seed=1, crash_dir=tmp_path)
    assert not report["ok"] and report["fatal"]["kind"] == "finding"
    assert "ZeroDivisionError: planted" in report["fatal"]["error"]
    saved = Path(report["fatal"]["input"]).read_bytes()
    assert saved[:1] == b"\x07"
    assert "planted" in Path(report["fatal"]["input"]).with_suffix(".txt").read_text()


def test_a_hang_is_caught_by_the_alarm(
    planted: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(engine, "HANG_S", 0.3)
    report = run_random(planted("hang"), Budget(count=100_000), seed=1, crash_dir=tmp_path)
    assert not report["ok"] and report["fatal"]["kind"] == "hang"


def test_a_known_finding_is_counted_and_the_run_goes_on(planted: Any, tmp_path: Path) -> None:
    report = run_random(planted("known"), Budget(count=20_000), seed=1, crash_dir=tmp_path)
    assert report["ok"] and report["count"] >= 20_000
    assert report["known_findings"]["odometry-future-timestamp-latch"] > 0


def test_a_lost_genuine_frame_fails_the_run(planted: Any, tmp_path: Path) -> None:
    report = run_random(
        planted("lost"), Budget(count=50_000), seed=1, crash_dir=tmp_path, check_every=1_000
    )
    assert not report["ok"] and "genuine frame not taken" in report["fatal"]["error"]


def test_memory_growth_fails_the_run(planted: Any, tmp_path: Path) -> None:
    report = run_random(planted("leak", bad=-1), Budget(count=3_000), seed=1, crash_dir=tmp_path)
    assert report["fatal"] is None
    assert report["rss_growth_after_warmup_mib"] > engine.RSS_GROWTH_LIMIT_MIB
    assert not report["ok"] and "RSS grew" in report["memory_growth"]


def test_cli_lists_targets_and_refuses_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    from fuzz.__main__ import main

    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in ("gcs-link", "emulator-px4", "toml", "mcap"))
    assert main(["run", "no-such-target", "--frames", "10"]) == 2
    assert main(["run", "gcs-link"]) == 2  # no budget
    err = capsys.readouterr().err
    assert "unknown target 'no-such-target'" in err and "give --frames" in err
