"""Mission, vehicle, gains and plant-parameter TOML from untrusted sources: bounded reads, one
printable line per error, never a traceback (docs/reliability.md, "Untrusted files")."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from flightdefs.paths import bundled_data_dir
from fuzz.engine import Budget, run_random
from fuzz.file_targets import MAX_ERROR_CHARS
from gcs.cli import main as gcs_main
from gcs.errors import UserError
from gcs.laws.gains import load_gains
from gcs.mission import MAX_BEZIER_ORDER, MAX_WAYPOINTS, load_mission
from gcs.toml_files import MAX_TOML_BYTES
from gcs.vehicle_model import load_controller_model
from sitl_plant.params import PlantConfigError, load_plant_params

ARDRONE = (bundled_data_dir("vehicles") / "ardrone.toml").read_text()
PAPER = (bundled_data_dir("missions") / "paper.toml").read_text()
LOADERS: dict[str, Callable[[Path], Any]] = {
    "mission": load_mission,
    "vehicle": load_controller_model,
    "plant": load_plant_params,
    "gains": load_gains,
}


def _error(loader: Callable[[Path], Any], path: Path) -> str:
    with pytest.raises((UserError, PlantConfigError)) as info:
        loader(path)
    text = str(info.value)
    assert text.isprintable() and len(text) <= MAX_ERROR_CHARS, text[:200]
    return text


@pytest.mark.parametrize("kind", sorted(LOADERS))
def test_a_file_past_the_size_bound_is_refused_unread(kind: str, tmp_path: Path) -> None:
    path = tmp_path / "big.toml"
    path.write_bytes(b"# padding\n" * (MAX_TOML_BYTES // 10 + 1))
    assert "larger than 1024 KiB" in _error(LOADERS[kind], path)


@pytest.mark.parametrize("kind", sorted(LOADERS))
def test_devices_fifos_and_directories_are_not_read(kind: str, tmp_path: Path) -> None:
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)  # opening it for reading would block until someone writes
    for path in (Path("/dev/zero"), fifo, tmp_path):
        assert "not a regular file" in _error(LOADERS[kind], path)


@pytest.mark.parametrize("kind", sorted(LOADERS))
def test_deep_nesting_and_bad_utf8_are_one_line_errors(kind: str, tmp_path: Path) -> None:
    path = tmp_path / "x.toml"
    path.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    assert "nested too deeply" in _error(LOADERS[kind], path)
    path.write_bytes(b'a = "\xff\xfe"\n')
    assert "not UTF-8" in _error(LOADERS[kind], path)


def test_values_in_errors_are_shortened_and_escaped(tmp_path: Path) -> None:
    path = tmp_path / "m.toml"
    points = ", ".join(["[1.0, 2.0, 3.0]"] * 20_000)
    path.write_text(PAPER + f'\n["\\u001b[2Jevil"]\nx = [{points}]\n')
    text = _error(load_mission, path)
    assert "\x1b" not in text and len(text) < 300


def test_integers_past_the_float_range_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "v.toml"
    path.write_text(ARDRONE.replace("mass_kg = 0.5", "mass_kg = 1" + "0" * 400))
    for loader in (load_controller_model, load_plant_params):
        assert "mass_kg" in _error(loader, path)
    path.write_text(PAPER.replace("duration_s = 10.0", "duration_s = 1" + "0" * 400))
    assert "duration_s" in _error(load_mission, path)


@pytest.mark.parametrize(
    ("old", "new", "says"),
    [
        ('name = "paper"', 'name = "\\u001b]0;owned\\u0007"', "control characters"),
        ("order = 8", f"order = {MAX_BEZIER_ORDER + 1}", f"1..{MAX_BEZIER_ORDER}"),
        ("duration_s = 10.0", "duration_s = 1e-9", "must be >= 0.001 s"),
        ("[2.0, -8.0, 0.0]", "[2.0, -8.0e9, 0.0]", "at most 1e+06"),
    ],
)
def test_mission_values_beyond_the_bounds(old: str, new: str, says: str, tmp_path: Path) -> None:
    path = tmp_path / "m.toml"
    assert old in PAPER
    path.write_text(PAPER.replace(old, new))
    assert says in _error(load_mission, path)


def test_too_many_waypoints(tmp_path: Path) -> None:
    rows = "".join(
        f"[[trajectory.waypoints]]\npos_ned_m = [{i}, 0, -1]\nt_s = {i}\n"
        for i in range(MAX_WAYPOINTS + 1)
    )
    head = PAPER.split("[trajectory]")[0]
    path = tmp_path / "w.toml"
    path.write_text(head + '[trajectory]\ntype = "waypoints"\n' + rows)
    assert f"2..{MAX_WAYPOINTS} waypoints" in _error(load_mission, path)


def test_vehicle_values_beyond_the_bounds(tmp_path: Path) -> None:
    path = tmp_path / "v.toml"
    path.write_text(ARDRONE.replace("arm_length_m = 0.175", "arm_length_m = 1e-300"))
    assert "arm_length_m" in _error(load_controller_model, path)
    assert "arm_length_m" in _error(load_plant_params, path)


def test_gcs_plan_names_the_bad_vehicle_in_one_line(tmp_path: Path, capsys: Any) -> None:
    path = tmp_path / "m.toml"
    path.write_text(PAPER.replace('vehicle = "ardrone"', 'vehicle = "/dev/zero"'))
    assert gcs_main(["plan", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a regular file" in err and "Traceback" not in err


def test_bounded_seeded_run_finds_nothing(tmp_path: Path) -> None:
    report = run_random("toml", Budget(count=30), seed=4, crash_dir=tmp_path)
    assert report["fatal"] is None, report["fatal"]
    assert report["ok"] and report["count"] == 30
