"""Issue 6 round trip: one real lockstep `gcs fly` (paper mission, smc2, PX4 personality of the
built-in emulator) writes a log; the `mcap` library's own reader reads it back.

Checked: every channel and metadata record issue 6 lists; message counts that match what the
flight reported; every raw frame decodes to the logged JSON; every JSON message validates
against its channel's JSON Schema; `gcs replay --json` agrees with the `gcs fly --json`
summary; `gcs replay --verify` passes on the log and fails on a copy with one setpoint altered.

One flight (module-scoped fixture) serves every test: about 4 s of wall time.
"""

from __future__ import annotations

import base64
import io
import json
import math
import sys
import tomllib
from collections import Counter, defaultdict
from collections.abc import Callable
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from pymavlink.dialects.v20 import common as mavlink

from gcs import __version__
from gcs.cli import main
from gcs.mission import DEFAULT_MISSION

pytestmark = pytest.mark.integration

RATE_HZ = 100.0
DISPLAY_RATE_HZ = 50.0  # the writer's default decimation of /tf, /vehicle/pose, /reference/point
STEP = "/controller/step"
RAW = "/mavlink/raw"
SAT = "/mavlink/out/SET_ATTITUDE_TARGET"
GROUND = "/controller/ground"  # the core's own setpoints next to the ground (lift-off, touchdown)

REQUIRED_TOPICS = {
    STEP: "flatsmc.ControllerStep",
    RAW: "flatsmc.MavlinkRaw",
    "/mavlink/in/HEARTBEAT": "mavlink.HEARTBEAT",
    "/mavlink/in/ODOMETRY": "mavlink.ODOMETRY",
    "/mavlink/in/ATTITUDE_QUATERNION": "mavlink.ATTITUDE_QUATERNION",
    "/mavlink/in/LOCAL_POSITION_NED": "mavlink.LOCAL_POSITION_NED",
    "/mavlink/in/COMMAND_ACK": "mavlink.COMMAND_ACK",
    "/mavlink/in/TIMESYNC": "mavlink.TIMESYNC",
    "/mavlink/in/PARAM_VALUE": "mavlink.PARAM_VALUE",
    "/mavlink/out/HEARTBEAT": "mavlink.HEARTBEAT",
    "/mavlink/out/COMMAND_LONG": "mavlink.COMMAND_LONG",
    SAT: "mavlink.SET_ATTITUDE_TARGET",
    "/tf": "foxglove.FrameTransform",
    "/vehicle/pose": "foxglove.PoseInFrame",
    "/reference/point": "foxglove.SceneUpdate",
    "/plan/path": "foxglove.SceneUpdate",
    "/events": "foxglove.Log",
    "/phase": "flatsmc.Phase",
}
METADATA = {
    "mission", "vehicle", "gains", "law", "autopilot", "autopilot_params", "software",
    "command_line",
}  # fmt: skip


@dataclass(frozen=True)
class Msg:
    topic: str
    log_time: int
    publish_time: int
    sequence: int
    data: bytes

    def json(self) -> Any:
        return json.loads(self.data)

    @staticmethod
    def of(channel: Any, message: Any) -> Msg:
        return Msg(channel.topic, message.log_time, message.publish_time, message.sequence,
                   message.data)  # fmt: skip


@dataclass
class McapContent:
    """Everything `mcap.reader.make_reader` gives back, in file order."""

    library: str
    messages: list[Msg] = field(default_factory=list)
    schemas: dict[str, tuple[str, str, bytes]] = field(default_factory=dict)  # topic -> schema
    encodings: dict[str, str] = field(default_factory=dict)  # topic -> message encoding
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    stats_counts: dict[str, int] = field(default_factory=dict)  # from the MCAP summary
    stats_total: int = 0

    def on(self, topic: str) -> list[Msg]:
        return [m for m in self.messages if m.topic == topic]

    def counts(self) -> Counter[str]:
        return Counter(m.topic for m in self.messages)


