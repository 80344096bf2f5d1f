"""The smoothness measure on signals whose figures are known analytically (issue 17)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flightdefs.rotations import quat_from_euler
from gcs.smoothness import (
    attitude_tv_rad_per_s,
    high_frequency_share,
    smoothness,
    total_variation_per_s,
)

FS_HZ = 250.0


def _t(duration_s: float) -> np.ndarray:
    return np.arange(round(duration_s * FS_HZ) + 1) / FS_HZ


def test_sine_total_variation_is_four_amplitudes_per_period() -> None:
    t = _t(10.0)
    a, f = 0.05, 2.0
    x = 0.5 + a * np.sin(2 * math.pi * f * t)
    assert total_variation_per_s(t, x) == pytest.approx(4 * a * f, rel=1e-3)


def test_white_noise_total_variation_is_fs_two_sigma_over_root_pi() -> None:
    rng = np.random.default_rng(3)
    t = _t(200.0)
    sigma = 0.02
    x = 0.5 + sigma * rng.standard_normal(t.size)
    expected = FS_HZ * 2 * sigma / math.sqrt(math.pi)
    assert total_variation_per_s(t, x) == pytest.approx(expected, rel=0.01)


def test_attitude_total_variation_of_a_constant_yaw_rate() -> None:
    """A yaw ramp at 0.3 rad/s rotates 0.3 rad per second, whatever the sign of q."""
    t = _t(5.0)
    q = np.array([quat_from_euler(0.1, -0.05, 0.3 * ti) for ti in t])
    q[::2] *= -1.0  # q and -q are the same attitude
    assert attitude_tv_rad_per_s(t, q) == pytest.approx(0.3, rel=1e-6)


@pytest.mark.parametrize(("f_hz", "low", "high"), [(2.0, 0.0, 0.01), (30.0, 0.99, 1.0)])
def test_sine_power_sits_on_its_side_of_the_cutoff(f_hz: float, low: float, high: float) -> None:
    t = _t(8.0)
    x = np.sin(2 * math.pi * f_hz * t)
    assert low <= high_frequency_share(t, x) <= high


def test_white_noise_share_above_ten_hz_is_the_band_fraction() -> None:
    rng = np.random.default_rng(5)
    t = _t(100.0)
    x = rng.standard_normal((t.size, 3))
    expected = (FS_HZ / 2 - 10.0) / (FS_HZ / 2)
    assert high_frequency_share(t, x) == pytest.approx(expected, abs=0.01)


def test_a_slow_manoeuvre_with_noise_on_top_is_mostly_noise_above_ten_hz() -> None:
    """Trend removal: a ramp does not leak into the high band; the noise does show."""
    rng = np.random.default_rng(7)
    t = _t(10.0)
    thrust = 0.4 + 0.01 * t + 0.002 * rng.standard_normal(t.size)
    q = np.array([quat_from_euler(0.0, 0.02 * ti, 0.0) for ti in t])
    s = smoothness(t, thrust, q)
    assert s.thrust_tv_per_s == pytest.approx(FS_HZ * 2 * 0.002 / math.sqrt(math.pi), rel=0.1)
    assert s.attitude_tv_rad_per_s == pytest.approx(0.02, rel=1e-6)
    assert 0.5 < s.high_freq_share < 1.0


def test_too_short_or_degenerate_streams_are_not_measured() -> None:
    assert math.isnan(total_variation_per_s([0.0], [1.0]))
    assert math.isnan(high_frequency_share(_t(0.01), np.zeros(3)))
    assert math.isnan(high_frequency_share(_t(1.0), np.ones(_t(1.0).size)))
    s = smoothness([0.0], [0.5])
    assert math.isnan(s.thrust_tv_per_s) and math.isnan(s.high_freq_share)
    torque_law = smoothness(_t(1.0), 0.5 + 0.0 * _t(1.0), None)
    assert math.isnan(torque_law.attitude_tv_rad_per_s)
