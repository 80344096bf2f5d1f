"""The emulator's ground truth in `gcs fly` (issue 10, gcs side): requested when the vehicle is
the emulator (AUTOPILOT_VERSION vendor 0xF1A7), logged on /vehicle/truth (+ a Foxglove pose),
reported apart from the estimate in the fly summary, and the same figures from the log in
`gcs replay`'s summary; with the setpoint smoothness (issue 17) and the hover estimate (issue 12
item 9) beside them."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from conftest import Flight

from gcs.cli import main
from gcs.flightlog import read_log

pytestmark = pytest.mark.integration

FIGURE8 = str(Path(__file__).resolve().parents[2] / "missions" / "figure8.toml")


@pytest.fixture
def flight() -> Iterator[Flight]:
    f = Flight(autopilot="px4", estimator_error=True, seed=3)
    yield f
    f.stop()


def test_truth_and_estimate_are_reported_apart_in_fly_and_replay(
    flight: Flight, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, s = flight.fly(tmp_path, capsys, FIGURE8)
    assert code == 0 and s is not None and s["completed"], flight.err
    # the estimate's figure keeps its name; the truth's is separate and really differs
    # (--estimator-error: the estimate is off by tens of cm, which the law does not see)
    assert s["rms_pos_err_est_m"] == pytest.approx(s["rms_pos_err_m"])
    assert s["truth_samples"] > 100
    assert math.isfinite(s["rms_pos_err_truth_m"]) and s["rms_pos_err_truth_m"] > 0.0
    assert s["max_pos_err_truth_m"] >= s["rms_pos_err_truth_m"]
    assert abs(s["rms_pos_err_truth_m"] - s["rms_pos_err_est_m"]) > 0.005
    for key in ("thrust_tv_per_s", "attitude_tv_rad_per_s", "high_freq_share"):
        assert math.isfinite(s[key]), key
    assert 0.2 < s["hover_thrust_norm_estimated"] < 0.8

    log = read_log(flight.log)
    truth = [m for _, m in log.iter_json("/vehicle/truth")]
    assert len(truth) == s["truth_samples"]
    errs = np.array([m["pos_err_m"] for m in truth if m["phase"] == "track"])
    assert float(np.sqrt(np.mean(errs**2))) == pytest.approx(s["rms_pos_err_truth_m"], rel=1e-6)

    assert main(["replay", str(flight.log), "--json"]) == 0
    r = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["summary"]
    assert r["rms_pos_err_truth_m"] == pytest.approx(s["rms_pos_err_truth_m"], rel=1e-6)
    assert r["max_pos_err_truth_m"] == pytest.approx(s["max_pos_err_truth_m"], rel=1e-6)
    assert r["rms_pos_err_est_m"] == pytest.approx(s["rms_pos_err_est_m"], rel=0.05)
    assert r["smoothness"]["thrust_tv_per_s"] == pytest.approx(s["thrust_tv_per_s"], rel=0.05)
