"""The closed loop over loopback UDP against `sitl-plant` in real time, and the lockstep flight.

Real time (100, 250, 500 Hz): `sitl-plant --listen udpin:127.0.0.1:PORT --autopilot px4` runs
as its own process; the benchmark is the ground station - a deadline-paced loop built from the
product's pieces: it sleeps until each absolute deadline, drains the socket (pymavlink parse),
turns the newest ODOMETRY into a `VehicleState`, samples the paper mission, steps `smc2`,
encodes the validated SET_ATTITUDE_TARGET (`gcs.link.codec`), sends it, and logs the frames and
the controller step (`gcs.flightlog`, when present). ODOMETRY is requested at the loop rate with
SET_MESSAGE_INTERVAL; the vehicle is put in OFFBOARD and armed after one second of setpoints.

At 250 Hz the same loop also runs telemetry-paced (`gcs fly --pace telemetry`, rows
`loop.250hz_telemetry.*`): it waits in select() for the next ODOMETRY and answers it at once,
the deadline (1.5 periods after the last wake-up) only waking it when telemetry is missing.

Per rate it reports: achieved setpoint rate, deadline lateness (wake-up minus deadline),
state-to-setpoint latency (kernel receive timestamp of the ODOMETRY used -> its setpoint sent),
the cycle's compute time (wake-up -> setpoint sent and logged) and CPU% of this (gcs) process.
A deadline missed by more than a period is skipped, not caught up, so misses lower the rate.

Lockstep: `gcs fly --lockstep --json` on the paper mission, wall time and real-time factor.
"""

from __future__ import annotations

import json
import math
import os
import resource
import select
import socket
import struct
import subprocess
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.bench_limits import TIMER, UDP_RTT
from benchmarks.harness import Bench, Context, Measurement, RowSpec, Skip, Target, require
from benchmarks.procs import LOOPBACK, free_udp_port, script, spawned

RATES_HZ = (100, 250, 500)
READY = "sitl-plant: listening on"
MSG_ODOMETRY = 331
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
PX4_OFFBOARD_MAIN = 6
SO_TIMESTAMPNS: int = getattr(socket, "SO_TIMESTAMPNS", 35)  # Linux; kernel receive time

LOCKSTEP_WALL = "lockstep.paper_mission_wall"
LOCKSTEP_RTF = "lockstep.paper_mission_realtime_factor"
LOCKSTEP_CPU = "lockstep.paper_mission_cpu"
LOCKSTEP_OUTSIDE = "lockstep.startup_and_teardown"
LOCKSTEP_FIRST_SETPOINT = "lockstep.first_setpoint_wall"


PACED_RATE_HZ = 250  # the rate the telemetry-paced loop is measured at (the target)
STATE_GAP_INTERVALS = 1.5  # gcs.flight.config's: the watchdog deadline, in state intervals


def row(rate: int, what: str, pace: str = "deadline") -> str:
    suffix = "" if pace == "deadline" else f"_{pace}"
    return f"loop.{rate}hz{suffix}.{what}"


