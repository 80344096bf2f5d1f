"""`sitl-plant --log FILE.mcap`: the vehicle side's log of every frame and the true state.

A lockstep session (arm, stream setpoints, OFFBOARD, climb) in a thread and in a forked child
is read back with the `mcap` library: every frame the client sent is logged "in", every frame
it received is logged "out" (byte for byte), truth samples lie on the configured grid, every
message is valid against its channel's JSON Schema, and `gcs replay` summarises the file. A
real-time `sitl-plant --log` process killed with SIGKILL leaves a file readable up to at most
one second before the kill.
"""

from __future__ import annotations

import base64
import collections
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import jsonschema
import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as mav

from gcs.cli import main as gcs_main
from gcs.flightlog import read_log
from sitl_plant.endpoint import LENIENT_SETTINGS, Emulator, EmulatorConfig
from sitl_plant.testing import PlantClient, px4_mode

pytestmark = pytest.mark.integration

RATE_HZ = 250
PERIOD_US = 1_000_000 // RATE_HZ
CHANNELS = {
    "/mavlink/raw": "flatsmc.MavlinkRaw",
    "/truth/state": "flatsmc.TruthState",
    "/tf": "foxglove.FrameTransform",
    "/vehicle/pose": "foxglove.PoseInFrame",
}


def _fly(client: PlantClient) -> None:
    """Arm in HOLD, stream 1.2 s of setpoints, switch to OFFBOARD, climb for 0.6 s."""
    client.heartbeat()
    assert client.recv("HEARTBEAT") is not None
    assert client.set_interval(mav.MAVLINK_MSG_ID_ODOMETRY, RATE_HZ).result == 0
    assert client.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    for i in range(450):
        if i == 300:
            ack = client.command(mav.MAV_CMD_DO_SET_MODE, 1, 6)
            assert ack is not None and ack.result == 0
        client.attitude_target(thrust=0.75 if i >= 300 else 0.2)
        client.last_time_usec += PERIOD_US
        assert client.wait_time(client.last_time_usec) is not None


def _read(path: Path) -> tuple[dict[str, list[Any]], dict[str, dict[str, str]]]:
    """Every message by topic (decoded JSON, schema-validated) and the metadata records."""
    by_topic: dict[str, list[Any]] = collections.defaultdict(list)
    with path.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None  # closed cleanly: summary and footer present
        validators: dict[int, Any] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema is not None and channel.message_encoding == "json"
            assert schema.encoding == "jsonschema" and CHANNELS[channel.topic] == schema.name
            if schema.id not in validators:
                validators[schema.id] = jsonschema.Draft202012Validator(json.loads(schema.data))
            obj = json.loads(message.data)
            validators[schema.id].validate(obj)
            by_topic[channel.topic].append((message.log_time, message.sequence, obj))
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return by_topic, metadata


