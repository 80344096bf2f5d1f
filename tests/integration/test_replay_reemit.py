"""`gcs replay --to` re-emits the recorded vehicle stream over a real socket, in the original
order and byte for byte. The schedule's timing is tested with a fake clock
(tests/unit/test_reemit_schedule.py); the real timing error is the benchmark row
`logging.reemit_timing_error_ms`."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from pymavlink import mavutil

from gcs.flightlog import FlightLogWriter, read_log
from gcs.flightlog.replay import vehicle_frames
from gcs.flightlog.synthetic import write_synthetic_flight

pytestmark = pytest.mark.integration

SENDER = """
import argparse, sys
from gcs.commands import replay
p = argparse.ArgumentParser()
replay.add_arguments(p)
sys.exit(replay.run(p.parse_args([sys.argv[1], "--to", sys.argv[2], "--speed", "4", "--json"])))
"""


def test_reemission_keeps_order_and_bytes(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    with FlightLogWriter(path) as writer:
        write_synthetic_flight(writer, 1.0, 50.0)  # ~100 frames over 1 s, several per instant
    sent = vehicle_frames(read_log(path))
    listener = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255)
    port = int(listener.port.getsockname()[1])
    got: list[bytes] = []

    def listen() -> None:
        # bounded: stops after the expected count or 10 s without a frame
        while len(got) < len(sent):
            msg = listener.recv_match(blocking=True, timeout=10.0)
            if msg is None:
                return
            got.append(bytes(msg.get_msgbuf()))

    thread = threading.Thread(target=listen)
    thread.start()
    try:
        # the sender runs as its own process, as `gcs replay --to` does
        sender = subprocess.run(
            [sys.executable, "-c", SENDER, str(path), f"udpout:127.0.0.1:{port}"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        thread.join(timeout=30.0)
    finally:
        listener.close()
    assert sender.returncode == 0, sender.stderr
    assert json.loads(sender.stdout)["reemit"]["frames"] == len(sent)
    assert got == [raw for _t, raw in sent]
