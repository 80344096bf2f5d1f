"""Behaviour unchanged, checked: the lockstep flights of tests/data/flight_digests.json fly to
the digests recorded on the commit named there (issue 11). A difference names the digest and
the first block of controller steps that differs; re-record only on purpose, with
`python tests/integration/flight_digests.py --record --twice` (see that module)."""

from __future__ import annotations

from typing import Any

import pytest
from flight_digests import compare, load, record_one

pytestmark = pytest.mark.integration

FLIGHTS: list[dict[str, Any]] = load()["flights"]
# two flights (one per personality and mission) in every run; the rest in the long-run harness
# (python -m pytest -m long -n 0) and in `flight_digests.py --check`, run before a refactor lands
QUICK = {"figure8-smc2-px4", "paper_airborne-se3-ardupilot"}


@pytest.mark.parametrize(
    "spec",
    [
        pytest.param(s, id=s["name"], marks=() if s["name"] in QUICK else pytest.mark.long)
        for s in FLIGHTS
    ],
)
def test_flight_flies_to_its_recorded_digests(spec: dict[str, Any]) -> None:
    problems = compare(spec["digests"], record_one(spec))
    assert not problems, "\n".join(problems)
