"""Pure checks of the flight core: observations (mode, ages, position) -> supervisor events or
summary numbers, with no I/O and no clock, so every vehicle port aborts for the same reasons.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from gcs.autopilot import Mode
from gcs.errors import UserError
from gcs.flight.config import TAKEOFF_MIN_TOLERANCE_M, TAKEOFF_REL_TOLERANCE, TAKEOFF_STILL_M_S
from gcs.flight.supervisor import Abort, AbortReason, Phase

# What the vehicle refused (exit 4) rather than what we aborted (exit 1).
REFUSALS = frozenset(
    {AbortReason.ARM_REFUSED, AbortReason.TAKEOFF_FAILED, AbortReason.OFFBOARD_REJECTED}
)

# Phases in which a stale state or a geofence breach aborts the flight.
WATCHED_PHASES = frozenset(
    {Phase.TAKEOFF, Phase.PRESTREAM, Phase.OFFBOARD, Phase.LIFTOFF, Phase.TRACK,
     Phase.TOUCHDOWN, Phase.HOLD}
)  # fmt: skip
# Phases in which the vehicle disarming by itself is an event.
DISARM_WATCHED = WATCHED_PHASES | {Phase.LAND, Phase.DISARM}

EventLevel = Literal["debug", "info", "warning", "error"]


def pilot_took_over(phase: Phase, mode: Mode, in_phase_s: float, land_holds: bool = False) -> bool:
    """A mode we did not ask for while we are in charge: the pilot (or a failsafe) took
    over. Never fought. `land_holds`: LAND is what we asked for as the hold (a vehicle without
    GPS: ArduCopter GUIDED_NOGPS has no position hold)."""
    if phase in (Phase.TRACK, Phase.LIFTOFF, Phase.TOUCHDOWN):
        return mode is not Mode.OFFBOARD
    if phase is Phase.PRESTREAM:
        # PX4 goes TAKEOFF -> LOITER by itself; ArduPilot stays GUIDED
        return mode not in (Mode.OFFBOARD, Mode.HOLD, Mode.TAKEOFF)
    if phase is Phase.HOLD:
        held = (Mode.HOLD, Mode.OFFBOARD, Mode.LAND) if land_holds else (Mode.HOLD, Mode.OFFBOARD)
        return in_phase_s > 0.5 and mode not in held
    if phase is Phase.LAND:
        return in_phase_s > 0.5 and mode not in (Mode.LAND, Mode.HOLD, Mode.OFFBOARD)
    return False


NOT_RE_ENGAGING = (
    "gcs will not re-engage offboard by itself (the autopilot's failsafe or the pilot has the "
    "vehicle; fly again with a new gcs fly)"
)


def comm_lost_abort(silent_s: float, what: str) -> Abort:
    """The link is silent (nothing at all from the vehicle for `silent_s`, link clock):
    comm lost, said as such, with the promise the core keeps (ABORTED is terminal)."""
    detail = f"nothing from the vehicle for {silent_s:.2f} s ({what}); {NOT_RE_ENGAGING}"
    return Abort(AbortReason.COMM_LOST, detail)


def state_abort(
    phase: Phase,
    state_age_s: float,
    stale: bool,
    geofence_breach: Callable[[], str] | None,
    silent_s: float = 0.0,
    silent_after_s: float = math.inf,
) -> Abort | None:
    """The telemetry-age and geofence checks of the watched phases, in that order. `stale`:
    the state is too old (or the lockstep vehicle stopped answering); `geofence_breach`
    returns why the fence is breached ("" when inside). A stale state while nothing at all
    has arrived for `silent_after_s` or more (`silent_s`, link clock) is a lost link
    (`comm_lost_abort`); with other messages still arriving it is stale telemetry."""
    if phase not in WATCHED_PHASES:
        return None
    if stale and silent_s >= silent_after_s:
        return comm_lost_abort(silent_s, f"last state {state_age_s:.2f} s old")
    if stale:
        return Abort(AbortReason.STALE_TELEMETRY, f"last state {state_age_s:.2f} s old")
    if geofence_breach is not None:
        why = geofence_breach()
        if why:
            return Abort(AbortReason.GEOFENCE, why)
    return None


def delay_over_bound(
    loop_delay_s: float, bound_s: float, now_s: float, since_s: float | None
) -> float | None:
    """Since when (vehicle clock) the loop delay has been above `bound_s`: `since_s` kept
    while it stays above, `now_s` when it just went above, None when it is within."""
    if loop_delay_s <= bound_s:
        return None
    return now_s if since_s is None else since_s


def on_ground(landed: bool | None, height_m: float | None, speed_m_s: float | None) -> bool:
    """The vehicle's landed state when it reports one; without it, within 10 cm of home and
    still (below 0.1 m/s)."""
    if landed is not None:
        return landed
    if height_m is None or speed_m_s is None:
        return False
    return height_m < 0.1 and speed_m_s < 0.1


def takeoff_tolerance_m(target_m: float) -> float:
    """How close to the takeoff altitude counts as there: max(0.2 m, 10 % of it)."""
    return max(TAKEOFF_MIN_TOLERANCE_M, TAKEOFF_REL_TOLERANCE * target_m)


def takeoff_done(
    target_m: float,
    height_m: float,
    speed_m_s: float,
    *,
    px4: bool,
    mode: Mode | None,
    takeoff_mode_seen: bool,
) -> bool:
    """The autopilot's own takeoff is over: PX4 has left AUTO.TAKEOFF for AUTO.LOITER
    (it does so within NAV_MC_ALT_RAD and then holds the target altitude); ArduPilot has
    reached the altitude. Either way at the target within max(0.2 m, 10 %), nearly still."""
    if target_m <= 0.0:
        return True  # no takeoff commanded: the trajectory itself lifts off
    if abs(height_m - target_m) > takeoff_tolerance_m(target_m) or speed_m_s > TAKEOFF_STILL_M_S:
        return False
    if px4:
        # HOLD before the takeoff started does not count (heartbeats are 1 Hz: a short
        # takeoff may pass unseen, so a vehicle clearly up in HOLD counts too)
        return mode is Mode.HOLD and (takeoff_mode_seen or height_m > 0.5 * target_m)
    return True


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


def statustext_level(severity: int) -> Literal["error", "warning", "info"]:
    """MAV_SEVERITY (0 emergency .. 7 debug) as a log-event level."""
    return "error" if severity <= 3 else "warning" if severity <= 4 else "info"


def is_failsafe_text(text: str) -> bool:
    """A STATUSTEXT that announces a failsafe (listed in the summary)."""
    return "failsafe" in text.lower()


def percentile_or_nan(values: Any, q: float) -> float:
    """The q-th percentile, NaN for no values (the summary's "not measured")."""
    arr = np.asarray(values, dtype=float)
    return float(np.percentile(arr, q)) if arr.size else float("nan")


def send_rate_hz(times_ns: list[int]) -> float:
    """Average rate of timestamped sends (NaN with fewer than two)."""
    if len(times_ns) < 2 or times_ns[-1] <= times_ns[0]:
        return float("nan")
    return (len(times_ns) - 1) / ((times_ns[-1] - times_ns[0]) / 1e9)
