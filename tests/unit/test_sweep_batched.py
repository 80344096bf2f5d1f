"""The batched engine against the one-by-one reference path (today's `gcs.sim.run_closed_loop`
on a `sitl_plant` Simulator), flight for flight, on a short hop mission (the paper mission's
11-s version of this is tests/slow/test_sweep_equivalence.py).

The batched laws, plant, wind, noise and link are written operation for operation like the
scalar code: on the paper mission (heading 0) the figures agree to the bit; with this hop's
20 deg heading numpy's and libm's sin/cos may differ in the last bit, which moves the figures
by about 1e-15 m. The stated tolerance is 1e-9 m.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from mission_toml import SWEEP_HOP_TOML

from gcs.sim import run_closed_loop
from gcs.sweep.engine import fly_batch
from gcs.sweep.linkmodel import LinkConfig, LinkedSimulator, used_indices
from gcs.sweep.scenario import CampaignConfig, build_setup, control_steps
from gcs.sweep.single import fly_single, make_simulator, single_metrics
from gcs.sweep.space import parse_space, sample_space
from sitl_plant import batch_contact

HOP = SWEEP_HOP_TOML
TOLERANCE_M = 1e-9
EVERYTHING = (
    "mass=-30%..+30%,inertia=-30%..+30%,noise=on,wind=0..6,gust=0..1.5,"
    "delay_ms=0..40,jitter_ms=0..8,loss=0..0.1,hover=true,time_scale=0.8..1.3,"
    "com_x=-0.01..0.01,thrust_k=-10%..+10%,motor_tau=-50%..+50%,drag=-50%..+50%"
)


@pytest.fixture(scope="module")
def hop(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("sweep") / "hop.toml"
    path.write_text(HOP)
    return path


def _compare(cfg: CampaignConfig, law: str, vary: str, n: int = 2) -> None:
    samples = sample_space(parse_space(vary), n, 5)
    batched = fly_batch(cfg, law, samples)
    for s, b in zip(samples, batched, strict=True):
        one = single_metrics(cfg, fly_single(cfg, build_setup(cfg, law, s)))
        assert one.keys() == b.keys()
        for key, value in one.items():
            if math.isnan(value):
                assert math.isnan(b[key]), key
            elif key.endswith("_m"):
                assert abs(b[key] - value) <= TOLERANCE_M, (law, s.index, key, value, b[key])
            else:
                assert b[key] == pytest.approx(value, rel=1e-9, abs=1e-12), (law, key)


def _cfg(hop: Path, law: str, plant: str = "full") -> CampaignConfig:
    return CampaignConfig(hop, (law,), plant=plant, hold_after_s=0.25)  # type: ignore[arg-type]


@pytest.mark.parametrize("contact", ["scalar", "array"])
@pytest.mark.parametrize("law", ["smc2", "smc4"])  # every law: tests/slow/test_sweep_equivalence
def test_batched_equals_one_by_one_full_plant_everything_on(
    hop: Path, law: str, contact: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The hop starts on the ground: lift-off through the contact solver, done by the scalar
    solver per vehicle (few near the ground) or by the array solver (forced here)."""
    if contact == "array":
        monkeypatch.setattr(batch_contact, "SCALAR_BELOW", 0)
    _compare(_cfg(hop, law), law, EVERYTHING)


def test_batched_equals_one_by_one_paper_plant(hop: Path) -> None:
    vary = "mass=-30%..+30%,inertia=-30%..+30%,noise=on,delay_ms=0..20"
    _compare(_cfg(hop, "smc4", "paper"), "smc4", vary)


def test_batched_with_varied_gains_and_the_observer(hop: Path) -> None:
    vary = "mass=-20%..+20%,gains.smc4.observer_time_constant_s=0.02..0.1,gains.smc4.xy.alpha=2..6"
    _compare(_cfg(hop, "smc4"), "smc4", vary)


