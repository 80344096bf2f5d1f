"""Peers, where they install from PyPI, measured beside ours on this machine.

- RotorPy (PyPI `rotorpy`, not a project dependency: `pip install rotorpy` to measure it): the
  paper mission flown by RotorPy's SE3 controller in RotorPy's own simulator (its Hummingbird,
  0.5 kg like the AR.Drone; 100 Hz control as in RotorPy's examples), wall time and RMS
  position error; beside it, ours in-process on the same mission at 100 Hz: our `Simulator`
  (1 kHz physics, PX4-style attitude loop) under our `se3` and `smc2` laws.
- MAVSDK-Python (`mavsdk`, a project dependency): its Offboard.set_attitude stream at its best
  achievable rate against our emulator, beside our own pymavlink stream (gcs.link.codec +
  UDP send) at its best rate. Both go through the same counting relay on 127.0.0.1, which
  counts the SET_ATTITUDE_TARGET frames that actually leave each client.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

from benchmarks.harness import Bench, Context, Measurement, RowSpec, Skip, require
from benchmarks.procs import LOOPBACK, free_udp_port, script, spawned, stop

RP_WALL = "peers.rotorpy_se3_wall"
RP_RMS = "peers.rotorpy_se3_rms_pos_err"
OURS_SE3_WALL = "peers.ours_se3_inprocess_wall"
OURS_SE3_RMS = "peers.ours_se3_inprocess_rms_pos_err"
OURS_SMC2_WALL = "peers.ours_smc2_inprocess_wall"
OURS_SMC2_RMS = "peers.ours_smc2_inprocess_rms_pos_err"
MAVSDK_RATE = "peers.mavsdk_offboard_attitude_stream_rate"
PYMAV_RATE = "peers.pymavlink_attitude_stream_rate"
CONTROL_HZ = 100.0


def _ned_to_up(v: Any) -> Any:
    """NED -> RotorPy's z-up world (a proper rotation by pi about north: x, -y, -z)."""
    a = np.asarray(v, dtype=float)
    return np.array([a[0], -a[1], -a[2]])


def fly_rotorpy(traj: Any, t_end: float) -> tuple[float, float]:
    """(wall s, RMS position error m) of RotorPy SE3 + Multirotor on `traj`."""
    try:
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.vehicles.hummingbird_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except Exception as exc:
        raise Skip(f"rotorpy is not importable ({type(exc).__name__}: {exc})") from None
    vehicle = Multirotor(quad_params)
    controller = SE3Control(quad_params)
    state = {k: np.array(v, dtype=float) for k, v in vehicle.initial_state.items()}
    start = traj.sample(traj.t0_s)
    state["x"] = _ned_to_up(start.pos_ned_m)
    dt = 1.0 / CONTROL_HZ
    n = round(t_end / dt)
    err2: list[float] = []
    t0 = time.perf_counter()
    for k in range(n):
        t = k * dt
        ref = traj.sample(traj.t0_s + t)
        flat = {
            "x": _ned_to_up(ref.pos_ned_m),
            "x_dot": _ned_to_up(ref.vel_ned_m_s),
            "x_ddot": _ned_to_up(ref.acc_ned_m_s2),
            "x_dddot": _ned_to_up(ref.jerk_ned_m_s3),
            "x_ddddot": _ned_to_up(ref.snap_ned_m_s4),
            "yaw": -float(ref.yaw_rad),
            "yaw_dot": -float(ref.yaw_rate_rad_s),
            "yaw_ddot": -float(ref.yaw_acc_rad_s2),
        }
        err2.append(float(np.sum((state["x"] - flat["x"]) ** 2)))
        control = controller.update(t, state, flat)
        state = vehicle.step(state, control, dt)
    wall = time.perf_counter() - t0
    return wall, float(np.sqrt(np.mean(err2)))


