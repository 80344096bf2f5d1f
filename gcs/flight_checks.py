"""Pure checks both `gcs fly` backends share (pymavlink's FlightRunner and the MAVSDK path).

They turn observations (mode, telemetry age, position) into supervisor events or summary
numbers, with no I/O and no clock, so the two backends abort for the same reasons.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from gcs.autopilot import Mode
from gcs.errors import UserError
from gcs.supervisor import Abort, AbortReason, Phase

# What the vehicle refused (exit 4) rather than what we aborted (exit 1).
REFUSALS = frozenset(
    {AbortReason.ARM_REFUSED, AbortReason.TAKEOFF_FAILED, AbortReason.OFFBOARD_REJECTED}
)

# Phases in which a stale state or a geofence breach aborts the flight.
WATCHED_PHASES = frozenset(
    {Phase.TAKEOFF, Phase.PRESTREAM, Phase.OFFBOARD, Phase.TRACK, Phase.HOLD}
)


def pilot_took_over(phase: Phase, mode: Mode, in_phase_s: float) -> bool:
    """A mode we did not ask for while we are in charge: the pilot (or a failsafe) took
    over. Never fought."""
    if phase is Phase.TRACK:
        return mode is not Mode.OFFBOARD
    if phase is Phase.PRESTREAM:
        # PX4 goes TAKEOFF -> LOITER by itself; ArduPilot stays GUIDED
        return mode not in (Mode.OFFBOARD, Mode.HOLD, Mode.TAKEOFF)
    if phase is Phase.HOLD:
        return in_phase_s > 0.5 and mode not in (Mode.HOLD, Mode.OFFBOARD)
    if phase is Phase.LAND:
        return in_phase_s > 0.5 and mode not in (Mode.LAND, Mode.HOLD, Mode.OFFBOARD)
    return False


def state_abort(
    phase: Phase,
    state_age_s: float,
    stale_after_s: float,
    geofence_breach: Callable[[], str] | None,
) -> Abort | None:
    """The telemetry-age and geofence checks of the watched phases, in that order.
    `geofence_breach` returns why the fence is breached ("" when inside)."""
    if phase not in WATCHED_PHASES:
        return None
    if state_age_s > stale_after_s:
        return Abort(AbortReason.STALE_TELEMETRY, f"last state {state_age_s:.2f} s old")
    if geofence_breach is not None:
        why = geofence_breach()
        if why:
            return Abort(AbortReason.GEOFENCE, why)
    return None


def require_feasible(feasibility: Callable[[], Any] | None, vehicle_name: str) -> None:
    """Refuse (UserError) a trajectory the vehicle cannot fly, naming the first violation."""
    if feasibility is None:
        return
    report = feasibility()
    if not report.feasible:
        v = report.violations[0]
        raise UserError(
            f"trajectory not feasible for {vehicle_name}: {v.name} {v.value:.3g} "
            f"{v.unit} beyond the limit {v.limit} at t={v.t_s:.2f} s"
        )


def percentile_or_nan(values: Any, q: float) -> float:
    """The q-th percentile, NaN for no values (the summary's "not measured")."""
    arr = np.asarray(values, dtype=float)
    return float(np.percentile(arr, q)) if arr.size else float("nan")


def send_rate_hz(times_ns: list[int]) -> float:
    """Average rate of timestamped sends (NaN with fewer than two)."""
    if len(times_ns) < 2 or times_ns[-1] <= times_ns[0]:
        return float("nan")
    return (len(times_ns) - 1) / ((times_ns[-1] - times_ns[0]) / 1e9)
