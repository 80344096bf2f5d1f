"""What a flight measured, and the summary `gcs fly` prints (and `--json` dumps)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gcs.flight.checks import REFUSALS, percentile_or_nan, send_rate_hz
from gcs.flight.config import EXIT_ABORTED, EXIT_LINK, EXIT_OK, EXIT_REFUSED
from gcs.flight.supervisor import AbortReason, SupervisorState


@dataclass
class FlightResult:
    """The summary of one flight."""

    completed: bool
    exit_code: int
    abort_reason: str
    abort_detail: str
    autopilot: str
    law: str
    phases: list[dict[str, Any]]
    rms_pos_err_m: float  # against the estimate (the vehicle's own state), the track phase
    max_pos_err_m: float
    setpoint_rate_hz: float
    wall_setpoint_rate_hz: float
    send_jitter_p50_ms: float
    send_jitter_p99_ms: float
    deadline_misses: int
    compute_time_p99_ms: float
    latency_ms: float
    track_steps: int
    messages_in: int
    messages_out: int
    messages_lost: int
    failsafes: list[str]
    statustexts: list[str]
    log: str
    lockstep: bool
    wall_time_s: float
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        d = {k: v for k, v in self.__dict__.items() if k != "extra"}
        d.update(self.extra)
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d


@dataclass
class FlightStats:
    """Figures the core collects while flying. Clocks: `send_wall_ns` wall (monotonic),
    `send_vehicle_s` vehicle; compute times are wall CPU seconds; latencies vehicle seconds
    (state age). `pos_errs` against the estimate, `truth_errs` against the emulator's truth.
    The port counts what its pacing and link see (LinkCounts)."""

    pos_errs: list[float] = field(default_factory=list)
    truth_errs: list[float] = field(default_factory=list)
    send_wall_ns: list[int] = field(default_factory=list)
    send_vehicle_s: list[float] = field(default_factory=list)
    compute_s: list[float] = field(default_factory=list)
    latencies_s: list[float] = field(default_factory=list)
    started_wall_s: float = field(default_factory=time.monotonic)


@dataclass(frozen=True)
class LinkCounts:
    """What a vehicle port counted on its link, for the summary."""

    messages_in: int
    messages_out: int
    messages_lost: int
    failsafes: list[str]
    statustexts: list[str]
    deadline_misses: int = 0  # real time: ticks late by more than a period (skipped)
    lockstep_waits_missed: int = 0  # lockstep: ticks the vehicle did not answer in time
    messages_reordered: int = 0  # arrived after a newer one (not lost: gcs/link/sequence.py)
    messages_duplicated: int = 0


def build_result(
    sup: SupervisorState,
    stats: FlightStats,
    *,
    period_s: float,
    lockstep: bool,
    autopilot: str,
    law: str,
    phases: list[dict[str, Any]],
    counts: LinkCounts,
    extra: dict[str, Any],
) -> FlightResult:
    """The summary: tracking error, send rate and jitter (on the vehicle clock in lockstep,
    where the wall clock is irrelevant, else on the wall clock), timings, link counts."""
    errs = np.asarray(stats.pos_errs, dtype=float)
    wall_ms = np.diff(np.asarray(stats.send_wall_ns, dtype=float)) / 1e6
    wall_jitter = np.abs(wall_ms - period_s * 1e3) if wall_ms.size else np.zeros(0)
    if lockstep and len(stats.send_vehicle_s) > 1:
        v = np.asarray(stats.send_vehicle_s)
        rate = (len(v) - 1) / float(v[-1] - v[0]) if v[-1] > v[0] else float("nan")
        jitter = np.abs(np.diff(v) * 1e3 - period_s * 1e3)
    else:
        rate = send_rate_hz(stats.send_wall_ns)
        jitter = wall_jitter
    completed = sup.completed
    reason = sup.abort_reason
    code = EXIT_OK if completed else (EXIT_REFUSED if reason in REFUSALS else EXIT_ABORTED)
    if reason is AbortReason.NOT_READY:
        code = EXIT_LINK  # the preflight's wait for the vehicle timed out
    compute = stats.compute_s
    return FlightResult(
        completed=completed,
        exit_code=code,
        abort_reason=reason.value if reason is not None else "",
        abort_detail=sup.abort_detail,
        autopilot=autopilot,
        law=law,
        phases=phases,
        rms_pos_err_m=float(np.sqrt(np.mean(errs**2))) if errs.size else float("nan"),
        max_pos_err_m=float(errs.max()) if errs.size else float("nan"),
        setpoint_rate_hz=rate,
        wall_setpoint_rate_hz=send_rate_hz(stats.send_wall_ns),
        send_jitter_p50_ms=percentile_or_nan(jitter, 50),
        send_jitter_p99_ms=percentile_or_nan(jitter, 99),
        deadline_misses=counts.deadline_misses,
        compute_time_p99_ms=float(np.percentile(compute, 99) * 1e3) if compute else float("nan"),
        latency_ms=float(np.median(stats.latencies_s) * 1e3) if stats.latencies_s else 0.0,
        track_steps=len(stats.pos_errs),
        messages_in=counts.messages_in,
        messages_out=counts.messages_out,
        messages_lost=counts.messages_lost,
        failsafes=counts.failsafes,
        statustexts=counts.statustexts[-20:],
        log="",
        lockstep=lockstep,
        wall_time_s=time.monotonic() - stats.started_wall_s,
        extra={
            "rms_pos_err_est_m": float(np.sqrt(np.mean(errs**2))) if errs.size else float("nan"),
            **extra,
            "wall_send_jitter_p99_ms": percentile_or_nan(wall_jitter, 99),
            "lockstep_waits_missed": counts.lockstep_waits_missed,
            "messages_reordered": counts.messages_reordered,
            "messages_duplicated": counts.messages_duplicated,
        },
    )
