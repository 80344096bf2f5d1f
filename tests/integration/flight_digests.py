"""Flight digests: lockstep flights reduced to sha256 digests, recorded once and compared later.

The behaviour check of the flight-core redesign (issue 11): record on the last commit before a
refactor, then the refactored code must fly the same flights to the same digests. A digest
covers, per flight:

- `steps`: every record of the MCAP `/controller/step` channel with its log time, every float
  exactly (repr precision), except `compute_time_s` (wall-clock CPU time);
- `summary`: the `gcs fly --json` summary without its wall-clock figures (see WALL_FIELDS and
  the phases' `t_wall_s`) and without the log path;
- `mavlink_out`: every message the ground station sent (`/mavlink/out/*`, decoded, with its
  log time, in order), except SYSTEM_TIME's `time_unix_usec` (the wall clock) — this pins the
  order of sends the lockstep timeline depends on.

`steps` is also stored per block of STEP_BLOCK records, so a mismatch says where the flights
part. The JSON holds the flight specs themselves (EmulatorConfig keyword arguments + the
`gcs fly` argv), so extra emulator options can be pinned by editing a spec and re-recording;
`--record` keeps the specs of an existing file (`--default-specs` starts from DEFAULT_SPECS).

    python tests/integration/flight_digests.py --record          # fly, write the JSON
    python tests/integration/flight_digests.py --record --twice  # ... twice, must agree
    python tests/integration/flight_digests.py --check           # fly, compare (exit 1)
    python tests/integration/flight_digests.py --check --only 'figure8-*'

The flights are deterministic: the emulator runs in lockstep in its own process, seeded
(EmulatorConfig.seed), and every stamp in the digested records is on the lockstep clock.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import fnmatch
import hashlib
import io
import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
DIGESTS_FILE = REPO / "tests" / "data" / "flight_digests.json"
STEP_BLOCK = 200
FORMAT = 1

# summary fields measured on the wall clock (or naming a file): not part of the behaviour.
# `messages_in` too: a lockstep emulator sends a keep-alive HEARTBEAT after 1 s of wall-clock
# silence (sitl_plant.endpoint), so a ground station stalled by the machine's load receives
# one more message without flying any differently (the sent messages are all digested).
WALL_FIELDS = frozenset(
    {
        "wall_setpoint_rate_hz",
        "compute_time_p99_ms",
        "wall_time_s",
        "wall_send_jitter_p99_ms",
        "log",
        "messages_in",
    }
)
STEP_WALL_FIELDS = frozenset({"compute_time_s"})
MAVLINK_OUT_WALL_FIELDS = {"SYSTEM_TIME": frozenset({"time_unix_usec"})}

_DELAY_10MS = {"delay_ns": 10_000_000}
# The flights fly the hardened emulator's defaults (vehicle clock at an uptime drawn from the
# seed, estimator warm-up, hover parameter configured, ArduCopter's arming delay): the flight
# core copes with them since issue 12 (the digests recorded before it pinned the lenient
# settings, sitl_plant.endpoint.LENIENT_SETTINGS, as the old core needed).
_ROUGH = {
    "perturb_mass_pct": 20.0,
    "perturb_inertia_pct": 20.0,
    "noise": True,
    "uplink": _DELAY_10MS,
    "downlink": _DELAY_10MS,
    "seed": 0,
}


def _default_specs() -> list[dict[str, Any]]:
    """figure8 and the airborne paper mission; smc2, smc4, se3; PX4 and ArduPilot; the
    `--perturb 20 --noise --delay-ms 10` emulator (mass/inertia +20 %, noise, 10 ms each way)."""
    specs = []
    for mission in ("figure8", "paper_airborne"):
        for law in ("smc2", "smc4", "se3"):
            for autopilot in ("px4", "ardupilot"):
                specs.append(
                    {
                        "name": f"{mission}-{law}-{autopilot}",
                        "emulator": {
                            "autopilot": autopilot,
                            "lockstep": True,
                            "lockstep_rate_hz": 100.0,
                            **_ROUGH,
                        },
                        "argv": [
                            "fly",
                            f"missions/{mission}.toml",
                            "--law",
                            law,
                            "--rate",
                            "100",
                            "--yes",
                            "--lockstep",
                            "--json",
                            "--connect-timeout",
                            "5",
                        ],
                    }
                )
    return specs


DEFAULT_SPECS = _default_specs()


# ----------------------------------------------------------------------------- canonical forms
def _canonical(obj: Any) -> bytes:
    """One line of JSON with sorted keys; floats at repr precision (round-trip exact)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True).encode()


