"""The preflight's policy, apart from the loop: what the vehicle's estimator still lacks (the
"waiting for the position estimate: ..." status line and events), and the parameters gcs needs
set (GUID_OPTIONS, ATC_ANGLE_BOOST: set with --yes, else one refusal naming them all).

`position_missing` is pure (an `EstimatorView` in, a text out); `apply_param_changes` talks to
the vehicle through the port.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from gcs.errors import UserError
from gcs.link.mavlink_ids import GPS_FIX_TYPE_3D_FIX, GPS_FIX_TYPE_NO_GPS
from gcs.link.telemetry import EstimatorView

if TYPE_CHECKING:
    from gcs.autopilot import AutopilotFacts
    from gcs.flight.ports import VehiclePort

WAITING_PREFIX = "waiting for the position estimate"


def position_missing(view: EstimatorView, needs_global: bool, origin_sent: bool) -> str:
    """What the position estimate still lacks, from what the vehicle says ("" when it is there).

    The estimate is there once a LOCAL_POSITION_NED arrived (both autopilots send it only with a
    valid horizontal position: PX4 `streams/LOCAL_POSITION_NED.hpp`, ArduPilot
    `send_local_position`) and, when `needs_global` (PX4, which arms in HOLD: a global position,
    `HealthAndArmingChecks/checks/modeCheck.cpp`), a GLOBAL_POSITION_INT with a location.
    Otherwise the reasons, from the EKF origin (GPS_GLOBAL_ORIGIN / HOME_POSITION), the GPS
    receiver (GPS_RAW_INT fix_type, SYS_STATUS' GPS bit) and the attitude (SYS_STATUS AHRS),
    joined by " / ", e.g. "no EKF origin / no GPS fix".
    """
    no_gps = view.gps_present is False or view.gps_fix_type == GPS_FIX_TYPE_NO_GPS
    if view.local_position and (view.global_position or not needs_global):
        return ""
    parts: list[str] = []
    if not view.origin_known and (needs_global or not no_gps):
        hint = " (no GPS: --ekf-origin LAT,LON,ALT sets one)" if no_gps and not origin_sent else ""
        parts.append("no EKF origin" + hint)
    if no_gps:
        parts.append("no GPS detected")
    elif view.gps_fix_type is not None and view.gps_fix_type < GPS_FIX_TYPE_3D_FIX:
        parts.append("no GPS fix" if view.gps_fix_type <= 1 else "2D GPS fix only")
    if view.ahrs_healthy is False:
        parts.append("no attitude")
    if not view.local_position and not parts:
        parts.append("no local position yet")
    elif view.local_position and not parts:
        parts.append("no global position yet")
    return " / ".join(parts)


def waiting_text(missing: str, waited_s: float) -> str:
    """The status line's and the log events' text while the preflight waits."""
    return f"{WAITING_PREFIX}: {missing}, {waited_s:.0f} s"


def apply_param_changes(
    port: VehiclePort,
    facts: AutopilotFacts,
    params: dict[str, float],
    *,
    attitude_law: bool,
    allowed: bool,
    event: Callable[[str], None],
) -> None:
    """Set what `facts.required_changes` asks for (with --yes), else refuse (UserError, exit 2)
    naming every parameter. `params` is updated with the values the vehicle now holds."""
    changes = facts.required_changes(params, attitude_law)
    if not changes:
        return
    kind = facts.kind.value
    if not allowed:
        listed = "; ".join(c.describe() for c in changes)
        names = " and ".join(c.name for c in changes)
        raise UserError(
            f"{kind}: gcs needs {listed}: set {names} on the vehicle, or rerun with --yes to "
            "let gcs set them"
        )
    for change in changes:
        new = port.set_param(change.name, change.wanted, change.param_type)
        params[change.name] = new
        event(f"set {change.name} {change.current:g} -> {new:g} (--yes)")
    left = facts.required_changes(params, attitude_law)
    if left:
        raise UserError(f"{kind} kept {left[0].name}={left[0].current:g}: not accepted")
