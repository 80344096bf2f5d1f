"""The wire engine (`gcs sweep --wire`): each sample flown over real MAVLink on 127.0.0.1.

Per flight, a `sitl-plant --lockstep` process with the sample's truth model, environment and
link, and a `gcs fly --connect ... --lockstep --json` process against it, exactly as a user
would run them (the emulator's vehicle time advances only on setpoints, so a loaded machine
changes the wall time, not the flight). The row has the in-process engines' columns where the
fly summary has the figure (`WIRE_COLUMNS`) and NaN elsewhere.

How each `--vary` parameter maps (the rest have no sitl-plant counterpart and are refused by
`check_wire_space` with a one-line error naming the parameter):
- mass, inertia -> `--perturb-mass`, `--perturb-inertia` (percent; all inertia axes);
- wind, wind_dir, gust -> `--wind N,E,0,GUST` (the same mean and Gauss-Markov turbulence);
- noise -> `--noise` (0 or 1 only: the emulator's noise is on or off);
- delay_ms, jitter_ms -> half of each on `--delay-ms` / `--jitter-ms` (sitl-plant applies them
  each way, the in-process model is the whole measurement-to-actuation latency);
- loss -> `--loss-down` (telemetry only, as in-process; the uplink is lossless);
- hover -> `--hover-param configured|true`, and `gcs fly --no-hover-estimate` so the thrust
  map stays on that parameter as in-process;
- `--plant` -> `--model`; the mission's vehicle -> `--vehicle`.
The estimator is ready at once (`--ekf-warmup 0`); the vehicle clock starts at the emulator's
default uptime (seeded); the emulator's noise seed is the sample's seed (a different stream
from the in-process one: the two flights see different noise draws of the same level).

Why the two differ (docs/robustness.md, "wire vs in-process"): over the wire the flight is
`gcs fly`'s, preflight, arming and the autopilot's spool-up and land detector included, the
truth error counted over the tracking phase only; the setpoints cross the emulated autopilot
(its attitude controller and thrust curve) at the lockstep rate; the estimate is the
emulator's; noise and turbulence are other draws.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gcs.errors import UserError
from gcs.sweep.scenario import CampaignConfig, mission_of
from gcs.sweep.space import Sample, Space

WIRE_PARAMS: tuple[str, ...] = (
    "mass",
    "inertia",
    "wind",
    "wind_dir",
    "gust",
    "noise",
    "delay_ms",
    "jitter_ms",
    "loss",
    "hover",
)
"""The `--vary` parameters the wire engine flies."""

WIRE_COLUMNS: dict[str, str] = {
    "err_truth_rms_m": "rms_pos_err_truth_m",
    "err_truth_max_m": "max_pos_err_truth_m",
    "err_est_rms_m": "rms_pos_err_est_m",
    "thrust_tv_per_s": "thrust_tv_per_s",
    "attitude_tv_rad_per_s": "attitude_tv_rad_per_s",
    "high_freq_share": "high_freq_share",
}
"""Result column <- `gcs fly --json` summary key."""

FLY_TIMEOUT_S = 600.0
"""Wall-clock seconds one wire flight may take before it is stopped (a lockstep flight of the
paper mission took 20-30 s on the shared 2-core VM)."""


def check_wire_space(space: Space) -> None:
    """Refuse, naming it, any parameter the wire engine cannot fly."""
    for t in (*space.terms, *space.grid):
        if t.name not in WIRE_PARAMS:
            raise UserError(
                f"--wire: --vary {t.name} has no sitl-plant counterpart "
                f"(the wire flies {', '.join(WIRE_PARAMS)})"
            )
        if t.name == "noise" and not (t.fixed and t.lo in (0.0, 1.0)):
            raise UserError(
                f"--wire: --vary noise={t.lo}..{t.hi}: the emulator's noise is on or off "
                "(noise=on or noise=off)"
            )


def plant_argv(cfg: CampaignConfig, sample: Sample) -> list[str]:
    """The `sitl-plant` command line of `sample` (see the module docstring). Values that may
    be negative are attached with "=" (argparse would take "-1.5,0,0,0" for an option)."""
    s = sample
    mission = mission_of(cfg)
    argv = [sys.executable, "-m", "sitl_plant.cli", "--listen", "udpin:127.0.0.1:0",
            "--lockstep", "--lockstep-rate", repr(cfg.control_rate_hz),
            "--vehicle", mission.vehicle, "--model", cfg.plant, "--seed", str(s.seed),
            "--ekf-warmup", "0",
            f"--perturb-mass={100.0 * s.number('mass')!r}",
            f"--perturb-inertia={100.0 * s.number('inertia')!r}",
            "--hover-param", "true" if s.get("hover") == "true" else "configured"]  # fmt: skip
    speed, gust = s.number("wind"), s.number("gust")
    if speed != 0.0 or gust != 0.0:
        d = math.radians(s.number("wind_dir"))
        north, east = -speed * math.cos(d), -speed * math.sin(d)
        argv.append(f"--wind={north!r},{east!r},0,{gust!r}")
    if s.number("noise") != 0.0:
        argv.append("--noise")
    if s.number("delay_ms") != 0.0:
        argv += ["--delay-ms", repr(0.5 * s.number("delay_ms"))]
    if s.number("jitter_ms") != 0.0:
        argv += ["--jitter-ms", repr(0.5 * s.number("jitter_ms"))]
    if s.number("loss") != 0.0:
        argv += ["--loss-down", repr(s.number("loss")), "--loss-up", "0"]
    return argv


def fly_argv(cfg: CampaignConfig, law: str, url: str, log: Path) -> list[str]:
    """The `gcs fly` command line against the emulator at `url` (the emulator's udpin)."""
    port = url.rpartition(":")[2]
    argv = [sys.executable, "-m", "gcs.cli", "fly", str(cfg.mission_path),
            "--connect", f"udpout:127.0.0.1:{port}", "--lockstep", "--json", "--no-status",
            "--law", law, "--rate", repr(cfg.control_rate_hz), "--log", str(log),
            "--max-error", repr(cfg.fail_error_m), "--connect-timeout", "30",
            "--no-hover-estimate"]  # fmt: skip
    if cfg.gains_file is not None:
        argv += ["--gains", str(cfg.gains_file)]
    return argv


_LIVE: set[subprocess.Popen[str]] = set()
"""This process's emulator and fly processes still running (`kill_live`)."""


def kill_live() -> None:
    """SIGKILL every emulator and fly process this process started and has not reaped: a pool
    worker's SIGTERM handler calls it (`gcs.sweep.executors._worker_init`), so a stopped
    campaign leaves no process behind."""
    for proc in list(_LIVE):
        with contextlib.suppress(OSError):
            proc.kill()


def _spawn(argv: Sequence[str]) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        list(argv),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    _LIVE.add(proc)
    return proc


def _reap(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    _LIVE.discard(proc)


def _start_plant(argv: Sequence[str]) -> tuple[subprocess.Popen[str], str]:
    """Start the emulator, read its ready line; (process, bound udpin URL)."""
    proc = _spawn(argv)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if not line.startswith("sitl-plant: listening on "):
        _reap(proc)
        err = proc.stderr.read() if proc.stderr is not None else ""
        last = (line + err).strip().splitlines()[-1:] or ["no output"]
        raise UserError(f"--wire: sitl-plant did not start: {last[0]}")
    url = line[len("sitl-plant: listening on ") :].split(" ", 1)[0]
    return proc, url


def fly_wire(cfg: CampaignConfig, law: str, sample: Sample) -> dict[str, Any]:
    """One flight over the wire; the fly summary (`gcs fly --json`) with its exit code."""
    with tempfile.TemporaryDirectory(prefix="flatsmc-wire-") as tmp:
        plant, url = _start_plant(plant_argv(cfg, sample))
        fly = None
        try:
            fly = _spawn(fly_argv(cfg, law, url, Path(tmp) / "flight.mcap"))
            out, err = fly.communicate(timeout=FLY_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            raise UserError(
                f"--wire: gcs fly ({law}, sample {sample.index}) took over {FLY_TIMEOUT_S:g} s"
            ) from None
        except BaseException:
            kill_live()  # stopped (Ctrl-C, SIGTERM): a simulated vehicle needs no hand-over
            raise
        finally:
            if fly is not None:
                _reap(fly)
            _reap(plant)
    lines = out.strip().splitlines()
    if not lines:
        last = err.strip().splitlines()[-1:] or ["no output"]
        raise UserError(f"--wire: gcs fly printed no summary (exit {fly.returncode}): {last[0]}")
    summary: dict[str, Any] = json.loads(lines[-1])
    summary["exit_code"] = fly.returncode
    return summary


def wire_metrics(summary: dict[str, Any]) -> dict[str, float]:
    """The result columns a fly summary gives (NaN for the others)."""
    from gcs.sweep.metrics import metric_columns

    out = {c: math.nan for c in metric_columns()}
    for col, key in WIRE_COLUMNS.items():
        v = summary.get(key)
        if isinstance(v, int | float):
            out[col] = float(v)
    out["completed"] = 1.0 if summary.get("completed") else 0.0
    return out
