"""Flight summary from a log: phases, tracking error, setpoint rate/jitter, link loss, events.

Conventions (docs/logging.md): times are seconds from the first message of the log; tracking
error is |state.pos_ned_m - reference.pos_ned_m| of each controller step; setpoint rate and
jitter come from the sent setpoint frames (SET_ATTITUDE_TARGET, SET_ACTUATOR_CONTROL_TARGET,
SET_POSITION_TARGET_LOCAL_NED) or, without MAVLink (in-process), from the controller steps;
link loss counts gaps in the sequence numbers of received frames per (sysid, compid); a
failsafe is any event whose text mentions "failsafe"; warnings are events at level warning or
error and received STATUSTEXTs of severity WARNING (4) or worse. Against the truth (a flight of
the emulator): |true position - reference| of each /vehicle/truth record of the track phase
(`truth`; the estimate's figures stay in `tracking`). Smoothness (gcs/smoothness.py) of the
setpoints sent during the track phase: the normalised thrust and attitude of each
SET_ATTITUDE_TARGET (SET_ACTUATOR_CONTROL_TARGET: its thrust), timed by the frame's own
vehicle timestamp (time_boot_ms / time_usec).
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

import numpy as np

from gcs.flightlog import schemas as sch
from gcs.flightlog.reader import LogReadResult
from gcs.smoothness import smoothness

SETPOINT_TYPES = frozenset(
    {"SET_ATTITUDE_TARGET", "SET_ACTUATOR_CONTROL_TARGET", "SET_POSITION_TARGET_LOCAL_NED"}
)
TOPIC_STATUSTEXT = "/mavlink/in/STATUSTEXT"
TOPIC_SENT_ATTITUDE = "/mavlink/out/SET_ATTITUDE_TARGET"
TOPIC_SENT_ACTUATORS = "/mavlink/out/SET_ACTUATOR_CONTROL_TARGET"
SUMMARY_TOPICS = frozenset(
    {sch.TOPIC_STEP, sch.TOPIC_PHASE, sch.TOPIC_EVENTS, sch.TOPIC_MAVLINK_RAW, TOPIC_STATUSTEXT,
     sch.TOPIC_TRUTH, TOPIC_SENT_ATTITUDE, TOPIC_SENT_ACTUATORS}
)  # fmt: skip
TRACK_PHASE = "track"
_LEVEL_NAMES = {0: "unknown", 1: "debug", 2: "info", 3: "warning", 4: "error", 5: "fatal"}


_scan_once = json.JSONDecoder().scan_once  # type: ignore[attr-defined]  # the C scanner, without json.loads' overhead
# /mavlink/raw objects are written with a fixed key order; read their header without JSON.
_RAW_HEAD = re.compile(
    rb'\{"direction":"(in|out)","type":"([^"]*)","sysid":(-?\d+),"compid":(-?\d+),"seq":(-?\d+)'
)


# Fast path for /controller/step (the writer's key order); anything else falls back to JSON.
_STEP_HEAD = re.compile(
    rb'"law":"([^"\\]*)","phase":"([^"\\]*)","deadline_lateness_s":([^,]*),'
    rb'"compute_time_s":([^,]*),"state":\{"t_s":[^,]*,"pos_ned_m":\[([^\]]*)\]'
    rb'.*?"reference":\{"t_s":[^,]*,"pos_ned_m":\[([^\]]*)\]'
    rb'.*"clamped":(true|false)',
    re.DOTALL,
)


def _num(b: bytes) -> float:
    return math.nan if b == b"null" else float(b)


def _step_fields(
    data: bytes,
) -> tuple[str, str, float, float, list[float], list[float], bool] | None:
    """(law, phase, lateness, compute time, state pos, reference pos, clamped) of one step."""
    m = _STEP_HEAD.search(data)
    if m is not None:
        try:
            pos = [_num(x) for x in m[5].split(b",")]
            ref = [_num(x) for x in m[6].split(b",")]
            if len(pos) == 3 and len(ref) == 3:
                return (
                    m[1].decode(),
                    m[2].decode(),
                    _num(m[3]),
                    _num(m[4]),
                    pos,
                    ref,
                    m[7] == b"true",
                )
        except ValueError:
            pass
    d = _loads(data)
    try:
        p = [math.nan if x is None else float(x) for x in d["state"]["pos_ned_m"]]
        r = [math.nan if x is None else float(x) for x in d["reference"]["pos_ned_m"]]
        diag = d.get("diagnostics") or {}
        return (
            str(d["law"]),
            str(d["phase"]),
            float(d.get("deadline_lateness_s") or 0.0),
            float(d.get("compute_time_s") or 0.0),
            p,
            r,
            bool(diag.get("clamped")),
        )
    except (TypeError, KeyError, ValueError, AttributeError):
        return None


def _loads(data: bytes) -> Any:
    """One JSON message, or None for anything unreadable (a log may come from anyone: nesting
    past the recursion limit raises RecursionError, not ValueError)."""
    try:
        return _scan_once(data.decode("utf-8"), 0)[0]
    except (ValueError, StopIteration, RecursionError):
        return None


def _raw_head(data: bytes) -> tuple[str, str, int, int, int] | None:
    m = _RAW_HEAD.match(data)
    if m is not None:
        return m[1].decode(), m[2].decode(), int(m[3]), int(m[4]), int(m[5])
    d = _loads(data)
    if not isinstance(d, dict):
        return None
    try:
        return (
            str(d["direction"]),
            str(d["type"]),
            int(d["sysid"]),
            int(d["compid"]),
            int(d["seq"]),
        )
    except (KeyError, TypeError, ValueError, OverflowError):  # int(Infinity) overflows
        return None


def _stats_ms(x: np.ndarray) -> dict[str, float]:
    """Mean/p50/p99/max in ms of the finite durations (a logged NaN/Infinity is no duration)."""
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {}
    return {
        "mean": float(np.mean(x) * 1e3),
        "p50": float(np.percentile(x, 50) * 1e3),
        "p99": float(np.percentile(x, 99) * 1e3),
        "max": float(np.max(x) * 1e3),
    }


def _rate(times_ns: list[int]) -> dict[str, Any]:
    n = len(times_ns)
    if n < 2:
        return {"count": n}
    t = np.asarray(times_ns, dtype=np.int64)
    dt = np.diff(t) * 1e-9
    span = (t[-1] - t[0]) * 1e-9
    nominal = float(np.median(dt))
    dev = np.abs(dt - nominal)
    return {
        "count": n,
        "rate_hz": (n - 1) / span if span > 0 else math.inf,
        "interval_ms_median": nominal * 1e3,
        "jitter_ms_std": float(np.std(dt) * 1e3),
        "jitter_ms_p99": float(np.percentile(dev, 99) * 1e3),
        "max_interval_ms": float(np.max(dt) * 1e3),
    }


def summarize(log: LogReadResult) -> dict[str, Any]:
    """The summary as a JSON-ready dict (see the module docstring for definitions)."""
    t0 = log.t_start_ns or 0

    def rel(t_ns: int) -> float:
        return (t_ns - t0) * 1e-9

    steps_t: list[int] = []
    step_phase: list[str] = []
    pos: list[list[float]] = []
    ref: list[list[float]] = []
    compute: list[float] = []
    late: list[float] = []
    clamped = 0
    laws: dict[str, int] = {}
    phases: list[tuple[int, str]] = []
    events: list[dict[str, Any]] = []
    failsafes: list[dict[str, Any]] = []
    sp_times: list[int] = []
    rx_last: dict[tuple[int, int], int] = {}
    rx_frames = 0
    rx_lost = 0
    rx_times: list[int] = []
    for m in log.messages:
        topic = m.topic
        if topic == sch.TOPIC_MAVLINK_RAW:
            head = _raw_head(m.data)
            if head is None:
                continue
            direction, mtype, sysid, compid, seq = head
            if direction == "in":
                rx_frames += 1
                rx_times.append(m.log_time_ns)
                if seq >= 0:
                    key = (sysid, compid)
                    prev = rx_last.get(key)
                    if prev is not None and seq != prev:  # equal: a duplicate, not a loss
                        rx_lost += (seq - prev - 1) % 256
                    rx_last[key] = seq
            elif mtype in SETPOINT_TYPES:
                sp_times.append(m.log_time_ns)
        elif topic == sch.TOPIC_STEP:
            f = _step_fields(m.data)
            if f is None or len(f[4]) != 3 or len(f[5]) != 3:
                continue
            law, ph, lateness, ctime, p, r, was_clamped = f
            steps_t.append(m.log_time_ns)
            step_phase.append(ph)
            pos.append(p)
            ref.append(r)
            compute.append(ctime)
            late.append(lateness)
            clamped += was_clamped
            laws[law] = laws.get(law, 0) + 1
        elif topic == sch.TOPIC_PHASE:
            d = _loads(m.data)
            if isinstance(d, dict) and "phase" in d:
                phases.append((m.log_time_ns, str(d["phase"])))
        elif topic == sch.TOPIC_EVENTS:
            d = _loads(m.data)
            if not isinstance(d, dict):
                continue
            text = str(d.get("message", ""))
            level = int(d.get("level", 0)) if isinstance(d.get("level"), int) else 0
            item = {"t_s": rel(m.log_time_ns), "level": _LEVEL_NAMES.get(level, "?"), "text": text}
            if "failsafe" in text.lower():
                failsafes.append(item)
            if level >= 3:
                events.append(item)
        elif topic == TOPIC_STATUSTEXT:
            d = _loads(m.data)
            if isinstance(d, dict) and isinstance(d.get("severity"), int) and d["severity"] <= 4:
                text = f"vehicle: {d.get('text', '')}"
                item = {"t_s": rel(m.log_time_ns), "level": "vehicle", "text": text}
                events.append(item)
                if "failsafe" in text.lower():
                    failsafes.append(item)

    if not phases and step_phase:  # no /phase channel: phase changes seen in the steps
        phases = [(t, ph) for i, (t, ph) in enumerate(zip(steps_t, step_phase, strict=True))
                  if i == 0 or ph != step_phase[i - 1]]  # fmt: skip
    t_end = log.t_end_ns or t0
    phase_rows = [
        {"phase": ph, "start_s": rel(t), "end_s": rel(end), "duration_s": (end - t) * 1e-9}
        for (t, ph), end in zip(phases, [t for t, _ in phases[1:]] + [t_end], strict=False)
    ]

    tracking: dict[str, Any] = {}
    if pos:
        err = np.asarray(pos, dtype=float) - np.asarray(ref, dtype=float)
        norm = np.linalg.norm(err, axis=1)
        labels = np.asarray(step_phase)

        def track(mask: np.ndarray) -> dict[str, Any]:
            e, n = err[mask], norm[mask]
            return {
                "steps": int(mask.sum()),
                "rms_m": float(np.sqrt(np.nanmean(n**2))),
                "max_m": float(np.nanmax(n)),
                "rms_ned_m": [float(v) for v in np.sqrt(np.nanmean(e**2, axis=0))],
            }

        for ph in dict.fromkeys(step_phase):
            tracking[ph] = track(labels == ph)
        tracking["all"] = track(np.ones(len(norm), dtype=bool))

    setpoints = _rate(sp_times) if sp_times else _rate(steps_t)
    setpoints["source"] = "mavlink out" if sp_times else "controller steps"
    rx_gaps = np.diff(np.asarray(rx_times, dtype=np.int64)) * 1e-9 if len(rx_times) > 1 else None
    link = {
        "rx_frames": rx_frames,
        "rx_lost_frames": rx_lost,
        "rx_loss_pct": 100.0 * rx_lost / (rx_frames + rx_lost) if rx_frames + rx_lost else 0.0,
        "rx_max_gap_s": float(np.max(rx_gaps)) if rx_gaps is not None and rx_gaps.size else None,
        "sources": sorted(f"{s}:{c}" for s, c in rx_last),
    }
    loop = {
        "steps": len(steps_t),
        "laws": laws,
        "clamped_steps": clamped,
        "compute_time_ms": _stats_ms(np.asarray(compute, dtype=float)),
        "deadline_lateness_ms": _stats_ms(np.asarray(late, dtype=float)),
    }
    return {
        "file": log.source,
        "complete": log.complete,
        **_truth_fields(log, tracking, phases),
        "damaged": log.damaged,
        "read_warnings": list(log.warnings),
        "bytes": log.bytes_total,
        "duration_s": log.duration_s,
        "messages": log.total_messages,
        "message_counts": dict(sorted(log.message_counts.items())),
        "metadata": sorted(log.metadata),
        "phases": phase_rows,
        "tracking": tracking,
        "setpoints": setpoints,
        "control_loop": loop,
        "link": link,
        "failsafes": failsafes,
        "warnings": events,
    }


def _truth_fields(
    log: LogReadResult, tracking: dict[str, Any], phases: list[tuple[int, str]]
) -> dict[str, Any]:
    """The track phase against the estimate and against the truth (as `gcs fly` reports
    them), the truth's tracking, and the track phase's setpoint smoothness."""
    truth = _truth_tracking(log)
    est, tru = tracking.get(TRACK_PHASE, {}), truth.get(TRACK_PHASE, {})
    return {
        "rms_pos_err_est_m": est.get("rms_m", math.nan),
        "rms_pos_err_truth_m": tru.get("rms_m", math.nan),
        "max_pos_err_truth_m": tru.get("max_m", math.nan),
        "truth": truth,
        "smoothness": _smoothness(log, phases),
    }


def _truth_tracking(log: LogReadResult) -> dict[str, Any]:
    """The track phase's error against the truth (/vehicle/truth), when the log has it."""
    errs = [float(d["pos_err_m"]) for _, d in log.iter_json(sch.TOPIC_TRUTH)
            if isinstance(d, dict) and d.get("phase") == TRACK_PHASE
            and isinstance(d.get("pos_err_m"), int | float)]  # fmt: skip
    if not errs:
        return {}
    e = np.asarray(errs)
    return {TRACK_PHASE: {"samples": int(e.size), "rms_m": float(np.sqrt(np.mean(e**2))),
                          "max_m": float(e.max())}}  # fmt: skip


