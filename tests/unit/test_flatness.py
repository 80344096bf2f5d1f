"""The NED flatness map: hover, exact large-angle attitude, and derivatives that round-trip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flightdefs.rotations import euler_from_quat
from gcs.flatness import FlatState, flat_state
from gcs.types import FloatArray

M, G = 0.5, 9.81
J = np.array([0.002, 0.003, 0.004])
Z = np.zeros(3)


def fs(
    a: FloatArray,
    j: FloatArray = Z,
    s: FloatArray = Z,
    yaw: float = 0.0,
    yaw1: float = 0.0,
    yaw2: float = 0.0,
) -> FlatState:
    return flat_state(a, j, s, yaw, yaw1, yaw2, mass_kg=M, gravity_m_s2=G, inertia_kg_m2=J)


def test_hover_is_level_at_weight() -> None:
    out = fs(Z, yaw=0.7)
    assert out.thrust_n == pytest.approx(M * G)
    roll, pitch, yaw = euler_from_quat(out.q_ned_frd)
    assert (roll, pitch, yaw) == pytest.approx((0.0, 0.0, 0.7))
    assert np.allclose(out.omega_frd_rad_s, 0.0) and np.allclose(out.torque_frd_nm, 0.0)


def test_large_angle_attitude_is_exact() -> None:
    # Accelerating north at 1 g needs 45 deg nose down and sqrt(2) m g: no small-angle error.
    out = fs(np.array([G, 0.0, 0.0]))
    roll, pitch, _ = euler_from_quat(out.q_ned_frd)
    assert pitch == pytest.approx(-math.pi / 4) and roll == pytest.approx(0.0)
    assert out.thrust_n == pytest.approx(math.sqrt(2.0) * M * G)


def test_thrust_and_attitude_reproduce_the_acceleration() -> None:
    a = np.array([2.0, -3.0, -1.5])
    out = fs(a, yaw=-1.2)
    acc = np.array([0, 0, G]) - out.thrust_n / M * out.rotmat_ned_frd[:, 2]
    assert acc == pytest.approx(a)
    assert euler_from_quat(out.q_ned_frd)[2] == pytest.approx(-1.2)


def _smooth(t: float) -> FlatState:
    w = np.array([1.3, 0.9, 1.7])
    amp = np.array([2.0, 1.5, 1.0])
    d = [amp * w**k * np.sin(w * t + k * np.pi / 2) for k in range(5)]
    return fs(
        d[2],
        d[3],
        d[4],
        0.5 * math.sin(0.7 * t),
        0.35 * math.cos(0.7 * t),
        -0.245 * math.sin(0.7 * t),
    )


@pytest.mark.parametrize("t", [0.3, 1.1, 2.4])
def test_rates_and_angular_accelerations_round_trip(t: float) -> None:
    h = 1e-5
    mid, plus, minus = _smooth(t), _smooth(t + h), _smooth(t - h)
    R_dot = (plus.rotmat_ned_frd - minus.rotmat_ned_frd) / (2 * h)
    W = mid.rotmat_ned_frd.T @ R_dot  # [omega]x
    assert mid.omega_frd_rad_s == pytest.approx([W[2, 1], W[0, 2], W[1, 0]], rel=1e-6, abs=1e-8)
    alpha_num = (plus.omega_frd_rad_s - minus.omega_frd_rad_s) / (2 * h)
    assert mid.alpha_frd_rad_s2 == pytest.approx(alpha_num, rel=1e-5, abs=1e-7)
    w = mid.omega_frd_rad_s
    assert mid.torque_frd_nm == pytest.approx(J * mid.alpha_frd_rad_s2 + np.cross(w, J * w))


def test_free_fall_request_gives_zero_thrust_not_nan() -> None:
    out = fs(np.array([0.0, 0.0, G]))
    assert out.thrust_n == 0.0
    assert np.all(np.isfinite(out.q_ned_frd))