class _Gcs:
    """The benchmark's ground station side: one UDP socket, kernel rx timestamps, and the
    product's wire path (`lean`): the link's frame reader (flightdefs/wire_parse.py, the ids
    `gcs.link.connection.LINK_READ_IDS` decoded, the rest raw for the log) and the preallocated
    SET_ATTITUDE_TARGET packer (gcs/link/codec.py); `lean=False`: pymavlink's parse_buffer
    and encode + pack, the path before issue 18 (for before/after pairs)."""

    def __init__(self, port: int, lean: bool = True) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink2

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind((LOOPBACK, 0))
        self.sock.connect((LOOPBACK, port))
        self.sock.setblocking(False)
        self.mav: Any = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.cmsg_space = socket.CMSG_SPACE(16)
        self.lean = lean
        self.reader: Any = None
        self.packer: Any = None
        if lean:
            wire = require("flightdefs.wire_parse", "FrameReader")
            conn = require("gcs.link.connection", "LINK_READ_IDS")
            codec = require("gcs.link.codec", "AttitudeTargetPacker")
            self.reader = wire.FrameReader(self.mav, conn.LINK_READ_IDS, raw_others=True)
            self.raw_frame = wire.RawFrame
            self.packer = codec.AttitudeTargetPacker(self.mav)

    def send(self, msg: Any) -> bytes:
        return self.send_raw(bytes(msg.pack(self.mav)))

    def send_raw(self, raw: bytes) -> bytes:
        """Write a frame packed with `mav.seq` (counted here, as the link does)."""
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sock.send(raw)
        return raw

    def drain(self) -> list[tuple[int, bytes, Any]]:
        """Every frame waiting: (kernel receive time ns, CLOCK_REALTIME; raw; message)."""
        out: list[tuple[int, bytes, Any]] = []
        while True:
            try:
                data, anc, _flags, _addr = self.sock.recvmsg(4096, self.cmsg_space)
            except (BlockingIOError, InterruptedError):
                return out
            except ConnectionRefusedError:
                return out
            rx_ns = time.time_ns()
            for level, kind, cdata in anc:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                    sec, nsec = struct.unpack("qq", cdata[:16])
                    rx_ns = sec * 1_000_000_000 + nsec
            if self.reader is None:
                for msg in self.mav.parse_buffer(data) or []:
                    if msg.get_type() != "BAD_DATA":
                        out.append((rx_ns, bytes(msg.get_msgbuf()), msg))
                continue
            for msg in self.reader.parse(data):
                if type(msg) is self.raw_frame:  # an id the loop does not read: log only
                    out.append((rx_ns, msg.frame, None))
                elif msg.get_type() != "BAD_DATA":
                    out.append((rx_ns, bytes(msg.get_msgbuf()), msg))

    def wait_for(self, kind: str, timeout_s: float, every: Any = None) -> Any:
        deadline = time.monotonic() + timeout_s
        next_every = 0.0
        while time.monotonic() < deadline:
            if every is not None and time.monotonic() >= next_every:
                every()
                next_every = time.monotonic() + 0.2
            for _rx, _raw, msg in self.drain():
                if msg is not None and msg.get_type() == kind:
                    return msg
            time.sleep(0.002)
        return None

    def heartbeat(self) -> None:
        self.send(self.mav.heartbeat_encode(6, 8, 0, 0, 4))  # GCS, invalid autopilot, active

    def command(self, cmd: int, *params: float) -> None:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.send(self.mav.command_long_encode(1, 1, cmd, 0, *p))

    def close(self) -> None:
        self.sock.close()


def _state_from_odometry(msg: Any, t0_us: int) -> Any:
    from gcs.types import VehicleState

    return VehicleState(
        (int(msg.time_usec) - t0_us) * 1e-6,
        np.array([msg.x, msg.y, msg.z], dtype=float),
        np.array([msg.vx, msg.vy, msg.vz], dtype=float),
        np.array(msg.q, dtype=float),
        np.array([msg.rollspeed, msg.pitchspeed, msg.yawspeed], dtype=float),
    )


def fly_realtime(
    rate_hz: int, duration_s: float, pace: str = "deadline", lean: bool = True
) -> dict[str, Any]:
    """One real-time flight of `duration_s` at `rate_hz` against a fresh `sitl-plant`, paced
    by the deadline or by the telemetry; `lean`: the product's wire path and a batched log
    (one hand-over a cycle), else the path before issue 18 (see `_Gcs`)."""
    laws = require("gcs.laws", "make_law")
    vm = require("gcs.vehicle_model", "load_controller_model")
    codec = require("gcs.link.codec", "encode_attitude_target")
    autopilot = require("gcs.autopilot", "ThrustMap")
    mission_mod = require("gcs.mission", "load_mission", "DEFAULT_MISSION")
    types = require("gcs.types", "AttitudeThrustSetpoint")
    require("sitl_plant.cli", "main")
    argv = script("sitl-plant")
    mission = mission_mod.load_mission(mission_mod.DEFAULT_MISSION)
    traj = mission.trajectory
    model = vm.load_controller_model("ardrone")
    law = laws.make_law("smc2", model)
    thrust_map = autopilot.ThrustMap(0.5, model.hover_thrust_n, model.thrust_model_factor)
    flightlog: Any = None
    try:
        flightlog = require("gcs.flightlog", "FlightLogWriter", "ControllerStepRecord")
    except Skip:
        flightlog = None

    port = free_udp_port()
    cmd = [*argv, "--listen", f"udpin:{LOOPBACK}:{port}", "--autopilot", "px4"]
    with (
        spawned(cmd, ready=READY, ready_timeout_s=30.0),
        tempfile.TemporaryDirectory(prefix="flatsmc-bench-") as tmp,
    ):
        g = _Gcs(port, lean)
        writer = None
        if flightlog:
            writer = flightlog.FlightLogWriter(Path(tmp) / "loop.mcap", batched=lean)
        try:
            hb = g.wait_for("HEARTBEAT", 15.0, every=g.heartbeat)
            if hb is None:
                raise RuntimeError("no HEARTBEAT from sitl-plant within 15 s")
            g.command(MAV_CMD_SET_MESSAGE_INTERVAL, MSG_ODOMETRY, 1e6 / rate_hz)
            odo = g.wait_for("ODOMETRY", 5.0)
            if odo is None:
                raise RuntimeError("no ODOMETRY from sitl-plant after SET_MESSAGE_INTERVAL")
            return _loop(
                g, law, traj, model, thrust_map, codec, types, flightlog, writer, rate_hz,
                duration_s, pace,
            )  # fmt: skip
        finally:
            if writer is not None:
                writer.close()
            g.close()


