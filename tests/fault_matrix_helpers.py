"""Whole-loop flights for the fault matrix (issue 14): a `sitl-plant` process and a `gcs fly`
process over loopback UDP, as a user runs them, a few at a time.

Not a test module (tests/ is on sys.path: see tests/conftest.py). Every flight is two real
processes: the vehicle (`sitl-plant --log`, so what the vehicle did is read back from its own
MCAP log on its own clock) and `gcs fly --connect ... --json --log`. Both are started at a raised
priority where the OS permits it (`os.nice(-10)`, as docs/reliability.md tells a laptop user): a
link-fault row must measure the link fault, not the neighbours' load on a shared machine (the
CPU-starvation rows start theirs at the default priority on purpose). The emulator flies the
lenient settings today's gcs needs (`LENIENT_SETTINGS`: clock at 0, no estimator warm-up, the
true hover thrust), as `gcs fly`'s embedded emulator does.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.flightlog import read_log

BIN = Path(sys.executable).parent
LENIENT_ARGS = ("--uptime", "0", "--ekf-warmup", "0", "--hover-param", "true")
RAISED_NICE = -10


def raise_priority() -> None:
    """preexec_fn: a raised priority where permitted (root / CAP_SYS_NICE), else unchanged."""
    with contextlib.suppress(PermissionError, OSError):
        os.nice(RAISED_NICE)


@contextlib.contextmanager
def raised_priority() -> Iterator[None]:
    """This thread's priority raised where permitted (root / CAP_SYS_NICE), restored after; the
    threads it starts meanwhile (the emulator's, the log writer's, MAVSDK's) inherit it (Linux
    nice values are per thread). An in-process real-time flight on a shared 2-vCPU machine
    otherwise stalls for most of a second at times, and the loop watchdog (0.5 s, wall clock)
    ends it before what the test is there for."""
    before = os.getpriority(os.PRIO_PROCESS, 0)
    with contextlib.suppress(PermissionError, OSError):
        os.setpriority(os.PRIO_PROCESS, 0, RAISED_NICE)
    try:
        yield
    finally:
        os.setpriority(os.PRIO_PROCESS, 0, before)


@dataclass
class FlightSpec:
    """One row of a matrix: the vehicle's options and the gcs's options."""

    name: str
    plant_args: Sequence[str] = ()
    gcs_args: Sequence[str] = ()
    lockstep: bool = False
    rate_hz: float = 100.0
    priority: bool = True  # raise both processes' priority where permitted


@dataclass
class FlightRun:
    """What one flight gave: the gcs's exit code, JSON summary and stderr, and the paths."""

    spec: FlightSpec
    code: int
    summary: dict[str, Any]
    stderr: str
    gcs_log: Path
    vehicle_log: Path
    wall_s: float
    plant_stderr: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def truth(self) -> list[dict[str, Any]]:
        """The vehicle's /truth/state samples (t_ns on the vehicle clock, mode, armed, ...)."""
        return [d for _, d in read_log(self.vehicle_log, topics={"/truth/state"})
                .iter_json("/truth/state")]  # fmt: skip

    def received_by_vehicle(self) -> list[tuple[int, int, bytes]]:
        """(vehicle t_ns, msgid, frame) of every frame the vehicle received (before uplink
        impairment: lost ones included)."""
        import base64

        log = read_log(self.vehicle_log, topics={"/mavlink/raw"})
        return [(t, d["msgid"], base64.b64decode(d["frame_b64"]))
                for t, d in log.iter_json("/mavlink/raw") if d["direction"] == "in"]  # fmt: skip

    def row(self) -> str:
        s = self.summary
        rms = s.get("rms_pos_err_m")
        mx = s.get("max_pos_err_m")
        rate = s.get("setpoint_rate_hz")
        reason = s.get("abort_reason") or s.get("error")
        what = "completed" if s.get("completed") else f"ABORT {reason}"
        return (f"{self.spec.name:32s} exit {self.code} {what:34s} "
                f"rms {_cm(rms)} max {_cm(mx)} rate {_num(rate)} Hz "
                f"latency {_num(s.get('latency_ms'))} ms lost {s.get('messages_lost')} "
                f"wall {self.wall_s:.0f} s")  # fmt: skip


def _cm(v: Any) -> str:
    return "   -   " if v is None else f"{v * 100:6.2f}cm"


def _num(v: Any) -> str:
    return "  -  " if v is None else f"{v:5.1f}"


