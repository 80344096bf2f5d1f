"""A process logging a real-time 250 Hz flight is killed with SIGKILL at random moments
(issue 14): every log replays, the reader recovers every step up to at most one second before
the kill, with no gaps. Five kills here; twenty in tests/slow/test_replay_sigkill_long.py, with the
figures in docs/reliability.md ("Logs under faults")."""

from __future__ import annotations

from pathlib import Path

import pytest
from sigkill_helpers import sigkill_trials

# Back in the default run: its one failure (a full CI run, 2 cores: a log without its
# metadata records; seed 6 kills 1 ms after the first step) was the writer's metadata still
# queued behind a sleeping writer thread; `metadata()` now returns once the record is in the
# file (tests/integration/test_sigkill_metadata.py kills at that moment on purpose).
pytestmark = pytest.mark.integration


def test_sigkill_loses_at_most_the_last_second(tmp_path: Path) -> None:
    tails_s = sigkill_trials(tmp_path, kills=5, seed=6)
    assert tails_s[-1] <= 1.0, tails_s
