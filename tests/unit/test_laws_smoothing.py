"""The anti-chattering options of smc2 and smc4 (issue 17; docs/theory.md Part III section 4.1):
the sliding-variable low-pass, the noise-scaled boundary layer, super-twisting, and smc2's
reference-gravity thrust axis. Each on the law's own steps, against the equations."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from flightdefs.rotations import rotmat_from_quat
from gcs.errors import UserError
from gcs.laws import make_law
from gcs.laws.smc2 import Smc2SmoothState, Smc2State
from gcs.laws.smc4 import Smc4State, Smc4TwistState
from gcs.smoothness import total_variation_per_s
from gcs.types import VehicleState
from gcs.vehicle_model import ControllerModel, load_controller_model
from trajectories import FlatOutput

LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
Z3 = np.zeros(3)
RATE_HZ = 250.0
OFF = {
    "smc2.xy.surface_filter_hz": 0.0,
    "smc2.z.surface_filter_hz": 0.0,
    "smc2.boundary": "fixed",
    "smc2.switching": "boundary",
}


@pytest.fixture(scope="module")
def model() -> ControllerModel:
    return load_controller_model("ardrone")


def _state(t: float, pos: Any = Z3, vel: Any = Z3) -> VehicleState:
    return VehicleState(t, np.asarray(pos, float), np.asarray(vel, float), LEVEL, Z3)


def _acc(sp: Any, model: ControllerModel) -> np.ndarray:
    """The acceleration an attitude setpoint asks for: g e3 - (T/m) R e3."""
    z_b = rotmat_from_quat(np.asarray(sp.q_ned_frd))[:, 2]
    return np.array([0.0, 0.0, model.gravity_m_s2]) - sp.thrust_n / model.mass_kg * z_b


def _run(law: Any, states: list[VehicleState], ref: FlatOutput | None = None) -> list[Any]:
    ref = ref if ref is not None else FlatOutput.hover(Z3)
    law_state, out = law.initial_state(), []
    for st in states:
        step = law.step(law_state, st, ref)
        law_state = step.law_state
        out.append(step)
    return out


def test_options_off_keep_the_plain_state_and_on_add_theirs(model: ControllerModel) -> None:
    assert type(make_law("smc2", model, overrides=OFF).initial_state()) is Smc2State
    assert isinstance(make_law("smc2", model).initial_state(), Smc2SmoothState)  # default: filter
    assert type(make_law("smc4", model).initial_state()) is Smc4State
    st4 = make_law("smc4", model, overrides={"smc4.switching": "super_twisting"})
    assert isinstance(st4.initial_state(), Smc4TwistState)


def test_surface_filter_is_the_exact_first_order_lag(model: ControllerModel) -> None:
    """A step of position error: the filtered surface the law reports follows
    s_f[k] = s_f[k-1] + (1 - exp(-2 pi f dt)) (s[k] - s_f[k-1]), s_f[0] = s[0]."""
    f_hz = 3.0
    one_pole = {**OFF, "smc2.integral": False}
    one_pole.update({"smc2.xy.poles_rad_s": [2.0], "smc2.z.poles_rad_s": [2.0]})
    plain = make_law("smc2", model, overrides=one_pole)
    filt = make_law("smc2", model, overrides={**one_pole, "smc2.xy.surface_filter_hz": f_hz})
    rng = np.random.default_rng(1)
    states = [_state(k / RATE_HZ, (0.01 * rng.normal(), 0.0, 0.0)) for k in range(50)]
    raw = [o.diagnostics.sliding_surface[0] for o in _run(plain, states)]
    got = [o.diagnostics.sliding_surface[0] for o in _run(filt, states)]
    a = 1.0 - math.exp(-2.0 * math.pi * f_hz / RATE_HZ)
    want = [raw[0]]
    for x in raw[1:]:
        want.append(want[-1] + a * (x - want[-1]))
    assert got == pytest.approx(want, rel=1e-12, abs=1e-15)


def test_surface_filter_cuts_the_noise_in_the_commands(model: ControllerModel) -> None:
    """White position noise of 1 cm at a hover reference: the defaults' filters (3 Hz
    vertical) cut the thrust setpoint's total variation by more than 4x (on the reaching law's
    K s part; the unfiltered c1 e' + c0 e part is what is left)."""
    rng = np.random.default_rng(2)
    states = [_state(k / RATE_HZ, rng.normal(0.0, 0.01, 3)) for k in range(1000)]
    t = np.arange(1000) / RATE_HZ

    def tv(overrides: dict[str, Any]) -> float:
        out = _run(make_law("smc2", model, overrides=overrides), states)
        return total_variation_per_s(t, [o.setpoint.thrust_n for o in out])

    assert tv({}) < 0.25 * tv(OFF)