def _loop(
    g: _Gcs,
    law: Any,
    traj: Any,
    model: Any,
    thrust_map: Any,
    codec: Any,
    types: Any,
    flightlog: Any,
    writer: Any,
    rate_hz: int,
    duration_s: float,
    pace: str = "deadline",
) -> dict[str, Any]:
    period = 1.0 / rate_hz
    prestream_s = 1.2
    law_state = law.initial_state()
    latest: tuple[int, Any] | None = None
    t0_us: int | None = None
    lateness: list[float] = []
    latency: list[float] = []
    cycle: list[float] = []
    sent = 0
    offboard = armed = False
    next_hb = 0.0
    start = time.perf_counter()
    t_measure = start + prestream_s
    t_end = t_measure + duration_s
    k = 1
    cpu0 = wall0 = 0.0
    paced = pace == "telemetry"
    last_wake = start
    while True:
        deadline = last_wake + STATE_GAP_INTERVALS * period if paced else start + k * period
        if deadline >= t_end:
            break
        wake, late, frames = _wait_frames(g, paced, deadline)
        last_wake = wake
        if late > period and not paced:  # missed: skip to the next future deadline
            k += int(late / period)
        k += 1
        measuring = (wake if paced else deadline) >= t_measure
        if measuring and not cpu0:
            cpu0, wall0, sent = time.process_time(), wake, 0
        for rx_ns, raw, msg in frames:
            if writer is not None:
                writer.mavlink("in", rx_ns, raw, msg)
            if msg is not None and msg.get_type() == "ODOMETRY":
                latest = (rx_ns, msg)
        if latest is None:
            continue
        rx_ns, odo = latest
        if t0_us is None:
            t0_us = int(odo.time_usec)
        state = _state_from_odometry(odo, t0_us)
        ref = traj.sample(max(state.t_s - prestream_s, 0.0))
        step = law.step(law_state, state, ref)
        law_state = step.law_state
        sp = step.setpoint
        thrust = min(max(thrust_map.norm_from_force(float(sp.thrust_n)), 0.0), 1.0)
        t_ms = int(state.t_s * 1e3)
        if g.packer is not None:  # validated arguments into the preallocated frame
            args = codec.attitude_target_args(1, 1, t_ms, sp.q_ned_frd, sp.omega_ff_frd_rad_s,
                                              thrust)  # fmt: skip
            raw = g.send_raw(g.packer.pack(g.mav, args))
        else:
            msg = codec.encode_attitude_target(
                g.mav, 1, 1, t_ms, sp.q_ned_frd, sp.omega_ff_frd_rad_s, thrust
            )
            raw = g.send(msg)
        tx_ns = time.time_ns()
        if writer is not None:
            if g.packer is not None:
                writer.mavlink_built("out", tx_ns, raw, g.packer.cls, args)
            else:
                writer.mavlink("out", tx_ns, raw, msg)
            writer.controller_step(
                tx_ns,
                flightlog.ControllerStepRecord(
                    state.t_s, law.name, "track", state, ref, step.raw_setpoint, sp,
                    step.diagnostics, late, time.perf_counter() - wake,
                ),
            )  # fmt: skip
            writer.handoff()  # (not batched: nothing to hand over)
        done = time.perf_counter()
        sent += 1
        if measuring:
            lateness.append(late * 1e3)
            latency.append((tx_ns - rx_ns) * 1e-6)
            cycle.append((done - wake) * 1e6)
        if wake >= next_hb:
            g.heartbeat()
            next_hb = wake + 1.0
        if not offboard and wake - start >= 1.05:
            g.command(MAV_CMD_DO_SET_MODE, 1 | 128, PX4_OFFBOARD_MAIN)
            offboard = True
        if offboard and not armed and wake - start >= 1.1:
            g.command(MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 21196.0)
            armed = True
    wall = time.perf_counter() - wall0 if wall0 else float("nan")
    cpu = time.process_time() - cpu0
    return {
        "rate_hz": sent / wall if wall > 0 else 0.0,
        "lateness_ms": lateness,
        "latency_ms": latency,
        "cycle_us": cycle,
        "cpu_pct": 100.0 * cpu / wall if wall > 0 else math.nan,
        "logging": writer is not None,
        "log_dropped": getattr(writer, "dropped", 0),
    }