@dataclass(frozen=True)
class FlownLog:
    path: Path
    code: int
    fly: dict[str, Any]  # the `gcs fly --json` summary
    argv: list[str]


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """gcs.cli.main in-process with the console script's sys.argv; (exit code, out, err)."""
    out, err = io.StringIO(), io.StringIO()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sys, "argv", ["gcs", *argv])
        with redirect_stdout(out), redirect_stderr(err):
            code = main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> FlownLog:
    path = tmp_path_factory.mktemp("roundtrip") / "flight.mcap"
    argv = ["fly", "--lockstep", "--json", "--law", "smc2", "--autopilot", "px4",
            "--rate", str(RATE_HZ), "--log", str(path), "--no-status"]  # fmt: skip
    code, out, err = run_cli(argv)
    assert code == 0, err
    return FlownLog(path, code, json.loads(out.strip().splitlines()[-1]), argv)


def read_mcap(path: Path) -> McapContent:
    with path.open("rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        content = McapContent(library=header.library)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema is not None, channel.topic
            content.schemas.setdefault(channel.topic, (schema.name, schema.encoding, schema.data))
            content.encodings.setdefault(channel.topic, channel.message_encoding)
            content.messages.append(Msg.of(channel, message))
        content.metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None  # cleanly closed
        stats = summary.statistics
        content.stats_total = stats.message_count
        for cid, n in stats.channel_message_counts.items():
            content.stats_counts[summary.channels[cid].topic] = n
    return content


@pytest.fixture(scope="module")
def log(flown: FlownLog) -> McapContent:
    return read_mcap(flown.path)


# ------------------------------------------------------------------------------ the file
def test_fly_reports_a_completed_flight_with_the_issue_5_keys(flown: FlownLog) -> None:
    s = flown.fly
    assert s["completed"] and s["law"] == "smc2" and s["autopilot"] == "px4"
    for key in ("rms_pos_err_m", "max_pos_err_m", "setpoint_rate_hz", "send_jitter_p99_ms"):
        assert isinstance(s[key], float), key
    assert s["log"] == str(flown.path) and s["lockstep"] is True
    names = [p["phase"] for p in s["phases"]]
    # the paper mission starts and ends on the ground: gcs's lift-off and touchdown (issue 12)
    assert {"prestream", "offboard", "liftoff", "track", "touchdown"} <= set(names)
    assert names[-1] == "done"


def test_the_mcap_library_reads_a_complete_indexed_file(log: McapContent) -> None:
    assert log.library == f"flatsmc {__version__}"
    counts = log.counts()
    assert log.stats_total == len(log.messages) > 10_000
    assert log.stats_counts == dict(counts)  # the summary's statistics match the data
    assert set(log.encodings.values()) == {"json"}
    assert {enc for _, enc, _ in log.schemas.values()} == {"jsonschema"}


def test_every_channel_of_issue_6_is_there_with_its_schema(log: McapContent) -> None:
    names = {topic: s[0] for topic, s in log.schemas.items()}
    missing = sorted(set(REQUIRED_TOPICS) - set(names))
    assert not missing, missing
    for topic, schema_name in REQUIRED_TOPICS.items():
        assert names[topic] == schema_name, topic
    for topic, name in names.items():  # decoded MAVLink: one channel per type and direction
        if topic.startswith(("/mavlink/in/", "/mavlink/out/")):
            assert name == "mavlink." + topic.rpartition("/")[2]
    counts = log.counts()
    assert all(counts[t] > 0 for t in REQUIRED_TOPICS)


def test_metadata_records_describe_the_flight(log: McapContent, flown: FlownLog) -> None:
    md = log.metadata
    assert set(md) >= METADATA, sorted(METADATA - set(md))
    assert md["mission"]["toml"] == Path(DEFAULT_MISSION).read_text(encoding="utf-8")
    vehicle = tomllib.loads(md["vehicle"]["toml"])
    assert vehicle["vehicle"]["mass_kg"] == 0.5  # the paper's AR.Drone
    assert tomllib.loads(md["gains"]["toml"])  # the gains the law ran with, as TOML text
    assert md["law"] == {"name": "smc2"}
    assert md["autopilot"]["kind"] == "px4" and md["autopilot"]["emulator"] == "True"
    assert {"MPC_THR_HOVER", "COM_OF_LOSS_T"} <= set(md["autopilot_params"])
    assert md["software"]["flatsmc"] == __version__
    assert md["command_line"]["argv"].split()[1:] == flown.argv


# ------------------------------------------------------------------------------ counts
def test_one_controller_step_per_setpoint_sent_and_tracking_steps_match(
    log: McapContent, flown: FlownLog
) -> None:
    steps = [m.json() for m in log.on(STEP)]
    ground = [m.json() for m in log.on(GROUND)]
    raw_out = Counter(d["type"] for d in (m.json() for m in log.on(RAW)) if d["direction"] == "out")
    # every law.step is logged on /controller/step, every setpoint of the core's own next to the
    # ground on /controller/ground, and each sends exactly one SET_ATTITUDE_TARGET
    assert len(steps) + len(ground) == len(log.on(SAT)) == raw_out["SET_ATTITUDE_TARGET"] > 0
    by_phase = Counter(d["phase"] for d in steps)
    assert by_phase["track"] == flown.fly["track_steps"] > 0
    assert set(by_phase) <= {"track", "touchdown"}  # the law flies from release to contact
    on_ground = Counter(d["phase"] for d in ground)
    assert set(on_ground) <= {"prestream", "offboard", "liftoff", "touchdown", "disarm"}
    assert on_ground["prestream"] >= RATE_HZ  # PX4 needs > 1 s of setpoints before OFFBOARD
    assert {d["law"] for d in steps} == {"smc2"}


def test_raw_frames_match_decoded_channels_and_the_flight_counters(
    log: McapContent, flown: FlownLog
) -> None:
    counts = log.counts()
    raw = Counter((d["direction"], d["type"]) for d in (m.json() for m in log.on(RAW)))
    for (direction, mtype), n in raw.items():
        assert counts[f"/mavlink/{direction}/{mtype}"] == n, (direction, mtype)
    for direction, key in (("in", "messages_in"), ("out", "messages_out")):
        decoded = sum(n for t, n in counts.items() if t.startswith(f"/mavlink/{direction}/"))
        frames = sum(n for (d, _), n in raw.items() if d == direction)
        assert frames == decoded == flown.fly[key], direction


def test_every_raw_frame_is_the_decoded_message_at_the_same_time(log: McapContent) -> None:
    """Parse each /mavlink/raw frame with pymavlink: it is the next message of its decoded
    channel, with the same log time and the same fields (float32 on the wire)."""
    decoded: dict[str, list[Msg]] = defaultdict(list)
    for m in log.messages:
        if m.topic.startswith(("/mavlink/in/", "/mavlink/out/")):
            decoded[m.topic].append(m)
    taken: Counter[str] = Counter()
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = False
    for m in log.on(RAW):
        head = m.json()
        frame = base64.b64decode(head["frame_b64"])
        msgs = parser.parse_buffer(frame)
        assert msgs is not None and len(msgs) == 1, head
        msg = msgs[0]
        assert msg.get_type() == head["type"] and msg.get_msgId() == head["msgid"]
        assert (msg.get_srcSystem(), msg.get_srcComponent(), msg.get_seq()) == (
            head["sysid"],
            head["compid"],
            head["seq"],
        )
        topic = f"/mavlink/{head['direction']}/{head['type']}"
        twin = decoded[topic][taken[topic]]
        taken[topic] += 1
        assert twin.log_time == m.log_time, topic
        logged = twin.json()
        for name in msg.get_fieldnames():
            assert same_field(getattr(msg, name), logged[name]), (topic, name)
    assert taken == Counter({t: len(v) for t, v in decoded.items()})  # none left over


def same_field(wire: Any, logged: Any) -> bool:
    """A wire value (float32 for floats) against the logged JSON value (null = NaN)."""
    if isinstance(wire, list | tuple):
        return (
            isinstance(logged, list)
            and len(wire) == len(logged)
            and all(same_field(w, v) for w, v in zip(wire, logged, strict=True))
        )
    if isinstance(wire, float):
        if logged is None:
            return math.isnan(wire)
        return bool(np.float32(logged) == np.float32(wire))
    if isinstance(wire, bytes):
        return bool(
            logged == wire.decode("ascii", "replace").rstrip("\x00") or logged == list(wire)
        )
    return bool(wire == logged)


def test_display_channels_are_decimated_and_sequences_are_gapless(log: McapContent) -> None:
    counts = log.counts()
    # the pose of every new state in every phase (ODOMETRY at the loop rate in lockstep),
    # thinned to the display rate; the reference point while the law flies
    expect = counts["/mavlink/in/ODOMETRY"] * DISPLAY_RATE_HZ / RATE_HZ
    assert abs(counts["/vehicle/pose"] - expect) <= 0.02 * expect
    assert abs(counts["/reference/point"] - counts[STEP] * DISPLAY_RATE_HZ / RATE_HZ) <= 1
    # placed at the prestream, again at the lift-off and at its release (the same entity id:
    # Foxglove shows the last)
    assert 1 <= counts["/plan/path"] <= 3
    span_s = (log.messages[-1].log_time - log.messages[0].log_time) * 1e-9
    static_tf = counts["/tf"] - counts["/vehicle/pose"]  # the fixed map -> ned, once a second
    assert 1 <= static_tf <= span_s + 2
    per_topic: dict[str, list[Msg]] = defaultdict(list)
    for m in log.messages:
        per_topic[m.topic].append(m)
    for topic, msgs in per_topic.items():
        assert [m.sequence for m in msgs] == list(range(len(msgs))), topic
        times = [m.log_time for m in msgs]
        assert times == sorted(times), topic
        assert all(m.publish_time == m.log_time for m in msgs), topic


def test_every_message_is_stamped_on_the_flight_clock(log: McapContent) -> None:
    """Nothing in the log predates the first MAVLink frame: the log's time span is the
    flight's, which is what `gcs replay` reports as its duration and phase times."""
    first_frame = log.on(RAW)[0].log_time
    early = [(m.topic, m.log_time, m.data[:60]) for m in log.messages if m.log_time < first_frame]
    assert not early


def test_phases_are_logged_in_the_order_the_flight_went_through_them(
    log: McapContent, flown: FlownLog
) -> None:
    logged = [m.json()["phase"] for m in log.on("/phase")]
    assert logged == [p["phase"] for p in flown.fly["phases"]]


def test_sent_setpoints_are_the_logged_ones(log: McapContent, flown: FlownLog) -> None:
    """SET_ATTITUDE_TARGET i carries step i's validated setpoint: same time, same quaternion,
    thrust normalised by the hover thrust (linear in thrust: PX4's mixer inverts THR_MDL_FAC) —
    MPC_THR_HOVER's seed, refined by the online hover estimate (gcs/flight/hover.py), never
    more than its range away, and the final estimate on the touchdown's steps — and the
    reference yaw rate as PX4's world-z yaw feed-forward."""
    md = log.metadata
    vehicle = tomllib.loads(md["vehicle"]["toml"])["vehicle"]
    hover_n = vehicle["mass_kg"] * vehicle["gravity_m_s2"]
    hover_norm = float(md["autopilot_params"]["MPC_THR_HOVER"])
    assert float(md["autopilot_params"]["THR_MDL_FAC"]) == 0.0
    ground_times = {m.log_time for m in log.on(GROUND)}
    law_sent = [m for m in log.on(SAT) if m.log_time not in ground_times]
    for step_msg, sat_msg in zip(log.on(STEP), law_sent, strict=True):
        assert step_msg.log_time == sat_msg.log_time
        sp, sent = step_msg.json()["setpoint"], sat_msg.json()
        assert sp["kind"] == "attitude"
        assert np.allclose(sent["q"], sp["q_ned_frd"], rtol=0, atol=1e-7)
        if 0.0 < sent["thrust"] < 1.0:
            used_hover = sent["thrust"] * hover_n / sp["thrust_n"]
            assert abs(used_hover - hover_norm) <= 0.25 + 1e-9
            if step_msg.json()["phase"] == "touchdown":
                final = flown.fly["hover_thrust_norm_estimated"]
                assert used_hover == pytest.approx(final, rel=1e-6)
        # PX4 reads body_yaw_rate (with an attitude) as a world-z yaw rate: the reference psi'
        ref = step_msg.json()["reference"]
        assert sent["body_yaw_rate"] == pytest.approx(ref["yaw_rate_rad_s"], abs=1e-12)


# ------------------------------------------------------------------------------ schemas
def test_every_json_message_validates_against_its_channel_schema(log: McapContent) -> None:
    validators: dict[str, Any] = {}
    for topic, (_name, _enc, data) in log.schemas.items():
        schema = json.loads(data)
        cls = jsonschema.validators.validator_for(schema)
        cls.check_schema(schema)
        validators[topic] = cls(schema)
    failures: list[str] = []
    for m in log.messages:
        validator, obj = validators[m.topic], m.json()
        if not validator.is_valid(obj):  # (is_valid first: the explanation costs more)
            err = jsonschema.exceptions.best_match(validator.iter_errors(obj))
            failures.append(f"{m.topic} #{m.sequence}: {err.message}")
    assert not failures, f"{len(failures)} invalid, first: {failures[:3]}"


def test_schemas_reject_what_they_should() -> None:
    """The validation above can fail: the schemas are not vacuous."""
    from gcs.flightlog import schemas as sch

    step = jsonschema.Draft202012Validator(sch.controller_step_schema())
    assert not step.is_valid({"law": "smc2"})
    raw = jsonschema.Draft202012Validator(sch.MAVLINK_RAW_SCHEMA)
    good = {"direction": "in", "type": "HEARTBEAT", "sysid": 1, "compid": 1, "seq": 0,
            "msgid": 0, "frame_b64": "/Q=="}  # fmt: skip
    assert raw.is_valid(good) and not raw.is_valid({**good, "direction": "sideways"})
    tf = jsonschema.Draft202012Validator(sch.FRAME_TRANSFORM_SCHEMA)
    assert not tf.is_valid({"parent_frame_id": "map"})


# ------------------------------------------------------------------------------ replay
def test_replay_json_summary_agrees_with_the_fly_summary(flown: FlownLog) -> None:
    """Both summaries compute |p - p_ref| over the tracking steps. `gcs fly` measures the
    received state against the reference at the state's time, the log holds the
    latency-extrapolated state against the reference at the step's time; in lockstep the
    measured latency is 0, so the two coincide up to rounding (1e-9 m)."""
    fly = flown.fly
    code, out, err = run_cli(["replay", str(flown.path), "--json"])
    assert code == 0, err
    s = json.loads(out)["summary"]
    assert s["complete"] and not s["damaged"] and s["read_warnings"] == []
    assert fly["latency_ms"] == 0.0
    track = s["tracking"]["track"]
    assert track["steps"] == fly["track_steps"]
    assert track["rms_m"] == pytest.approx(fly["rms_pos_err_m"], abs=1e-9)
    assert track["max_m"] == pytest.approx(fly["max_pos_err_m"], abs=1e-9)
    assert s["setpoints"]["source"] == "mavlink out"
    assert s["setpoints"]["rate_hz"] == pytest.approx(fly["setpoint_rate_hz"], rel=1e-9)
    assert s["setpoints"]["jitter_ms_p99"] == pytest.approx(fly["send_jitter_p99_ms"], abs=1e-6)
    assert s["link"]["rx_frames"] == fly["messages_in"]
    assert s["link"]["rx_lost_frames"] == fly["messages_lost"] == 0
    assert s["control_loop"]["laws"] == {"smc2": s["control_loop"]["steps"]}
    assert len(s["failsafes"]) == len(fly["failsafes"]) == 0
    assert set(s["metadata"]) >= METADATA
    # the same phases, with the same durations (vehicle clock in fly, log clock in the log);
    # the first phase starts before the vehicle clock is known, so it is left out
    assert [p["phase"] for p in s["phases"]] == [p["phase"] for p in fly["phases"]]
    fly_t = [p["t_vehicle_s"] for p in fly["phases"]]
    for i in range(1, len(fly_t) - 1):
        row = s["phases"][i]
        assert row["duration_s"] == pytest.approx(fly_t[i + 1] - fly_t[i], abs=1e-6), row


def test_replay_verify_reproduces_every_step(flown: FlownLog, log: McapContent) -> None:
    code, out, err = run_cli(["replay", str(flown.path), "--verify", "--json"])
    assert code == 0, err
    v = json.loads(out)["verify"]
    assert v["ok"] and v["law"] == "smc2" and v["divergence"] is None
    assert v["steps_checked"] == v["steps_total"] == len(log.on(STEP))


def copy_with(src: Path, dst: Path, edit: Callable[[Msg], bytes | None]) -> None:
    """Re-write an MCAP file message by message with the mcap Writer; `edit` may replace a
    message's payload (None keeps it). Schemas, channels, metadata, times kept."""
    with src.open("rb") as f, dst.open("wb") as out:
        reader = make_reader(f)
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start(profile="", library=reader.get_header().library)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema is not None
            if schema.id not in schema_ids:
                schema_ids[schema.id] = writer.register_schema(
                    schema.name, schema.encoding, schema.data
                )
            if channel.id not in channel_ids:
                channel_ids[channel.id] = writer.register_channel(
                    channel.topic,
                    channel.message_encoding,
                    schema_ids[schema.id],
                    dict(channel.metadata),
                )
            data = edit(Msg.of(channel, message))
            writer.add_message(
                channel_ids[channel.id],
                message.log_time,
                message.data if data is None else data,
                message.publish_time,
                message.sequence,
            )
        for md in reader.iter_metadata():
            writer.add_metadata(md.name, dict(md.metadata))
        writer.finish()  # type: ignore[no-untyped-call]


def _compact(obj: Any) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


ALTERATIONS: dict[str, tuple[str, Callable[[dict[str, Any]], None]]] = {
    # one ulp on the validated thrust: --verify promises bit-for-bit
    "thrust one ulp": (
        "setpoint.thrust_n",
        lambda d: d["setpoint"].update(thrust_n=math.nextafter(d["setpoint"]["thrust_n"], 9.0)),
    ),
    # an input, not an output: the re-run sees another state, so its setpoint differs
    "state input": (
        "setpoint.",  # whichever field of the validated setpoint compares first
        lambda d: d["state"]["vel_ned_m_s"].__setitem__(0, d["state"]["vel_ned_m_s"][0] + 0.05),
    ),
    # a visibly different quaternion before validation
    "raw quaternion": (
        "raw_setpoint.q_ned_frd[1]",
        lambda d: d["raw_setpoint"]["q_ned_frd"].__setitem__(
            1, d["raw_setpoint"]["q_ned_frd"][1] + 1e-3
        ),
    ),
}


@pytest.mark.parametrize("alteration", list(ALTERATIONS))
def test_replay_verify_fails_on_one_altered_setpoint(
    alteration: str, flown: FlownLog, log: McapContent, tmp_path: Path
) -> None:
    steps = log.on(STEP)
    target = next(i for i, m in enumerate(steps) if m.json()["phase"] == "track") + 200
    field_path, change = ALTERATIONS[alteration]

    def edit(m: Msg) -> bytes | None:
        if m.topic != STEP or m.sequence != target:
            return None
        d = m.json()
        change(d)
        return _compact(d)

    altered = tmp_path / "altered.mcap"
    copy_with(flown.path, altered, edit)
    # the copy differs from the original in that one record only
    again = read_mcap(altered)
    diff = [i for i, (a, b) in enumerate(zip(log.messages, again.messages, strict=True)) if a != b]
    assert len(diff) == 1 and again.messages[diff[0]].topic == STEP
    code, out, err = run_cli(["replay", str(altered), "--verify", "--json"])
    assert code == 1, err
    v = json.loads(out)["verify"]
    assert not v["ok"] and v["divergence"]["step"] == target == v["steps_checked"]
    field = v["divergence"]["field"]
    assert field == field_path or (field_path.endswith(".") and field.startswith(field_path))