def test_adaptive_boundary_learns_the_noise_of_s(model: ControllerModel) -> None:
    """The noise variance of s from its increments: white position noise sigma on one axis
    with integral off gives s = c1 e, so var -> (c1 sigma)^2; the layer then widens to
    boundary_noise_gain sqrt(var) where that exceeds tau."""
    sigma, c1 = 0.05, 2.0
    over = {**OFF, "smc2.boundary": "adaptive", "smc2.integral": False,
            "smc2.xy.poles_rad_s": [c1], "smc2.z.poles_rad_s": [c1], "smc2.xy.tau": 0.01,
            "smc2.boundary_noise_time_s": 0.5}  # fmt: skip
    law = make_law("smc2", model, overrides=over)
    rng = np.random.default_rng(3)
    states = [_state(k / RATE_HZ, (rng.normal(0.0, sigma), 0.0, 0.0)) for k in range(2500)]
    last = _run(law, states)[-1].law_state
    assert math.sqrt(last.surface_noise_var[0]) == pytest.approx(c1 * sigma, rel=0.15)
    assert last.surface_noise_var[1] == 0.0  # no noise on y
    # a smooth ramp of error (no noise) leaves the layer at tau: increments of s ~ s' dt
    ramp = [_state(k / RATE_HZ, (1e-3 * k / RATE_HZ, 0.0, 0.0)) for k in range(500)]
    var = _run(law, ramp)[-1].law_state.surface_noise_var[0]
    assert 3.0 * math.sqrt(var) < 0.01


def _double_integrator(law: Any, model: ControllerModel, d_m_s2: float, seconds: float) -> float:
    """Fly `law` vertically on an ideal double integrator (the commanded acceleration plus a
    constant disturbance d), from rest at the reference; the final |s_z|."""
    p = v = 0.0
    law_state, dt = law.initial_state(), 1.0 / RATE_HZ
    for k in range(int(seconds * RATE_HZ)):
        out = law.step(
            law_state, _state(k * dt, (0.0, 0.0, p), (0.0, 0.0, v)), FlatOutput.hover(Z3)
        )
        law_state = out.law_state
        a = _acc(out.setpoint, model)[2] + d_m_s2
        p, v = p + v * dt + 0.5 * a * dt * dt, v + a * dt
    return abs(out.diagnostics.sliding_surface[2])


def test_super_twisting_reaches_the_surface_where_the_layer_leaves_an_offset(
    model: ControllerModel,
) -> None:
    """Without integral action, a constant matched disturbance d: the boundary layer keeps
    s = tau d/(alpha - d) (its s' = 0 point), the super-twisting integral v absorbs d and s goes
    to 0 (second-order sliding: no boundary layer, a continuous command)."""
    base = {**OFF, "smc2.integral": False, "smc2.xy.poles_rad_s": [2.0],
            "smc2.z.poles_rad_s": [2.0], "smc2.z.k": 0.0, "smc2.z.alpha": 2.0, "smc2.z.tau": 0.1,
            "smc2.gravity_term": "command"}  # fmt: skip
    d = 1.0
    layer = _double_integrator(make_law("smc2", model, overrides=base), model, d, 6.0)
    assert layer == pytest.approx(0.1 * d / (2.0 - d), rel=0.05)
    st = {**base, "smc2.switching": "super_twisting", "smc2.z.st_k1": 3.0, "smc2.z.st_k2": 5.0}
    assert _double_integrator(make_law("smc2", model, overrides=st), model, d, 6.0) < 2e-3


