"""`gcs sweep` end to end: a seeded campaign is reproducible run to run, bad terms exit 2 with
one line naming them, outputs are written, and the worst flights' MCAP logs replay with
`gcs replay --verify` bit for bit."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest
from mission_toml import SWEEP_HOP_TOML

pytestmark = [pytest.mark.integration, pytest.mark.timeout(900)]

HOP = SWEEP_HOP_TOML


def gcs(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", *args], capture_output=True, text=True, timeout=800
    )


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("cli") / "hop.toml"
    path.write_text(HOP)
    return path


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(fh)]


def test_campaign_is_reproducible_and_writes_everything(mission: Path, tmp_path: Path) -> None:
    common = [
        str(mission),
        "--laws",
        "smc2,smc4",
        "--n",
        "3",
        "--seed",
        "4",
        "--workers",
        "1",
        "--vary",
        "mass=-30%..+30%,inertia=-30%..+30%,noise=on,delay_ms=0..20",
        "--no-progress",
    ]
    a = gcs("sweep", *common, "--out", str(tmp_path / "a"), "--worst", "1", "--json")
    assert a.returncode == 0, a.stderr
    doc = json.loads(a.stdout)
    assert set(doc["laws"]) == {"smc2", "smc4"}
    assert doc["campaign"]["flights"] == 6
    assert doc["errors"].startswith("err_truth_*: true position")  # what the figures use
    assert {"err_est_rms_m", "thrust_tv_per_s_median"} <= set(doc["laws"]["smc2"])
    b = gcs("sweep", *common, "--out", str(tmp_path / "b"), "--worst", "0", "--no-figures")
    assert b.returncode == 0, b.stderr
    assert "smc2" in b.stdout and "flights in" in b.stdout
    ra, rb = _rows(tmp_path / "a" / "results.csv"), _rows(tmp_path / "b" / "results.csv")
    assert ra == rb and len(ra) == 6
    # the same campaign one by one (today's gcs.sim) gives the same figures within 1e-9 m
    # (here a few ulps: numpy's and libm's sin/cos of the 20 deg heading differ in the last bit)
    c = gcs(
        "sweep",
        *common,
        "--out",
        str(tmp_path / "c"),
        "--worst",
        "0",
        "--no-figures",
        "--engine",
        "single",
    )
    assert c.returncode == 0, c.stderr
    rc = _rows(tmp_path / "c" / "results.csv")
    assert [(r["law"], r["sample"], r["seed"]) for r in rc] == [
        (r["law"], r["sample"], r["seed"]) for r in ra
    ]
    figures = ("err_", "tv_", "peak_", "thrust_tv", "attitude_tv", "high_freq")
    for x, y in zip(ra, rc, strict=True):
        for key in x:
            if key.startswith(figures) and x[key] != "nan":
                assert float(y[key]) == pytest.approx(float(x[key]), rel=1e-9, abs=1e-9), key
            elif not key.startswith(figures):
                assert x[key] == y[key], key
    for name in (
        "rms_distribution.png",
        "rms_boxplot.png",
        "summary.json",
        "worst/worst_trajectories.png",
    ):
        assert (tmp_path / "a" / name).stat().st_size > 0, name
    logs = sorted((tmp_path / "a" / "worst").glob("*.mcap"))
    assert [p.name.split("_")[0] for p in logs] == ["smc2", "smc4"]
    for log in logs:
        v = gcs("replay", str(log), "--verify", "--json")
        assert v.returncode == 0, v.stderr
        assert json.loads(v.stdout)["verify"]["ok"] is True
    again = gcs("sweep", *common, "--out", str(tmp_path / "a"))
    assert again.returncode == 2 and "exists" in again.stderr


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--vary", "mass=-30..+30"], "--vary 'mass=-30..+30': mass is relative"),
        (["--vary", "wnd=0..3"], "unknown parameter 'wnd'"),
        (["--laws", "smc9"], "--laws 'smc9'"),
        (["--grid", "mass=-40%..+40%:9"], "expected two axes"),
        (["--executor", "dask://nowhere"], "expected dask://HOST:PORT"),
        (["--plant", "paper", "--vary", "wind=1..2"], "the paper plant has no aerodynamics"),
        (["--vary", "gains.smc2.xy.k=-1"], "smc2.xy.k = -1.0: must be >= 0"),
        (["--wire", "--vary", "thrust_k=-10%..+10%"], "--wire: --vary thrust_k has no sitl-plant"),
        (["--wire", "--vary", "noise=0..1"], "the emulator's noise is on or off"),
        (["--wire", "--engine", "single"], "--wire with --engine single"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    mission: Path, tmp_path: Path, args: list[str], needle: str
) -> None:
    r = gcs("sweep", str(mission), "--n", "2", "--out", str(tmp_path / "x"), *args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert not (tmp_path / "x").exists()


def test_help_shows_an_example_and_writes_nothing(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "gcs.cli", "sweep", "--help"], capture_output=True,
                       text=True, cwd=tmp_path, timeout=60)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "example" in r.stdout and "gcs sweep --laws" in r.stdout
    assert list(tmp_path.iterdir()) == []
