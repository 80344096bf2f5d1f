"""Every law's step gives the same bits as the recorded reference (tests/data/law_golden.json).

The laws' per-step code is tuned for speed (fewer arrays and dataclass constructions); a lockstep
flight digest or `gcs replay --verify` must not move by a bit. Each scenario steps a law along
the paper mission (states off the reference by up to 0.5 m, tilted, spinning; a few steps far
enough off to trip the validation bounds) and hashes every float of every `LawStep`: setpoint,
raw setpoint, diagnostics, clamp report and next law state. Two digests per scenario: `all`
steps, and the steps `within_bounds` (no clamp reported), so a change confined to the bounds
(docs/theory.md Part III section 6) shows as exactly that.

History of the reference (`python tests/unit/test_law_golden.py --write`):
- recorded before the speed work, with the code of commit e7561b0;
- re-recorded for issue 12 item 7 (the attitude bounds rebuilt from the law's thrust vector,
  vertical priority, reference heading): only the steps that trip the tilt/thrust bounds
  changed (smc2 4, smc2_no_integral 4, smc2_tanh 187, pid 8, se3 4 steps; smc4 and ff none);
  the `within_bounds` digests are those of the code before that change, checked then;
- re-recorded when the rebuilt thrust was clamped to the minimum as well as the maximum (a
  rounding bit below min_thrust_n, found by the invalid-setpoint property test): only
  smc2_tanh's all-steps digest moved, every `within_bounds` digest is unchanged;
- smc2's anti-chattering scenarios added (recorded on main 583c463, before the smc2 step's
  speed work of issue 18), the other digests unchanged.
The scenarios fly the gains of tests/data/gains_e7561b0.toml (the defaults until the
equal-bandwidth rule), so a change of the bundled defaults does not move them.
Pure-Python float arithmetic is IEEE and the same everywhere, but sin/cos/atan2/asin come from
the C library, so the digests are checked exactly where they were recorded (same machine
architecture, C library and numpy); elsewhere the test is skipped with the reason.
"""

from __future__ import annotations

import hashlib
import json
import math
import platform
import sys
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs.laws import make_law
from gcs.mission import DEFAULT_MISSION, load_mission
from gcs.types import VehicleState

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "law_golden.json"
RATE_HZ = 250.0
STEPS = 400

GAINS = Path(__file__).resolve().parents[1] / "data" / "gains_e7561b0.toml"
NONE: dict[str, Any] = {}
SMC2_FILTER = {"smc2.xy.surface_filter_hz": 8.0, "smc2.z.surface_filter_hz": 3.0}
SCENARIOS: dict[str, tuple[str, dict[str, Any] | None, dict[str, Any]]] = {
    "smc2": ("smc2", None, NONE),
    "smc2_no_integral": (
        "smc2",
        {"smc2.integral": False, "smc2.xy.poles_rad_s": [1.5], "smc2.z.poles_rad_s": [2.0]},
        NONE,
    ),
    "smc2_tanh": ("smc2", {"smc2.switching": "tanh"}, NONE),
    # the anti-chattering options (issue 17) and the bundled defaults' gravity term
    "smc2_filter_refgravity": ("smc2", None, {**SMC2_FILTER, "smc2.gravity_term": "reference"}),
    "smc2_adaptive": ("smc2", None, {**SMC2_FILTER, "smc2.boundary": "adaptive"}),
    "smc2_adaptive_tanh": ("smc2", None, {"smc2.boundary": "adaptive", "smc2.switching": "tanh"}),
    "smc2_super_twisting": ("smc2", None, {"smc2.switching": "super_twisting"}),
    "smc4": ("smc4", None, NONE),
    "smc4_sgn": ("smc4", {"smc4.switching": "sgn"}, NONE),
    # gains/observer.toml's one key
    "smc4_observer": ("smc4", None, {"smc4.observer_time_constant_s": 0.05}),
    "pid": ("pid", None, NONE),
    "se3": ("se3", None, NONE),
    "ff": ("ff", None, NONE),
}


