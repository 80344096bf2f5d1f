"""Physical limits of this machine, measured first so every other figure reads as a ratio.

- the OS timer: how late a thread wakes when it sleeps until an absolute deadline at 250 Hz
  (the floor under any deadline-paced control loop's lateness);
- a raw UDP round trip on loopback between two processes (the floor under any
  state-to-setpoint latency over MAVLink/UDP);
- one pymavlink parse of an ATTITUDE frame (the unit of MAVLink work in Python).
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from collections.abc import Mapping
from typing import Any

from benchmarks.harness import Bench, Context, Measurement, RowSpec, scale, time_calls
from benchmarks.procs import LOOPBACK, stop

TIMER = "limit.os_timer_lateness_250hz"
UDP_RTT = "limit.udp_loopback_rtt"
PARSE = "limit.pymavlink_parse_attitude"
TIMER_SPIN = "limit.sleep_then_spin_lateness_250hz"


def sleep_until(deadline_s: float) -> float:
    """Sleep until `deadline_s` on perf_counter's clock; return the lateness in seconds."""
    remaining = deadline_s - time.perf_counter()
    if remaining > 0:
        time.sleep(remaining)
    return time.perf_counter() - deadline_s


def bench_timer(ctx: Context) -> Mapping[str, Measurement]:
    period = 1.0 / 250.0
    n = ctx.pick(1250, 250)  # 5 s / 1 s of deadlines
    late: list[float] = []
    t0 = time.perf_counter() + period
    for k in range(n):
        late.append(sleep_until(t0 + k * period))
    return {TIMER: Measurement(scale(late, 1e3), {"rate_hz": 250}, include_p99=True)}


def sleep_spin_until(deadline_s: float, spin_s: float = 5e-4) -> float:
    """Sleep until `spin_s` before the deadline, then spin; return the lateness in seconds."""
    remaining = deadline_s - time.perf_counter() - spin_s
    if remaining > 0:
        time.sleep(remaining)
    while time.perf_counter() < deadline_s:
        pass
    return time.perf_counter() - deadline_s


def bench_timer_spin(ctx: Context) -> Mapping[str, Measurement]:
    period = 1.0 / 250.0
    n = ctx.pick(1250, 250)
    late: list[float] = []
    cpu0, t_start = time.process_time(), time.perf_counter()
    t0 = t_start + period
    for k in range(n):
        late.append(sleep_spin_until(t0 + k * period))
    cpu = 100.0 * (time.process_time() - cpu0) / (time.perf_counter() - t_start)
    extra = {"rate_hz": 250, "spin_ms": 0.5, "cpu_pct": round(cpu, 1)}
    return {TIMER_SPIN: Measurement(scale(late, 1e3), extra, include_p99=True)}


_ECHO = (
    "import socket,sys\n"
    "s=socket.socket(socket.AF_INET,socket.SOCK_DGRAM)\n"
    "s.bind(('127.0.0.1',0))\n"
    "print(s.getsockname()[1],flush=True)\n"
    "s.settimeout(30)\n"
    "while True:\n"
    "    d,a=s.recvfrom(2048)\n"
    "    if d==b'stop': break\n"
    "    s.sendto(d,a)\n"
)


def bench_udp(ctx: Context) -> Mapping[str, Measurement]:
    """Round trips of a 128-byte datagram to an echo process on 127.0.0.1."""
    proc = subprocess.Popen(
        [sys.executable, "-u", "-c", _ECHO],
        stdout=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        assert proc.stdout is not None
        port = int(proc.stdout.readline().strip() or 0)
        if port == 0:
            raise RuntimeError("the UDP echo process did not start")
        return _measure_udp(ctx, port)
    finally:
        stop(proc)
        if proc.stdout is not None:
            proc.stdout.close()


def _measure_udp(ctx: Context, port: int) -> Mapping[str, Measurement]:
    n = ctx.pick(5000, 500)
    payload = bytes(range(64)) * 2  # 128 bytes, an ODOMETRY frame's order of size
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(2.0)
        s.connect((LOOPBACK, port))
        for _ in range(200):  # warm-up
            s.send(payload)
            s.recv(2048)
        rtt: list[float] = []
        for _ in range(n):
            t0 = time.perf_counter_ns()
            s.send(payload)
            s.recv(2048)
            rtt.append((time.perf_counter_ns() - t0) * 1e-3)
        s.send(b"stop")
    return {UDP_RTT: Measurement(rtt, {"payload_bytes": len(payload)}, include_p99=True)}


def mavlink_pair() -> tuple[Any, Any]:
    """A pymavlink MAVLink 2 (common dialect) encoder as the vehicle and a parser as the GCS."""
    from pymavlink.dialects.v20 import common

    vehicle = common.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = common.MAVLink(None, srcSystem=255, srcComponent=190)
    return vehicle, gcs


def attitude_frame(vehicle: Any) -> bytes:
    frame: bytes = vehicle.attitude_encode(123456, 0.01, -0.02, 0.3, 0.001, 0.002, 0.003).pack(
        vehicle
    )
    return frame


def bench_parse(ctx: Context) -> Mapping[str, Measurement]:
    vehicle, gcs = mavlink_pair()
    frame = attitude_frame(vehicle)
    msg = gcs.parse_char(frame)
    if msg is None or msg.get_type() != "ATTITUDE":
        raise RuntimeError("pymavlink did not parse its own ATTITUDE frame")
    samples = time_calls(lambda: gcs.parse_char(frame), repeats=ctx.pick(30, 5))
    return {PARSE: Measurement(scale(samples, 1e6), {"frame_bytes": len(frame)})}


BENCHES = [
    Bench(
        "limits.timer",
        (
            RowSpec(
                TIMER,
                "ms",
                description="wake-up minus deadline, time.sleep until absolute deadlines at 250 Hz",
            ),
        ),
        bench_timer,
    ),
    Bench(
        "limits.timer_spin",
        (
            RowSpec(
                TIMER_SPIN,
                "ms",
                description="the same with sleep to 0.5 ms before the deadline, then a busy-wait",
            ),
        ),
        bench_timer_spin,
    ),
    Bench(
        "limits.udp",
        (RowSpec(UDP_RTT, "us", description="128-byte datagram to an echo process and back"),),
        bench_udp,
    ),
    Bench(
        "limits.parse",
        (RowSpec(PARSE, "us", description="MAVLink.parse_char of one ATTITUDE frame (v2)"),),
        bench_parse,
    ),
]