def test_super_twisting_integral_and_its_clamp(model: ControllerModel) -> None:
    """v <- clamp(v - k2 sgn(s) dt): a constant positive s_z for 1 s drives v_z to -k2 (2 s:
    to the clamp), in the state; smc4's v likewise per channel."""
    over = {
        **OFF,
        "smc2.switching": "super_twisting",
        "smc2.z.st_k2": 3.0,
        "smc2.max_twist_m_s2": 5.0,
    }
    law = make_law("smc2", model, overrides=over)
    states = [_state(k / RATE_HZ, (0.0, 0.0, 0.1)) for k in range(int(RATE_HZ) + 1)]
    assert _run(law, states)[-1].law_state.twist_m_s2[2] == pytest.approx(-3.0, rel=1e-9)
    states = [_state(k / RATE_HZ, (0.0, 0.0, 0.1)) for k in range(2 * int(RATE_HZ) + 1)]
    assert _run(law, states)[-1].law_state.twist_m_s2[2] == pytest.approx(-5.0)
    smc4 = make_law("smc4", model, overrides={"smc4.switching": "super_twisting"})
    k2 = smc4.gains.st_k2[0]  # type: ignore[attr-defined]
    # 0.1 m too low in NED is paper z = -0.1: s_z < 0, v_z grows at k2
    states = [_state(k / RATE_HZ, (0.0, 0.0, 0.1)) for k in range(26)]
    assert _run(smc4, states)[-1].law_state.twist[0] == pytest.approx(k2 * 0.1, rel=1e-9)


def test_reference_gravity_keeps_the_tilt_and_meets_the_vertical(model: ControllerModel) -> None:
    """gravity_term = "reference": with a vertical correction in the command (here an error
    below the reference), the thrust axis is the flatness map's of (a_x, a_y, a_z,ref) and the
    thrust's vertical component is m (g - a_z); "command" tilts less for the same a_x."""
    ref = FlatOutput(0.0, Z3, Z3, np.array([2.0, 0.0, 0.0]), Z3, Z3)
    st = _state(0.0, (0.0, 0.0, 0.02))  # 2 cm below: the law asks to climb (within bounds)
    out_ref = make_law("smc2", model, overrides={**OFF, "smc2.gravity_term": "reference"}).step(
        make_law("smc2", model, overrides=OFF).initial_state(), st, ref
    )
    out_cmd = make_law("smc2", model, overrides={**OFF, "smc2.gravity_term": "command"}).step(
        make_law("smc2", model, overrides=OFF).initial_state(), st, ref
    )
    ax, _, az, _ = out_ref.diagnostics.v
    g = model.gravity_m_s2
    z_b = rotmat_from_quat(np.asarray(out_ref.setpoint.q_ned_frd))[:, 2]
    assert not out_ref.diagnostics.clamped and az < -1.0
    assert z_b[0] / z_b[2] == pytest.approx(-ax / g)  # tilt from a_x and g - a_z,ref (0)
    assert out_ref.setpoint.thrust_n * z_b[2] == pytest.approx(model.mass_kg * (g - az))
    tilt = lambda o: math.acos(rotmat_from_quat(np.asarray(o.setpoint.q_ned_frd))[2, 2])  # noqa: E731
    assert tilt(out_cmd) < tilt(out_ref)


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        (
            {"smc2.switching": "twist"},
            r"smc2.switching = 'twist': expected one of .*super_twisting",
        ),
        ({"smc2.z.surface_filter_hz": -1.0}, r"smc2.z.surface_filter_hz = -1.0: must be >= 0"),
        ({"smc2.boundary": "wide"}, r"smc2.boundary = 'wide': expected one of fixed, adaptive"),
        (
            {"smc2.gravity_term": "g"},
            r"smc2.gravity_term = 'g': expected one of command, reference",
        ),
        ({"smc2.boundary_noise_time_s": 0.0}, r"smc2.boundary_noise_time_s = 0.0: must be > 0"),
    ],
)
def test_bad_option_values_name_key_and_value(
    model: ControllerModel, overrides: dict[str, Any], match: str
) -> None:
    with pytest.raises(UserError, match=match):
        make_law("smc2", model, overrides=overrides)


def test_a_gains_file_selects_a_variant(tmp_path: Path, model: ControllerModel) -> None:
    path = tmp_path / "st.toml"
    path.write_text('[smc2]\nswitching = "super_twisting"\n[smc2.z]\nsurface_filter_hz = 0.0\n')
    law = make_law("smc2", model, path)
    gains = law.gains  # type: ignore[attr-defined]
    assert gains.switching == "super_twisting" and gains.surface_filter_hz.tolist() == [8, 8, 0]
