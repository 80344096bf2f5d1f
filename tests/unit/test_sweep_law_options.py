"""`gcs sweep` flies the law a gains file selects, whatever the engine: options without a
batched form (smc2's adaptive boundary and super-twisting, smc4's super-twisting) fly one by
one, and an attitude-law flight that leaves the tilt/thrust bounds is batched too (the batched
validation rebuilds the setpoint from the law's thrust intent as the scalar one does,
docs/theory.md Part III 6). Either way a batched campaign's rows are the one-by-one rows."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from mission_toml import bezier_mission_toml

from gcs.laws import make_law
from gcs.mission import load_mission
from gcs.sweep.executors import Chunk, run_chunk
from gcs.sweep.laws import batchable
from gcs.sweep.scenario import CampaignConfig
from gcs.sweep.space import parse_space, sample_space

ROOT = Path(__file__).resolve().parents[2]
HOP = bezier_mission_toml("hop", 1.5, [[0.2, 0.0, -0.7], [0.4, 0.0, -0.7], [0.6, 0.0, -0.7]],
                          [0.8, 0.0, -0.4])  # fmt: skip


def _rows(tmp_path: Path, law: str, gains: str, vary: str) -> tuple[list[dict], list[dict]]:
    hop = tmp_path / "hop.toml"
    hop.write_text(HOP)
    overlay = tmp_path / "gains.toml"
    overlay.write_text(gains)
    cfg = CampaignConfig(hop, (law,), gains_file=overlay, hold_after_s=0.25)
    samples = tuple(sample_space(parse_space(vary), 3, 11))
    return (
        run_chunk(Chunk(cfg, law, samples, "batched")),
        run_chunk(Chunk(cfg, law, samples, "single")),
    )


def _same(batched: list[dict], single: list[dict]) -> None:
    for b, s in zip(batched, single, strict=True):
        for key, value in s.items():
            if key == "wall_s":
                continue
            if not isinstance(value, float):
                assert b[key] == value, key
            elif math.isnan(value):
                assert math.isnan(b[key]), key
            else:
                assert b[key] == pytest.approx(value, rel=1e-9, abs=1e-9), key


def test_batchable_names_the_options_without_a_batched_form() -> None:
    model = load_mission(ROOT / "missions" / "paper.toml").vehicle_model
    assert batchable(make_law("smc2", model))  # the defaults: low-pass, reference gravity
    assert batchable(make_law("smc2", model, overrides={"smc2.gravity_term": "command"}))
    assert not batchable(make_law("smc2", model, overrides={"smc2.boundary": "adaptive"}))
    st = {"smc2.switching": "super_twisting"}
    assert not batchable(make_law("smc2", model, overrides=st))
    assert batchable(make_law("smc4", model))
    assert not batchable(make_law("smc4", model, overrides={"smc4.switching": "super_twisting"}))
    assert all(batchable(make_law(n, model)) for n in ("pid", "se3", "ff"))


@pytest.mark.parametrize(
    ("law", "gains"),
    [
        ("smc2", '[smc2]\nswitching = "super_twisting"\n'),
        ("smc2", '[smc2]\nboundary = "adaptive"\nboundary_noise_gain = 30.0\n'),
    ],
)
def test_options_without_batched_form_fly_one_by_one(tmp_path: Path, law: str, gains: str) -> None:
    batched, single = _rows(tmp_path, law, gains, "mass=-30%..+30%,noise=on")
    _same(batched, single)


@pytest.mark.parametrize("law", ["smc2", "pid", "se3"])
def test_flights_beyond_the_bounds_are_the_scalar_laws(tmp_path: Path, law: str) -> None:
    """A 4 deg tilt limit: the 0.8 m hop in 1.5 s asks for more, every flight is bounded."""
    batched, single = _rows(tmp_path, law, "[validation]\nmax_tilt_deg = 4.0\n", "mass=-20%..+20%")
    assert all(r["clamped_steps"] > 0 for r in single)
    _same(batched, single)


@pytest.mark.parametrize("law", ["se3", "pid"])
def test_batched_baselines_fly_their_bundled_gains(tmp_path: Path, law: str) -> None:
    """Within the bounds the batched form flies as well: se3 with its
    diagonal gains (vertical kx_z, kv_z of the equal-bandwidth rule), pid with its own."""
    batched, single = _rows(tmp_path, law, "", "mass=-20%..+20%,noise=on")
    assert any(r["clamped_steps"] == 0 for r in batched)
    _same(batched, single)