def platform_key() -> dict[str, str]:
    """What the C library's maths and numpy's conversions depend on."""
    libc, libc_version = platform.libc_ver()
    return {
        "machine": platform.machine(),
        "libc": f"{libc} {libc_version}",
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


def _bytes(value: Any) -> bytes:
    """Every float (and flag, and text) of a step's output, in a fixed order."""
    if value is None:
        return b"N"
    if isinstance(value, str):
        return value.encode()
    if isinstance(value, bool | np.bool_):
        return b"T" if value else b"F"
    if isinstance(value, np.ndarray):
        return np.ascontiguousarray(value, dtype=np.float64).tobytes()
    if isinstance(value, float | int | np.floating):
        return np.float64(value).tobytes()
    if is_dataclass(value):
        return b"|".join(_bytes(getattr(value, f.name)) for f in fields(value))
    raise TypeError(f"cannot hash {type(value).__name__}")


def states_along(traj: Any, rng: np.random.Generator) -> tuple[list[VehicleState], list[Any]]:
    """STEPS states at 250 Hz near the reference (some far off), and the references there."""
    ts = traj.t0_s + np.arange(STEPS) / RATE_HZ * (traj.duration_s + 1.0) / (STEPS / RATE_HZ)
    batch = traj.sample_many(ts)  # the Horner evaluation: IEEE arithmetic only, no BLAS
    states, refs = [], []
    for i, t in enumerate(ts.tolist()):
        ref = batch.at(i)
        far = i % 97 == 13  # now and then far enough off to trip a clamp
        dp = rng.normal(0.0, 3.0 if far else 0.05, 3)
        dv = rng.normal(0.0, 4.0 if far else 0.1, 3)
        axis = rng.normal(size=3)
        angle = rng.uniform(0.0, 1.4 if far else 0.3)
        q = np.concatenate(
            ([math.cos(angle / 2)], math.sin(angle / 2) * axis / np.linalg.norm(axis))
        )
        omega = rng.normal(0.0, 3.0 if far else 0.3, 3)
        states.append(VehicleState(t, ref.pos_ned_m + dp, ref.vel_ned_m_s + dv, q, omega))
        refs.append(ref)
    return states, refs


def law_stream_digests() -> dict[str, dict[str, str]]:
    """sha256 of every LawStep of every scenario, and of those within the bounds (see the
    module docstring)."""
    mission = load_mission(DEFAULT_MISSION)
    traj = mission.placed([0.3, -0.2, -1.0], 100.0)
    out: dict[str, dict[str, str]] = {}
    for name, (law_name, overrides, extra) in SCENARIOS.items():
        rng = np.random.default_rng(sum(name.encode()))
        states, refs = states_along(traj, rng)
        law = make_law(
            law_name, mission.vehicle_model, GAINS, overrides={**(overrides or {}), **extra}
        )
        h_all, h_within = hashlib.sha256(), hashlib.sha256()
        law_state = law.initial_state()
        for st, ref in zip(states, refs, strict=True):
            step = law.step(law_state, st, ref)
            data = _bytes(step)
            h_all.update(data)
            if not step.diagnostics.clamped:
                h_within.update(data)
            law_state = step.law_state
        out[name] = {"all": h_all.hexdigest(), "within_bounds": h_within.hexdigest()}
    return out


def test_every_law_step_is_bit_identical_to_the_reference() -> None:
    golden = json.loads(GOLDEN.read_text())
    if golden["platform"] != platform_key():
        pytest.skip(f"reference recorded on {golden['platform']}, this is {platform_key()}")
    got = law_stream_digests()
    assert set(got) == set(golden["digests"])
    for part in ("within_bounds", "all"):
        changed = [n for n, d in got.items() if d[part] != golden["digests"][n][part]]
        assert not changed, f"law outputs changed (not bit-identical), {part} steps: {changed}"


if __name__ == "__main__":  # python tests/unit/test_law_golden.py --write
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/unit/test_law_golden.py --write")
    doc = {"platform": platform_key(), "digests": law_stream_digests()}
    GOLDEN.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN}")
