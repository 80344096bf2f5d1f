"""The per-step records built without their dataclass `__init__` (issue 18's speed work), and
the laws' written-out twins of shared code.

`build`, `FlatOutput.of`/`from_floats`, `VehicleState.of` and the bodies written out item by
item in gcs/laws fill an instance's `__dict__` by hand: a field added to a dataclass and not to
one of them would be silently missing (an AttributeError far away, or a default never applied).
Each record any law step or per-step builder gives must carry exactly its dataclass's fields.
Validation's `*_f` functions take plain Python floats (a numpy scalar there can overflow with a
RuntimeWarning); every law must hand them floats. `Smc2._filtered_reaching` duplicates part of
`_smooth_reaching` for speed: the two must agree to the bit on any input.
"""

from __future__ import annotations

import math
import struct
from dataclasses import fields, is_dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_law_golden import GAINS, SCENARIOS, states_along

import gcs.laws.common as common
from gcs.flight.control import extrapolate
from gcs.flight.reference import restamp, shift_reference
from gcs.laws import make_law
from gcs.laws.smc2 import Smc2, Smc2SmoothState
from gcs.mission import DEFAULT_MISSION, load_mission
from gcs.types import VehicleState
from trajectories import FlatOutput

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
STEPS = 120  # per scenario: the first steps, a far-off one (i % 97 == 13) and its recovery


def _dataclasses_in(value: Any, seen: list[Any]) -> None:
    """Every dataclass instance reachable from `value` (its fields, tuples), depth first."""
    if is_dataclass(value) and not isinstance(value, type):
        seen.append(value)
        for f in fields(value):
            _dataclasses_in(vars(value).get(f.name), seen)
    elif isinstance(value, tuple | list):
        for item in value:
            _dataclasses_in(item, seen)


def _assert_exact_fields(obj: Any) -> None:
    want = {f.name for f in fields(obj)}
    assert set(vars(obj)) == want, (type(obj).__name__, sorted(set(vars(obj)) ^ want))


def _scenario_steps(name: str) -> tuple[Any, list[Any]]:
    """The law of a golden scenario and its first STEPS steps (law state carried)."""
    law_name, overrides, extra = SCENARIOS[name]
    mission = load_mission(DEFAULT_MISSION)
    traj = mission.placed([0.3, -0.2, -1.0], 100.0)
    states, refs = states_along(traj, np.random.default_rng(sum(name.encode())))
    law = make_law(law_name, mission.vehicle_model, GAINS, overrides={**(overrides or {}), **extra})
    law_state, out = law.initial_state(), []
    for state, ref in list(zip(states, refs, strict=True))[:STEPS]:
        step = law.step(law_state, state, ref)
        out.append(step)
        law_state = step.law_state
    return law, out


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_every_record_a_law_step_builds_has_exactly_its_fields(name: str) -> None:
    """LawStep, LawDiagnostics, both setpoints (raw and validated) and the next law state of
    every law (smc2's smooth state, smc4's, pid's, the memoryless one), clamped steps too."""
    _, steps = _scenario_steps(name)
    if SCENARIOS[name][0] != "ff":  # ff flies the reference alone: never out of bounds here
        assert any(s.diagnostics.clamped for s in steps)  # the validation rebuild is covered
    kinds: set[str] = set()
    for step in steps:
        seen: list[Any] = []
        _dataclasses_in(step, seen)
        for obj in seen:
            _assert_exact_fields(obj)
            kinds.add(type(obj).__name__)
    assert {"LawStep", "LawDiagnostics"} <= kinds
    assert kinds & {"AttitudeThrustSetpoint", "TorqueThrustSetpoint"}


def test_every_per_step_input_record_has_exactly_its_fields() -> None:
    """FlatOutput.of / from_floats (every bundled trajectory's sample paths and the wrappers),
    VehicleState.of, and the flight loop's builders on them."""
    traj = load_mission(MISSIONS / "paper.toml").trajectory
    t = traj.t0_s + 2.7
    samples = [traj.sample(t), FlatOutput.from_floats(t, [0.5] * 20)]
    exact = getattr(traj, "sample_exact", None)
    if exact is not None:
        samples.append(exact(t))
    offset = np.array([1.0, -2.0, 0.25])
    samples += [shift_reference(samples[0], offset, 0.3, 7.0), restamp(samples[0], 9.5)]
    for obj in samples:
        _assert_exact_fields(obj)
    v3 = np.array([0.1, 0.2, -1.0])
    state = VehicleState.of(1.0, v3, v3, np.array([1.0, 0.0, 0.0, 0.0]), v3)
    for obj in (state, extrapolate(state, 1.01), VehicleState(1.0, v3, v3, state.q_ned_frd, v3)):
        _assert_exact_fields(obj)


