"""Pieces every law shares: the time step from state times, limits, output validation.

Laws compute on plain floats (numpy per-call overhead on 3-vectors costs more than the maths):
`law_inputs` (and `floats`) convert at entry, and `finish_attitude` / `finish_torque` build the
public arrays once at exit (one array per step, the vectors views of it). The per-step records
(`LawStep`, `LawDiagnostics`, the setpoints, the law states) are built without their frozen
dataclass `__init__` (`build`, or its body written out item by item); that every field is
set is pinned by tests/unit/test_law_records.py.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, Protocol, Self, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from flightdefs.rotations import QuatLike
from gcs.errors import UserError
from gcs.laws.base import LawDiagnostics, LawStep, OutputKind
from gcs.laws.gains import GainsDoc
from gcs.laws.validation import Limits, ThrustIntent, validate_attitude_f, validate_torque_f
from gcs.types import (
    AttitudeThrustSetpoint,
    FloatArray,
    Setpoint,
    TorqueThrustSetpoint,
    VehicleState,
)
from gcs.vehicle_model import ControllerModel
from trajectories import FlatOutput

T = TypeVar("T")
G = TypeVar("G")
_new = object.__new__


def build(cls: type[T], **values: Any) -> T:
    """`cls(**values)` for a frozen dataclass, without its `__init__`'s one
    `object.__setattr__` per field (~0.3 us each on a slow core, several per control step).

    Every field must be given (defaults are not applied); nothing is converted or checked, as
    with the generated `__init__` of these dataclasses.
    """
    out = _new(cls)
    out.__dict__.update(values)
    return out


def limits_from_gains(model: ControllerModel, gains: GainsDoc) -> Limits:
    """Output limits: the vehicle's, with the [validation] table's overrides."""
    frac = gains.number("validation.min_thrust_fraction", allow_zero=True)
    if frac >= 1.0:
        raise gains_error(gains, "validation.min_thrust_fraction", frac, "must be < 1")
    tilt = gains.number("validation.max_tilt_deg", allow_zero=True)
    if tilt >= 90.0:
        raise gains_error(gains, "validation.max_tilt_deg", tilt, "must be < 90")
    margin = gains.number("validation.horizontal_margin_fraction", allow_zero=True)
    if margin >= 1.0:
        raise gains_error(gains, "validation.horizontal_margin_fraction", margin, "must be < 1")
    return Limits.from_model(model, frac, tilt if tilt > 0.0 else None, margin)


def gains_error(gains: GainsDoc, key: str, value: object, why: str) -> UserError:
    """A one-line gains error (helper so messages look the same everywhere)."""
    return UserError(f"{gains.where(key)} = {value!r}: {why}")


class GainsTable(Protocol):
    """A law's gains, parsed from the gains document."""

    @staticmethod
    def from_doc(doc: GainsDoc) -> Any: ...


@dataclass(frozen=True)
class GainedLaw(Generic[G]):
    """What smc2, smc4 and pid share: the nominal model, the law's gains table, the output
    limits, and `from_doc` building all three from a gains document. A law adds a `name`
    field with its default, its gains table class (`gains_type`) and, if not "attitude",
    `output_kind`."""

    model: ControllerModel
    gains: G
    limits: Limits

    output_kind: ClassVar[OutputKind] = "attitude"
    gains_type: ClassVar[type[GainsTable]]

    @classmethod
    def from_doc(cls, model: ControllerModel, doc: GainsDoc) -> Self:
        return cls(model, cls.gains_type.from_doc(doc), limits_from_gains(model, doc))


def time_step(prev_t_s: float | None, t_s: float) -> float:
    """dt from consecutive state times; 0 on the first step or if time did not advance."""
    if prev_t_s is None:
        return 0.0
    dt = t_s - prev_t_s
    return dt if dt > 0.0 and math.isfinite(dt) else 0.0


_F64 = np.dtype(np.float64)