def fly_ours(traj: Any, t_end: float, law_name: str) -> tuple[float, float]:
    """(wall s, RMS position error m) of our law + Simulator in-process, 100 Hz control."""
    laws = require("gcs.laws", "make_law")
    vm = require("gcs.vehicle_model", "load_controller_model")
    types = require("gcs.types", "VehicleState", "AttitudeThrustSetpoint")
    sim_mod = require("sitl_plant.simulator", "Simulator")
    params_mod = require("sitl_plant.params", "load_plant_params")
    physics = require("sitl_plant.physics", "RigidBodyState")
    law = laws.make_law(law_name, vm.load_controller_model("ardrone"))
    if law.output_kind != "attitude":
        raise Skip(f"{law_name} is not an attitude law")
    params = params_mod.load_plant_params("ardrone")
    start = traj.sample(traj.t0_s)
    sim = sim_mod.Simulator(
        params,
        physics_rate_hz=1000.0,
        initial_state=physics.RigidBodyState.at_rest(start.pos_ned_m),
    )
    dt_ns = round(1e9 / CONTROL_HZ)
    n = round(t_end * CONTROL_HZ)
    law_state = law.initial_state()
    err2: list[float] = []
    t0 = time.perf_counter()
    for k in range(n):
        truth = sim.truth
        t = k / CONTROL_HZ
        state = types.VehicleState(
            t, truth.pos_ned_m, truth.vel_ned_m_s, truth.q_ned_frd, truth.omega_frd_rad_s
        )
        ref = traj.sample(traj.t0_s + t)
        err2.append(float(np.sum((np.asarray(state.pos_ned_m) - ref.pos_ned_m) ** 2)))
        step = law.step(law_state, state, ref)
        law_state = step.law_state
        sp = step.setpoint
        sim.command_attitude(sp.q_ned_frd, float(sp.thrust_n), sp.omega_ff_frd_rad_s)
        sim.advance(dt_ns)
    wall = time.perf_counter() - t0
    return wall, float(np.sqrt(np.mean(err2)))


def bench_mission_peers(ctx: Context) -> Mapping[str, Measurement | str]:
    mission_mod = require("gcs.mission", "load_mission", "DEFAULT_MISSION")
    traj = mission_mod.load_mission(mission_mod.DEFAULT_MISSION).trajectory
    t_end = float(traj.duration_s) + 1.0
    runs = ctx.pick(3, 1)
    out: dict[str, Measurement | str] = {}
    extra = {"mission_s": t_end, "control_hz": CONTROL_HZ, "runs": runs}
    try:
        rp = [fly_rotorpy(traj, t_end) for _ in range(runs)]
        out[RP_WALL] = Measurement([w for w, _ in rp], {**extra, "vehicle": "rotorpy hummingbird"})
        out[RP_RMS] = Measurement([e for _, e in rp], {**extra, "vehicle": "rotorpy hummingbird"})
    except Skip as exc:
        out[RP_WALL] = out[RP_RMS] = str(exc)
    for law, wall_row, rms_row in (
        ("se3", OURS_SE3_WALL, OURS_SE3_RMS),
        ("smc2", OURS_SMC2_WALL, OURS_SMC2_RMS),
    ):
        try:
            ours = [fly_ours(traj, t_end, law) for _ in range(runs)]
        except Skip as exc:
            out[wall_row] = out[rms_row] = str(exc)
            continue
        ex = {**extra, "vehicle": "flatsmc ardrone (nominal)"}
        out[wall_row] = Measurement([w for w, _ in ours], ex)
        out[rms_row] = Measurement([e for _, e in ours], ex)
    return out


_RELAY = r"""
import select, signal, socket, sys
signal.signal(signal.SIGINT, lambda *a: sys.exit(0))
plant = ("127.0.0.1", int(sys.argv[1]))
a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); a.bind(("127.0.0.1", 0))
b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); b.bind(("127.0.0.1", 0))
for s in (a, b):
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
print(a.getsockname()[1], flush=True)
client = None
count = 0
while True:
    r, _, _ = select.select([a, b, sys.stdin], [], [], 30.0)
    if not r:
        break
    for s in r:
        if s is sys.stdin:
            line = sys.stdin.readline()
            if not line or line.startswith("q"):
                sys.exit(0)
            print(count, flush=True)
            if line.startswith("r"):
                count = 0
            continue
        data, addr = s.recvfrom(4096)
        if s is a:
            client = addr
            i = 0
            while i + 10 <= len(data):
                if data[i] == 0xFD:
                    n = data[i + 1]
                    if data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16 == 82:
                        count += 1
                    i += 12 + n + (13 if data[i + 2] & 1 else 0)
                elif data[i] == 0xFE:
                    if data[i + 5] == 82:
                        count += 1
                    i += 8 + data[i + 1]
                else:
                    break
            b.sendto(data, plant)
        elif client is not None:
            a.sendto(data, client)
"""


