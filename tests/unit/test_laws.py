"""Control laws: construction from gains, pole placement, switching, purity, hover fixed point."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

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


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (
            "[smc2]\nintegral = false\n",
            r"default.toml: smc2.xy.poles_rad_s = \[[0-9., ]+\]: expected 1 .*integral = false",
        ),
        (
            "[smc2.xy]\npoles_rad_s = [1.5]\n",
            r"smc2.xy.poles_rad_s = \[1.5\]: expected 2 .*integral = true",
        ),
    ],
)
def test_smc2_pole_count_follows_the_integral_mode(
    tmp_path: Path, model: ControllerModel, text: str, match: str
) -> None:
    with pytest.raises(UserError, match=match):
        make_law("smc2", model, write(tmp_path, text))
    ok = "[smc2]\nintegral = false\n[smc2.xy]\npoles_rad_s = [2.0]\n[smc2.z]\npoles_rad_s = [3.0]\n"
    assert make_law("smc2", model, write(tmp_path, ok)).output_kind == "attitude"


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


def fields(value: Any) -> dict[str, Any]:
    """Every field of a (frozen) dataclass, nested dataclasses flattened; arrays copied."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(value):
        item = getattr(value, f.name)
        if dataclasses.is_dataclass(item) and not isinstance(item, type):
            out.update({f"{f.name}.{k}": v for k, v in fields(item).items()})
        else:
            out[f.name] = np.array(item, copy=True) if isinstance(item, np.ndarray) else item
    return out


def assert_same(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert a.keys() == b.keys()
    for key in a:
        if isinstance(a[key], np.ndarray) or isinstance(b[key], np.ndarray):
            assert np.array_equal(a[key], b[key], equal_nan=True), key
        else:
            assert a[key] == b[key], key


@pytest.mark.parametrize("name", LAW_NAMES)
def test_step_is_pure(name: str, model: ControllerModel) -> None:
    # Observer on, so that smc4's state carries every field it has.
    law = make_law(name, model, overrides={"smc4.observer_time_constant_s": 0.05})
    ref = FlatOutput(
        0.1,
        np.array([0.2, -0.1, -1.0]),
        np.array([0.1, 0.0, 0.0]),
        np.array([0.3, 0.1, -0.2]),
        np.array([0.5, -0.2, 0.1]),
        np.array([-1.0, 0.4, 0.3]),
        0.2,
        0.3,
        -0.1,
    )
    q = np.array([0.99, 0.05, -0.08, 0.1])
    st = VehicleState(
        0.1,
        np.array([0.0, 0.1, -0.9]),
        np.array([0.2, -0.1, 0.05]),
        q / np.linalg.norm(q),
        np.array([0.1, -0.2, 0.3]),
    )
    s1 = law.step(law.initial_state(), state(0.0), ref).law_state
    before = fields(s1)
    a = law.step(s1, st, ref)
    assert_same(fields(s1), before)  # the input state is not mutated
    b = law.step(s1, st, ref)
    for part in ("setpoint", "raw_setpoint", "law_state", "diagnostics"):
        assert_same(fields(getattr(a, part)), fields(getattr(b, part)))
    assert type(a.law_state) is type(s1)
    assert fields(a.law_state) != {} and a.law_state.t_s == 0.1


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