def _sha(lines: Iterable[bytes]) -> str:
    h = hashlib.sha256()
    for line in lines:
        h.update(line)
        h.update(b"\n")
    return h.hexdigest()


def step_lines(log_path: Path) -> list[bytes]:
    """The `/controller/step` records (log time + record, minus wall fields), canonical."""
    from gcs.flightlog import read_log

    out = []
    for t_ns, rec in read_log(log_path).iter_json("/controller/step"):
        kept = {k: v for k, v in rec.items() if k not in STEP_WALL_FIELDS}
        out.append(_canonical([t_ns, kept]))
    return out


def mavlink_out_lines(log_path: Path) -> list[bytes]:
    """Every decoded outgoing MAVLink message in send order (the log's file order is the
    order the loop wrote them): log time, name, fields minus the wall-clock ones."""
    from gcs.flightlog import read_log

    out = []
    for m in read_log(log_path).iter_prefix("/mavlink/out/"):
        name = m.topic.rsplit("/", 1)[1]
        drop = MAVLINK_OUT_WALL_FIELDS.get(name, frozenset())
        fields = {k: v for k, v in json.loads(m.data).items() if k not in drop}
        out.append(_canonical([m.log_time_ns, name, fields]))
    return out


def summary_fields(summary: dict[str, Any]) -> dict[str, Any]:
    """The deterministic part of a `gcs fly --json` summary."""
    kept = {k: v for k, v in summary.items() if k not in WALL_FIELDS}
    kept["phases"] = [{k: v for k, v in p.items() if k != "t_wall_s"} for p in summary["phases"]]
    return kept


def digests_of(log_path: Path, summary: dict[str, Any]) -> dict[str, Any]:
    steps = step_lines(log_path)
    blocks = [_sha(steps[i : i + STEP_BLOCK]) for i in range(0, len(steps), STEP_BLOCK)]
    return {
        "steps": _sha(steps),
        "n_steps": len(steps),
        "step_blocks": blocks,
        "summary": _sha([_canonical(summary_fields(summary))]),
        "mavlink_out": _sha(mavlink_out_lines(log_path)),
    }


# ----------------------------------------------------------------------------- flying
def emulator_config(kwargs: dict[str, Any]) -> Any:
    """An EmulatorConfig from JSON keyword arguments: nested dicts become the field's dataclass
    (ImpairmentConfig, ...), lists become tuples (recursively)."""
    import typing

    from sitl_plant.endpoint import EmulatorConfig

    hints = typing.get_type_hints(EmulatorConfig)  # resolved in its own module's namespace
    built: dict[str, Any] = {}
    for key, value in kwargs.items():
        if key not in hints:
            raise ValueError(f"emulator option {key!r}: not an EmulatorConfig field")
        hint = hints[key]
        if isinstance(value, dict) and dataclasses.is_dataclass(hint):
            built[key] = hint(**{k: _tuples(v) for k, v in value.items()})
        else:
            built[key] = _tuples(value)
    return EmulatorConfig(listen="udpin:127.0.0.1:0", **built)