def _wait_frames(g: _Gcs, paced: bool, deadline: float) -> tuple[float, float, list[Any]]:
    """(wake-up, lateness past `deadline`, frames read), perf_counter seconds. Deadline pace:
    sleep to the deadline, then read. Telemetry pace: read as frames come (select) until an
    ODOMETRY is among them (lateness 0) or the deadline passes (telemetry missing)."""
    if not paced:
        now = time.perf_counter()
        if deadline > now:
            time.sleep(deadline - now)
        wake = time.perf_counter()
        return wake, wake - deadline, g.drain()
    frames: list[Any] = []
    while True:
        got = g.drain()
        frames.extend(got)
        if any(msg is not None and msg.get_type() == "ODOMETRY" for _, _, msg in got):
            return time.perf_counter(), 0.0, frames
        left = deadline - time.perf_counter()
        if left <= 0:
            wake = time.perf_counter()
            return wake, wake - deadline, frames
        select.select([g.sock], [], [], left)


def _loop_bench(rate: int, pace: str = "deadline") -> Any:
    def bench(ctx: Context) -> Mapping[str, Measurement | str]:
        runs = ctx.pick(3, 1)
        duration = ctx.pickf(5.0, 1.5)
        results = [fly_realtime(rate, duration, pace) for _ in range(runs)]
        pooled: dict[str, list[float]] = {"lateness_ms": [], "latency_ms": [], "cycle_us": []}
        for r in results:
            for key in pooled:
                pooled[key].extend(r[key])
        extra = {
            "runs": runs,
            "run_s": duration,
            "law": "smc2",
            "logging": results[0]["logging"],
            "loop": "benchmark's own (gcs.flight not used)",
            "pace": pace,
        }
        rates = [r["rate_hz"] for r in results]
        out = {
            row(rate, "rate", pace): Measurement(
                rates,
                {**extra, "requested_hz": rate, "achieved_pct": round(100 * min(rates) / rate, 2)},
            ),
            row(rate, "latency", pace): Measurement(pooled["latency_ms"], extra, include_p99=True),
            row(rate, "cycle", pace): Measurement(pooled["cycle_us"], extra, include_p99=True),
            row(rate, "cpu", pace): Measurement([r["cpu_pct"] for r in results], extra),
        }
        if pace == "deadline":
            out[row(rate, "lateness")] = Measurement(pooled["lateness_ms"], extra, include_p99=True)
        return out

    return bench


def _loop_rows(rate: int) -> tuple[RowSpec, ...]:
    at250 = rate == 250
    return (
        RowSpec(
            row(rate, "rate"),
            "Hz",
            target=Target(">=", 0.995 * rate) if at250 else None,
            description=f"setpoints sent per second, requested {rate} Hz",
        ),
        RowSpec(
            row(rate, "lateness"),
            "ms",
            target=Target("<=", 0.2) if at250 else None,
            limit=TIMER,
            description="wake-up minus absolute deadline",
        ),
        RowSpec(
            row(rate, "latency"),
            "ms",
            limit=UDP_RTT,
            description="ODOMETRY kernel receive -> its setpoint sent",
        ),
        RowSpec(
            row(rate, "cycle"),
            "us",
            target=Target("<=", 100.0) if at250 else None,
            description="wake-up -> receive, parse, control, send, log done",
        ),
        RowSpec(row(rate, "cpu"), "%", description="CPU of the gcs process (all its threads)"),
    )


