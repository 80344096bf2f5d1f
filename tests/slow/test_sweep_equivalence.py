"""Acceptance: on the paper mission (10 s + 1 s hold, 250 Hz control, 1 kHz physics, full
plant), every law's batched flights give the one-by-one reference path's figures (today's
`gcs.sim.run_closed_loop` on a Simulator) within 1e-9 m, with every variation on at once;
and the paper plant likewise. Observed: identical to the bit."""

from __future__ import annotations

import math

import pytest

from gcs.mission import DEFAULT_MISSION
from gcs.sweep.engine import fly_batch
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


@pytest.mark.parametrize(
    ("law", "plant", "vary"),
    [(law, "full", EVERYTHING) for law in ("smc2", "smc4", "se3", "pid", "ff")]
    + [
        (law, "paper", "mass=-30%..+30%,inertia=-30%..+30%,noise=on,delay_ms=0..40")
        for law in ("smc2", "smc4")
    ],
)
@pytest.mark.parametrize("contact", ["scalar", "array"])
def test_paper_mission_batched_equals_one_by_one(
    law: str, plant: str, vary: str, contact: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The paper mission starts on the ground and ends on it: lift-off, touchdown and the hold
    on the ground go through the contact solver (the scalar one per vehicle, or the array one,
    forced)."""
    if contact == "array":
        if plant == "paper":
            pytest.skip("the paper plant has its own ground projection, no contact solver")
        monkeypatch.setattr(batch_contact, "SCALAR_BELOW", 0)
    cfg = CampaignConfig(DEFAULT_MISSION, (law,), plant=plant)  # type: ignore[arg-type]
    samples = sample_space(parse_space(vary), 3, 7)
    for s, b in zip(samples, fly_batch(cfg, law, samples), strict=True):
        one = single_metrics(cfg, fly_single(cfg, build_setup(cfg, law, s)))
        for key in ("err_truth_rms_m", "err_truth_max_m", "err_est_rms_m", "err_truth_final_m"):
            if math.isnan(one[key]):
                assert math.isnan(b[key])
            else:
                assert abs(b[key] - one[key]) <= 1e-9, (law, s.index, key, one[key], b[key])
        assert b["completed"] == one["completed"]
