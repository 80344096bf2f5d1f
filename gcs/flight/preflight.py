"""The preflight's policy, apart from the loop: what the vehicle's estimator still lacks (the
"waiting for the position estimate: ..." status line and events), and the parameters gcs needs
set (GUID_OPTIONS, ATC_ANGLE_BOOST: set with --yes, else one refusal naming them all).

`position_missing` is pure (an `EstimatorView` in, a text out); `apply_param_changes` and the
`PreflightMixin` steps of `FlightCore` (the EKF origin, the arming mode) talk to the vehicle
through the port.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from flightdefs.mavlink_ids import GPS_FIX_TYPE_3D_FIX, GPS_FIX_TYPE_NO_GPS
from gcs.autopilot import AutopilotKind, Mode
from gcs.errors import UserError
from gcs.flight.config import EKF_ORIGIN_RESEND_S
from gcs.link.telemetry import EstimatorView

if TYPE_CHECKING:
    from gcs.autopilot import AutopilotFacts
    from gcs.flight.config import FlightConfig
    from gcs.flight.ports import VehiclePort

WAITING_PREFIX = "waiting for the position estimate"
ARMING_PREFIX = "waiting to arm"  # the estimate is there; the vehicle is not ready to arm yet
# PX4 modes a vehicle cannot arm in from a GCS (`HealthAndArmingChecks/checks/modeCheck.cpp`:
# RTL and LAND "not suitable for arming"; `offboardCheck.cpp`: OFFBOARD without a setpoint
# stream). A previous flight leaves the vehicle in OFFBOARD (or LAND after an abort).
PX4_NO_ARM_MODES = frozenset({Mode.OFFBOARD, Mode.LAND, Mode.RTL})
MODE_RESEND_S = 1.0  # link clock: the HOLD request again until the vehicle is in it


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


def waiting_text(missing: str, waited_s: float, waiting_for: str = WAITING_PREFIX) -> str:
    """The status line's and the log events' text while the preflight waits for `waiting_for`
    (the position estimate, or, once it is there, the vehicle's readiness to arm)."""
    return f"{waiting_for}: {missing}, {waited_s:.0f} s"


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


class PreflightMixin:
    """The preflight's steps that talk to the vehicle (a mixin of `FlightCore`)."""

    port: VehiclePort
    cfg: FlightConfig
    kind: AutopilotKind | None
    _origin_sent_link_ns: int | None
    _hold_sent_link_ns: int | None

    def event(self, level: Any, text: str) -> None: ...

    def _send_ekf_origin(self) -> None:
        """--ekf-origin: SET_GPS_GLOBAL_ORIGIN every EKF_ORIGIN_RESEND_S (link clock) until
        the vehicle confirms an origin (its EKF ignores one before its attitude is aligned)."""
        origin = self.cfg.ekf_origin
        if origin is None or self.port.estimator_view().origin_known:
            return
        now = self.port.link_now_ns()
        last = self._origin_sent_link_ns
        if last is None or now - last >= EKF_ORIGIN_RESEND_S * 1e9:
            self._origin_sent_link_ns = now
            self.port.send_ekf_origin(*origin)
            if last is None:
                self.event("info", f"SET_GPS_GLOBAL_ORIGIN {origin[0]:.7f}, {origin[1]:.7f}, "
                                   f"{origin[2]:.1f} m (--ekf-origin)")  # fmt: skip

    def _arming_mode_missing(self) -> str:
        """PX4 in a mode it refuses to arm in (PX4_NO_ARM_MODES, e.g. OFFBOARD after a previous
        flight): request HOLD (every MODE_RESEND_S, link clock) and say so until it is in it."""
        tel = self.port.tel
        if self.kind is not AutopilotKind.PX4 or tel.mode not in PX4_NO_ARM_MODES:
            return ""
        mode_name = tel.mode_name  # before the request (a port may apply it at once)
        now = self.port.link_now_ns()
        last = self._hold_sent_link_ns
        if last is None or now - last >= MODE_RESEND_S * 1e9:
            self._hold_sent_link_ns = now
            self.port.request_mode(Mode.HOLD)
            if last is None:
                self.event("info", f"the vehicle is in {mode_name}, where PX4 does not arm: "
                                   "requesting HOLD")  # fmt: skip
        return f"switching from {mode_name} to HOLD"
