"""Synthetic but realistic flights for tests and benchmarks of the logging path.

A vehicle follows a horizontal circle with small deterministic disturbances; a tiny pure PD law
(`DemoLaw`, deterministic like the real laws) computes attitude/thrust setpoints; the MAVLink
traffic is what an offboard flight exchanges at the control rate (ATTITUDE_QUATERNION and
LOCAL_POSITION_NED in, SET_ATTITUDE_TARGET out, HEARTBEATs at 1 Hz), as real pymavlink frames.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from gcs.flightlog.records import ControllerStepRecord
from gcs.flightlog.writer import FlightLogWriter
from gcs.laws.base import ControlLaw, LawDiagnostics, LawStep, OutputKind
from gcs.types import AttitudeThrustSetpoint, VehicleState
from trajectories import FlatOutput

DEMO_VEHICLE_TOML = """[vehicle]
name = "demo"
mass_kg = 0.5
gravity_m_s2 = 9.81
arm_length_m = 0.175
inertia_kg_m2 = [0.002, 0.002, 0.004]
max_collective_thrust_n = 9.81
thrust_model_factor = 0.0
max_tilt_deg = 35.0
max_body_rate_rad_s = 6.0
max_torque_frd_nm = [0.607, 0.607, 0.0785]
"""

DEMO_GAINS_TOML = """[demo]
kp = 4.0
kd = 2.5
"""


@dataclass(frozen=True)
class DemoLaw:
    """A pure position PD law with an integrator-like counter as its explicit state.

    Only for exercising the log/verify machinery; it has the ControlLaw interface.
    """

    mass_kg: float = 0.5
    g: float = 9.81
    kp: float = 4.0
    kd: float = 2.5
    max_thrust_n: float = 9.0

    @property
    def name(self) -> str:
        return "demo"

    @property
    def output_kind(self) -> OutputKind:
        return "attitude"

    def initial_state(self) -> Any:
        return 0

    def step(self, law_state: Any, state: VehicleState, ref: FlatOutput) -> LawStep:
        e = state.pos_ned_m - ref.pos_ned_m
        ev = state.vel_ned_m_s - ref.vel_ned_m_s
        acc = ref.acc_ned_m_s2 - self.kp * e - self.kd * ev
        f = self.mass_kg * (acc - np.array([0.0, 0.0, self.g]))  # force along -z_body
        thrust = float(np.linalg.norm(f))
        pitch = math.atan2(-f[0], -f[2])
        roll = math.atan2(f[1], -f[2])
        q = np.array(
            [
                math.cos(roll / 2) * math.cos(pitch / 2),
                math.sin(roll / 2) * math.cos(pitch / 2),
                math.cos(roll / 2) * math.sin(pitch / 2),
                -math.sin(roll / 2) * math.sin(pitch / 2),
            ]
        )
        raw = AttitudeThrustSetpoint(q, np.zeros(3), thrust)
        clamped = thrust > self.max_thrust_n
        sp = AttitudeThrustSetpoint(q, np.zeros(3), min(thrust, self.max_thrust_n))
        s = ev + self.kp / self.kd * e
        diag = LawDiagnostics(
            pos_err_ned_m=e,
            vel_err_ned_m_s=ev,
            sliding_surface=np.append(s, np.nan),
            v=np.append(acc, np.nan),
            clamped=clamped,
            clamp_reason="thrust" if clamped else "",
        )
        return LawStep(sp, raw, int(law_state) + 1, diag)


def demo_law_factory(law_name: str, model: Any, gains_file: Any) -> DemoLaw:
    """Same signature as gcs.laws.make_law; ignores its inputs (tests/benchmarks only)."""
    return DemoLaw()


def _pack(link: Any, msg: Any) -> bytes:
    """Frame `msg` with the link's next sequence number (what MAVLink.send would do)."""
    raw = bytes(msg.pack(link))
    link.seq = (link.seq + 1) % 256
    return raw


@dataclass(frozen=True)
class SyntheticStep:
    t_ns: int
    record: ControllerStepRecord
    frames: list[tuple[str, bytes, Any]]  # (direction, raw frame, pymavlink message)


