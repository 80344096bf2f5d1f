"""`--backend mavsdk` on the hardened emulator (issue 12 item 6), in real time (MAVSDK runs on
the wall clock, so no lockstep here).

Real PX4 SIH: smc2 on the paper mission through MAVSDK aborted at 1 m (roll at the tilt clamp
while on the ground, yaw setpoint flipping +-180 deg) where the pymavlink backend completed.
The cause was the ground start, shared by both backends: the law flew the landed vehicle (the
reference lifting away during spool-up, a drifting estimate). The flight core's lift-off phase
(gcs/flight/ground.py: level on the reference heading, thrust ramp, release on an observed
lift-off) fixed it for both; the yaw at +-180 deg is a setpoint the autopilot takes either way
(the same attitude), not a divergence.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gcs.cli import main
from gcs.flightlog import read_log
from sitl_plant.endpoint import Emulator, EmulatorConfig

pytestmark = [pytest.mark.integration, pytest.mark.slow]

PAPER = str(Path(__file__).resolve().parents[2] / "missions" / "paper.toml")


def test_mavsdk_paper_mission_from_the_ground_on_hardened_px4(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    em = Emulator(EmulatorConfig(listen="udpin:127.0.0.1:0", autopilot="px4", estimator_error=True))
    url = em.start()
    try:
        log = tmp_path / "mavsdk.mcap"
        port = url.rpartition(":")[2]
        code = main(["fly", PAPER, "--backend", "mavsdk", "--json", "--log", str(log),
                     "--connect", f"udpout:127.0.0.1:{port}"])  # fmt: skip
        out = capsys.readouterr()
        s = json.loads(out.out.strip().splitlines()[-1])
        assert code == 0 and s["completed"], (s, out.err)
        assert s["rms_pos_err_m"] < 0.15
        assert em.sim.landed and not em.personality.armed
        assert read_log(log).complete
    finally:
        em.stop()
