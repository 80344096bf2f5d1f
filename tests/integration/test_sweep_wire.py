"""`gcs sweep --wire`: the same samples flown over real MAVLink (a lockstep `sitl-plant` and
`gcs fly --connect` per flight, on 127.0.0.1) agree with the in-process campaign within the
stated bound (docs/robustness.md, "wire vs in-process"): the true-position RMS error within
WIRE_ABS_M + WIRE_REL x the in-process figure, the same flights completed.

Why they are not equal: over the wire the flight is `gcs fly`'s (preflight, arming, the
emulated autopilot's spool-up, lift-off detection and land detector; the truth error counted
over the tracking phase only), the setpoints cross the emulated autopilot's attitude loop
and thrust curve, and the noise and turbulence are other draws of the same level.
The bound holds on the paper mission; on short hops the wire's lift-off phase weighs more,
and with mean wind the two differ by more (docs/robustness.md, section 7)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.sweep.results import read_csv

# The paper mission: 4 samples x smc2/smc4/se3/pid measured within 1.7 mm (attitude laws) and
# 7.0 mm = 8 % (smc4) of each other (docs/robustness.md, section 3).

pytestmark = [pytest.mark.integration, pytest.mark.timeout(900)]

WIRE_ABS_M = 0.003
WIRE_REL = 0.10
VARY = "mass=-30%..+30%,inertia=-30%..+30%,hover=nominal,noise=on"


def _sweep(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs.cli", "sweep", *args],
                          capture_output=True, text=True, timeout=800)  # fmt: skip


def test_wire_flights_agree_with_in_process_within_the_bound(tmp_path: Path) -> None:
    """The paper mission (the campaign's), 2 samples x one law per setpoint representation."""
    common = ["--laws", "smc2,smc4", "--n", "2", "--seed", "7", "--vary", VARY,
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
        assert w["mass"] == h["mass"] and w["inertia"] == h["inertia"]  # the same sample
        assert w["completed"] == h["completed"] == 1.0
        bound = WIRE_ABS_M + WIRE_REL * h["err_truth_rms_m"]
        gap = abs(w["err_truth_rms_m"] - h["err_truth_rms_m"])
        assert gap <= bound, (w["law"], w["sample"], w["err_truth_rms_m"], h["err_truth_rms_m"])
        # a column the fly summary does not have is NaN, never a made-up figure
        assert math.isnan(w["peak_tilt_deg"]) and math.isnan(w["clamped_steps"])
