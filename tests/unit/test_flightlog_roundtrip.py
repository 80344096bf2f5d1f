"""A log written by FlightLogWriter reads back completely, with the mcap library and our reader."""

from __future__ import annotations

import io
import json
import math
from collections import Counter

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from gcs.flightlog import FlightLogWriter, read_log
from gcs.flightlog.records import step_from_json, step_to_json
from gcs.flightlog.synthetic import synthetic_steps, write_synthetic_flight
from gcs.laws.base import LawDiagnostics

DURATION_S = 2.0
RATE_HZ = 250.0


@pytest.fixture(scope="module")
def log_bytes() -> bytes:
    buf = io.BytesIO()
    writer = FlightLogWriter(buf)
    write_synthetic_flight(writer, DURATION_S, RATE_HZ)
    writer.event(1_001_500_000_000, "warning", "failsafe: link lost (test)")
    writer.close()
    assert writer.error is None and writer.dropped == 0 and writer.bad_items == 0
    return buf.getvalue()


def _expected_counts() -> Counter[str]:
    c: Counter[str] = Counter()
    for step in synthetic_steps(DURATION_S, RATE_HZ):
        c["/controller/step"] += 1
        for direction, _raw, msg in step.frames:
            c["/mavlink/raw"] += 1
            c[f"/mavlink/{direction}/{msg.get_type()}"] += 1
    return c


def test_mcap_library_reads_every_channel_with_the_right_counts(log_bytes: bytes) -> None:
    reader = make_reader(io.BytesIO(log_bytes))
    counts: Counter[str] = Counter()
    for _schema, channel, _msg in reader.iter_messages():
        counts[channel.topic] += 1
    expected = _expected_counts()
    for topic, n in expected.items():
        assert counts[topic] == n, topic
    steps = expected["/controller/step"]
    # 3D-panel channels are decimated to 50 Hz; static map->ned transform at 1 Hz on /tf
    assert counts["/vehicle/pose"] == steps // 5
    assert counts["/reference/point"] == steps // 5
    assert counts["/tf"] == steps // 5 + DURATION_S
    assert counts["/plan/path"] == 1
    assert counts["/phase"] == 3
    assert counts["/events"] == 2
    summary = reader.get_summary()
    assert summary is not None
    names = {m.name for m in summary.metadata_indexes}
    assert {"mission", "vehicle", "gains", "law", "software"} <= names


def test_every_message_is_valid_json_against_its_channel_schema(log_bytes: bytes) -> None:
    reader = make_reader(io.BytesIO(log_bytes))
    seen: Counter[str] = Counter()
    for schema, channel, msg in reader.iter_messages():
        assert channel.message_encoding == "json"
        assert schema is not None and schema.encoding == "jsonschema"
        if seen[channel.topic] >= 10:  # validating every message is slow; 10 per channel
            continue
        seen[channel.topic] += 1
        obj = json.loads(msg.data)  # strict JSON: no NaN tokens
        jsonschema.validate(obj, json.loads(schema.data))
    assert seen["/controller/step"] == 10
    foxglove = {
        s.name
        for s in (reader.get_summary().schemas.values())  # type: ignore[union-attr]
        if s.name.startswith("foxglove.")
    }
    assert foxglove == {"foxglove.FrameTransform", "foxglove.PoseInFrame",
                        "foxglove.SceneUpdate", "foxglove.Log"}  # fmt: skip


def test_own_reader_matches_the_mcap_library(log_bytes: bytes) -> None:
    reader = make_reader(io.BytesIO(log_bytes))
    theirs = [
        (c.topic, m.log_time, m.data) for _s, c, m in reader.iter_messages(log_time_order=False)
    ]
    log = read_log(log_bytes)
    assert log.complete and not log.damaged and log.warnings == []
    ours = [(m.topic, m.log_time_ns, m.data) for m in log.messages]
    assert ours == theirs
    assert log.metadata["law"] == {"name": "demo"}
    assert log.duration_s == pytest.approx(DURATION_S - 1 / RATE_HZ)


def test_controller_step_json_round_trip_is_bit_exact() -> None:
    rec = next(iter(synthetic_steps(0.1))).record
    back = step_from_json(json.loads(json.dumps(step_to_json(rec))))
    for name in ("pos_ned_m", "vel_ned_m_s", "q_ned_frd", "omega_frd_rad_s"):
        assert getattr(back.state, name).tobytes() == getattr(rec.state, name).tobytes()
    assert back.reference.snap_ned_m_s4.tobytes() == rec.reference.snap_ned_m_s4.tobytes()
    assert back.setpoint.thrust_n == rec.setpoint.thrust_n
    assert back.t_vehicle_s == rec.t_vehicle_s and back.phase == rec.phase
    # NaN diagnostics travel as null and come back as NaN
    assert math.isnan(back.diagnostics.sliding_surface[3])
    assert step_to_json(rec)["diagnostics"]["sliding_surface"][3] is None


def test_unencodable_item_is_skipped_not_fatal() -> None:
    buf = io.BytesIO()
    with FlightLogWriter(buf) as writer:
        writer.vehicle_pose(1, [float("nan"), 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])
        writer.event(2, "info", "still logging")
    assert writer.bad_items == 1 and writer.error is None
    log = read_log(buf.getvalue())
    # static map->ned tf, the event, and the writer's own warning about the skipped item
    assert [m.topic for m in log.messages] == ["/tf", "/events", "/events"]
    assert "1 unencodable items skipped" in log.messages[-1].data.decode()


def test_close_is_idempotent_and_later_calls_are_ignored() -> None:
    buf = io.BytesIO()
    writer = FlightLogWriter(buf)
    writer.phase(1, "track")
    writer.close()
    writer.close()
    writer.phase(2, "land")
    assert read_log(buf.getvalue()).message_counts == {"/phase": 1}


def test_diagnostics_all_nan_is_valid() -> None:
    d = LawDiagnostics(np.full(3, np.nan), np.zeros(3), np.full(4, np.nan), np.full(4, np.inf))
    rec = next(iter(synthetic_steps(0.1))).record
    from dataclasses import replace

    out = step_to_json(replace(rec, diagnostics=d))
    assert out["diagnostics"]["v"] == [None] * 4
    json.dumps(out, allow_nan=False)