def synthetic_steps(
    duration_s: float,
    rate_hz: float = 250.0,
    *,
    t0_ns: int = 1_000_000_000_000,
    law: ControlLaw | None = None,
    drop_rx_every: int = 0,
    clock: Callable[[], int] | None = None,
) -> Iterator[SyntheticStep]:
    """Control steps of a circle flight; `clock` (ns) replaces the simulated time stamps.

    `drop_rx_every` > 0 skips every n-th received frame's sequence number (simulated link loss).
    """
    law = law if law is not None else DemoLaw()
    law_state = law.initial_state()
    vehicle = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs_link = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    rng = np.random.default_rng(7)
    n = round(duration_s * rate_hz)
    dt = 1.0 / rate_hz
    radius, omega = 2.0, 0.5
    rx_count = 0
    for k in range(n):
        t = k * dt
        t_ns = clock() if clock is not None else t0_ns + round(t * 1e9)
        phase = "takeoff" if t < 0.2 * duration_s else "track" if t < 0.8 * duration_s else "land"
        c, s = math.cos(omega * t), math.sin(omega * t)
        ref = FlatOutput(
            t,
            np.array([radius * c, radius * s, -1.5]),
            np.array([-radius * omega * s, radius * omega * c, 0.0]),
            np.array([-radius * omega**2 * c, -radius * omega**2 * s, 0.0]),
            np.array([radius * omega**3 * s, -radius * omega**3 * c, 0.0]),
            np.array([radius * omega**4 * c, radius * omega**4 * s, 0.0]),
            0.0,
            0.0,
            0.0,
        )
        state = VehicleState(
            t + 0.0007,
            ref.pos_ned_m + rng.normal(0.0, 0.05, 3),
            ref.vel_ned_m_s + rng.normal(0.0, 0.05, 3),
            np.array([1.0, 0.0, 0.0, 0.0]) + np.append(0.0, rng.normal(0.0, 0.01, 3)),
            rng.normal(0.0, 0.1, 3),
        )
        state = VehicleState(
            state.t_s,
            state.pos_ned_m,
            state.vel_ned_m_s,
            state.q_ned_frd / np.linalg.norm(state.q_ned_frd),
            state.omega_frd_rad_s,
        )
        out = law.step(law_state, state, ref)
        law_state = out.law_state
        rec = ControllerStepRecord(
            t_vehicle_s=state.t_s,
            law=law.name,
            phase=phase,
            state=state,
            reference=ref,
            raw_setpoint=out.raw_setpoint,
            setpoint=out.setpoint,
            diagnostics=out.diagnostics,
            deadline_lateness_s=float(abs(rng.normal(0.0, 2e-4))),
            compute_time_s=float(abs(rng.normal(1e-4, 1e-5))),
        )
        frames: list[tuple[str, bytes, Any]] = []
        boot_ms = int(t * 1000)
        q = state.q_ned_frd
        w = state.omega_frd_rad_s
        p, v = state.pos_ned_m, state.vel_ned_m_s
        incoming = [
            vehicle.attitude_quaternion_encode(boot_ms, *map(float, q), *map(float, w)),
            vehicle.local_position_ned_encode(boot_ms, *map(float, p), *map(float, v)),
        ]
        if k % int(rate_hz) == 0:
            incoming.append(vehicle.heartbeat_encode(2, 12, 129, 6 << 16, 4))
        for m in incoming:
            rx_count += 1
            if drop_rx_every and rx_count % drop_rx_every == 0:
                _pack(vehicle, m)  # this sequence number never arrives
            frames.append(("in", _pack(vehicle, m), m))
        sp = out.setpoint
        assert isinstance(sp, AttitudeThrustSetpoint)
        sat = gcs_link.set_attitude_target_encode(
            boot_ms, 1, 1, 0, [float(x) for x in sp.q_ned_frd], 0.0, 0.0, 0.0,
            min(sp.thrust_n / 9.81, 1.0),
        )  # fmt: skip
        frames.append(("out", _pack(gcs_link, sat), sat))
        if k % int(rate_hz) == 0:
            hb = gcs_link.heartbeat_encode(6, 8, 0, 0, 0)
            frames.append(("out", _pack(gcs_link, hb), hb))
        yield SyntheticStep(t_ns, rec, frames)


def write_step(writer: FlightLogWriter, step: SyntheticStep) -> None:
    """Log one step the way the flight loop does: frames, the controller step, pose, reference."""
    for direction, raw, msg in step.frames:
        writer.mavlink(direction, step.t_ns, raw, msg)  # type: ignore[arg-type]
    writer.controller_step(step.t_ns, step.record)
    writer.vehicle_pose(step.t_ns, step.record.state.pos_ned_m, step.record.state.q_ned_frd)
    writer.reference_point(step.t_ns, step.record.reference.pos_ned_m)


def write_metadata(writer: FlightLogWriter, law_name: str = "demo") -> None:
    """The metadata records `gcs fly` writes, with demo contents."""
    writer.metadata("mission", {"path": "<synthetic>", "toml": "[mission]\nname = 'circle'\n"})
    writer.metadata("vehicle", {"path": "<demo>", "toml": DEMO_VEHICLE_TOML})
    writer.metadata("gains", {"path": "<demo>", "toml": DEMO_GAINS_TOML})
    writer.metadata("law", {"name": law_name})
    writer.metadata("software", {"flatsmc": "synthetic"})


def write_synthetic_flight(
    writer: FlightLogWriter, duration_s: float, rate_hz: float = 250.0, **kw: Any
) -> int:
    """A whole synthetic flight into `writer` (not closed); returns the number of steps."""
    write_metadata(writer)
    n = 0
    last_phase = ""
    for step in synthetic_steps(duration_s, rate_hz, **kw):
        if n == 0:
            writer.phase(step.t_ns, step.record.phase)
            pts = [[2.0 * math.cos(a), 2.0 * math.sin(a), -1.5] for a in np.linspace(0, 6.3, 64)]
            writer.planned_path(step.t_ns, pts)
            writer.event(step.t_ns, "info", "synthetic flight started")
        elif step.record.phase != last_phase:
            writer.phase(step.t_ns, step.record.phase)
        last_phase = step.record.phase
        write_step(writer, step)
        n += 1
    return n