class _Running:
    def __init__(self, spec: FlightSpec, workdir: Path) -> None:
        self.spec = spec
        safe = "".join(c if c.isalnum() else "_" for c in spec.name)
        self.vehicle_log = workdir / f"{safe}.vehicle.mcap"
        self.gcs_log = workdir / f"{safe}.gcs.mcap"
        pre = raise_priority if spec.priority else None
        clock = ["--lockstep", "--lockstep-rate", str(spec.rate_hz)] if spec.lockstep else []
        self.plant = subprocess.Popen(
            [str(BIN / "sitl-plant"), "--listen", "udpin:127.0.0.1:0", "--log",
             str(self.vehicle_log), *LENIENT_ARGS, *clock, *spec.plant_args],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=pre,
        )  # fmt: skip
        assert self.plant.stdout is not None
        ready = self.plant.stdout.readline()
        if "listening on" not in ready:
            self.plant.kill()
            raise AssertionError(f"{spec.name}: sitl-plant did not start: {ready!r}")
        port = ready.split("listening on ")[1].split()[0].rpartition(":")[2]
        argv = [
            str(BIN / "gcs"),
            "fly",
            "--connect",
            f"udpout:127.0.0.1:{port}",
            "--json",
            "--log",
            str(self.gcs_log),
            "--rate",
            str(spec.rate_hz),
            *spec.gcs_args,
        ]
        if spec.lockstep:
            argv.append("--lockstep")
        self.started = time.monotonic()
        self.gcs = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True, preexec_fn=pre)  # fmt: skip

    def finish(self, timeout_s: float) -> FlightRun:
        try:
            out, err = self.gcs.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.gcs.kill()
            out, err = self.gcs.communicate()
            err += f"\n(test: gcs fly killed after {timeout_s} s)"
        wall = time.monotonic() - self.started
        self.plant.send_signal(signal.SIGTERM)  # finishes the vehicle's log
        try:
            _, plant_err = self.plant.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            self.plant.kill()
            _, plant_err = self.plant.communicate()
        lines = out.strip().splitlines()
        summary = json.loads(lines[-1]) if lines else {}
        return FlightRun(self.spec, self.gcs.returncode, summary, err, self.gcs_log,
                         self.vehicle_log, wall, plant_err)  # fmt: skip


def fly_all(specs: Sequence[FlightSpec], workdir: Path, parallel: int = 4,
            timeout_s: float = 300.0, report: Callable[[str], None] | None = None,
            ) -> list[FlightRun]:  # fmt: skip
    """Fly `specs`, at most `parallel` at once (real-time flights mostly wait: a few at a time
    share two cores), in order; `report(row)` after each."""
    out: list[FlightRun] = []
    for i in range(0, len(specs), parallel):
        batch = [_Running(spec, workdir) for spec in specs[i : i + parallel]]
        for running in batch:
            run = running.finish(timeout_s)
            out.append(run)
            if report is not None:
                report(run.row())
    return out


def table(runs: Sequence[FlightRun]) -> str:
    return "\n".join(run.row() for run in runs)


# ---------------------------------------------------------------- packet loss rows
BURST_PACKETS = 10
RMS_BOUND_M = 0.02  # a clean flight is ~0.1-0.2 cm; the gcs aborts at 1 m


def loss_spec(direction: str, kind: str, loss: float, seed: int = 1) -> FlightSpec:
    option = f"--loss-{direction}" if kind == "iid" else f"--burst-loss-{direction}"
    value = f"{loss:g}" if kind == "iid" else f"{loss:g},{BURST_PACKETS}"
    return FlightSpec(
        f"loss {direction} {kind} {loss:.0%}", plant_args=[option, value, "--seed", str(seed)],
        lockstep=direction == "up",
    )  # fmt: skip


def applied_loss(run: FlightRun, direction: str) -> tuple[int, int, int]:
    """(lost, submitted, lost in bursts) of one direction, from the emulator's stop line."""
    found = re.search(rf"{direction}link lost (\d+) of (\d+) \((\d+) in bursts\)", run.plant_stderr)
    assert found is not None, run.plant_stderr
    lost, submitted, burst = (int(g) for g in found.groups())
    return lost, submitted, burst


def check_loss_row(run: FlightRun, direction: str, kind: str, loss: float) -> None:
    s = run.summary
    assert run.code == 0 and s.get("completed"), (run.row(), run.stderr[-800:])
    assert s["rms_pos_err_m"] <= RMS_BOUND_M, run.row()
    lost, submitted, burst = applied_loss(run, direction)
    assert submitted > 1000
    # the loss asked for was applied: within 4 standard deviations of a run of that length
    # (a burst row's count varies more: runs of mean length BURST_PACKETS)
    sigmas = 4.0 if kind == "iid" else 4.0 * BURST_PACKETS**0.5
    spread = (loss * (1 - loss) / submitted) ** 0.5 * sigmas
    assert abs(lost / submitted - loss) <= spread + 0.002, (lost, submitted)
    assert (burst == lost) if kind == "burst" else (burst == 0)