def _track_window(phases: list[tuple[int, str]]) -> tuple[int, int] | None:
    for i, (t, ph) in enumerate(phases):
        if ph == TRACK_PHASE:
            end = phases[i + 1][0] if i + 1 < len(phases) else 2**63 - 1
            return t, end
    return None


def _smoothness(log: LogReadResult, phases: list[tuple[int, str]]) -> dict[str, float]:
    """gcs/smoothness.py over the setpoints sent in the track phase (see the module docstring)."""
    window = _track_window(phases)
    if window is None:
        return {}
    t0, t1 = window
    ts: list[float] = []
    thrust: list[float] = []
    quats: list[list[float]] = []
    for t_ns, d in log.iter_json(TOPIC_SENT_ATTITUDE):
        if t0 <= t_ns < t1 and isinstance(d, dict):
            ts.append(float(d["time_boot_ms"]) / 1e3)
            thrust.append(float(d["thrust"]))
            quats.append([float(v) for v in d["q"]])
    if not ts:
        for t_ns, d in log.iter_json(TOPIC_SENT_ACTUATORS):
            if t0 <= t_ns < t1 and isinstance(d, dict):
                ts.append(float(d["time_usec"]) / 1e6)
                thrust.append(float(d["controls"][3]))
    if len(ts) < 2:
        return {}
    return smoothness(ts, thrust, quats if quats else None).as_dict()


