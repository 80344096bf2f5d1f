"""The paper's claim, made measurable (issue 3 targets), on the paper's own model (eqs. 1-6).

The truth model is the emulator's `model="paper"` (the model the paper designs and simulates
on); the controller keeps the nominal AR.Drone values while M, Ix, Iy are off by +-20 %.
The full 6-DoF plant's figures are in docs/theory.md (Part III) (see there for why they differ).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from gcs.commands.paper import Case, metrics_row, run_case

pytestmark = pytest.mark.slow

MODEL = "paper"
# PX4's MPC_* defaults for pid and Lee's paper gains for se3 (the gains until e7561b0): the
# baselines as their authors ship them, what the paper's claim is against. At the bundled
# equal-bandwidth gains pid matches smc4 at +-20 % (docs/theory.md Part III section 7).
PUBLISHED = Path(__file__).resolve().parents[1] / "data" / "gains_e7561b0.toml"
_cache: dict[tuple[Case, Path | None], dict[str, Any]] = {}


def metrics(
    law: str, perturbation: float, variant: str = "default", gains: Path | None = None
) -> dict[str, Any]:
    case = Case(law, variant, perturbation)
    if (case, gains) not in _cache:
        _cache[case, gains] = metrics_row(case, MODEL, run_case(case, MODEL, gains))
    return _cache[case, gains]


def test_smc4_nominal_tracks_within_2_mm() -> None:
    assert metrics("smc4", 0.0)["rms_pos_err_m"] <= 0.002


@pytest.mark.parametrize("perturbation", [0.2, -0.2])
def test_smc4_robust_to_20_percent(perturbation: float) -> None:
    rms = metrics("smc4", perturbation)["rms_pos_err_m"]
    best_baseline = min(
        metrics(b, perturbation, gains=PUBLISHED)["rms_pos_err_m"] for b in ("ff", "pid", "se3")
    )
    assert rms <= 0.015
    assert rms <= 0.5 * best_baseline


@pytest.mark.parametrize("perturbation", [0.2, -0.2])
def test_smc2_with_inner_attitude_loop_within_3_cm(perturbation: float) -> None:
    assert metrics("smc2", perturbation)["rms_pos_err_m"] <= 0.03


def test_boundary_layer_removes_chattering() -> None:
    smooth = metrics("smc4", 0.2)["chattering"]
    chattering = metrics("smc4", 0.2, "sgn")["chattering"]
    assert smooth <= 0.1 * chattering


def test_no_setpoint_needed_clamping_for_the_sliding_mode_laws() -> None:
    assert metrics("smc4", 0.2)["clamped_steps"] == 0
    assert metrics("smc2", 0.2)["clamped_steps"] == 0