@pytest.mark.parametrize("serve", ["thread", "process"])
def test_lockstep_log_has_every_frame_and_the_truth(tmp_path: Path, serve: str) -> None:
    path = tmp_path / f"plant_{serve}.mcap"
    truth_hz = 50.0 if serve == "thread" else 125.0
    em = Emulator(
        EmulatorConfig(
            listen="udpin:127.0.0.1:0",
            lockstep=True,
            lockstep_rate_hz=RATE_HZ,
            perturb_mass_pct=10.0,
            log_path=str(path),
            log_rate_hz=truth_hz,
            **LENIENT_SETTINGS,
        )
    )
    url = em.start() if serve == "thread" else em.start_process()
    client = PlantClient(url)
    sent: list[bytes] = []  # every frame the client writes to its socket
    write = client.conn.write

    def record(buf: bytes) -> Any:
        sent.append(bytes(buf))
        return write(buf)

    client.conn.write = record
    try:
        _fly(client)
    finally:
        em.stop()  # closes the log (in the child for "process") before we count
    client.drain()
    client.close()
    received = [bytes(m.get_msgbuf()) for m in client.received if m.get_type() != "BAD_DATA"]

    topics, metadata = _read(path)
    assert set(topics) == set(CHANNELS)
    raw = topics["/mavlink/raw"]
    frames_in = [o for _, _, o in raw if o["direction"] == "in"]
    frames_out = [base64.b64decode(o["frame_b64"]) for _, _, o in raw if o["direction"] == "out"]
    assert [base64.b64decode(o["frame_b64"]) for o in frames_in] == sent  # in order
    assert len(sent) == 1 + 3 + 450 and all(o["sysid"] == 255 for o in frames_in)
    assert sum(o["type"] == "SET_ATTITUDE_TARGET" for o in frames_in) == 450
    assert collections.Counter(frames_out) == collections.Counter(received)
    assert [seq for _, seq, _ in raw] == list(range(len(raw)))

    truth = [o for _, _, o in topics["/truth/state"]]
    period_ns = round(1e9 / truth_hz)
    end_ns = 450 * PERIOD_US * 1000
    assert [o["t_ns"] for o in truth] == list(range(0, end_ns + 1, period_ns))
    assert [t for t, _, _ in topics["/truth/state"]] == [o["t_ns"] for o in truth]
    assert truth[0]["landed"] and not truth[0]["armed"]
    last = truth[-1]
    assert last["armed"] and last["mode"] == "Offboard" and not last["landed"]
    assert last["custom_mode"] == px4_mode(6)
    assert last["pos_ned_m"][2] < -0.05 and last["vel_ned_m_s"][2] < 0.0  # climbing, truly
    assert all(f > 0.0 for f in last["motor_thrust_n"])

    tf = [o for _, _, o in topics["/tf"]]
    assert {(o["parent_frame_id"], o["child_frame_id"]) for o in tf} == {
        ("map", "ned"),
        ("ned", "base_frd"),
    }
    poses = [o for _, _, o in topics["/vehicle/pose"]]
    assert len(poses) == len(truth) and poses[-1]["frame_id"] == "ned"
    assert poses[-1]["pose"]["position"]["z"] == last["pos_ned_m"][2]
    assert poses[-1]["pose"]["orientation"]["w"] == last["q_ned_frd"][0]

    assert {"vehicle", "personality", "command_line", "emulator", "sim_params", "noise"} <= set(
        metadata
    )
    assert "[vehicle]" in metadata["vehicle"]["toml"]
    assert metadata["personality"]["autopilot"] == "px4"
    assert float(metadata["sim_params"]["SIM_MASS_PCT"]) == 10.0
    assert json.loads(metadata["emulator"]["log_rate_hz"]) == truth_hz

    # The GCS's replay reads a vehicle-side log without crashing (it has no controller steps),
    # and what it would re-emit (--to) is the vehicle's own stream: the frames it sent.
    assert gcs_main(["replay", str(path), "--json"]) == 0
    from gcs.flightlog import read_log
    from gcs.flightlog.replay import vehicle_frames

    assert [frame for _, frame in vehicle_frames(read_log(path))] == frames_out


def test_sigkill_of_a_realtime_plant_loses_at_most_the_last_second(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    child = subprocess.Popen(
        [sys.executable, "-m", "sitl_plant.cli", "--listen", "udpin:127.0.0.1:0",
         "--log", str(path)],
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    client: PlantClient | None = None
    last_seen_us = 0
    try:
        assert child.stdout is not None
        line = child.stdout.readline()
        assert "listening on" in line, line
        client = PlantClient(line.split()[3])
        client.heartbeat()
        # Fly (on the ground) for about two wall seconds; remember the vehicle's latest time.
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            msg = client.recv("ODOMETRY", timeout_s=1.0)
            assert msg is not None
            last_seen_us = msg.time_usec
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if client is not None:
            client.close()
        if child.poll() is None:
            child.kill()
            child.wait()
        if child.stdout is not None:
            child.stdout.close()
    assert child.returncode == -signal.SIGKILL

    log = read_log(path)
    assert log.readable and not log.complete  # no summary: the writer never closed
    truth = [m for m in log.messages if m.topic == "/truth/state"]
    assert truth and [m.sequence for m in truth] == list(range(len(truth)))  # no gaps
    t_truth = [json.loads(m.data)["t_ns"] for m in truth]
    # The 50 Hz grid from the start: the vehicle clock, up for minutes (--uptime from the seed).
    assert t_truth[0] > 60e9
    assert t_truth == list(range(t_truth[0], t_truth[-1] + 1, 20_000_000))
    # Vehicle time runs at most at wall speed, so one wall second covers <= 1 s of it.
    assert last_seen_us * 1000 - t_truth[-1] <= 1_000_000_000
    odometry_out = [
        m.log_time_ns
        for m in log.messages
        if m.topic == "/mavlink/raw" and b'"type":"ODOMETRY"' in m.data
    ]
    assert odometry_out and last_seen_us * 1000 - odometry_out[-1] <= 1_000_000_000
    assert {"vehicle", "command_line", "sim_params"} <= set(log.metadata)
    assert "--log" in log.metadata["command_line"]["argv"]
