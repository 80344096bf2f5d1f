"""Issue 17's target on a seeded campaign small enough for CI (`gcs sweep`'s engine, paper
mission, mass and inertia +-30 %, hover nominal, sensor noise on; every law on the SAME
samples), at the bundled gains and at e7561b0's (before the equal-bandwidth rule and the
low-pass on the sliding variable; PX4's MPC defaults for pid, Lee's gains for se3): smc2's
setpoints move no more than se3's under noise (thrust and attitude total variation per second,
medians), its p95 RMS true error stays within 1.5x of smc2's at e7561b0 and well below (under
half) se3's and PX4-default pid's; at equal bandwidth pid is smc2's peer (the same linear loop),
and smc2 stays within 1.5x of it. Every smc2 flight completes. The 200-sample campaign of
docs/theory.md Part III section 8 is the same measure at scale."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs.sweep.executors import make_chunks, run_local
from gcs.sweep.scenario import CampaignConfig
from gcs.sweep.space import parse_space, sample_space

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]  # 96 flights, ~2 CPU-min

ROOT = Path(__file__).resolve().parents[2]
E7561B0 = ROOT / "tests" / "data" / "gains_e7561b0.toml"
VARY = "mass=-30%..+30%,inertia=-30%..+30%,hover=nominal,noise=on"
N, SEED = 16, 7


def _campaign(laws: tuple[str, ...], gains: Path | None) -> dict[str, list[dict[str, float]]]:
    cfg = CampaignConfig(ROOT / "missions" / "paper.toml", laws, gains_file=gains)
    samples = sample_space(parse_space(VARY), N, SEED)
    rows = run_local(make_chunks(cfg, samples, "batched", N), workers=2)
    return {law: [r for r in rows if r["law"] == law] for law in laws}


@pytest.fixture(scope="module")
def flights() -> dict[str, list[dict[str, float]]]:
    laws = ("smc2", "se3", "pid")
    out = _campaign(laws, None)
    out.update({f"{law}@e7561b0": rows for law, rows in _campaign(laws, E7561B0).items()})
    return out


def _median(rows: list[dict[str, float]], key: str) -> float:
    return float(np.median([r[key] for r in rows]))


def _p95(rows: list[dict[str, float]]) -> float:
    return float(np.percentile([r["err_truth_rms_m"] for r in rows], 95))


def test_same_samples_for_every_law(flights: dict[str, list[dict[str, float]]]) -> None:
    keys = [
        [(r["sample"], r["mass"], r["inertia"], r["seed"]) for r in rs] for rs in flights.values()
    ]
    assert all(k == keys[0] for k in keys) and len(keys[0]) == N


@pytest.mark.parametrize("se3", ["se3", "se3@e7561b0"])
def test_smc2_setpoints_no_rougher_than_se3(
    flights: dict[str, list[dict[str, float]]], se3: str
) -> None:
    smc2 = flights["smc2"]
    for key in ("thrust_tv_per_s", "attitude_tv_rad_per_s"):
        assert _median(smc2, key) <= _median(flights[se3], key), key


def test_smc2_p95_within_1_5x_of_e7561b0_and_well_below_baselines(
    flights: dict[str, list[dict[str, float]]],
) -> None:
    smc2 = flights["smc2"]
    assert all(r["completed"] == 1.0 for r in smc2)
    assert _p95(smc2) <= 1.5 * _p95(flights["smc2@e7561b0"])
    for baseline in ("se3", "se3@e7561b0", "pid@e7561b0"):
        assert _p95(smc2) < 0.5 * _p95(flights[baseline]), baseline
    assert _p95(smc2) <= 1.5 * _p95(flights["pid"])