def json_ready(obj: Any) -> Any:
    """`obj` with non-finite floats replaced by None (strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_ready(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_ready(v) for v in obj]
    return obj


def format_summary(s: dict[str, Any]) -> str:
    """Human-readable text of `summarize`'s dict."""
    out = [f"log      {s['file']}  ({s['bytes'] / 1e6:.2f} MB, {s['messages']} messages)"]
    status = "complete" if s["complete"] else "DAMAGED/TRUNCATED" if s["damaged"] else "no footer"
    out.append(f"status   {status}")
    out.append(f"duration {s['duration_s']:.2f} s")
    loop = s["control_loop"]
    if loop["laws"]:
        out.append("law      " + ", ".join(f"{k} ({v} steps)" for k, v in loop["laws"].items()))
    if s["phases"]:
        out.append("phases")
        for p in s["phases"]:
            out.append(
                f"  {p['phase']:<14} {p['start_s']:8.2f} .. {p['end_s']:8.2f} s"
                f"  ({p['duration_s']:.2f} s)"
            )
    if s.get("truth"):
        t = s["truth"][TRACK_PHASE]
        out.append(
            f"truth    |true pos - ref| (track): rms {t['rms_m']:.4f} m, max {t['max_m']:.4f} m "
            f"over {t['samples']} samples"
        )
    if s.get("smoothness"):
        sm = s["smoothness"]
        out.append(
            f"smoothness (track) thrust TV {sm['thrust_tv_per_s']:.3f}/s, attitude TV "
            f"{sm['attitude_tv_rad_per_s']:.3f} rad/s, above 10 Hz {sm['high_freq_share']:.3f}"
        )
    if s["tracking"]:
        out.append("tracking |pos - ref|        rms [m]   max [m]   rms N/E/D [m]")
        for ph, t in s["tracking"].items():
            axes = "/".join(f"{v:.3f}" for v in t["rms_ned_m"])
            out.append(
                f"  {ph:<14} {t['steps']:7d} steps {t['rms_m']:9.4f} {t['max_m']:9.4f}   {axes}"
            )
    sp = s["setpoints"]
    if "rate_hz" in sp:
        out.append(
            f"setpoints {sp['count']} ({sp['source']}): {sp['rate_hz']:.1f} Hz, interval median "
            f"{sp['interval_ms_median']:.2f} ms, jitter std {sp['jitter_ms_std']:.3f} ms, "
            f"p99 {sp['jitter_ms_p99']:.3f} ms, max interval {sp['max_interval_ms']:.2f} ms"
        )
    ct, dl = loop["compute_time_ms"], loop["deadline_lateness_ms"]
    if ct:
        out.append(
            f"loop     compute p50 {ct['p50']:.3f} ms p99 {ct['p99']:.3f} ms; lateness p99 "
            f"{dl['p99']:.3f} ms max {dl['max']:.3f} ms; clamped steps {loop['clamped_steps']}"
        )
    link = s["link"]
    gap = link["rx_max_gap_s"]
    out.append(
        f"link     {link['rx_frames']} frames received, {link['rx_lost_frames']} lost "
        f"({link['rx_loss_pct']:.2f} %)" + (f", longest gap {gap * 1e3:.1f} ms" if gap else "")
    )
    out.append(f"failsafes {len(s['failsafes'])}")
    for f in s["failsafes"]:
        out.append(f"  {f['t_s']:8.2f} s  {f['text']}")
    out.append(f"warnings {len(s['warnings'])}")
    for w in s["warnings"][:20]:
        out.append(f"  {w['t_s']:8.2f} s  [{w['level']}] {w['text']}")
    if len(s["warnings"]) > 20:
        out.append(f"  ... {len(s['warnings']) - 20} more")
    for w in s["read_warnings"]:
        out.append(f"warning: {w}")
    return "\n".join(out)
