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
        what="one ODOMETRY from the vehicle's ids stamped up to CLOCK_RESTART_S (5 s) ahead makes "
        "the tracker drop genuine ODOMETRY until the vehicle's clock passes that stamp (it keeps "
        "the newest by the message's own stamp; further ahead it is taken as a clock restart "
        "since issue 12, so the old latch for good is gone); on an unsigned link only",
        markers=("odometry-future-timestamp-latch",),
        test="tests/unit/test_fuzz_link.py::test_far_future_odometry_does_not_latch_the_tracker",
    ),
)


def classify(text: str) -> KnownFinding | None:
    """The known finding `text` (a finding's message or traceback) is, if any."""
    for known in KNOWN_FINDINGS:
        if all(marker in text for marker in known.markers):
            return known
    return None
