"""`gcs fly --backend mavsdk` against the emulator's PX4 personality (real time: it is MAVSDK)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gcs.cli import main
from gcs.flightlog import read_log
from sitl_plant.endpoint import Emulator, EmulatorConfig

pytestmark = [pytest.mark.integration, pytest.mark.slow]

HOP = """
[mission]
name = "hop"
vehicle = "ardrone"
origin = "takeoff"
takeoff_altitude_m = 0.0
yaw_policy = "fixed"
yaw_deg = 0.0

[trajectory]
type = "bezier"
duration_s = 4.0
order = 8
free_points_ned_m = [[0.2, -0.3, -1.0], [0.4, -0.6, -1.0], [0.6, -0.9, -1.0]]

[trajectory.start]
pos_ned_m = [0.0, 0.0, 0.0]
vel_ned_m_s = [0.0, 0.0, 0.0]
acc_ned_m_s2 = [0.0, 0.0, 0.0]

[trajectory.end]
pos_ned_m = [0.8, -1.2, 0.0]
vel_ned_m_s = [0.0, 0.0, 0.0]
acc_ned_m_s2 = [0.0, 0.0, 0.0]
"""


def test_mavsdk_backend_completes_against_px4(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mission = tmp_path / "hop.toml"
    mission.write_text(HOP)
    emulator = Emulator(EmulatorConfig(listen="udpin:127.0.0.1:0", autopilot="px4"))
    url = emulator.start()
    try:
        log = tmp_path / "mavsdk.mcap"
        code = main(["fly", str(mission), "--backend", "mavsdk", "--json", "--log", str(log),
                     "--connect", "udpout:127.0.0.1:" + url.rpartition(":")[2]])  # fmt: skip
        s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert code == 0 and s["completed"], s
        assert s["rms_pos_err_m"] < 0.1
        assert s["setpoint_rate_hz"] > 50
        assert not emulator.personality.armed and emulator.sim.landed
        r = read_log(log)
        assert r.readable and any(
            t.startswith("/mavlink/out/SET_ATTITUDE_TARGET") for t in r.topics()
        )
    finally:
        emulator.stop()