def test_transparent_link_is_todays_gcs_sim(hop: Path) -> None:
    """With no delay/loss and hover=nominal the wrapper changes nothing: the SimResult is the
    one run_closed_loop gives on the bare Simulator."""
    cfg = CampaignConfig(hop, ("smc2",))
    (sample,) = sample_space(parse_space("mass=+20%,noise=on"), 1, 3)
    setup = build_setup(cfg, "smc2", sample)
    dt_ns, n = control_steps(cfg, setup.duration_s)
    bare = run_closed_loop(
        setup.law,
        setup.trajectory,
        make_simulator(cfg, setup),
        control_rate_hz=cfg.control_rate_hz,
        duration_s=setup.duration_s,
    )
    wrapped = LinkedSimulator(make_simulator(cfg, setup), setup.link, setup.seed, n, dt_ns)
    via = run_closed_loop(
        setup.law,
        setup.trajectory,
        wrapped,
        control_rate_hz=cfg.control_rate_hz,
        duration_s=setup.duration_s,
    )
    for name in ("pos_ned_m", "q_sp_ned_frd", "thrust_n", "t_s"):
        assert np.array_equal(getattr(bare, name), getattr(via, name))
    assert via.truth_pos_ned_m is not None and len(via.truth_pos_ned_m) == n
    assert np.array_equal(via.truth_pos_ned_m, bare.truth_pos_ned_m)


def test_link_indices() -> None:
    dt = 4_000_000
    assert used_indices(LinkConfig(), 1, 6, dt).tolist() == list(range(6))
    # 10 ms latency at 4 ms: measurement j arrives at the control instant ceil(j + 2.5)
    u = used_indices(LinkConfig(delay_s=0.010), 1, 8, dt)
    assert u.tolist() == [0, 0, 0, 0, 1, 2, 3, 4]
    lossy = used_indices(LinkConfig(loss=0.5), 9, 2000, dt)
    assert np.all(np.diff(lossy) >= 0) and np.all(lossy <= np.arange(2000))
    stale = np.arange(2000) - lossy
    assert 0.4 < np.mean(stale > 0) < 0.6  # about half the steps see an older measurement
    assert np.array_equal(lossy, used_indices(LinkConfig(loss=0.5), 9, 2000, dt))


def test_hover_true_scales_attitude_thrust_by_the_true_mass(hop: Path) -> None:
    cfg = CampaignConfig(hop, ("smc2", "smc4"))
    (s,) = sample_space(parse_space("mass=+25%,hover=true,thrust_k=-20%"), 1, 1)
    assert build_setup(cfg, "smc2", s).thrust_scale == pytest.approx(1.25 / 0.8)
    assert build_setup(cfg, "smc4", s).thrust_scale == 1.0
    (nominal,) = sample_space(parse_space("mass=+25%"), 1, 1)
    assert build_setup(cfg, "smc2", nominal).thrust_scale == 1.0


def test_error_columns_are_gcs_sim_metrics_against_truth_and_estimate(hop: Path) -> None:
    """The campaign's error columns mean what `gcs.sim.compute_metrics` reports for the same
    flight (truth and estimate kept apart; with noise and delay they differ)."""
    from gcs.sim import compute_metrics
    from gcs.sweep.scenario import mission_of

    cfg = _cfg(hop, "smc2")
    (s,) = sample_space(parse_space("mass=+20%,noise=on,delay_ms=20"), 1, 3)
    flight = fly_single(cfg, build_setup(cfg, "smc2", s))
    cols = single_metrics(cfg, flight)
    m = compute_metrics(flight.result, mission_of(cfg).vehicle_model)
    for col, want in (
        ("err_truth_rms_m", m.rms_pos_err_truth_m),
        ("err_truth_max_m", m.max_pos_err_truth_m),
        ("err_truth_final_m", m.final_pos_err_truth_m),
        ("err_est_rms_m", m.rms_pos_err_est_m),
        ("err_est_max_m", m.max_pos_err_m),
        ("err_est_final_m", m.final_pos_err_m),
    ):
        assert cols[col] == pytest.approx(want, rel=1e-12), col
    assert abs(cols["err_est_rms_m"] - cols["err_truth_rms_m"]) > 1e-4