@contextlib.contextmanager
def counting_relay(plant_port: int) -> Iterator[tuple[int, Any]]:
    """A relay process client <-> plant; yields (its client-side port, count(reset) fn)."""
    proc = subprocess.Popen(
        [sys.executable, "-u", "-c", _RELAY, str(plant_port)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        assert proc.stdin is not None and proc.stdout is not None
        port = int(proc.stdout.readline().strip() or 0)
        if port == 0:
            raise RuntimeError("the counting relay did not start")

        def count(reset: bool = True) -> int:
            assert proc.stdin is not None and proc.stdout is not None
            proc.stdin.write("r\n" if reset else "c\n")
            proc.stdin.flush()
            return int(proc.stdout.readline().strip())

        yield port, count
    finally:
        with contextlib.suppress(Exception):
            if proc.stdin is not None:
                proc.stdin.write("q\n")
                proc.stdin.flush()
        stop(proc)
        for stream in (proc.stdin, proc.stdout):
            if stream is not None:
                with contextlib.suppress(Exception):
                    stream.close()


def _pymavlink_stream(port: int, duration_s: float) -> None:
    """Our stream: validated SET_ATTITUDE_TARGET encode + pack + send, as fast as it goes."""
    import socket

    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    codec = require("gcs.link.codec", "encode_attitude_target")
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    rates = np.zeros(3)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.connect((LOOPBACK, port))
        s.send(mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav))
        t_end = time.perf_counter() + duration_s
        k = 0
        while time.perf_counter() < t_end:
            msg = codec.encode_attitude_target(mav, 1, 1, k, q, rates, 0.5)
            s.send(msg.pack(mav))
            mav.seq = (mav.seq + 1) % 256
            k += 1


def _mavsdk_stream(port: int, duration_s: float) -> str | None:
    """MAVSDK's stream: Offboard.set_attitude in a tight loop; None if it ran, else why not."""
    try:
        from mavsdk import ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.offboard import Attitude, Offboard
    except Exception as exc:
        return f"mavsdk (sync API) is not importable ({type(exc).__name__}: {exc})"
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    m = Mavsdk(cfg)
    try:
        m.add_any_connection(f"udpout://{LOOPBACK}:{port}")
        system = m.first_autopilot(10.0)
        if system is None:
            return "MAVSDK found no autopilot within 10 s"
        offboard = Offboard(system)
        sp = Attitude(0.0, 0.0, 0.0, 0.5)
        t_end = time.perf_counter() + duration_s
        while time.perf_counter() < t_end:
            offboard.set_attitude(sp)
    finally:
        m.destroy()
    return None


def bench_stream(ctx: Context) -> Mapping[str, Measurement | str]:
    require("sitl_plant.cli", "main")
    argv = script("sitl-plant")
    duration = ctx.pickf(3.0, 1.0)
    runs = ctx.pick(3, 1)
    port = free_udp_port()
    cmd = [*argv, "--listen", f"udpin:{LOOPBACK}:{port}", "--autopilot", "px4"]
    out: dict[str, Measurement | str] = {}
    with (
        spawned(cmd, ready="sitl-plant: listening on", ready_timeout_s=30.0),
        counting_relay(port) as (relay_port, count),
    ):
        ours: list[float] = []
        theirs: list[float] = []
        why: str | None = None
        for _ in range(runs):
            count(True)
            _pymavlink_stream(relay_port, duration)
            time.sleep(0.05)
            ours.append(count(True) / duration)
            if why is None:
                count(True)
                t0 = time.perf_counter()
                why = _mavsdk_stream(relay_port, duration)
                elapsed = max(time.perf_counter() - t0, duration)
                time.sleep(0.05)
                n = count(True)
                if why is None:
                    theirs.append(n / duration if elapsed < duration + 15 else n / elapsed)
        extra = {"stream_s": duration, "runs": runs, "counted_at": "relay on 127.0.0.1"}
        out[PYMAV_RATE] = Measurement(ours, extra)
        out[MAVSDK_RATE] = why if why is not None else Measurement(theirs, extra)
    return out


BENCHES = [
    Bench(
        "peers.mission",
        (
            RowSpec(RP_WALL, "s", description="RotorPy SE3 + Multirotor, paper mission + 1 s"),
            RowSpec(RP_RMS, "m", description="RotorPy SE3 RMS position error on the mission"),
            RowSpec(OURS_SE3_WALL, "s", description="our se3 + Simulator in-process, same"),
            RowSpec(OURS_SE3_RMS, "m", description="our se3 RMS position error"),
            RowSpec(OURS_SMC2_WALL, "s", description="our smc2 + Simulator in-process, same"),
            RowSpec(OURS_SMC2_RMS, "m", description="our smc2 RMS position error"),
        ),
        bench_mission_peers,
    ),
    Bench(
        "peers.stream",
        (
            RowSpec(
                MAVSDK_RATE, "Hz", description="MAVSDK Offboard.set_attitude, best rate reached"
            ),
            RowSpec(PYMAV_RATE, "Hz", description="our validated pymavlink stream, best rate"),
        ),
        bench_stream,
    ),
]
