"""The campaign's result columns on known signals (gcs/sweep/metrics.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.smoothness import smoothness
from gcs.sweep.metrics import METRICS, MetricContext, MetricSet, StepData, metric_columns


def _ctx(kind: str = "attitude", steps: int = 251) -> MetricContext:
    return MetricContext(
        n=2,
        dt_s=0.004,
        output_kind=kind,
        max_thrust_n=np.full(2, 9.81),
        min_thrust_n=np.full(2, 0.49),
        max_collective_thrust_n=9.81,
        max_torque_frd_nm=np.array([0.6, 0.6, 0.08]),
        fail_error_m=0.5,
        n_steps=steps,
    )


def _run(kind: str, n: int, f: object) -> dict[str, np.ndarray]:
    ms = MetricSet(_ctx(kind, n))
    for k in range(n):
        ms.update(f(k))  # type: ignore[operator]
    return ms.finish()


def _step(
    k: int,
    *,
    err: tuple[float, float],
    thrust: float,
    yaw: float = 0.0,
    torque: float = 0.0,
    active: tuple[bool, bool] = (True, True),
) -> StepData:
    ref = np.zeros((2, 3))
    truth = np.array([[err[0], 0.0, 0.0], [0.0, err[1], 0.0]])
    q = np.array([[math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]] * 2)
    return StepData(
        t_s=k * 0.004,
        active=np.array(active),
        truth_pos_ned_m=truth,
        truth_q_ned_frd=np.array([[1.0, 0, 0, 0]] * 2),
        est_pos_ned_m=truth * 2.0,
        ref_pos_ned_m=ref,
        thrust_n=np.full(2, thrust),
        raw_thrust_n=np.full(2, thrust),
        q_sp_ned_frd=q,
        torque_frd_nm=np.full((2, 3), torque),
        clamped=np.zeros(2, dtype=bool),
    )


def test_error_columns_and_completion() -> None:
    out = _run(
        "attitude", 251, lambda k: _step(k, err=(0.03, 0.6 if k == 100 else 0.1), thrust=5.0)
    )
    assert out["err_truth_rms_m"][0] == pytest.approx(0.03)
    assert out["err_truth_max_m"].tolist() == pytest.approx([0.03, 0.6])
    assert out["err_truth_final_m"].tolist() == pytest.approx([0.03, 0.1])
    assert out["err_est_rms_m"][0] == pytest.approx(0.06)
    assert out["completed"].tolist() == [1.0, 0.0]  # vehicle 1 exceeded fail_error_m = 0.5


def test_thrust_total_variation_of_a_sine_is_4_a_f() -> None:
    a, f = 0.1 * 9.81, 2.0  # amplitude (N), frequency (Hz): TV/s of a sine = 4 A f
    out = _run(
        "attitude",
        251,
        lambda k: _step(k, err=(0.0, 0.0), thrust=5.0 + a * math.sin(2 * math.pi * f * k * 0.004)),
    )
    assert out["thrust_tv_per_s"][0] == pytest.approx(4 * 0.1 * f, rel=1e-3)
    assert out["high_freq_share"][0] < 0.02  # 2 Hz: only window leakage above 10 Hz
    assert math.isnan(out["tv_torque_per_s"][0])


def test_attitude_variation_of_a_steady_yaw_turn_is_its_rate() -> None:
    rate = math.radians(30.0)
    out = _run(
        "attitude", 251, lambda k: _step(k, err=(0.0, 0.0), thrust=5.0, yaw=rate * k * 0.004)
    )
    assert out["attitude_tv_rad_per_s"][0] == pytest.approx(rate, rel=1e-9)


def test_smoothness_columns_are_gcs_smoothness_on_the_active_steps() -> None:
    """One definition: the columns are `gcs.smoothness.smoothness` of the flight's validated
    thrust / F_max and attitude setpoints over its own (active) steps; white noise puts about
    (fs/2 - 10 Hz) / (fs/2) of its power above 10 Hz."""
    rng = np.random.default_rng(4)
    thrust = 5.0 + rng.normal(0.0, 0.2, 251)
    yaw = rng.normal(0.0, 0.01, 251)

    def f(k: int) -> StepData:
        return _step(k, err=(0.0, 0.0), thrust=thrust[k], yaw=yaw[k], active=(True, k < 200))

    out = _run("attitude", 251, f)
    t = np.arange(251) * 0.004
    q = np.array([[math.cos(y / 2), 0.0, 0.0, math.sin(y / 2)] for y in yaw])
    for i, steps in enumerate((251, 200)):
        want = smoothness(t[:steps], thrust[:steps] / 9.81, q[:steps])
        assert out["thrust_tv_per_s"][i] == want.thrust_tv_per_s
        assert out["attitude_tv_rad_per_s"][i] == want.attitude_tv_rad_per_s
        assert out["high_freq_share"][i] == want.high_freq_share
    assert out["high_freq_share"][0] == pytest.approx((125.0 - 10.0) / 125.0, abs=0.05)
    torque = _run("torque", 251, f)
    assert math.isnan(torque["attitude_tv_rad_per_s"][0])
    assert torque["high_freq_share"][0] == smoothness(t, thrust / 9.81).high_freq_share


def test_torque_variation_and_inactive_steps_do_not_count() -> None:
    # torque alternates +-0.06 N m on every axis: |dtau|/tau_max = 0.12/0.6 + 0.12/0.6 + 0.12/0.08
    def f(k: int) -> StepData:
        return _step(
            k, err=(0.01, 0.01), thrust=5.0, torque=0.06 * (-1) ** k, active=(True, k < 126)
        )

    out = _run("torque", 251, f)
    per_step = 0.12 / 0.6 + 0.12 / 0.6 + 0.12 / 0.08
    assert out["tv_torque_per_s"].tolist() == pytest.approx([per_step / 0.004] * 2)
    assert math.isnan(out["attitude_tv_rad_per_s"][0])


def test_every_metric_declares_the_columns_it_returns() -> None:
    out = _run("attitude", 3, lambda k: _step(k, err=(0.0, 0.0), thrust=0.1))
    assert out.keys() == {c for c in metric_columns()}
    assert list(out) == metric_columns()
    assert out["thrust_sat_s"].tolist() == pytest.approx([0.012, 0.012])  # below the minimum
    assert len(METRICS) >= 5