def bench_lockstep(ctx: Context) -> Mapping[str, Measurement | str]:
    """Whole `gcs fly --lockstep --json` commands: wall, CPU (both processes), start-up."""
    require("gcs.commands.fly", "run")
    argv = script("gcs")
    runs = ctx.pick(3, 1)
    walls: list[float] = []
    rtfs: list[float] = []
    cpus: list[float] = []
    outside: list[float] = []
    first_sp: list[float] = []
    summary: dict[str, Any] = {}
    flight_s: float | None = None
    with tempfile.TemporaryDirectory(prefix="flatsmc-bench-") as tmp:
        for i in range(runs):
            log = Path(tmp) / f"f{i}.mcap"
            cmd = [*argv, "fly", "--lockstep", "--json", "--log", str(log)]
            usage0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False,
                                  env=_bytecode_env())  # fmt: skip
            wall = time.perf_counter() - t0
            usage1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            if proc.returncode != 0:
                tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:]
                raise Skip(f"`gcs fly --lockstep` exited {proc.returncode}: {' '.join(tail)}")
            summary = _last_json(proc.stdout)
            flight_s = _lockstep_vehicle_seconds(log, summary)
            if flight_s is None:
                raise Skip("`gcs fly --json` summary has no setpoint rate to count ticks with")
            walls.append(wall)
            rtfs.append(flight_s / wall)
            cpus.append(usage1.ru_utime - usage0.ru_utime + usage1.ru_stime - usage0.ru_stime)
            core_s = float(summary.get("wall_time_s", 0.0))
            outside.append(wall - core_s)
            first_sp.append(wall - core_s + _phase_wall_s(summary, "prestream"))
    extra = {
        "vehicle_s": flight_s,
        "completed": summary.get("completed"),
        "rate_hz": summary.get("setpoint_rate_hz"),
        "flight_wall_s": summary.get("wall_time_s"),
        "note": "wall = the whole `gcs fly` command, process start included; vehicle_s = "
        "lockstep ticks sent (setpoints + SYSTEM_TIME, one period each) / rate, the "
        "estimator warm-up included",
    }
    return {
        LOCKSTEP_WALL: Measurement(walls, extra),
        LOCKSTEP_RTF: Measurement(rtfs, extra),
        LOCKSTEP_CPU: Measurement(cpus, {"note": "user + system CPU of gcs and its emulator"}),
        LOCKSTEP_OUTSIDE: Measurement(
            outside,
            {
                "note": "whole-command wall minus the flight core's wall_time_s: "
                "interpreter start, imports, log open, emulator start; log close, "
                "emulator stop"
            },
        ),
        LOCKSTEP_FIRST_SETPOINT: Measurement(
            first_sp,
            {
                "note": "start-up (with teardown: an upper bound) + the core's wall "
                "to its prestream phase (the first setpoint), the 5 s of vehicle "
                "time of PX4's estimator warm-up included"
            },
        ),
    }


