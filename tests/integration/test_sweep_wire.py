"""`gcs sweep --wire`: the same samples flown over real MAVLink (a lockstep `sitl-plant` and
`gcs fly --connect` per flight, on 127.0.0.1) agree with the in-process campaign within the
stated bound (docs/robustness.md, "wire vs in-process"): the true-position RMS error within
WIRE_ABS_M + WIRE_REL x the in-process figure, the same flights completed.

Why they are not equal: over the wire the flight is `gcs fly`'s (preflight, arming, the
emulated autopilot's spool-up, lift-off detection and land detector; the truth error counted
over the tracking phase only), the setpoints cross the emulated autopilot's attitude loop
and thrust curve, and the noise and turbulence are other draws of the same level."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.sweep.results import read_csv

pytestmark = [pytest.mark.integration, pytest.mark.timeout(900)]

WIRE_ABS_M = 0.003
WIRE_REL = 0.10
VARY = "mass=-30%..+30%,inertia=-30%..+30%,hover=nominal,noise=on,wind=0..3,delay_ms=0..20"
HOP_AND_LAND = """
[mission]
name = "hop-and-land"
vehicle = "ardrone"
origin = "takeoff"
takeoff_altitude_m = 0.0
yaw_policy = "fixed"
yaw_deg = 20.0

[trajectory]
type = "bezier"
duration_s = 2.5
order = 8
free_points_ned_m = [[0.2, -0.1, -0.9], [0.4, -0.3, -0.9], [0.6, -0.4, -0.9]]

[trajectory.start]
pos_ned_m = [0.0, 0.0, 0.0]
vel_ned_m_s = [0.0, 0.0, 0.0]
acc_ned_m_s2 = [0.0, 0.0, 0.0]

[trajectory.end]
pos_ned_m = [0.8, -0.5, 0.0]
vel_ned_m_s = [0.0, 0.0, 0.0]
acc_ned_m_s2 = [0.0, 0.0, 0.0]
"""


def _sweep(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs.cli", "sweep", *args],
                          capture_output=True, text=True, timeout=800)  # fmt: skip


def test_wire_flights_agree_with_in_process_within_the_bound(tmp_path: Path) -> None:
    mission = tmp_path / "hop.toml"
    mission.write_text(HOP_AND_LAND)
    common = [str(mission), "--laws", "smc2,smc4", "--n", "2", "--seed", "5", "--vary", VARY,
              "--no-progress", "--no-figures", "--json"]  # fmt: skip
    wire = _sweep(*common, "--wire", "--workers", "2", "--out", str(tmp_path / "wire"))
    assert wire.returncode == 0, wire.stderr
    assert json.loads(wire.stdout)["campaign"]["engine"] == "wire"
    here = _sweep(*common, "--workers", "1", "--worst", "0", "--out", str(tmp_path / "here"))
    assert here.returncode == 0, here.stderr
    rw = read_csv(tmp_path / "wire" / "results.csv")
    rh = read_csv(tmp_path / "here" / "results.csv")
    assert [(r["law"], r["sample"], r["seed"]) for r in rw] == [
        (r["law"], r["sample"], r["seed"]) for r in rh
    ]
    assert len(rw) == 4
    for w, h in zip(rw, rh, strict=True):
        assert w["mass"] == h["mass"] and w["wind"] == h["wind"]  # the same sample
        assert w["completed"] == h["completed"] == 1.0
        bound = WIRE_ABS_M + WIRE_REL * h["err_truth_rms_m"]
        gap = abs(w["err_truth_rms_m"] - h["err_truth_rms_m"])
        assert gap <= bound, (w["law"], w["sample"], w["err_truth_rms_m"], h["err_truth_rms_m"])
        # a column the fly summary does not have is NaN, never a made-up figure
        assert math.isnan(w["peak_tilt_deg"]) and math.isnan(w["clamped_steps"])
