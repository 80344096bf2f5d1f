"""`gcs replay --to` re-emits the recorded vehicle stream with its original order and timing."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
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
sys.exit(replay.run(p.parse_args([sys.argv[1], "--to", sys.argv[2], "--json"])))
"""


def test_reemission_keeps_order_and_timing(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    with FlightLogWriter(path) as writer:
        write_synthetic_flight(writer, 1.5, 50.0)  # ~150 frames over 1.5 s, several per instant
    sent = vehicle_frames(read_log(path))
    # Datagrams are time-stamped by a plain socket as they arrive and decoded by pymavlink's
    # parser (a mavutil listener thread adds tens of ms of wake-up jitter of its own).
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    port = int(sock.getsockname()[1])
    sock.settimeout(10.0)
    arrivals: list[tuple[float, bytes]] = []

    def listen() -> None:
        try:
            while len(arrivals) < len(sent):
                data = sock.recv(65535)
                arrivals.append((time.perf_counter(), data))
        except TimeoutError:
            pass

    thread = threading.Thread(target=listen)
    thread.start()
    # the sender runs as its own process, as `gcs replay --to` does
    sender = subprocess.run(
        [sys.executable, "-c", SENDER, str(path), f"udpout:127.0.0.1:{port}"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert sender.returncode == 0, sender.stderr
    thread.join()
    sock.close()
    parser = mavutil.mavlink.MAVLink(None)
    got = []
    for t_rx, data in arrivals:
        msgs = parser.parse_buffer(data) or []
        assert len(msgs) == 1
        got.append((t_rx, msgs[0].get_msgId(), msgs[0].get_seq()))
    assert len(got) == len(sent)
    # order: the same (msgid, seq) sequence as logged
    assert [(g[1], g[2]) for g in got] == [(raw[7] | raw[8] << 8, raw[4]) for _t, raw in sent]
    # timing: each frame's receive time minus its log time is the same constant (the transport
    # latency, taken as the median): within 5 ms at speed 1 for 95 % of the frames, so that a
    # scheduler hiccup on a loaded CI machine does not fail the test; never off by 50 ms
    lag = sorted(g[0] - t * 1e-9 for g, (t, _raw) in zip(got, sent, strict=True))
    median = lag[len(lag) // 2]
    dev = sorted(abs(x - median) for x in lag)
    assert dev[int(0.95 * len(dev))] < 5e-3, f"p95 timing error {dev[int(0.95 * len(dev))]:.4f} s"
    assert dev[-1] < 50e-3, f"max timing error {dev[-1]:.4f} s"
