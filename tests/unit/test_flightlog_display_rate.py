"""The 3D-panel decimation (gcs/flightlog/records.py `display_slot`): states at 100 Hz with
link jitter give the documented 50 Hz (issue 13 item 7: keeping "20 ms since the last kept
sample" gave ~39 Hz, since a sample 19.9 ms after the last one waits for the next)."""

from __future__ import annotations

import random

from gcs.flightlog.records import display_slot

PERIOD_NS = 20_000_000  # 50 Hz


def kept_rate_hz(times_ns: list[int]) -> float:
    due, kept = None, 0
    for t in times_ns:
        keep, due = display_slot(due, t, PERIOD_NS)
        kept += keep
    return kept / ((times_ns[-1] - times_ns[0]) * 1e-9)


def test_jittered_100_hz_gives_50_hz() -> None:
    rng = random.Random(1)
    times = sorted(int(i * 10e6 + rng.uniform(-3e6, 3e6)) for i in range(1, 10_001))
    assert 49.5 < kept_rate_hz(times) <= 50.5


def test_slower_input_keeps_every_sample_and_a_clock_jump_back_restarts() -> None:
    times = [int(i * 30e6) for i in range(100)]  # 33 Hz: each one kept
    assert kept_rate_hz(times) > 33.0
    keep, due = display_slot(10 * PERIOD_NS, 2 * PERIOD_NS, PERIOD_NS)  # clock went back
    assert keep and due == 3 * PERIOD_NS
