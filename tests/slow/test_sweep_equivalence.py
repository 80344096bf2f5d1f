"""Acceptance: every law's batched flights, as `gcs sweep` flies them, give the one-by-one
reference path's figures (today's `gcs.sim.run_closed_loop` on a Simulator) within 1e-9 m,
with every variation on at once. Observed: identical to the bit.

Cost is kept down without losing coverage (a batched run costs the same per step for 1 or 3
vehicles, so runs are few and samples several):
- the whole paper mission (10 s + 1 s hold, 250 Hz control, 1 kHz physics, full plant) with
  smc2 on the array contact solver (forced: what campaigns of many vehicles use);
- every law on a 2.5-s hop that lifts off, lands and holds on the ground (the scalar contact
  solver at both ends; for the torque law smc4 the array one too) with a tilt limit low
  enough that validation rebuilds setpoints (issue 17 item 7: clamped flights are batched);
- the paper plant (its own ground projection, no contact solver) with smc2 and smc4 on the hop.
About 55 s of CPU on this 2-core VM (the file took about 250 s before).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from mission_toml import bezier_mission_toml

from gcs.mission import DEFAULT_MISSION
from gcs.sweep.executors import Chunk, run_chunk
from gcs.sweep.scenario import CampaignConfig, build_setup
from gcs.sweep.single import fly_single, single_metrics
from gcs.sweep.space import parse_space, sample_space
from sitl_plant import batch_contact

pytestmark = pytest.mark.slow
EVERYTHING = (
    "mass=-30%..+30%,inertia=-30%..+30%,noise=on,wind=0..6,gust=0..1.5,"
    "delay_ms=0..40,jitter_ms=0..8,loss=0..0.1,hover=true,time_scale=0.9..1.2,"
    "com_x=-0.01..0.01,com_y=-0.01..0.01,thrust_k=-10%..+10%,motor_tau=-50%..+50%,"
    "drag=-50%..+50%"
)
# the hop's flights tilt 2.5 deg and more: a 1-2 deg limit makes validation rebuild setpoints
CLAMPING = EVERYTHING + ",gains.validation.max_tilt_deg=1..2"
PAPER_PLANT = "mass=-30%..+30%,inertia=-30%..+30%,noise=on,delay_ms=0..40"
HOP_AND_LAND = bezier_mission_toml("hop-and-land", 2.0,
                                   [[0.2, -0.1, -0.9], [0.4, -0.3, -0.9], [0.6, -0.4, -0.9]],
                                   [0.8, -0.5, 0.0], yaw_deg=20.0)  # fmt: skip


@pytest.fixture(scope="module")
def hop(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("equivalence") / "hop_and_land.toml"
    path.write_text(HOP_AND_LAND)
    return path


def _check(
    mission: Path, law: str, plant: str, vary: str, n: int, hold_s: float = 1.0
) -> list[float]:
    """Batched == one by one on `n` samples (`hold_s` on the ground after the trajectory);
    each flight's clamped steps."""
    cfg = CampaignConfig(mission, (law,), plant=plant, hold_after_s=hold_s)  # type: ignore[arg-type]
    samples = sample_space(parse_space(vary), n, 7)
    batched = run_chunk(Chunk(cfg, law, tuple(samples), "batched"))
    clamped = []
    for s, b in zip(samples, batched, strict=True):
        one = single_metrics(cfg, fly_single(cfg, build_setup(cfg, law, s)))
        for key in ("err_truth_rms_m", "err_truth_max_m", "err_est_rms_m", "err_truth_final_m"):
            if math.isnan(one[key]):
                assert math.isnan(b[key])
            else:
                assert abs(b[key] - one[key]) <= 1e-9, (law, s.index, key, one[key], b[key])
        assert b["completed"] == one["completed"]
        assert b["clamped_steps"] == one["clamped_steps"]
        clamped.append(one["clamped_steps"])
    return clamped


def test_paper_mission_batched_equals_one_by_one(monkeypatch: pytest.MonkeyPatch) -> None:
    """The paper mission starts on the ground and ends on it: lift-off, touchdown and the hold
    on the ground go through the array contact solver (forced)."""
    monkeypatch.setattr(batch_contact, "SCALAR_BELOW", 0)
    _check(DEFAULT_MISSION, "smc2", "full", EVERYTHING, 2)


@pytest.mark.parametrize(
    ("law", "contact"),
    [(law, "scalar") for law in ("smc2", "smc4", "se3", "pid", "ff")] + [("smc4", "array")],
)
def test_every_law_on_a_clamped_hop_batched_equals_one_by_one(
    hop: Path, law: str, contact: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    if contact == "array":
        monkeypatch.setattr(batch_contact, "SCALAR_BELOW", 0)
    clamped = _check(hop, law, "full", CLAMPING, 3, hold_s=0.5)
    if law != "smc4":  # an attitude law at a 1-2 deg limit: setpoints rebuilt, on both paths
        assert min(clamped) > 0, clamped


@pytest.mark.parametrize("law", ["smc2", "smc4"])
def test_paper_plant_batched_equals_one_by_one(hop: Path, law: str) -> None:
    """The paper plant has its own ground projection (no contact solver)."""
    _check(hop, law, "paper", PAPER_PLANT, 2, hold_s=0.5)
