"""The delay predictor under model error (issue 14), lockstep, both personalities, smc2: the
paper mission from a hover (missions/paper_airborne.toml) on the flight digests' rough
emulator (+20 % mass and inertia, sensor noise, seed 0) with 0, 10 and 50 ms each way, and the
nominal 50 ms case of tests/integration/test_fault_matrix_delay.py (the embedded default
mission from the ground, hardened emulator). Each delayed case flies `off` (constant-velocity
extrapolation over the state's age, as before the predictor) and `predictor` (the default,
gcs/flight/predictor.py). Figures in docs/theory.md Part IV section 2 and docs/reliability.md;
the online model-error correction tried against them is commit 7cb1974 (reverted).

    python -m pytest -m long -n 0 -s tests/slow/test_predictor_model_error_long.py
    python tests/slow/test_predictor_model_error_long.py rough-50 px4 predictor   # one flight
"""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[2]
# 14 lockstep flights, two at a time: minutes
pytestmark = [pytest.mark.slow, pytest.mark.long, pytest.mark.timeout(900)]

ROUGH = {"perturb_mass_pct": 20.0, "perturb_inertia_pct": 20.0, "noise": True, "seed": 0}
AIRBORNE = str(REPO / "missions" / "paper_airborne.toml")
CASES: dict[str, tuple[dict[str, Any], int, str | None]] = {
    # name: (emulator options, delay ms each way, mission; None: the embedded default)
    "rough-0": (ROUGH, 0, AIRBORNE),
    "rough-10": (ROUGH, 10, AIRBORNE),
    "rough-50": (ROUGH, 50, AIRBORNE),
    "nominal-50": ({}, 50, None),
}
MODES = ("off", "predictor")
AUTOPILOTS = ("px4", "ardupilot")


def _use_mode(mode: str) -> None:
    """Select the predictor variant in this process (the flight core reads this module)."""
    from gcs.flight import control, predictor

    if mode == "off":
        predictor.predict = lambda _ps, st, t, _params: control.extrapolate(st, t)  # type: ignore[assignment]
    elif mode != "predictor":
        raise ValueError(f"mode {mode!r}: one of {MODES}")


def fly_one(case: str, autopilot: str, mode: str) -> dict[str, Any]:
    """One lockstep flight in this process (emulator in its own process); summary figures."""
    import tempfile

    from gcs.cli import main
    from sitl_plant.endpoint import Emulator, EmulatorConfig
    from sitl_plant.link_impairment import ImpairmentConfig

    _use_mode(mode)
    options, delay_ms, mission = CASES[case]
    link = ImpairmentConfig(delay_ns=delay_ms * 1_000_000)
    emulator = Emulator(EmulatorConfig(
        listen="udpin:127.0.0.1:0", autopilot=autopilot, lockstep=True, lockstep_rate_hz=100.0,
        uplink=link, downlink=link, **options,
    ))  # fmt: skip
    url = emulator.start_process()
    out = io.StringIO()
    with tempfile.TemporaryDirectory(prefix="predictor-model-error-") as tmp:
        argv = ["fly", *([mission] if mission else []), "--law", "smc2", "--rate", "100",
                "--yes", "--lockstep", "--json", "--connect-timeout", "5",
                "--connect", "udpout:127.0.0.1:" + url.rpartition(":")[2],
                "--log", str(Path(tmp) / "f.mcap")]  # fmt: skip
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
                code = main(argv)
        finally:
            emulator.stop()
    s = json.loads(out.getvalue().strip().splitlines()[-1])
    return {"case": case, "autopilot": autopilot, "mode": mode, "exit": code,
            "completed": s["completed"], "rms_cm": 100.0 * s["rms_pos_err_m"],
            "max_cm": 100.0 * s["max_pos_err_m"],
            "truth_rms_cm": 100.0 * s.get("rms_pos_err_truth_m", float("nan")),
            "latency_ms": s["latency_ms"]}  # fmt: skip


def fly_subprocess(case: str, autopilot: str, mode: str) -> dict[str, Any]:
    """`fly_one` in a fresh interpreter (the mode patches modules)."""
    done = subprocess.run([sys.executable, __file__, case, autopilot, mode], cwd=REPO,
                          capture_output=True, text=True, timeout=600, check=True)  # fmt: skip
    return dict(json.loads(done.stdout.strip().splitlines()[-1]))


def test_the_predictor_under_model_error_and_delay(capsys: pytest.CaptureFixture[str]) -> None:
    # no delay: the predictor's horizon is zero, "off" is the same flight
    keys = [(c, a, m) for c in CASES for a in AUTOPILOTS for m in MODES
            if not (c == "rough-0" and m == "off")]  # fmt: skip
    with ThreadPoolExecutor(max_workers=2) as pool:  # each flight is its own process
        rows = dict(zip(keys, pool.map(lambda k: fly_subprocess(*k), keys), strict=True))
    with capsys.disabled():
        print("\n| case | autopilot | off: RMS cm (completed) | predictor: RMS cm |")
        for c in CASES:
            for a in AUTOPILOTS:
                off = rows.get((c, a, "off"))
                on = rows[c, a, "predictor"]
                off_cell = "-" if off is None else f"{off['rms_cm']:.2f} ({off['completed']})"
                print(f"| {c} | {a} | {off_cell} | {on['rms_cm']:.2f} |")
    for a in AUTOPILOTS:
        for c in CASES:
            assert rows[c, a, "predictor"]["completed"], rows[c, a, "predictor"]
        nominal = rows["nominal-50", a, "predictor"]
        assert nominal["truth_rms_cm"] <= 1.0, nominal  # issue 14's 50 ms target
        # under +20 % mass the predictor costs nothing against no prediction at 10 ms
        assert rows["rough-10", a, "predictor"]["rms_cm"] <= rows["rough-10", a, "off"]["rms_cm"]


if __name__ == "__main__":
    print(json.dumps(fly_one(*sys.argv[1:4])))
