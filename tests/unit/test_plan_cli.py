"""`gcs plan`: text report, --json, --plot, exit codes 0 / 1 / 2, and the console script."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.cli import main
from gcs.mission import DEFAULT_MISSION

DATA = Path(__file__).resolve().parents[1] / "data"
JSON_KEYS = {
    "duration_s",
    "segments",
    "solve_time_s",
    "feasible",
    "max_speed_m_s",
    "max_acc_m_s2",
    "max_tilt_deg",
    "max_body_rate_rad_s",
    "min_thrust_n",
    "max_thrust_n",
}


def test_paper_mission_text_report(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", str(DEFAULT_MISSION)]) == 0
    out = capsys.readouterr().out
    assert "10.000 s" in out and "1 segment" in out and "solve time" in out
    for label in ("max speed", "max tilt", "max thrust", "min thrust", "max body rate"):
        assert label in out
    assert "feasible    yes" in out


def test_json_is_one_object_with_the_documented_keys(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", str(DEFAULT_MISSION), "--json"]) == 0
    out = capsys.readouterr().out
    doc = json.loads(out)
    assert doc.keys() >= JSON_KEYS
    assert doc["feasible"] is True and doc["segments"] == 1 and doc["duration_s"] == 10.0
    assert 0.0 < doc["min_thrust_n"] < doc["max_thrust_n"] < 9.81
    assert len(out.strip().splitlines()) == 1


def test_infeasible_mission_exits_1_and_names_the_violation(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["plan", str(DATA / "missions_too_fast.toml"), "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["feasible"] is False
    bad = {c["name"] for c in doc["checks"] if not c["ok"]}
    assert "tilt" in bad and doc["max_tilt_deg"] > 35.0


def test_bad_input_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(DEFAULT_MISSION.read_text().replace("duration_s = 10.0", "duration_s = -1.0"))
    assert main(["plan", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert str(f) in err and "[trajectory].duration_s" in err and "-1.0" in err


def test_plot_writes_a_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "plan.png"
    assert main(["plan", str(DEFAULT_MISSION), "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert str(png) in capsys.readouterr().out


def test_help_has_an_example(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["plan", "--help"])
    assert info.value.code == 0
    assert "gcs plan missions/paper.toml" in capsys.readouterr().out


def test_installed_console_script() -> None:
    exe = shutil.which("gcs", path=str(Path(sys.executable).parent)) or shutil.which("gcs")
    assert exe is not None, "the gcs console script is not installed"
    proc = subprocess.run(
        [exe, "plan", str(DEFAULT_MISSION), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["feasible"] is True
    bad = subprocess.run(
        [exe, "plan", str(DATA / "does_not_exist.toml")],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert bad.returncode == 2 and "not found" in bad.stderr
