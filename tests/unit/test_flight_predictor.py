"""The delay predictor (gcs/flight/predictor.py): the forward model over the setpoints in
flight, against closed forms and an independent fine integration of the same equations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flightdefs.rotations import quat_from_euler
from gcs.flight.predictor import (
    PredictorParams,
    PredictorState,
    SentSetpoint,
    body_down_axis,
    predict,
    record,
)
from gcs.types import VehicleState

M, G = 0.5, 9.81
LEVEL = (0.0, 0.0, 1.0)


def params(lag_s: float = 0.0, horizon_s: float = 0.3) -> PredictorParams:
    return PredictorParams(M, G, lag_s, horizon_s)


def state(t_s: float = 10.0, vel: tuple[float, float, float] = (1.0, -0.5, 0.2),
          q: np.ndarray | None = None) -> VehicleState:  # fmt: skip
    return VehicleState(
        t_s, np.array([1.0, 2.0, -3.0]), np.array(vel),
        np.array([1.0, 0.0, 0.0, 0.0]) if q is None else q, np.zeros(3),
    )  # fmt: skip


def history(*sent: tuple[float, float, tuple[float, float, float] | None]) -> PredictorState:
    ps = PredictorState()
    for t, thrust, z in sent:
        ps = record(ps, SentSetpoint(t, thrust, z), -math.inf)
    return ps


def test_a_zero_horizon_is_the_identity() -> None:
    st = state()
    ps = history((9.9, 2 * M * G, LEVEL))
    assert predict(ps, st, st.t_s, params()) is st
    assert predict(ps, st, st.t_s - 1.0, params()) is st  # a target in the past: no horizon


def test_without_setpoints_or_at_hover_it_is_constant_velocity() -> None:
    st = state()
    for ps in (PredictorState(), history((9.0, M * G, LEVEL))):
        out = predict(ps, st, st.t_s + 0.1, params())
        assert np.allclose(out.pos_ned_m, st.pos_ned_m + 0.1 * st.vel_ned_m_s, atol=1e-12)
        assert np.allclose(out.vel_ned_m_s, st.vel_ned_m_s, atol=1e-12)
        assert out.t_s == pytest.approx(st.t_s + 0.1)


def test_a_setpoint_in_flight_acts_from_its_arrival() -> None:
    # hover until 10.03, then 1.5 x hover thrust level: 0.5 g up for the last 0.07 s
    st = state()
    ps = history((9.0, M * G, LEVEL), (10.03, 1.5 * M * G, LEVEL))
    out = predict(ps, st, 10.1, params())
    a_down = G - 1.5 * G
    expect_down = st.pos_ned_m[2] + st.vel_ned_m_s[2] * 0.1 + 0.5 * a_down * 0.07**2
    assert out.pos_ned_m[2] == pytest.approx(expect_down, abs=1e-12)
    assert out.vel_ned_m_s[2] == pytest.approx(st.vel_ned_m_s[2] + a_down * 0.07, abs=1e-12)
    assert np.allclose(out.pos_ned_m[:2], st.pos_ned_m[:2] + 0.1 * st.vel_ned_m_s[:2])


def test_the_horizon_is_clamped() -> None:
    st = state()
    out = predict(PredictorState(), st, st.t_s + 5.0, params(horizon_s=0.2))
    assert out.t_s == pytest.approx(st.t_s + 0.2)


def _fine(st: VehicleState, cmds: list[tuple[float, float, tuple[float, float, float]]],
          t_end: float, lag: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Explicit Euler at 1 us on p' = v, v' = g e3 - T/m z, z' = (z_cmd - z)/lag."""
    p, v = st.pos_ned_m.copy(), st.vel_ned_m_s.copy()
    z = np.array(body_down_axis(tuple(float(c) for c in st.q_ned_frd)))  # type: ignore[arg-type]
    dt = 1e-6
    t = st.t_s
    while t < t_end - dt / 2:
        active = [c for c in cmds if c[0] <= t + 1e-12]
        thrust, zc = active[-1][1], np.array(active[-1][2])
        a = np.array([0.0, 0.0, G]) - thrust / M * z
        p, v = p + v * dt, v + a * dt
        z = z + (zc - z) / lag * dt
        t += dt
    return p, v


def test_the_attitude_lag_matches_a_fine_integration_of_the_same_model() -> None:
    q_meas = quat_from_euler(0.0, 0.0, 0.3)  # level, heading 0.3 rad
    st = state(q=np.asarray(q_meas))
    z_tilt = body_down_axis(tuple(quat_from_euler(0.2, -0.15, 0.3)))  # type: ignore[arg-type]
    cmds = [(9.95, M * G, LEVEL), (10.02, 1.1 * M * G, z_tilt), (10.06, 0.9 * M * G, LEVEL)]
    ps = history(*cmds)
    out = predict(ps, st, 10.12, params(lag_s=0.08))
    p, v = _fine(st, cmds, 10.12, 0.08)
    assert np.allclose(out.pos_ned_m, p, atol=2e-6)
    assert np.allclose(out.vel_ned_m_s, v, atol=5e-5)
    # and the tilt moved the vehicle sideways: the lag matters (no lag gives another answer)
    no_lag = predict(ps, st, 10.12, params(lag_s=0.0))
    assert np.linalg.norm(no_lag.vel_ned_m_s[:2] - out.vel_ned_m_s[:2]) > 1e-2


def test_record_keeps_only_what_a_prediction_from_the_oldest_state_needs() -> None:
    ps = PredictorState()
    for k in range(10):
        ps = record(ps, SentSetpoint(10.0 + 0.01 * k, 1.0 + k, LEVEL), oldest_needed_s=10.045)
    # in effect at 10.045: the one of 10.04, and everything after
    assert [round(s.t_apply_s, 3) for s in ps.sent] == [10.04, 10.05, 10.06, 10.07, 10.08, 10.09]
    # the uplink estimate shrank: a setpoint applying before the newest replaces the newer
    ps = record(ps, SentSetpoint(10.075, 0.0, None), oldest_needed_s=10.045)
    assert [round(s.t_apply_s, 3) for s in ps.sent] == [10.04, 10.05, 10.06, 10.07, 10.075]


def test_a_torque_setpoint_keeps_the_measured_axis() -> None:
    st = state(vel=(0.0, 0.0, 0.0))
    out = predict(history((9.0, 2 * M * G, None)), st, st.t_s + 0.1, params(lag_s=0.1))
    assert out.vel_ned_m_s[2] == pytest.approx(-G * 0.1)


BAD = [("mass_kg", 0.0), ("gravity_m_s2", math.nan), ("max_horizon_s", -1.0),
       ("attitude_lag_s", -0.1)]  # fmt: skip


@pytest.mark.parametrize(("field", "value"), BAD)
def test_bad_parameters_are_refused_by_name(field: str, value: float) -> None:
    kw = {"mass_kg": M, "gravity_m_s2": G, "attitude_lag_s": 0.1, "max_horizon_s": 0.3}
    kw[field] = value
    with pytest.raises(ValueError, match=field):
        PredictorParams(**kw)