def floats(v: ArrayLike) -> list[float]:
    """A vector's entries as Python floats (one numpy call, not one per entry)."""
    if type(v) is np.ndarray and v.dtype is _F64:
        fast: list[float] = v.tolist()  # the common case, without asarray's overhead
        return fast
    out: list[float] = np.asarray(v, dtype=float).tolist()
    return out


def diagnostics(
    pos_err: Sequence[float],
    vel_err: Sequence[float],
    sliding_surface: Sequence[float],
    v: Sequence[float],
    reasons: list[str],
) -> LawDiagnostics:
    """The diagnostics record, with the clamp report from validation."""
    return _diagnostics(np.array([*pos_err, *vel_err, *sliding_surface, *v], _F64), 0, reasons)


def _diagnostics(a: FloatArray, at: int, reasons: list[str]) -> LawDiagnostics:
    """Diagnostics whose vectors are views of `a[at:]` (3 + 3 + 4 + 4 floats): one numpy
    construction per step for all of them."""
    out = _new(LawDiagnostics)  # `build`, written out item by item: this runs every step
    d = out.__dict__
    d["pos_err_ned_m"] = a[at : at + 3]
    d["vel_err_ned_m_s"] = a[at + 3 : at + 6]
    d["sliding_surface"] = a[at + 6 : at + 10]
    d["v"] = a[at + 10 : at + 14]
    d["clamped"] = bool(reasons)
    d["clamp_reason"] = "; ".join(reasons) if reasons else ""
    return out


@dataclass(frozen=True)
class MemorylessState:
    """The state of a law without memory (ff, se3): the last state time only."""

    t_s: float | None = None


@dataclass(frozen=True)
class MemorylessLaw:
    """What ff and se3 share: the nominal model and the output limits, no law state beyond
    the state time (`MemorylessState`)."""

    model: ControllerModel
    limits: Limits

    output_kind: ClassVar[OutputKind] = "attitude"

    @classmethod
    def from_doc(cls, model: ControllerModel, doc: GainsDoc) -> Self:
        return cls(model, limits_from_gains(model, doc), **cls.gains_fields(model, doc))

    @staticmethod
    def gains_fields(model: ControllerModel, doc: GainsDoc) -> dict[str, float]:
        """The law's own fields from the gains document (none by default)."""
        return {}

    def initial_state(self) -> MemorylessState:
        return MemorylessState()


_NAN4 = (math.nan,) * 4
"""A memoryless law's sliding surface and v in its diagnostics: none (NaN)."""


def finish_memoryless(
    q: Sequence[float],
    omega: Sequence[float],
    thrust_n: float,
    limits: Limits,
    state: VehicleState,
    errors: tuple[Sequence[float], Sequence[float]],
    intent: ThrustIntent,
) -> LawStep:
    """`finish_attitude` for a law without memory: its next state is the state time, and it
    has no sliding surface or v to report (NaN)."""
    law_state = _new(MemorylessState)  # `build`, written out (per step)
    law_state.__dict__["t_s"] = state.t_s
    return finish_attitude(
        q, omega, thrust_n, limits, state, law_state, (*errors, _NAN4, _NAN4), intent
    )


def _law_step(
    setpoint: Setpoint, raw: Setpoint, law_state: object, diag: LawDiagnostics
) -> LawStep:
    """The `LawStep` record, built without its `__init__` (see `build`; item by item, ~25 %
    quicker than `dict.update` with keywords)."""
    out = _new(LawStep)
    d = out.__dict__
    d["setpoint"] = setpoint
    d["raw_setpoint"] = raw
    d["law_state"] = law_state
    d["diagnostics"] = diag
    return out


Diag = tuple[Sequence[float], Sequence[float], Sequence[float], Sequence[float]]
"""(position error, velocity error, sliding surface, v): 3, 3, 4 and 4 floats."""