def _bytecode_env() -> dict[str, str]:
    """The environment with bytecode caching on (as after `pip install`, which compiles):
    PYTHONDONTWRITEBYTECODE would make every start-up compile the modules from source."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def _lockstep_vehicle_seconds(log: Path, summary: Mapping[str, Any]) -> float | None:
    """Vehicle seconds a lockstep flight advanced: its ticks (every SET_ATTITUDE_TARGET,
    SET_ACTUATOR_CONTROL_TARGET and SYSTEM_TIME it sent moved the vehicle one period) / rate.
    (The phases' t_vehicle_s are the vehicle clock since boot, which starts at minutes to
    hours of uptime on the hardened emulator: not a duration.)"""
    from gcs.flightlog import read_log

    rate = summary.get("setpoint_rate_hz")
    if not isinstance(rate, int | float) or rate <= 0:
        return None
    ticks = sum(1 for m in read_log(log).iter_prefix("/mavlink/out/")
                if m.topic.rsplit("/", 1)[1] in _TICK_TOPICS)  # fmt: skip
    return ticks / round(float(rate))


_TICK_TOPICS = frozenset({"SET_ATTITUDE_TARGET", "SET_ACTUATOR_CONTROL_TARGET", "SYSTEM_TIME"})


def _phase_wall_s(summary: Mapping[str, Any], phase: str) -> float:
    for p in summary.get("phases", []):
        if isinstance(p, dict) and p.get("phase") == phase:
            return float(p.get("t_wall_s", 0.0))
    raise Skip(f"`gcs fly --json` summary has no {phase} phase")


def _last_json(text: str) -> dict[str, Any]:
    for line in reversed(text.strip().splitlines()):
        line = line.strip()
        if line.startswith("{"):
            try:
                doc = json.loads(line)
            except ValueError:
                continue
            if isinstance(doc, dict):
                return doc
    try:
        doc = json.loads(text)
    except ValueError:
        raise Skip("`gcs fly --json` printed no JSON object") from None
    if not isinstance(doc, dict):
        raise Skip("`gcs fly --json` printed no JSON object")
    return doc


def _flight_seconds(summary: Mapping[str, Any]) -> float | None:
    """Simulated seconds flown: the vehicle time of the last phase change of the summary."""
    phases = summary.get("phases")
    if isinstance(phases, list) and phases and isinstance(phases[-1], dict):
        value = phases[-1].get("t_vehicle_s")
        if isinstance(value, int | float) and value > 0:
            return float(value)
    return None


FLY_RATES_HZ = (100, 250, 500)


def fly_row(rate: int, what: str) -> str:
    return f"loop.gcs_fly_{rate}hz.{what}"


def bench_gcs_fly(ctx: Context) -> Mapping[str, Measurement | str]:
    """`gcs fly --rate R --json` in real time against its embedded emulator (the product's own
    flight loop), one paper flight per rate; figures from its JSON summary, CPU from rusage."""
    import resource

    require("gcs.commands.fly", "run")
    argv = script("gcs")
    out: dict[str, Measurement | str] = {}
    with tempfile.TemporaryDirectory(prefix="flatsmc-bench-") as tmp:
        for rate in FLY_RATES_HZ:
            cmd = [*argv, "fly", "--rate", str(rate), "--json", "--log", f"{tmp}/r{rate}.mcap"]
            ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
            wall = time.perf_counter() - t0
            ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            if proc.returncode != 0:
                tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:]
                reason = f"`gcs fly --rate {rate}` exited {proc.returncode}: {' '.join(tail)}"
                for what in ("rate", "jitter_p50", "jitter_p99", "compute_p99", "cpu"):
                    out[fly_row(rate, what)] = reason
                continue
            s = _last_json(proc.stdout)
            cpu = ru1.ru_utime + ru1.ru_stime - ru0.ru_utime - ru0.ru_stime
            extra = {
                "completed": s.get("completed"),
                "rms_pos_err_m": s.get("rms_pos_err_m"),
                "deadline_misses": s.get("deadline_misses"),
                "note": "one flight; gcs + embedded emulator in one process",
            }

            def one(key: str, s: Mapping[str, Any] = s, extra: Any = extra) -> Measurement | str:
                value = s.get(key)
                if not isinstance(value, int | float):
                    return f"`gcs fly --json` has no {key}"
                return Measurement([float(value)], extra)

            out[fly_row(rate, "rate")] = one("wall_setpoint_rate_hz")
            out[fly_row(rate, "jitter_p50")] = one("send_jitter_p50_ms")
            out[fly_row(rate, "jitter_p99")] = one("send_jitter_p99_ms")
            out[fly_row(rate, "compute_p99")] = one("compute_time_p99_ms")
            out[fly_row(rate, "cpu")] = Measurement([100.0 * cpu / wall], extra)
    return out


def _fly_rows() -> tuple[RowSpec, ...]:
    rows: list[RowSpec] = []
    for rate in FLY_RATES_HZ:
        rows += [
            RowSpec(
                fly_row(rate, "rate"), "Hz", description=f"gcs fly setpoint rate, asked {rate}"
            ),
            RowSpec(fly_row(rate, "jitter_p50"), "ms", description="gcs fly send jitter p50"),
            RowSpec(fly_row(rate, "jitter_p99"), "ms", description="gcs fly send jitter p99"),
            RowSpec(fly_row(rate, "compute_p99"), "ms", description="gcs fly compute time p99"),
            RowSpec(fly_row(rate, "cpu"), "%", description="CPU of the gcs fly process"),
        ]
    return tuple(rows)


def _paced_rows(rate: int) -> tuple[RowSpec, ...]:
    pace = "telemetry"
    return (
        RowSpec(row(rate, "rate", pace), "Hz", description="setpoints per second, one per state"),
        RowSpec(
            row(rate, "latency", pace),
            "ms",
            target=Target("<=", 0.3),
            limit=UDP_RTT,
            description="ODOMETRY kernel receive -> its setpoint sent, telemetry-paced",
        ),
        RowSpec(
            row(rate, "cycle", pace),
            "us",
            description="state read -> parse, control, send, log done, telemetry-paced",
        ),
        RowSpec(row(rate, "cpu", pace), "%", description="CPU of the gcs process, telemetry-paced"),
    )


BENCHES = [
    *(Bench(f"loop.{rate}hz", _loop_rows(rate), _loop_bench(rate)) for rate in RATES_HZ),
    Bench(
        f"loop.{PACED_RATE_HZ}hz_telemetry",
        _paced_rows(PACED_RATE_HZ),
        _loop_bench(PACED_RATE_HZ, "telemetry"),
    ),
    Bench("loop.gcs_fly", _fly_rows(), bench_gcs_fly, quick=False),
    Bench(
        "lockstep",
        (
            RowSpec(LOCKSTEP_WALL, "s", description="`gcs fly --lockstep` paper mission, wall"),
            RowSpec(
                LOCKSTEP_RTF,
                "x",
                target=Target(">=", 20.0),
                description="vehicle seconds (ticks / rate) per wall second (whole command)",
            ),
            RowSpec(LOCKSTEP_CPU, "s", description="CPU of the whole command, both processes"),
            RowSpec(LOCKSTEP_OUTSIDE, "s", description="whole command minus the flight core"),
            RowSpec(
                LOCKSTEP_FIRST_SETPOINT,
                "s",
                target=Target("<=", 0.3),
                description="command start -> first setpoint (upper bound)",
            ),
        ),
        bench_lockstep,
    ),
]


def lean_pairs(rate_hz: int, duration_s: float, pairs: int, pace: str) -> dict[str, Any]:
    """Interleaved before/after flights of the lean wire path (`fly_realtime(lean=...)`, the
    order alternating per pair): per mode, each run's cycle p50/p99 (us), latency p50 (ms)
    and CPU %, and their medians over the runs."""
    runs: dict[str, list[dict[str, float]]] = {"before": [], "after": []}
    for k in range(pairs):
        for mode in ("before", "after") if k % 2 == 0 else ("after", "before"):
            r = fly_realtime(rate_hz, duration_s, pace, lean=mode == "after")
            cyc, lat = np.asarray(r["cycle_us"]), np.asarray(r["latency_ms"])
            runs[mode].append({
                "cycle_p50_us": float(np.percentile(cyc, 50)),
                "cycle_p99_us": float(np.percentile(cyc, 99)),
                "latency_p50_ms": float(np.percentile(lat, 50)),
                "cpu_pct": float(r["cpu_pct"]),
            })  # fmt: skip
    medians = {mode: {key: float(np.median([run[key] for run in rows])) for key in rows[0]}
               for mode, rows in runs.items()}  # fmt: skip
    return {"rate_hz": rate_hz, "run_s": duration_s, "pace": pace, "runs": runs,
            "medians": medians, "load_avg": os.getloadavg()}  # fmt: skip


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_loop",
        description="interleaved before/after pairs of the lean wire path (issue 18); prints "
        "one JSON object. Example: python -m benchmarks.bench_loop --pairs 4 --pace telemetry",
    )
    parser.add_argument("--rate", type=int, default=PACED_RATE_HZ, help="loop rate, Hz")
    parser.add_argument("--seconds", type=float, default=3.0, help="measured s per flight")
    parser.add_argument("--pairs", type=int, default=4, help="before/after pairs")
    parser.add_argument("--pace", choices=("deadline", "telemetry"), default="deadline")
    a = parser.parse_args()
    print(json.dumps(lean_pairs(a.rate, a.seconds, a.pairs, a.pace), indent=1))
