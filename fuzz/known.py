"""Findings already reported, in code this harness does not own: counted, not fatal.

A long run must keep testing everything else after it hits a known bug, so a finding whose text
matches an entry here is counted under its id and the run goes on. Each entry names the xfail
test that reproduces it; when the bug is fixed that test XPASSes (strict), and the entry goes.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class KnownFinding:
    id: str
    where: str
    what: str
    markers: tuple[str, ...]  # all of them occur in the finding's text
    test: str


KNOWN_FINDINGS: tuple[KnownFinding, ...] = (
    KnownFinding(
        id="odometry-future-timestamp-latch",
        where="gcs/link/telemetry.py TelemetryTracker._odometry/_set",
        what="one ODOMETRY from the vehicle's ids with a far-future time_usec makes the tracker "
        "drop every later genuine ODOMETRY (it keeps the newest by the message's own stamp)",
        markers=("odometry-future-timestamp-latch",),
        test="tests/unit/test_fuzz_link.py::test_far_future_odometry_does_not_latch_the_tracker",
    ),
    KnownFinding(
        id="position-target-ignored-field-warning",
        where="sitl_plant/personality/base.py Personality._position_target_common",
        what="SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_BODY_NED rotates the velocity and "
        "acceleration even when type_mask says to ignore them; inf there raises numpy's "
        "'invalid value encountered in matmul' RuntimeWarning (an error under -W error, a "
        "stderr line otherwise; the result is discarded)",
        markers=("_position_target_common", "invalid value encountered"),
        test="tests/unit/test_fuzz_emulator.py::test_body_ned_target_with_ignored_inf_is_quiet",
    ),
)


def classify(text: str) -> KnownFinding | None:
    """The known finding `text` (a finding's message or traceback) is, if any."""
    for known in KNOWN_FINDINGS:
        if all(marker in text for marker in known.markers):
            return known
    return None
