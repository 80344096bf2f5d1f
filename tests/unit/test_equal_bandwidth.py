"""The bundled gains follow the equal-bandwidth rule (issue 12 item 8; docs/theory.md Part III
section 5.1): linearised about hover (ideal attitude loop, inside the boundary layer), every
attitude law is a PID on the position error, a = a_d - (Kd e' + Kp e + Ki int(e)), closed loop
s^3 + Kd s^2 + Kp s + Ki per axis. The rule: Kp and Ki are those of smc2's design until then
(tests/data/gains_e7561b0.toml), Kd = Kp^2 / (4 Ki), the largest the PX4-style cascade can
realise; se3 has no integral and takes Kd, Kp. Checked on the gains the laws read and, for the
instantaneous gains, on the commands the laws' steps actually produce."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from flightdefs.rotations import rotmat_from_quat
from gcs.laws import make_law
from gcs.types import VehicleState
from gcs.vehicle_model import ControllerModel, load_controller_model
from trajectories import FlatOutput

E7561B0 = Path(__file__).resolve().parents[1] / "data" / "gains_e7561b0.toml"
AXES = ((0, "x"), (1, "y"), (2, "z"))


@pytest.fixture(scope="module")
def model() -> ControllerModel:
    return load_controller_model("ardrone")


def smc2_coeffs(law: Any, i: int) -> tuple[float, float, float]:
    """(Kd, Kp, Ki) of smc2 on NED axis i: (c1 + K, c0 + K c1, K c0), K = k + alpha/tau."""
    g = law.gains
    c1, c0 = float(g.c1[i]), float(g.c0[i])
    K = float(g.k[i] + g.alpha[i] / g.tau[i])
    return c1 + K, c0 + K * c1, K * c0


def pid_coeffs(law: Any, i: int) -> tuple[float, float, float]:
    """(Kd, Kp, Ki) of the cascade: (1 + Kvd) s^3 + Kvp s^2 + (Kvp Kp + Kvi) s + Kvi Kp."""
    g = law.gains
    kp, kvp, kvi, kvd = (float(a[i]) for a in (g.p, g.vel_p, g.vel_i, g.vel_d))
    return kvp / (1 + kvd), (kvp * kp + kvi) / (1 + kvd), kvi * kp / (1 + kvd)


def se3_coeffs(law: Any, i: int, mass_kg: float) -> tuple[float, float]:
    kx = law.kx if i < 2 else law.kx_z
    kv = law.kv if i < 2 else law.kv_z
    return kv / mass_kg, kx / mass_kg


def rule(model: ControllerModel, i: int) -> tuple[float, float, float]:
    """The rule's (Kd, Kp, Ki) on axis i, from smc2's design at e7561b0."""
    _, kp, ki = smc2_coeffs(make_law("smc2", model, E7561B0), i)
    return kp * kp / (4.0 * ki), kp, ki


@pytest.mark.parametrize(("i", "axis"), AXES)
def test_every_attitude_law_has_the_rules_closed_loop(
    model: ControllerModel, i: int, axis: str
) -> None:
    kd, kp, ki = rule(model, i)
    assert (kp, ki) == pytest.approx((41.25, 29.25) if i < 2 else (100.0, 96.0))
    smc2 = make_law("smc2", model)
    pid = make_law("pid", model)
    se3 = make_law("se3", model)
    assert smc2_coeffs(smc2, i) == pytest.approx((kd, kp, ki), rel=1e-12)
    assert pid_coeffs(pid, i) == pytest.approx((kd, kp, ki), rel=1e-12)
    assert se3_coeffs(se3, i, model.mass_kg) == pytest.approx((kd, kp), rel=1e-12)
    # the same closed-loop poles for smc2 and pid, all real and stable
    poles = np.sort(np.roots([1.0, kd, kp, ki]))
    assert np.all(np.abs(poles.imag) < 1e-6) and np.all(poles.real < 0.0)
    smc2_poles = np.sort([-(smc2.gains.k[i] + smc2.gains.alpha[i] / smc2.gains.tau[i]),
                          *np.roots([1.0, smc2.gains.c1[i], smc2.gains.c0[i]])])  # fmt: skip
    assert smc2_poles.real == pytest.approx(poles.real, rel=1e-9)


def test_the_cascade_cannot_reach_a_larger_kd(model: ControllerModel) -> None:
    """Why Kd is Kp^2/(4 Ki): the cascade's Kp solves Kd Kp'^2 - Kp Kp' + Ki = 0 (real only for
    Kd <= Kp^2 / (4 Ki)); smc2's own Kd of then (16, 28) is beyond it."""
    for i in range(3):
        kd0, kp, ki = smc2_coeffs(make_law("smc2", model, E7561B0), i)
        assert kd0 > kp * kp / (4.0 * ki)
        assert np.all(np.abs(np.roots([kd0, -kp, ki]).imag) > 0.0)  # no real position gain


def _commanded_acc(law: Any, model: ControllerModel, states: list[VehicleState]) -> np.ndarray:
    """The acceleration the law's last setpoint asks for, a = g e3 - (T/m) R e3, after stepping
    through `states` (hover reference at the origin, heading 0)."""
    ref = FlatOutput.hover(np.zeros(3))
    law_state = law.initial_state()
    for st in states:
        out = law.step(law_state, st, ref)
        law_state = out.law_state
    sp = out.setpoint
    z_b = rotmat_from_quat(np.asarray(sp.q_ned_frd))[:, 2]
    return np.array([0.0, 0.0, model.gravity_m_s2]) - sp.thrust_n / model.mass_kg * z_b


def _state(t: float, pos: np.ndarray, vel: np.ndarray) -> VehicleState:
    return VehicleState(t, pos, vel, np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))


@pytest.mark.parametrize(("i", "axis"), AXES)
def test_the_laws_steps_have_those_gains(model: ControllerModel, i: int, axis: str) -> None:
    """Small errors (inside every boundary layer): the commanded acceleration is the
    linearisation's, per law and axis (smc2 and se3: a = -(Kd e' + Kp e) on a first step;
    pid: its instantaneous -(Kvp e' + Kvp p e) and the integral's rate -Kvi p e)."""
    kd, kp, ki = rule(model, i)
    d = 1e-4
    unit = np.eye(3)[i]
    zero = np.zeros(3)
    for name in ("smc2", "se3"):
        law = make_law(name, model)
        a_pos = _commanded_acc(law, model, [_state(0.0, d * unit, zero)])
        a_vel = _commanded_acc(law, model, [_state(0.0, zero, d * unit)])
        assert a_pos[i] == pytest.approx(-kp * d, rel=1e-3), name
        assert a_vel[i] == pytest.approx(-kd * d, rel=1e-3), name
    pid = make_law("pid", model)
    g = pid.gains  # type: ignore[attr-defined]
    p, kvp, kvi = float(g.p[i]), float(g.vel_p[i]), float(g.vel_i[i])
    a0 = _commanded_acc(pid, model, [_state(0.0, d * unit, zero)])
    a1 = _commanded_acc(pid, model, [_state(0.0, d * unit, zero), _state(0.1, d * unit, zero)])
    assert a0[i] == pytest.approx(-kvp * p * d, rel=1e-3)
    assert (a1[i] - a0[i]) / 0.1 == pytest.approx(-kvi * p * d, rel=1e-3)
    assert kvi * p == pytest.approx(ki) and kvp * p + kvi == pytest.approx(kp)
    assert math.isclose(kvp, kd)
