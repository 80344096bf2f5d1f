"""`gcs replay` summary figures and `--verify` determinism checks on synthetic flights."""

from __future__ import annotations

import argparse
import io
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gcs.commands import replay
from gcs.flightlog import FlightLogWriter, read_log
from gcs.flightlog.records import step_to_json
from gcs.flightlog.summary import _loads, _step_fields, summarize
from gcs.flightlog.synthetic import (
    demo_law_factory,
    synthetic_steps,
    write_metadata,
    write_step,
    write_synthetic_flight,
)
from gcs.flightlog.verify import verify_log
from gcs.types import AttitudeThrustSetpoint


def _log(duration_s: float = 2.0, **kw: object) -> bytes:
    buf = io.BytesIO()
    writer = FlightLogWriter(buf)
    write_synthetic_flight(writer, duration_s, **kw)  # type: ignore[arg-type]
    writer.event(10**12 + 1_500_000_000, "error", "failsafe: offboard setpoints lost")
    writer.close()
    return buf.getvalue()


def test_summary_reports_phases_tracking_rate_and_link_loss() -> None:
    s = summarize(read_log(_log(drop_rx_every=50)))
    assert [p["phase"] for p in s["phases"]] == ["takeoff", "track", "land"]
    assert s["phases"][1]["start_s"] == pytest.approx(0.4) and s["phases"][1]["end_s"] == 1.6
    steps = list(synthetic_steps(2.0))
    err = np.array([r.record.state.pos_ned_m - r.record.reference.pos_ned_m for r in steps])
    norm = np.linalg.norm(err, axis=1)
    assert s["tracking"]["all"]["rms_m"] == pytest.approx(float(np.sqrt(np.mean(norm**2))))
    assert s["tracking"]["all"]["max_m"] == pytest.approx(float(norm.max()))
    assert s["tracking"]["track"]["steps"] == 300
    assert s["setpoints"]["rate_hz"] == pytest.approx(250.0)
    assert s["setpoints"]["source"] == "mavlink out"
    rx = sum(1 for st in steps for f in st.frames if f[0] == "in")
    assert s["link"]["rx_frames"] == rx
    assert s["link"]["rx_lost_frames"] == (rx + s["link"]["rx_lost_frames"]) // 50
    assert [f["text"] for f in s["failsafes"]] == ["failsafe: offboard setpoints lost"]
    assert s["warnings"][0]["level"] == "error"


def test_summary_fast_path_agrees_with_full_json() -> None:
    for step in synthetic_steps(0.05):
        data = json.dumps(step_to_json(step.record), separators=(",", ":")).encode()
        fast = _step_fields(data)
        d = _loads(data)
        assert fast == (
            d["law"],
            d["phase"],
            d["deadline_lateness_s"],
            d["compute_time_s"],
            d["state"]["pos_ned_m"],
            d["reference"]["pos_ned_m"],
            d["diagnostics"]["clamped"],
        )
    odd = {**_loads(data), "phase": 'quoted "phase"'}  # regex misses: JSON fallback
    got = _step_fields(json.dumps(odd).encode())
    assert got is not None and got[1] == 'quoted "phase"'


def _args(log: Path, *extra: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    replay.add_arguments(p)
    return p.parse_args([str(log), *extra])


def test_replay_json_is_one_object_and_plot_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "f.mcap"
    path.write_bytes(_log(1.0))
    png = tmp_path / "f.png"
    assert replay.run(_args(path, "--json", "--plot", str(png))) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["summary"]["control_loop"]["steps"] == 250 and out["plot"] == str(png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_verify_passes_on_a_fresh_log() -> None:
    res = verify_log(read_log(_log(1.0)), demo_law_factory)
    assert res.ok and res.steps_checked == 250


def _altered_log(at: int) -> bytes:
    buf = io.BytesIO()
    with FlightLogWriter(buf) as writer:
        write_metadata(writer)
        for k, step in enumerate(synthetic_steps(1.0)):
            if k == at:
                sp = step.record.setpoint
                assert isinstance(sp, AttitudeThrustSetpoint)
                bumped = replace(sp, thrust_n=math.nextafter(sp.thrust_n, math.inf))  # 1 ulp
                step = replace(step, record=replace(step.record, setpoint=bumped))
            write_step(writer, step)
    return buf.getvalue()


def test_verify_reports_the_first_altered_setpoint() -> None:
    res = verify_log(read_log(_altered_log(at=123)), demo_law_factory)
    assert not res.ok
    assert res.divergence is not None
    assert res.divergence["step"] == 123 and res.divergence["field"] == "setpoint.thrust_n"
    assert res.divergence["logged"] == math.nextafter(res.divergence["recomputed"], math.inf)


def _real_law_log(tmp_path: Path, alter_at: int | None) -> Path:
    laws = pytest.importorskip("gcs.laws")
    make_law = getattr(laws, "make_law", None)
    if make_law is None:
        pytest.skip("gcs.laws.make_law is not there yet")
    from flightdefs.paths import BUNDLED_VEHICLES_DIR
    from gcs.vehicle_model import load_controller_model

    vehicle_toml = BUNDLED_VEHICLES_DIR / "ardrone.toml"
    law = make_law("smc2", load_controller_model(vehicle_toml), None)
    path = tmp_path / "smc2.mcap"
    with FlightLogWriter(path) as writer:
        writer.metadata("vehicle", {"path": str(vehicle_toml), "toml": vehicle_toml.read_text()})
        for k, step in enumerate(synthetic_steps(0.5, law=law)):
            if k == alter_at:
                sp = step.record.setpoint
                bumped = replace(sp, thrust_n=sp.thrust_n * (1 + 1e-12))
                step = replace(step, record=replace(step.record, setpoint=bumped))
            write_step(writer, step)
    return path


def test_cli_verify_with_a_real_law_exit_codes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "a").mkdir()
    good = _real_law_log(tmp_path / "a", None)
    assert replay.run(_args(good, "--verify")) == 0
    assert "verify   OK" in capsys.readouterr().out
    bad = _real_law_log(tmp_path, alter_at=40)
    assert replay.run(_args(bad, "--verify", "--json")) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["verify"]["divergence"]["step"] == 40
