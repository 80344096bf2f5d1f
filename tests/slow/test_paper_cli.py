"""`gcs paper` through the command line (issue 3): the JSON table and the figures.

`--quick --json` is the smoke run (smc4 and smc2, nominal and +-20 %, plus smc4 with sgn
switching); `--out DIR --json` is the full sweep (every law), the one that writes the figures.
The runs go to a process pool; a serial run (`--jobs 1`) must give the same results to the bit.
About 4 s, 3 s and 10 s of CPU.
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs.cli import main
from gcs.commands.paper import Case, sweep

pytestmark = pytest.mark.slow

PERTURBATIONS = {0.0, 0.2, -0.2}
ALL_LAWS = ("smc4", "smc2", "ff", "pid", "se3")
METRIC_KEYS = (
    "rms_pos_err_m",
    "max_pos_err_m",
    "final_pos_err_m",
    "chattering",
    "effort",
    "rms_pos_err_est_m",
    "rms_pos_err_truth_m",
    "max_pos_err_truth_m",
    "final_pos_err_truth_m",
    "thrust_tv_per_s",
    "high_freq_share",
)
FIGURES = ("fig3_position.png", "fig4_attitude.png", "fig5_path3d.png", "fig6_inputs_surfaces.png")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def expected_cases(laws: tuple[str, ...]) -> set[tuple[str, str, float]]:
    """Every law nominal and +-20 %, and smc4 with sgn switching (the chattering baseline)."""
    rows = {(law, "default", p) for law in laws for p in PERTURBATIONS}
    return rows | {("smc4", "sgn", p) for p in PERTURBATIONS}


def paper(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[dict[str, Any], str]:
    code = main(["paper", *argv])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out), err  # stdout is exactly one JSON object (progress on stderr)


def check_rows(doc: dict[str, Any], laws: tuple[str, ...]) -> None:
    rows = doc["cases"]
    got = [(r["law"], r["variant"], r["perturbation"]) for r in rows]
    assert len(got) == len(set(got))  # no case twice
    assert set(got) == expected_cases(laws)
    for r in rows:
        for key in METRIC_KEYS:
            v = r[key]
            assert isinstance(v, float) and math.isfinite(v) and v >= 0.0, (r["law"], key, v)
        assert (
            r["final_pos_err_m"] <= r["max_pos_err_m"] and r["rms_pos_err_m"] <= r["max_pos_err_m"]
        )
        assert r["effort"] > 0.0  # it flew: the thrust carried the weight
        # gcs.smoothness: the attitude figure is the attitude laws' (smc4 commands torques)
        att = r["attitude_tv_rad_per_s"]
        assert math.isnan(att) if r["law"] == "smc4" else (math.isfinite(att) and att >= 0.0)
        assert r["model"] == doc["model"] == "paper"
        # the historical figure is the estimate's; the emulator adds no noise here, so the
        # error against the truth is the same number
        assert r["rms_pos_err_m"] == r["rms_pos_err_est_m"] == r["rms_pos_err_truth_m"]


def test_quick_json_has_every_case_and_metric(capsys: pytest.CaptureFixture[str]) -> None:
    doc, err = paper(capsys, "--quick", "--json")
    check_rows(doc, ("smc4", "smc2"))
    assert doc["figures"] == []  # --quick draws nothing
    n = len(expected_cases(("smc4", "smc2")))
    assert sum(1 for line in err.splitlines() if line.startswith("[")) == n  # progress shown


def test_pool_results_are_the_serial_results_to_the_bit() -> None:
    todo = [Case("smc4", "default", 0.0), Case("smc2", "default", 0.2), Case("smc4", "sgn", -0.2)]
    rows_1, serial, _ = sweep("paper", None, todo, progress=False, jobs=1)
    rows_2, pooled, _ = sweep("paper", None, todo, progress=False, jobs=2)
    assert rows_1 == rows_2
    for case in todo:
        a, b = serial[case], pooled[case]
        for name, value in vars(a).items():
            if isinstance(value, np.ndarray):
                assert value.tobytes() == getattr(b, name).tobytes(), (case, name)
            else:
                assert value == getattr(b, name), (case, name)


def test_noise_and_variants_give_the_smoothness_of_issue_17(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """With sensor noise the default smc2 (low-pass on the sliding variable) moves its thrust
    setpoint less than the same gains without the filter, and its attitude setpoint too; the
    rows of `--variant no_filter` are smc2's, the noisy estimate is not the truth."""
    doc, _ = paper(capsys, "--quick", "--json", "--noise", "--variant", "no_filter")
    assert doc["noise"] is True
    rows = {(r["law"], r["variant"], r["perturbation"]): r for r in doc["cases"]}
    assert {k for k in rows if k[1] == "no_filter"} == {
        ("smc2", "no_filter", p) for p in (0.0, 0.2, -0.2)
    }
    for p in PERTURBATIONS:
        smooth, raw = rows[("smc2", "default", p)], rows[("smc2", "no_filter", p)]
        assert smooth["thrust_tv_per_s"] < 0.7 * raw["thrust_tv_per_s"], p
        assert smooth["attitude_tv_rad_per_s"] < raw["attitude_tv_rad_per_s"], p
        assert smooth["high_freq_share"] < raw["high_freq_share"], p
        assert smooth["rms_pos_err_est_m"] != smooth["rms_pos_err_truth_m"]


def test_jobs_must_be_positive(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["paper", "--quick", "--jobs", "0"]) != 0
    assert "--jobs 0: must be >= 1" in capsys.readouterr().err


def png_size(data: bytes) -> tuple[int, int]:
    """(width, height) from a PNG's IHDR chunk (which must come first)."""
    assert data[:8] == PNG_SIGNATURE
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    width, height = struct.unpack(">II", data[16:24])
    return int(width), int(height)


def test_full_sweep_writes_figures_3_to_6(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out_dir = tmp_path / "paper_out"  # does not exist yet: gcs paper creates it
    doc, _ = paper(capsys, "--out", str(out_dir), "--json")
    check_rows(doc, ALL_LAWS)
    listed = {Path(p).name for p in doc["figures"]}
    assert set(FIGURES) <= listed
    assert {p.name for p in out_dir.iterdir()} == listed  # every file written is reported
    import matplotlib.image

    for name in FIGURES:
        data = (out_dir / name).read_bytes()
        width, height = png_size(data)
        assert width >= 600 and height >= 400, (name, width, height)
        assert len(data) > 20_000, (name, len(data))  # curves, axes and text, not a blank page
        pixels = matplotlib.image.imread(out_dir / name)  # decodes: not truncated
        assert pixels.shape[:2] == (height, width)
        assert float(pixels[..., :3].std()) > 0.02, name


def test_an_error_in_a_worker_is_one_line_and_stops_the_sweep(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    gains = tmp_path / "bad.toml"
    gains.write_text('[smc2]\nswitching = "nope"\n')  # only smc2's runs fail, in the workers
    assert main(["paper", "--quick", "--json", "--jobs", "2", "--gains", str(gains)]) == 2
    out, err = capsys.readouterr()
    assert out == ""  # no partial table or JSON
    assert err.strip().splitlines()[-1] == (
        f"gcs paper: error: {gains}: smc2.switching = 'nope': "
        "expected one of sgn, boundary, tanh, super_twisting"
    )
