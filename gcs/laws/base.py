"""The interface every control law implements (smc4, smc2, ff, pid, se3).

A law is pure: `step` maps (law state, vehicle state, reference) to a setpoint, the next law
state and diagnostics, reading no clock and doing no I/O. The time step comes from the state's
`t_s`, so a logged flight re-runs bit for bit (`gcs replay --verify`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, Protocol

import numpy as np

from gcs.types import FloatArray, Setpoint, VehicleState
from trajectories import FlatOutput

OutputKind = Literal["attitude", "torque"]


@dataclass(frozen=True, eq=False)
class LawDiagnostics:
    """Controller internals for logs and plots (NED frame; NaN where a law has no such term).

    `sliding_surface` is [s_x, s_y, s_z, s_yaw] in NED axes; `v` is the sliding-mode corrected
    flat-output derivative each channel drives (the paper's v1..v3, plus yaw).
    """

    pos_err_ned_m: FloatArray
    vel_err_ned_m_s: FloatArray
    sliding_surface: FloatArray
    v: FloatArray
    clamped: bool = False
    clamp_reason: str = ""


@dataclass(frozen=True, eq=False)
class LawStep:
    """One controller step: the validated setpoint to send, the law's raw output before
    validation/clamping, the next law state and the diagnostics."""

    setpoint: Setpoint
    raw_setpoint: Setpoint
    law_state: Any
    diagnostics: LawDiagnostics


class ControlLaw(Protocol):
    """A tracking controller over flat-output references."""

    @property
    def name(self) -> str: ...

    @property
    def output_kind(self) -> OutputKind: ...

    def initial_state(self) -> Any: ...

    def step(self, law_state: Any, state: VehicleState, ref: FlatOutput) -> LawStep: ...


def no_diagnostics_vector(n: int) -> FloatArray:
    """A NaN vector for diagnostics a law does not have."""
    return np.full(n, np.nan)
