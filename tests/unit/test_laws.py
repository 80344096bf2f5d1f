"""Control laws: construction from gains, pole placement, switching, purity, hover fixed point."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs.errors import UserError
from gcs.laws import LAW_NAMES, make_law
from gcs.laws.gains import poly_from_poles, switching_function
from gcs.types import AttitudeThrustSetpoint, TorqueThrustSetpoint, VehicleState
from gcs.vehicle_model import ControllerModel, load_controller_model
from trajectories import FlatOutput

Z = np.zeros(3)
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def model() -> ControllerModel:
    return load_controller_model("ardrone")


def state(
    t: float = 0.0,
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0),
    vel: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> VehicleState:
    return VehicleState(t, np.array(pos), np.array(vel), LEVEL.copy(), Z.copy())


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "gains.toml"
    path.write_text(text)
    return path


def test_every_law_builds_with_its_output_kind(model: ControllerModel) -> None:
    kinds = {name: make_law(name, model).output_kind for name in LAW_NAMES}
    assert kinds == {
        "smc2": "attitude",
        "smc4": "torque",
        "ff": "attitude",
        "pid": "attitude",
        "se3": "attitude",
    }


def test_unknown_law_is_a_user_error(model: ControllerModel) -> None:
    with pytest.raises(UserError, match="'lqr'"):
        make_law("lqr", model)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[smc4.xy]\nalpha = -1.0\n", r"gains.toml: smc4.xy.alpha = -1.0: must be >= 0"),
        (
            "[smc4.xy]\npoles_rad_s = [1.0, 2.0]\n",
            r"smc4.xy.poles_rad_s = \[1.0, 2.0\]: expected 3",
        ),
        ('[smc4]\nswitching = "sign"\n', r"smc4.switching = 'sign': expected one of"),
        ("[smc4]\ngain = 1.0\n", r"gains.toml: smc4.gain: unknown gains key"),
        ('[pid]\nxy_p = "fast"\n', r"pid.xy_p = 'fast': expected a number"),
        ("[smc4.z\n", r"gains.toml: invalid TOML"),
    ],
)
def test_bad_gains_name_file_key_and_value(
    tmp_path: Path, model: ControllerModel, text: str, match: str
) -> None:
    name = text.split("]")[0].strip("[").split(".")[0]
    law = name if name in LAW_NAMES else "smc4"
    with pytest.raises(UserError, match=match):
        make_law(law, model, write(tmp_path, text))


def test_missing_gains_file(tmp_path: Path, model: ControllerModel) -> None:
    with pytest.raises(UserError, match="not found"):
        make_law("smc2", model, tmp_path / "nope.toml")


def test_pole_placement_gives_the_paper_coefficients() -> None:
    lam = 3.0
    assert poly_from_poles(np.array([lam, lam, lam])) == pytest.approx(
        [3 * lam, 3 * lam**2, lam**3]
    )
    assert poly_from_poles(np.array([2.0, 5.0])) == pytest.approx([7.0, 10.0])


def test_switching_functions() -> None:
    sgn, bl, th = (switching_function(n, 0.1) for n in ("sgn", "boundary", "tanh"))
    assert (sgn(0.001), sgn(-2.0), sgn(0.0)) == (1.0, -1.0, 0.0)
    assert bl(0.1) == pytest.approx(0.5) and bl(-1e3) == pytest.approx(-1.0, abs=1e-3)
    assert th(0.1) == pytest.approx(np.tanh(1.0))
    # the boundary layer is continuous through zero, the sign function is not
    assert abs(bl(1e-6) - bl(-1e-6)) < 1e-4 and sgn(1e-6) - sgn(-1e-6) == 2.0


@pytest.mark.parametrize("name", LAW_NAMES)
def test_hover_reference_at_the_vehicle_is_a_fixed_point(name: str, model: ControllerModel) -> None:
    law = make_law(name, model)
    out = law.step(
        law.initial_state(),
        state(pos=(1.0, 2.0, -3.0)),
        FlatOutput.hover(np.array([1.0, 2.0, -3.0])),
    )
    sp = out.setpoint
    assert sp.thrust_n == pytest.approx(model.hover_thrust_n)
    if isinstance(sp, TorqueThrustSetpoint):
        assert np.allclose(sp.torque_frd_nm, 0.0)
    else:
        assert isinstance(sp, AttitudeThrustSetpoint)
        assert np.allclose(sp.q_ned_frd, LEVEL) and np.allclose(sp.omega_ff_frd_rad_s, 0.0)
    assert not out.diagnostics.clamped
    assert np.allclose(out.diagnostics.pos_err_ned_m, 0.0)


@pytest.mark.parametrize("name", LAW_NAMES)
def test_step_is_pure(name: str, model: ControllerModel) -> None:
    law = make_law(name, model)
    s0 = law.initial_state()
    ref = FlatOutput(
        0.1,
        np.array([0.2, -0.1, -1.0]),
        np.array([0.1, 0.0, 0.0]),
        np.array([0.3, 0.1, -0.2]),
        Z,
        Z,
        0.2,
    )
    st = state(0.1, pos=(0.0, 0.1, -0.9))
    a = law.step(law.step(s0, state(0.0), ref).law_state, st, ref)
    b = law.step(law.step(s0, state(0.0), ref).law_state, st, ref)
    assert a.setpoint.thrust_n == b.setpoint.thrust_n
    assert a.diagnostics.pos_err_ned_m == pytest.approx(b.diagnostics.pos_err_ned_m)


def test_smc4_sliding_surfaces_in_ned(model: ControllerModel) -> None:
    law = make_law("smc4", model)
    # 0.1 m too low (NED +z) and sinking at 0.2 m/s: s_z(NED) = e' + b11 e with b11 = 5
    out = law.step(
        law.initial_state(), state(pos=(0, 0, 0.1), vel=(0, 0, 0.2)), FlatOutput.hover(Z)
    )
    assert out.diagnostics.sliding_surface[2] == pytest.approx(0.2 + 5.0 * 0.1)
    assert out.setpoint.thrust_n > model.hover_thrust_n
    # x: s_x = b21 e with b21 = 64 for poles (4, 4, 4), level and still
    out = law.step(law.initial_state(), state(pos=(0.01, 0, 0)), FlatOutput.hover(Z))
    assert out.diagnostics.sliding_surface[0] == pytest.approx(64.0 * 0.01)
    sp = out.setpoint
    assert isinstance(sp, TorqueThrustSetpoint)
    assert sp.torque_frd_nm[1] > 0.0  # too far north: pitch up (FRD +) to brake back


def test_smc2_integral_uses_state_time(model: ControllerModel) -> None:
    law = make_law("smc2", model)
    ref = FlatOutput.hover(Z)
    s1 = law.step(law.initial_state(), state(0.0, pos=(0.1, 0, 0)), ref).law_state
    s2 = law.step(s1, state(0.5, pos=(0.1, 0, 0)), ref).law_state
    assert s2.integral_ned_m_s == pytest.approx([0.05, 0.0, 0.0])
    # time that did not advance integrates nothing (a repeated state is harmless)
    s3 = law.step(s2, state(0.5, pos=(0.1, 0, 0)), ref).law_state
    assert s3.integral_ned_m_s == pytest.approx(s2.integral_ned_m_s)


def test_sgn_chatters_where_boundary_layer_does_not(tmp_path: Path, model: ControllerModel) -> None:
    sgn_law = make_law("smc4", model, write(tmp_path, '[smc4]\nswitching = "sgn"\n'))
    bl_law = make_law("smc4", model)
    ref = FlatOutput.hover(Z)
    tiny = [state(pos=(0, 0, d)) for d in (1e-5, -1e-5)]
    jump_sgn = abs(
        sgn_law.step(sgn_law.initial_state(), tiny[0], ref).setpoint.thrust_n
        - sgn_law.step(sgn_law.initial_state(), tiny[1], ref).setpoint.thrust_n
    )
    jump_bl = abs(
        bl_law.step(bl_law.initial_state(), tiny[0], ref).setpoint.thrust_n
        - bl_law.step(bl_law.initial_state(), tiny[1], ref).setpoint.thrust_n
    )
    assert jump_sgn > 1.0  # 2 M alpha_1
    assert jump_bl < 0.05
