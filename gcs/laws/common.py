"""Pieces every law shares: the time step from state times, limits, output validation."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from gcs.errors import UserError
from gcs.laws.base import LawDiagnostics, LawStep
from gcs.laws.gains import GainsDoc
from gcs.laws.validation import Limits, validate_attitude, validate_torque
from gcs.types import AttitudeThrustSetpoint, FloatArray, TorqueThrustSetpoint, VehicleState
from gcs.vehicle_model import ControllerModel
from trajectories import FlatOutput


def limits_from_gains(model: ControllerModel, gains: GainsDoc) -> Limits:
    """Output limits: the vehicle's, with the [validation] table's overrides."""
    frac = gains.number("validation.min_thrust_fraction", allow_zero=True)
    if frac >= 1.0:
        raise gains_error(gains, "validation.min_thrust_fraction", frac, "must be < 1")
    tilt = gains.number("validation.max_tilt_deg", allow_zero=True)
    if tilt >= 90.0:
        raise gains_error(gains, "validation.max_tilt_deg", tilt, "must be < 90")
    return Limits.from_model(model, frac, tilt if tilt > 0.0 else None)


def gains_error(gains: GainsDoc, key: str, value: object, why: str) -> UserError:
    """A one-line gains error (helper so messages look the same everywhere)."""
    return UserError(f"{gains.where(key)} = {value!r}: {why}")


def time_step(prev_t_s: float | None, t_s: float) -> float:
    """dt from consecutive state times; 0 on the first step or if time did not advance."""
    if prev_t_s is None:
        return 0.0
    dt = t_s - prev_t_s
    return dt if dt > 0.0 and np.isfinite(dt) else 0.0


def errors(state: VehicleState, ref: FlatOutput) -> tuple[FloatArray, FloatArray]:
    """Position and velocity tracking errors (measured - reference), NED."""
    return (
        np.asarray(state.pos_ned_m, dtype=float) - ref.pos_ned_m,
        np.asarray(state.vel_ned_m_s, dtype=float) - ref.vel_ned_m_s,
    )


def finish(
    raw: AttitudeThrustSetpoint | TorqueThrustSetpoint,
    limits: Limits,
    state: VehicleState,
    law_state: object,
    diagnostics: LawDiagnostics,
) -> LawStep:
    """Validate the raw output, fill in the clamp report, package the step."""
    if isinstance(raw, AttitudeThrustSetpoint):
        sp_a, reasons = validate_attitude(raw, limits, state.q_ned_frd)
        setpoint: AttitudeThrustSetpoint | TorqueThrustSetpoint = sp_a
    else:
        sp_t, reasons = validate_torque(raw, limits, state.q_ned_frd)
        setpoint = sp_t
    if reasons:
        diagnostics = replace(diagnostics, clamped=True, clamp_reason="; ".join(reasons))
    return LawStep(setpoint, raw, law_state, diagnostics)
