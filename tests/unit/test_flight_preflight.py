"""The preflight's policy (gcs/flight/preflight.py): what the status line says is missing from
the estimator, from what the vehicle tells (ArduCopter's EKF3 sequence, PX4's global position
for HOLD), and the parameters gcs needs (GUID_OPTIONS bit 3, ATC_ANGLE_BOOST 0)."""

from __future__ import annotations

from typing import Any

import pytest

from gcs.autopilot import ArduPilotFacts, Px4Facts
from gcs.errors import UserError
from gcs.flight.preflight import apply_param_changes, position_missing, waiting_text
from gcs.link.telemetry import EstimatorView


def view(**kw: Any) -> EstimatorView:
    base: dict[str, Any] = {"local_position": False, "global_position": False,
                            "origin_known": False, "gps_fix_type": None, "gps_present": None,
                            "ahrs_healthy": None}  # fmt: skip
    base.update(kw)
    return EstimatorView(**base)


@pytest.mark.parametrize(
    ("kw", "needs_global", "text"),
    [
        ({}, False, "no EKF origin"),
        ({"ahrs_healthy": False, "gps_fix_type": 0}, False, "no GPS detected / no attitude"),
        ({"gps_fix_type": 1, "gps_present": True}, False, "no EKF origin / no GPS fix"),
        ({"gps_fix_type": 3, "gps_present": True}, False, "no EKF origin"),
        ({"gps_fix_type": 3, "origin_known": True}, False, "no local position yet"),
        ({"local_position": True}, False, ""),
        ({"local_position": True, "gps_present": False}, True,
         "no EKF origin (no GPS: --ekf-origin LAT,LON,ALT sets one) / no GPS detected"),
        ({"local_position": True, "global_position": True}, True, ""),
    ],
)  # fmt: skip
def test_what_is_missing(kw: dict[str, Any], needs_global: bool, text: str) -> None:
    assert position_missing(view(**kw), needs_global, origin_sent=False) == text


def test_a_vehicle_without_gps_needs_no_origin_for_its_local_position() -> None:
    """Motion capture: ArduCopter GUIDED_NOGPS flies without an origin; its local position
    (external navigation) is all the flight needs."""
    nogps = view(local_position=True, gps_present=False, gps_fix_type=0)
    assert position_missing(nogps, needs_global=False, origin_sent=False) == ""
    before = view(gps_present=False, gps_fix_type=0)
    assert position_missing(before, needs_global=False, origin_sent=False) == "no GPS detected"


def test_the_status_text() -> None:
    assert waiting_text("no EKF origin / no GPS fix", 23.4) == (
        "waiting for the position estimate: no EKF origin / no GPS fix, 23 s"
    )


class ParamPort:
    def __init__(self, keep: bool = False) -> None:
        self.sets: list[tuple[str, float, int]] = []
        self.keep = keep

    def set_param(self, name: str, value: float, param_type: int) -> float:
        self.sets.append((name, value, param_type))
        return 0.0 if self.keep and name == "GUID_OPTIONS" else value


def test_ardupilot_needs_guid_options_and_no_angle_boost_one_refusal_naming_both() -> None:
    params = {"GUID_OPTIONS": 0.0, "ATC_ANGLE_BOOST": 1.0}
    with pytest.raises(UserError) as err:
        apply_param_changes(ParamPort(), ArduPilotFacts(), dict(params),  # type: ignore[arg-type]
                            attitude_law=True, allowed=False, event=lambda _: None)  # fmt: skip
    text = str(err.value)
    assert "GUID_OPTIONS=0 -> 8" in text and "ATC_ANGLE_BOOST=1 -> 0" in text and "--yes" in text
    assert "\n" not in text


def test_with_yes_gcs_sets_them_with_their_types() -> None:
    port, events = ParamPort(), []
    params = {"GUID_OPTIONS": 0.0, "ATC_ANGLE_BOOST": 1.0}
    apply_param_changes(port, ArduPilotFacts(), params, attitude_law=True,  # type: ignore[arg-type]
                        allowed=True, event=events.append)  # fmt: skip
    assert port.sets == [("GUID_OPTIONS", 8.0, 6), ("ATC_ANGLE_BOOST", 0.0, 2)]  # INT32, INT8
    assert params == {"GUID_OPTIONS": 8.0, "ATC_ANGLE_BOOST": 0.0} and len(events) == 2
    with pytest.raises(UserError, match="kept GUID_OPTIONS"):
        apply_param_changes(ParamPort(keep=True), ArduPilotFacts(),  # type: ignore[arg-type]
                            {"GUID_OPTIONS": 0.0}, attitude_law=True, allowed=True,
                            event=lambda _: None)  # fmt: skip


def test_nothing_to_set_for_px4_or_a_torque_law() -> None:
    port = ParamPort()
    apply_param_changes(port, Px4Facts(), {}, attitude_law=True, allowed=False,  # type: ignore[arg-type]
                        event=lambda _: None)  # fmt: skip
    apply_param_changes(port, ArduPilotFacts(), {"ATC_ANGLE_BOOST": 1.0},  # type: ignore[arg-type]
                        attitude_law=False, allowed=False, event=lambda _: None)  # fmt: skip
    assert port.sets == []