def test_sample_exact_floats_gives_a_new_list_each_call() -> None:
    """The wrappers write into the list (`trajectories.transform`): a cached list would be
    corrupted for the next caller."""
    traj = load_mission(MISSIONS / "paper.toml").trajectory
    fast = traj.sample_exact_floats  # type: ignore[attr-defined]
    t = traj.t0_s + 1.0
    a, b = fast(t), fast(t)
    assert a is not b and a == b
    a[0] += 1.0
    assert fast(t) == b


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_laws_hand_validation_plain_floats(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """validate_attitude_f / validate_torque_f take Python floats (their docstring): a numpy
    scalar could raise a RuntimeWarning on an overflowing sum under -W error."""
    seen: list[tuple[str, Any]] = []
    att, tor = common.validate_attitude_f, common.validate_torque_f

    def check_att(q: Any, omega: Any, thrust_n: Any, *rest: Any) -> Any:
        seen.extend(("attitude", v) for v in (*q, *omega, thrust_n))
        return att(q, omega, thrust_n, *rest)

    def check_tor(thrust_n: Any, torque: Any, *rest: Any) -> Any:
        seen.extend(("torque", v) for v in (thrust_n, *torque))
        return tor(thrust_n, torque, *rest)

    monkeypatch.setattr(common, "validate_attitude_f", check_att)
    monkeypatch.setattr(common, "validate_torque_f", check_tor)
    _scenario_steps(name)
    assert seen
    bad = {(where, type(v).__name__) for where, v in seen if type(v) is not float}
    assert not bad, bad


_S = st.one_of(
    st.floats(-1e3, 1e3, allow_nan=False),
    st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 5e-324]),
)
_VEC = st.tuples(_S, _S, _S)


def _bits(x: Any) -> Any:
    """Floats (nested in tuples/lists/arrays) as their IEEE bits, for bit-for-bit equality."""
    if isinstance(x, np.ndarray):
        return ("array", x.dtype.str, x.shape, x.tobytes())
    if isinstance(x, tuple | list):
        return tuple(_bits(v) for v in x)
    assert type(x) is float, type(x)
    return struct.pack("<d", x)


@settings(max_examples=300, deadline=None)
@given(
    s=_VEC,
    prev=st.none() | _VEC,
    dt=st.sampled_from([0.0, 0.004]) | st.floats(0.0, 0.1),
    filter_hz=st.tuples(*[st.sampled_from([0.0, 3.0, 8.0]) | st.floats(0.0, 50.0)] * 3),
    tau=st.tuples(*[st.floats(1e-3, 2.0)] * 3),
    k=st.tuples(*[st.floats(0.0, 20.0)] * 3),
    alpha=st.tuples(*[st.floats(0.0, 20.0)] * 3),
)
def test_filtered_reaching_is_its_smooth_reaching_twin(
    s: tuple[float, float, float],
    prev: tuple[float, float, float] | None,
    dt: float,
    filter_hz: tuple[float, float, float],
    tau: tuple[float, float, float],
    k: tuple[float, float, float],
    alpha: tuple[float, float, float],
) -> None:
    """smc2's written-out low-pass + boundary-layer reaching term (`_filtered_reaching`, the
    bundled gains' path) against the general `_smooth_reaching`, bit for bit: the filtered s,
    the reaching term r and the next option state. IEEE arithmetic and exp only on both sides,
    so this holds on every platform (not only where the law goldens were recorded)."""
    base = _smooth_law()
    gains = replace(
        base.gains,
        surface_filter_hz=np.array(filter_hz),
        tau=np.array(tau),
        k=np.array(k),
        alpha=np.array(alpha),
        switching="boundary",
        boundary="fixed",
    )
    law = replace(base, gains=gains)
    assert law._filter_consts is not None
    state = replace(Smc2SmoothState(), surface_filtered=None if prev is None else np.array(prev))
    fast = law._filtered_reaching(state, *s, dt)
    general = law._smooth_reaching(state, s, dt)
    assert _bits(fast) == _bits(general)
    assert fast[0][1] is state.twist_m_s2 and general[0][1] is state.twist_m_s2
    assert fast[0][2] is state.surface_noise_var and general[0][2] is state.surface_noise_var


def _smooth_law() -> Smc2:
    law = make_law(
        "smc2",
        load_mission(DEFAULT_MISSION).vehicle_model,
        GAINS,
        overrides={"smc2.xy.surface_filter_hz": 8.0, "smc2.z.surface_filter_hz": 3.0},
    )
    assert isinstance(law, Smc2)
    return law


def test_filtered_reaching_is_the_path_the_bundled_gains_take() -> None:
    """The twin is what flies with the bundled anti-chattering gains (low-pass, fixed layer),
    and not with the options it does not handle."""
    law = _smooth_law()
    assert law._filter_consts is not None
    for key, value in (("switching", "tanh"), ("boundary", "adaptive")):
        other = replace(law, gains=replace(law.gains, **{key: value}))
        assert other._filter_consts is None, key
    assert math.isfinite(law._filter_consts[0][0])
