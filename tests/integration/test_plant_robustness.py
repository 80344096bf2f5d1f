"""Hostile bytes never crash or stall the emulator; other transports and the CLI work."""

from __future__ import annotations

import random
import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import common as mav

from sitl_plant.endpoint import LENIENT_SETTINGS, Emulator, EmulatorConfig
from sitl_plant.testing import PlantClient

pytestmark = pytest.mark.integration


def _garbage(rng: random.Random, good: bytes) -> list[bytes]:
    """Random bytes, truncated frames, bad CRCs, wrong length fields, huge datagrams."""
    out = [bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300))) for _ in range(50)]
    for _ in range(50):
        frame = bytearray(good)
        kind = rng.randrange(4)
        if kind == 0:
            frame = frame[: rng.randint(1, len(frame) - 1)]
        elif kind == 1:
            frame[-1] ^= 0xFF  # CRC
        elif kind == 2:
            frame[1] = rng.randrange(256)  # payload length
        else:
            frame[rng.randrange(len(frame))] = rng.randrange(256)
        out.append(bytes(frame))
    out.append(b"\xfd" * 65000)
    out.append(b"\xfe\x00" * 1000)
    return out


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_fuzzed_input_then_a_normal_session(autopilot: str) -> None:
    em = Emulator(
        EmulatorConfig(
            listen="udpin:127.0.0.1:0", autopilot=autopilot, lockstep=True, **LENIENT_SETTINGS
        )
    )
    em.start()
    client = PlantClient(em.listen_url)
    try:
        packer = mav.MAVLink(None, srcSystem=255, srcComponent=190)
        good = mav.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(packer)
        rng = random.Random(1234)
        for chunk in _garbage(rng, good):
            client.conn.write(chunk)
        # Also a valid frame for a message id the dialect does not know.
        client.conn.write(bytes([0xFD, 1, 0, 0, 0, 255, 190, 0x12, 0x34, 0x56, 7, 0, 0]))
        client.heartbeat()
        assert client.recv("HEARTBEAT", 5.0) is not None
        # HIGHRES_IMU: both autopilots stream it (ArduPilot has no ODOMETRY).
        ack = client.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 105, 10_000)
        assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED
        client.attitude_target(thrust=0.2)
        assert client.wait_time(10_000, "HIGHRES_IMU") is not None
        assert em.stats.bad_packets > 0
        assert em.stats.handler_errors == 0
    finally:
        client.close()
        em.stop()


def test_tcpin_transport_serves_a_client() -> None:
    em = Emulator(EmulatorConfig(listen="tcpin:127.0.0.1:0", lockstep=True, **LENIENT_SETTINGS))
    em.start()
    client = PlantClient(em.listen_url)
    try:
        client.heartbeat()
        assert client.recv("HEARTBEAT", 5.0) is not None
        assert client.command(400, 1).result == mav.MAV_RESULT_ACCEPTED
    finally:
        client.close()
        em.stop()


def test_cli_prints_ready_line_and_rejects_bad_options() -> None:
    cmd = [sys.executable, "-m", "sitl_plant.cli", "--listen", "udpin:127.0.0.1:0", "--lockstep"]
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True) as proc:
        try:
            assert proc.stdout is not None
            line = proc.stdout.readline()
            assert line.startswith("sitl-plant: listening on udpin:127.0.0.1:")
            assert line.rstrip().endswith("(px4, lockstep)")
            port = int(line.split()[3].rsplit(":", 1)[1])
            client = PlantClient(f"udpin:127.0.0.1:{port}")
            client.heartbeat()
            assert client.recv("HEARTBEAT", 5.0).autopilot == mav.MAV_AUTOPILOT_PX4
            client.close()
        finally:
            proc.terminate()
            proc.wait(10)
    bad = subprocess.run(
        [sys.executable, "-m", "sitl_plant.cli", "--listen", "http://x", "--lockstep"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and "listen URL" in bad.stderr


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--perturb-mass", "nan"], "--perturb-mass nan: not finite"),
        (["--perturb-inertia=-inf"], "--perturb-inertia -inf: not finite"),
        (["--delay-ms", "inf"], "--delay-ms inf: not finite"),
        (["--cut", "nan:1"], "--cut 'nan:1': not finite"),
    ],
)
def test_cli_names_non_finite_options(
    argv: list[str], expected: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from sitl_plant.cli import main

    assert main(["--listen", "udpin:127.0.0.1:0", *argv]) == 2
    assert capsys.readouterr().err == f"sitl-plant: error: {expected}\n"
