"""The types and constants every part of a personality shares: the simulator interface it
drives, a validated setpoint, the navigator's state, a telemetry stream's schedule."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from flightdefs.rotations import FloatArray
from sitl_plant.personality.kinds import NavKind, SetpointKind
from sitl_plant.position_control import PositionTarget
from sitl_plant.simulator import Measurement

CONTROL_PERIOD_NS = 4_000_000  # autopilot navigation/failsafe loop: 250 Hz
MIN_MESSAGE_INTERVAL_US = 1000  # SET_MESSAGE_INTERVAL honoured up to 1 kHz
SETPOINT_STREAM_GAP_NS = 500_000_000  # a gap > 0.5 s (below 2 Hz) breaks a setpoint stream
STATUSTEXT_REPEAT_NS = 1_000_000_000  # same rejection reason at most once per vehicle second

TICK_MESSAGES = frozenset(
    {"SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED", "SET_ACTUATOR_CONTROL_TARGET"}
)
"""Setpoint messages; with SYSTEM_TIME they are the lockstep clock ticks."""


class SimulatorLike(Protocol):
    """The part of `sitl_plant.simulator.Simulator` a personality drives."""

    @property
    def t_ns(self) -> int: ...

    def measure(self) -> Measurement: ...

    def command_torque(self, thrust_n: float, torque_frd_nm: FloatArray) -> None: ...

    def command_attitude(
        self, q_ned_frd: FloatArray, thrust_n: float, omega_ff_frd_rad_s: FloatArray | None = None
    ) -> None: ...

    def command_rates(self, omega_frd_rad_s: FloatArray, thrust_n: float) -> None: ...

    def command_motors_off(self) -> None: ...

    def freeze_rate_integrators(self, frozen: bool | None) -> None: ...

    @property
    def landed(self) -> bool: ...

    @property
    def truth(self) -> Any: ...


@dataclass(frozen=True, eq=False)
class InnerSetpoint:
    """A validated offboard/guided setpoint, in the emulator's units.

    kind: attitude (q + yaw-rate/body-rate feed-forward), rates, torque or position.
    Exactly one of thrust_norm / climb_rate_up_m_s is finite for attitude and rates.
    """

    kind: SetpointKind
    q_ned_frd: FloatArray | None = None
    omega_frd_rad_s: FloatArray = field(default_factory=lambda: np.zeros(3))
    thrust_norm: float = math.nan
    climb_rate_up_m_s: float = math.nan
    torque_norm_frd: FloatArray | None = None
    position: PositionTarget | None = None
    # PX4: yaw-rate feed-forward about the WORLD z axis (AttitudeControl.cpp), mapped into the
    # body with the current attitude every control tick; 0 = none.
    yaw_rate_world_rad_s: float = 0.0


@dataclass
class NavState:
    """What the emulator's own navigator is doing in a position-controlled mode."""

    kind: NavKind
    target: PositionTarget
    done: bool = False


@dataclass
class Stream:
    interval_ns: int
    next_due_ns: int


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)
