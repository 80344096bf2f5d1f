"""100,000 invalid setpoints from the law (issue 14): NaN, +-inf, zero and non-unit quaternions,
thrust out of range, tilt above the limit, runaway rate feed-forward and torques. None reaches
the wire: each is clamped or replaced by a safe hold, and the change is logged.

The path is the one every flight takes, through its public seams: the laws' shared output
(`gcs.laws.common.finish_attitude` / `finish_torque`, which every law calls with its raw
output; validation in `gcs/laws/validation.py`), the core's command (`FlightCore._command`:
thrust through the autopilot's thrust map, clamped to [0, 1]), and the pymavlink port's encoder
(`PymavlinkPort.encode_setpoint` -> `gcs/link/codec.py`), for PX4 and ArduPilot. What reaches the
wire is the packed frame, decoded again by pymavlink as the vehicle would.

Hypothesis draws seeds (1,000 in tests/slow/test_invalid_setpoints_long.py, 100 here), each making a
batch of 100 raw outputs (one draw per
example, not eight per setpoint: hypothesis's own overhead for 800,000 draws took minutes), so
the 100,000 attitude setpoints (and 10,000 torque ones) run in seconds. Each raw output breaks
at least one rule (`bad_attitude`: the kinds in equal shares). Hypothesis's own float edge
cases (NaN payloads, subnormals, -0.0) go through `validate_attitude_f` in
`test_hypothesis_floats_anywhere_are_made_safe`.
"""

from __future__ import annotations

import math

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from invalid_setpoints import (
    CORE,
    DIAG,
    LIMITS,
    MODEL,
    PORTS,
    _check_attitude_frame,
    _on_the_wire,
    _raw_is_bad,
    _state,
    attitude_batch,
    hostile_intent,
    torque_batch,
)
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.flight.core import FlightCore
from gcs.flight.pymavlink_port import PymavlinkPort
from gcs.laws.common import finish_attitude

NON_FINITE = [math.nan, math.inf, -math.inf]
SEEDS = settings(max_examples=100, deadline=None, derandomize=True, database=None,
                 suppress_health_check=list(HealthCheck))  # fmt: skip


@SEEDS
@given(st.integers(0, 2**64 - 1), st.floats(-math.pi, math.pi))
def test_no_invalid_attitude_setpoint_reaches_the_wire(seed: int, yaw_rad: float) -> None:
    attitude_batch(seed, yaw_rad)


@settings(SEEDS, max_examples=10)
@given(st.integers(0, 2**64 - 1))
def test_no_invalid_torque_setpoint_reaches_the_wire(seed: int) -> None:
    torque_batch(seed)


@settings(max_examples=500, deadline=None, derandomize=True, database=None)
@given(st.lists(st.one_of(st.floats(-1e150, 1e150), st.sampled_from(NON_FINITE)), min_size=8,
                max_size=8))  # fmt: skip
# found by this test in CI: a finite setpoint whose law's thrust vector overflowed to inf (the
# rebuild made the thrust NaN and the codec refused it: an abort instead of the clamp)
@example(
    [0.0, 0.0, 2.9129930752777375e85, 2.9129930752777375e85, 0.0, 0.0, 0.0, 1.0592699686781913e137]
)
def test_hypothesis_floats_anywhere_are_made_safe(vec: list[float]) -> None:
    q, omega, thrust = vec[:4], vec[4:7], vec[7]
    step = finish_attitude(
        q, omega, thrust, LIMITS, _state(0.3), None, DIAG, hostile_intent(q, thrust, 0.3)
    )
    assert step.diagnostics.clamped == _raw_is_bad(q, omega, thrust)
    cmd = FlightCore._command(CORE, step.setpoint, 0.0)
    for port in PORTS.values():
        _check_attitude_frame(_on_the_wire(port, PymavlinkPort.encode_setpoint(port, cmd), True))


def test_a_huge_finite_quaternion_is_normalised() -> None:
    q = [0.0, 0.0, 0.0, 1.3407807929942597e154]
    intent = hostile_intent(q, MODEL.hover_thrust_n, 0.0)
    step = finish_attitude(
        q, [0.0] * 3, MODEL.hover_thrust_n, LIMITS, _state(0.0), None, DIAG, intent
    )
    assert abs(float(np.linalg.norm(step.setpoint.q_ned_frd)) - 1.0) <= 1e-6


@pytest.mark.parametrize("value", [math.nan, math.inf, 7.0, -1.0])
def test_the_codec_refuses_what_validation_would_have_caught(value: float) -> None:
    """The last line of defence: the encoder itself refuses a bad thrust (a law or a core that
    skipped validation is an exception and an abort, never a frame)."""
    from gcs.link.codec import SetpointError, encode_attitude_target

    mav = mavlink2.MAVLink(None)
    with pytest.raises(SetpointError):
        encode_attitude_target(mav, 1, 1, 0, [1.0, 0.0, 0.0, 0.0], None, value)
