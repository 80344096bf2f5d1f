"""SIGKILL at 20 random moments of a logged real-time 250 Hz flight (issue 14): every log
replays, losing at most the last second. Measured here (2026-12, shared 2-core machine at load
~13): lost tail median 0.26 s, max 0.47 s (seed 7; seed 6: 0.15 / 0.49 s); docs/reliability.md
("Logs under faults")."""

from __future__ import annotations

from pathlib import Path

import pytest
from sigkill_helpers import sigkill_trials

pytestmark = [pytest.mark.slow, pytest.mark.long]  # real time, minutes: python -m pytest -m long


def test_sigkill_at_20_random_moments_loses_at_most_the_last_second(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tails_s = sigkill_trials(tmp_path, kills=20, seed=7)
    with capsys.disabled():
        print(f"\nSIGKILL x20: lost tail median {tails_s[10]:.2f} s, max {tails_s[-1]:.2f} s")
    assert tails_s[-1] <= 1.0, tails_s
