"""100,000 invalid attitude setpoints (and 10,000 torque-level ones) from the law (issue 14):
none reaches the wire; each is clamped or replaced by a safe hold, and logged. The rules and the
path: tests/invalid_setpoints.py; the 10,000-setpoint slice: tests/unit/test_invalid_setpoints.py.
"""

from __future__ import annotations

import math

import hypothesis.strategies as st
import pytest
from hypothesis import HealthCheck, given, settings
from invalid_setpoints import BATCH, attitude_batch, torque_batch

pytestmark = [pytest.mark.slow, pytest.mark.long]  # the default run: tests/unit's 10,000 slice

SEEDS = settings(max_examples=100_000 // BATCH, deadline=None, derandomize=True, database=None,
                 suppress_health_check=list(HealthCheck))  # fmt: skip


@SEEDS
@given(st.integers(0, 2**64 - 1), st.floats(-math.pi, math.pi))
def test_100000_invalid_attitude_setpoints_none_reaches_the_wire(seed: int, yaw_rad: float) -> None:
    attitude_batch(seed, yaw_rad)


@settings(SEEDS, max_examples=10_000 // BATCH)
@given(st.integers(0, 2**64 - 1))
def test_10000_invalid_torque_setpoints_none_reaches_the_wire(seed: int) -> None:
    torque_batch(seed)
