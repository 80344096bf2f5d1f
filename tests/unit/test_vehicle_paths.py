"""Both packages read a vehicle argument the same way (one resolver, flightdefs.paths): a bare
name without suffix that is not an existing file is a bundled vehicle; anything else is a path."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

import flightdefs.paths as paths
from gcs.errors import UserError
from gcs.vehicle_model import load_controller_model
from sitl_plant.params import load_plant_params

Resolver = Callable[..., Path]
RESOLVERS = [pytest.param(paths.resolve_vehicle_path, paths.BUNDLED_VEHICLES_DIR, id="shared")]


@pytest.mark.parametrize(("resolve", "bundled"), RESOLVERS)
def test_bare_name_is_bundled(resolve: Resolver, bundled: Path, tmp_path: Path) -> None:
    assert resolve("ardrone", tmp_path) == bundled / "ardrone.toml"
    assert resolve("ardrone", tmp_path).is_file()


@pytest.mark.parametrize(("resolve", "bundled"), RESOLVERS)
def test_existing_file_without_suffix_is_a_path(
    resolve: Resolver, bundled: Path, tmp_path: Path
) -> None:
    (tmp_path / "ardrone").write_text("", encoding="utf-8")
    assert resolve("ardrone", tmp_path) == tmp_path / "ardrone"


@pytest.mark.parametrize(("resolve", "bundled"), RESOLVERS)
@pytest.mark.parametrize("arg", ["ardrone.toml", "sub/ardrone", "missing.toml"])
def test_suffix_or_directory_part_is_a_path(
    resolve: Resolver, bundled: Path, tmp_path: Path, arg: str
) -> None:
    assert resolve(arg, tmp_path) == tmp_path / arg


@pytest.mark.parametrize(("resolve", "bundled"), RESOLVERS)
def test_absolute_path_is_kept(resolve: Resolver, bundled: Path, tmp_path: Path) -> None:
    target = tmp_path / "v.toml"
    assert resolve(target, Path("elsewhere")) == target


@pytest.mark.parametrize(("resolve", "bundled"), RESOLVERS)
def test_default_base_is_the_working_directory(
    resolve: Resolver, bundled: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    assert resolve("x500") == bundled / "x500.toml"
    Path("x500").write_text("", encoding="utf-8")
    assert resolve("x500") == Path("x500")


def test_directory_named_like_a_vehicle_is_not_a_file(tmp_path: Path) -> None:
    """A directory is not a vehicle file: the bundled vehicle still wins."""
    (tmp_path / "ardrone").mkdir()
    assert (
        paths.resolve_vehicle_path("ardrone", tmp_path)
        == paths.BUNDLED_VEHICLES_DIR / "ardrone.toml"
    )


def test_unreadable_vehicle_path_is_a_one_line_error(tmp_path: Path) -> None:
    (tmp_path / "v.toml").mkdir()
    with pytest.raises(UserError, match=r"v\.toml: cannot read vehicle file"):
        load_controller_model(tmp_path / "v.toml")


def test_both_packages_load_the_same_bundled_vehicle_by_name() -> None:
    """The controller's model and the emulator's truth come from the same file for a name."""
    model = load_controller_model("ardrone")
    plant = load_plant_params("ardrone")
    assert model.mass_kg == plant.mass_kg
