"""Hostile vehicle-side MAVLink into the ground station (MavlinkLink.poll over MockTransport +
TelemetryTracker): no crash, bounded memory, and genuine frames still taken afterwards.

The bounded seeded run here is the test-suite slice of `python -m fuzz run gcs-link`; the long
runs and their figures are in docs/reliability.md ("Fuzzing")."""

from __future__ import annotations

import random
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega

from fuzz.engine import Budget, run_random
from fuzz.link_targets import GcsLinkTarget, gcs_link_adapter

_MAV = ardupilotmega.MAVLink(None, 1, 1)


def _pack(msg: object) -> bytes:
    raw = bytes(msg.pack(_MAV))  # type: ignore[attr-defined]
    _MAV.seq = (_MAV.seq + 1) % 256
    return raw


def _heartbeat() -> bytes:
    return _pack(_MAV.heartbeat_encode(2, 12, 1, 6 << 16, 4, 3))


def _odometry(t_us: int, pos: tuple[float, float, float]) -> bytes:
    nan21 = [float("nan")] * 21
    return _pack(
        _MAV.odometry_encode(t_us, 1, 1, *pos, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0, 0, 0, nan21, nan21)
    )


def test_bounded_seeded_run_finds_nothing_new(tmp_path: Path) -> None:
    report = run_random(
        "gcs-link", Budget(count=15_000), seed=11, crash_dir=tmp_path, check_every=3_000
    )
    assert report["fatal"] is None, report["fatal"]
    assert report["count"] >= 15_000
    assert report["genuine_checks"] >= 5
    assert set(report["known_findings"]) <= {"odometry-future-timestamp-latch"}
    assert report["ok"]


def test_genuine_odometry_after_10k_hostile_frames_updates_the_state() -> None:
    target = GcsLinkTarget("px4")
    rng = random.Random(5)
    while target.frames < 10_000:
        target.one_input(rng.randbytes(1024))
    target.side.forget_state()  # whatever hostile frames left
    t_us = target.profile.genuine_clock_us + 5_000_000
    for _ in range(12):  # a pending partial frame may swallow the first few
        target.side.feed(_odometry(t_us, (3.0, -4.0, -5.0)))
        if target.side.state() is not None:
            break
    assert target.side.state() == (t_us * 1e-6, (3.0, -4.0, -5.0))
    target.side.feed(_heartbeat())
    assert target.side.heartbeat() == 6 << 16


def test_hostile_frames_from_other_systems_are_ignored() -> None:
    """Frames claiming another sysid never reach the tracker (the link is bound to sysid 1)."""
    side = gcs_link_adapter("px4", _heartbeat())
    other = ardupilotmega.MAVLink(None, 42, 1)
    nan21 = [float("nan")] * 21
    forged = other.odometry_encode(
        9_000_000, 1, 1, 7.0, 7.0, 7.0, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0, 0, 0, nan21, nan21
    )
    side.feed(bytes(forged.pack(other)))
    assert side.state() is None
    side.feed(_odometry(1_000_000, (1.0, 2.0, 3.0)))
    assert side.state() == (1.0, (1.0, 2.0, 3.0))


def test_far_future_odometry_does_not_latch_the_tracker() -> None:
    side = gcs_link_adapter("px4", _heartbeat())
    side.feed(_odometry(10_000_000, (0.0, 0.0, -1.0)))
    side.feed(_odometry(2**64 - 1, (9.0, 9.0, 9.0)))  # well-formed, finite, unit quaternion
    side.feed(_odometry(10_020_000, (0.5, 0.0, -1.0)))  # 0.5: exact in ODOMETRY's float32
    assert side.state() == (10.02, (0.5, 0.0, -1.0))


def test_statustext_history_is_bounded() -> None:
    side = gcs_link_adapter("px4", _heartbeat())
    tracker = side.objects["tracker"]
    for i in range(10_000):
        side.feed(_pack(_MAV.statustext_encode(6, f"spam {i}".encode())))
    assert len(tracker.statustexts) < 10_000
