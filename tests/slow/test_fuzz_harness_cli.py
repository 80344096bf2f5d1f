"""`python -m fuzz run` end to end, coverage-guided (atheris, a dev dependency on Linux): every
target runs in its own child under libFuzzer, the JSON report has the figures docs/reliability.md
quotes, and no target finds anything new. A bounded run (about half a minute); the
1,000,000-frame runs are the harness's own (docs/reliability.md, "Fuzzing")."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("atheris", reason="atheris ships Linux wheels only (pyproject dev extra)")

pytestmark = pytest.mark.slow


def test_atheris_run_of_every_target(tmp_path: Path) -> None:
    out = tmp_path / "fuzz.json"
    res = subprocess.run(
        [sys.executable, "-m", "fuzz", "run", "all", "--engine", "atheris", "--seed", "5",
         "--frames", "6000", "--files", "30", "--check-every", "2000",
         "--crash-dir", str(tmp_path / "crashes"), "--json", str(out)],
        capture_output=True, text=True, timeout=600, cwd=tmp_path,
    )  # fmt: skip
    assert res.returncode == 0, res.stdout + res.stderr[-3000:]
    reports = {r["target"]: r for r in json.loads(out.read_text())}
    assert set(reports) == {
        "gcs-link",
        "emulator-px4",
        "emulator-ardupilot",
        "toml",
        "mcap",
        "wire-parse",
    }
    for name, r in reports.items():
        assert r["ok"] and r["fatal"] is None, (name, r.get("fatal"))
        assert r["engine"] == "atheris" and r["coverage"]["edges"] > 100, (name, r)
        assert r["rss_growth_after_warmup_mib"] <= 64
    for name in ("gcs-link", "emulator-px4", "emulator-ardupilot", "wire-parse"):
        r = reports[name]
        assert r["count"] >= 6_000 and r["genuine_checks"] >= 3