def _tuples(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value


def fly(spec: dict[str, Any], workdir: Path) -> tuple[int, dict[str, Any], Path]:
    """Fly one spec in this process against its emulator (own process); (exit, summary, log)."""
    from gcs.cli import main
    from sitl_plant.endpoint import Emulator

    emulator = Emulator(emulator_config(spec["emulator"]))
    url = emulator.start_process()
    log = workdir / f"{spec['name']}.mcap"
    argv = [_repo_path(a) for a in spec["argv"]]
    argv += ["--connect", "udpout:127.0.0.1:" + url.rpartition(":")[2], "--log", str(log)]
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(argv)
    finally:
        emulator.stop()
    lines = out.getvalue().strip().splitlines()
    if not lines:
        raise RuntimeError(f"{spec['name']}: no summary (exit {code}): {err.getvalue().strip()}")
    return code, json.loads(lines[-1]), log


def _repo_path(arg: str) -> str:
    """Mission paths in specs are relative to the repository root."""
    if arg.endswith(".toml") and not Path(arg).is_absolute():
        return str(REPO / arg)
    return arg


def record_one(spec: dict[str, Any]) -> dict[str, Any]:
    """Fly a spec; its digests plus a few readable figures (for a mismatch report)."""
    with tempfile.TemporaryDirectory(prefix="flight-digest-") as tmp:
        code, summary, log = fly(spec, Path(tmp))
        digests = digests_of(log, summary)
    digests["exit_code"] = code
    digests["readable"] = {
        "completed": summary["completed"],
        "abort_reason": summary["abort_reason"],
        "phases": [p["phase"] for p in summary["phases"]],
        "rms_pos_err_m": summary["rms_pos_err_m"],
        "track_steps": summary["track_steps"],
        "messages_in": summary["messages_in"],
        "messages_out": summary["messages_out"],
        "lockstep_waits_missed": summary.get("lockstep_waits_missed"),
    }
    return digests


def compare(expected: dict[str, Any], got: dict[str, Any]) -> list[str]:
    """What differs between two digest sets ([] when equal), naming the first step block."""
    problems = []
    for key in ("exit_code", "n_steps", "steps", "summary", "mavlink_out"):
        if expected.get(key) != got.get(key):
            problems.append(f"{key}: recorded {expected.get(key)!r}, now {got.get(key)!r}")
    eb, gb = expected.get("step_blocks", []), got.get("step_blocks", [])
    for i, (a, b) in enumerate(zip(eb, gb, strict=False)):
        if a != b:
            problems.append(f"steps first differ in records {i * STEP_BLOCK}..")
            break
    missed = (got.get("readable") or {}).get("lockstep_waits_missed") or 0
    if problems and missed:
        problems.append(
            f"the host stalled this flight ({missed} lockstep periods unanswered for seconds):"
            " it flew differently for that reason; re-run it on a less loaded machine"
        )
    if problems and expected.get("readable") != got.get("readable"):
        # (messages_in is only readable: it may differ by a keep-alive, see WALL_FIELDS)
        problems.append(f"recorded {expected.get('readable')}, now {got.get('readable')}")
    return problems


# ----------------------------------------------------------------------------- the file
def load(path: Path = DIGESTS_FILE) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(path.read_text())
    return data


def selected(specs: list[dict[str, Any]], only: str | None) -> Iterator[dict[str, Any]]:
    for spec in specs:
        if only is None or fnmatch.fnmatch(spec["name"], only):
            yield spec


def _commit() -> dict[str, Any]:
    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=REPO, capture_output=True, text=True, check=True
        ).stdout.strip()

    return {
        "commit": git("rev-parse", "HEAD"),
        "subject": git("log", "-1", "--format=%s"),
        "dirty_files": [
            line.split(maxsplit=1)[1] for line in git("status", "--porcelain").splitlines()
        ],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--record", action="store_true", help="fly every spec, write the file")
    mode.add_argument("--check", action="store_true", help="fly every spec, compare")
    p.add_argument("--file", type=Path, default=DIGESTS_FILE)
    p.add_argument("--only", metavar="GLOB", help="only specs whose name matches")
    p.add_argument(
        "--twice",
        action="store_true",
        help="--record: fly each spec twice, "
        "refuse to write unless both agree (the determinism check)",
    )
    p.add_argument(
        "--default-specs",
        action="store_true",
        help="--record: start from DEFAULT_SPECS, not the file's specs",
    )
    args = p.parse_args(argv)
    if args.check:
        data = load(args.file)
        failed = 0
        for spec in selected(data["flights"], args.only):
            t0 = time.monotonic()
            problems = compare(spec["digests"], record_one(spec))
            status = "ok" if not problems else "DIFFERS"
            print(f"{spec['name']:<28} {status} ({time.monotonic() - t0:.1f} s)", flush=True)
            for line in problems:
                print(f"    {line}", flush=True)
            failed += bool(problems)
        return 1 if failed else 0
    recorded_on = _commit()  # what the flights below run (taken before they start)
    existing = load(args.file) if args.file.exists() and not args.default_specs else None
    specs = existing["flights"] if existing is not None else DEFAULT_SPECS
    flights = []
    for spec in specs:
        spec = {k: v for k, v in spec.items() if k != "digests"}
        if args.only is not None and not fnmatch.fnmatch(spec["name"], args.only):
            continue
        t0 = time.monotonic()
        digests = record_one(spec)
        if args.twice:
            again = record_one(spec)
            problems = compare(digests, again)
            if problems:
                print(f"{spec['name']}: not deterministic: {problems}", file=sys.stderr)
                return 1
        print(
            f"{spec['name']:<28} {digests['readable']} ({time.monotonic() - t0:.1f} s)", flush=True
        )
        flights.append({**spec, "digests": digests})
    out = {"format": FORMAT, "recorded_on": recorded_on, "flights": flights}
    args.file.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.file}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    sys.exit(main())
