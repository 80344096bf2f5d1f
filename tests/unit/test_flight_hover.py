"""The online hover-thrust estimator (gcs/flight/hover.py): the model a = g (T cos(tilt) / h - 1)
on a simulated vertical channel with velocity noise, from a wrong parameter (a vehicle 20 %
heavier than configured), its gating and its lift-off seed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.flight import hover

G = 9.81
DT = 0.01


def fly(est: hover.HoverEstimate, h_true: float, seconds: float, *, tilt_rad: float = 0.2,
        noise_m_s: float = 0.02, seed: int = 0,
        thrust_of: object = None) -> hover.HoverEstimate:  # fmt: skip
    """A vehicle whose vertical speed follows a = g (T cos(tilt) / h_true - 1), commanded with a
    thrust that wobbles around what holds it (a law at work), its velocity measured with noise."""
    rng = np.random.default_rng(seed)
    vz, t = 0.0, 500.0
    c = math.cos(tilt_rad)
    for k in range(round(seconds / DT)):
        wobble = 0.08 * math.sin(2 * math.pi * 0.7 * k * DT)
        thrust = h_true / c * (1.0 + wobble + 0.1 * vz)  # more thrust when sinking (NED)
        est = hover.hover_sample(est, t, vz + rng.normal(0.0, noise_m_s), c, thrust, DT)
        acc_up = G * (thrust * c / h_true - 1.0)
        vz -= acc_up * DT  # NED: down positive
        t += DT
    return est


def test_converges_from_a_parameter_20_percent_low() -> None:
    est = fly(hover.hover_seed(0.5), h_true=0.6, seconds=8.0)
    assert est.hover_norm == pytest.approx(0.6, rel=0.01)
    assert est.sd < 0.01 and est.updates > 50


def test_the_liftoff_thrust_seeds_it_before_any_flight() -> None:
    est = hover.fuse_direct(hover.hover_seed(0.5), 0.6)
    # the lift-off measurement (sd 0.04) outweighs the parameter (sd 0.1)
    assert 0.58 < est.hover_norm < 0.6 and est.sd < hover.LIFTOFF_SD
    assert hover.fuse_direct(est, math.nan) == est  # nothing measured, nothing changed


def test_gated_out_when_tilted_past_the_limit_or_clamped() -> None:
    seed = hover.hover_seed(0.5)
    tilted = fly(seed, h_true=0.6, seconds=3.0, tilt_rad=math.radians(40.0))
    assert tilted.updates == 0 and tilted.hover_norm == 0.5
    est = seed
    for k in range(300):
        est = hover.hover_sample(est, 10.0 + k * DT, 0.0, 1.0, 1.0, DT)  # at full thrust
    assert est.updates == 0


def test_a_gap_in_the_samples_restarts_the_window() -> None:
    est = hover.hover_seed(0.5)
    est = hover.hover_sample(est, 1.0, 0.0, 1.0, 0.5, DT)
    est = hover.hover_sample(est, 1.05, 0.0, 1.0, 0.5, DT)  # 5 periods later: a gap
    assert est.win_n == 0 and est.updates == 0


def test_stays_within_the_range_around_the_parameter() -> None:
    est = fly(hover.hover_seed(0.3), h_true=0.8, seconds=10.0, tilt_rad=0.0)
    assert est.hover_norm == pytest.approx(0.3 + hover.RANGE)