def finish_attitude(
    q: Sequence[float],
    omega: Sequence[float],
    thrust_n: float,
    limits: Limits,
    state: VehicleState,
    law_state: object,
    diag: Diag,
    intent: ThrustIntent,
) -> LawStep:
    """Validate a raw attitude output, package the step (raw kept as the law produced it).

    `intent` (the law's thrust vector and reference heading) is what validation rebuilds the
    setpoint from when the raw one is outside the tilt or thrust bounds.
    The raw setpoint's two vectors and the four diagnostics vectors are views of one array.
    """
    e, ed, sl, v = diag
    a = np.array([*q, *omega, *e, *ed, *sl, *v], _F64)  # a list and the dtype: ~30 % quicker
    raw = _new(AttitudeThrustSetpoint)  # `build`, written out (per step)
    d = raw.__dict__
    d["q_ned_frd"] = a[:4]
    d["omega_ff_frd_rad_s"] = a[4:7]
    d["thrust_n"] = thrust_n
    qv, wv, tv, reasons = validate_attitude_f(q, omega, thrust_n, limits, state.q_ned_frd, intent)
    if qv == tuple(q) and wv == tuple(omega) and tv == thrust_n:
        setpoint = raw  # validation changed nothing (not even a rounding bit)
    else:
        setpoint = AttitudeThrustSetpoint(np.array(qv), np.array(wv), tv)
    return _law_step(setpoint, raw, law_state, _diagnostics(a, 7, reasons))


def finish_torque(
    thrust_n: float,
    torque: Sequence[float],
    limits: Limits,
    measured_q: QuatLike,
    law_state: object,
    diag: Diag,
) -> LawStep:
    """Validate a raw torque output, package the step (one array for the raw torque and the
    diagnostics vectors, as in `finish_attitude`)."""
    e, ed, sl, v = diag
    a = np.array([*torque, *e, *ed, *sl, *v], _F64)
    raw = build(TorqueThrustSetpoint, thrust_n=thrust_n, torque_frd_nm=a[:3])
    tv, cv, reasons = validate_torque_f(thrust_n, torque, limits, measured_q)
    if tv == thrust_n and cv == tuple(torque):
        setpoint = raw  # validation changed nothing
    else:
        setpoint = TorqueThrustSetpoint(tv, np.array(cv))
    return _law_step(setpoint, raw, law_state, _diagnostics(a, 3, reasons))


LawInputs = tuple[
    list[float], list[float], list[float], list[float], list[float], list[float], list[float]
]
"""(p, v, q, p_ref, v_ref, a_ref, jerk_ref): the state's and the reference's vectors as floats."""


def law_inputs(state: VehicleState, ref: FlatOutput) -> LawInputs:
    """Every vector a law reads, as Python floats, in one call (`floats` on each, without
    seven calls): the types' numpy vectors go through one `tolist` each, any other sequence
    through `floats`."""
    try:
        return (
            state.pos_ned_m.tolist(),
            state.vel_ned_m_s.tolist(),
            state.q_ned_frd.tolist(),
            ref.pos_ned_m.tolist(),
            ref.vel_ned_m_s.tolist(),
            ref.acc_ned_m_s2.tolist(),
            ref.jerk_ned_m_s3.tolist(),
        )
    except AttributeError:  # not numpy arrays
        return (
            floats(state.pos_ned_m),
            floats(state.vel_ned_m_s),
            floats(state.q_ned_frd),
            floats(ref.pos_ned_m),
            floats(ref.vel_ned_m_s),
            floats(ref.acc_ned_m_s2),
            floats(ref.jerk_ned_m_s3),
        )


def errors_f(state: VehicleState, ref: FlatOutput) -> tuple[list[float], list[float]]:
    """Position and velocity tracking errors (measured - reference), NED, as floats."""
    p, v = floats(state.pos_ned_m), floats(state.vel_ned_m_s)
    rp, rv = floats(ref.pos_ned_m), floats(ref.vel_ned_m_s)
    return errors_of(p, v, rp, rv)


def errors_of(
    p: Sequence[float], v: Sequence[float], rp: Sequence[float], rv: Sequence[float]
) -> tuple[list[float], list[float]]:
    """`errors_f` on vectors already converted to floats."""
    return (
        [p[0] - rp[0], p[1] - rp[1], p[2] - rp[2]],
        [v[0] - rv[0], v[1] - rv[1], v[2] - rv[2]],
    )
