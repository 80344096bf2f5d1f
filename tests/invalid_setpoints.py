"""Hostile law outputs and the checks of what reaches the wire (issue 14), shared by
tests/unit/test_invalid_setpoints.py (10,000) and tests/slow/test_invalid_setpoints_long.py
(100,000).
Not a test module (tests/ is on sys.path).
"""

from __future__ import annotations

import math
import random
from types import SimpleNamespace
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.autopilot import AutopilotKind, ThrustMap
from gcs.flight.core import FlightCore
from gcs.flight.pymavlink_port import PymavlinkPort
from gcs.laws.common import finish_attitude, finish_torque
from gcs.laws.validation import Limits, ThrustIntent
from gcs.link.codec import AttitudeTargetPacker
from gcs.types import AttitudeThrustSetpoint, TorqueThrustSetpoint, VehicleState
from gcs.vehicle_model import load_controller_model

MODEL = load_controller_model("ardrone")
LIMITS = Limits.from_model(MODEL, min_thrust_fraction=0.05, max_tilt_deg=None)
THRUST_MAP = ThrustMap(hover_thrust_norm=0.5, hover_thrust_n=MODEL.hover_thrust_n)
BATCH = 100
DECODE_EVERY = 10
DIAG = ((0.0,) * 3, (0.0,) * 3, (0.0,) * 4, (0.0,) * 4)


def hostile_intent(q: Any, thrust_n: float, yaw_rad: float) -> ThrustIntent:
    """The thrust intent a law with this (hostile) output would pass: its thrust along the
    body-down axis of its own quaternion, not normalised (NaN/inf/huge stay as they are), and
    the reference heading."""
    w, x, y, z = (float(c) for c in q)
    with np.errstate(all="ignore"):
        zb = (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))
        vec = (thrust_n * zb[0], thrust_n * zb[1], thrust_n * zb[2])
    return ThrustIntent(vec, yaw_rad, 0.0)


def _state(yaw_rad: float) -> VehicleState:
    q = np.array([math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)])
    return VehicleState(0.0, np.zeros(3), np.zeros(3), q, np.zeros(3))


def bad_attitude(rng: random.Random) -> tuple[list[float], list[float], float]:
    """A raw attitude output that breaks at least one rule."""
    kind = rng.choice(["nonfinite", "zero", "scaled", "tilt", "thrust", "rate"])
    yaw, axis = rng.uniform(-math.pi, math.pi), rng.uniform(0.0, 2 * math.pi)
    q = _tilted(rng.uniform(0.0, LIMITS.max_tilt_rad * 0.9), axis, yaw)
    omega = [rng.uniform(-1.0, 1.0) for _ in range(3)]
    thrust = rng.uniform(LIMITS.min_thrust_n, LIMITS.max_thrust_n)
    if kind == "nonfinite":
        vec = [*q, *omega, thrust]
        vec[rng.randrange(8)] = rng.choice([math.nan, math.inf, -math.inf])
        q, omega, thrust = vec[:4], vec[4:7], vec[7]
    elif kind == "zero":
        q = [0.0] * 4 if rng.random() < 0.5 else [rng.uniform(-1e-12, 1e-12) for _ in range(4)]
    elif kind == "scaled":
        k = rng.uniform(1e-9, 0.999) if rng.random() < 0.5 else 10 ** rng.uniform(0.001, 12)
        q = [c * k for c in q]
    elif kind == "tilt":
        q = _tilted(rng.uniform(LIMITS.max_tilt_rad * 1.01, math.pi), axis, yaw)
        if rng.random() < 0.5:
            q = [-c for c in q]  # the same rotation, w < 0
    elif kind == "thrust":
        low = -(10 ** rng.uniform(-3, 308)) if rng.random() < 0.3 else LIMITS.min_thrust_n * 0.99
        high = LIMITS.max_thrust_n * (1.01 + 10 ** rng.uniform(-3, 300))
        thrust = rng.choice([low, high, rng.uniform(0.0, LIMITS.min_thrust_n * 0.99)])
    else:
        omega = [rng.uniform(-1e3, 1e3) for _ in range(3)]
        omega[rng.randrange(3)] = rng.choice([1e3, -1e3, 1e308, -1e308])
    return q, omega, thrust


def _tilted(tilt_rad: float, axis_rad: float, yaw_rad: float) -> list[float]:
    """q_ned_frd: yaw, then a tilt of `tilt_rad` about a horizontal axis at `axis_rad`."""
    s, c = math.sin(tilt_rad / 2), math.cos(tilt_rad / 2)
    tilt = (c, s * math.cos(axis_rad), s * math.sin(axis_rad), 0.0)
    yw, yz = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    w, x, y, z = tilt
    return [yw * w - yz * z, yw * x - yz * y, yw * y + yz * x, yw * z + yz * w]


def _raw_is_bad(q: list[float], omega: list[float], thrust: float) -> bool:
    vals = [*q, *omega, thrust]
    if not all(math.isfinite(v) for v in vals):
        return True
    norm = math.sqrt(sum(c * c for c in q))
    if norm < 1e-9 or abs(norm - 1.0) > 1e-6:
        return True
    tilt = math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2) / norm**2)))
    rate = math.sqrt(sum(w * w for w in omega))
    return (tilt > LIMITS.max_tilt_rad + 1e-9 or rate > LIMITS.max_body_rate_rad_s
            or not LIMITS.min_thrust_n <= thrust <= LIMITS.max_thrust_n)  # fmt: skip


def _port(kind: AutopilotKind) -> Any:
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    link = SimpleNamespace(mav=mav, target_system=1, target_component=1)
    return SimpleNamespace(link=link, kind=kind, vehicle_now_s=lambda: 12.5)


CORE: Any = SimpleNamespace(thrust_map=THRUST_MAP, model=MODEL)
PORTS = {kind: _port(kind) for kind in (AutopilotKind.PX4, AutopilotKind.ARDUPILOT)}


def _on_the_wire(port: Any, encoded: Any, decode: bool) -> Any:
    """The message as encoded (a SET_ATTITUDE_TARGET comes as its validated arguments, packed
    at send time: gcs/link/codec.py AttitudeTargetPacker); with `decode`, the frame as packed
    (the packer's bytes for those), decoded by a fresh parser (what the vehicle reads: float32
    on the wire). Packing and parsing cost 10x the rest, so one frame in DECODE_EVERY goes the
    whole way."""
    if type(encoded) is tuple:
        packer = AttitudeTargetPacker(port.link.mav)
        msg = packer.cls(*encoded)
        frame = packer.pack(port.link.mav, encoded)
    else:
        msg = encoded
        frame = encoded.pack(port.link.mav)
    if not decode:
        return msg
    decoded = mavlink2.MAVLink(None).decode(bytearray(frame))
    assert decoded.get_type() == msg.get_type()
    return decoded


def _check_attitude_frame(msg: Any) -> None:
    q = [float(c) for c in msg.q]
    values = [*q, msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate, msg.thrust]
    assert all(math.isfinite(v) for v in values), values
    assert abs(math.sqrt(sum(c * c for c in q)) - 1.0) <= 1e-6
    tilt = math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2))))
    assert tilt <= LIMITS.max_tilt_rad + 1e-6
    assert 0.0 <= msg.thrust <= 1.0
    rates = (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate)
    assert math.sqrt(sum(r * r for r in rates)) <= LIMITS.max_body_rate_rad_s * (1 + 1e-6)


def attitude_batch(seed: int, yaw_rad: float) -> None:
    """BATCH hostile attitude outputs from `seed`, the vehicle at `yaw_rad`: all made safe."""
    rng = random.Random(seed)  # (st.randoms() records every call as a draw: minutes per run)
    state = _state(yaw_rad)
    for k, (q, omega, thrust) in enumerate(bad_attitude(rng) for _ in range(BATCH)):
        assert _raw_is_bad(q, omega, thrust)
        step = finish_attitude(
            q, omega, thrust, LIMITS, state, None, DIAG, hostile_intent(q, thrust, yaw_rad)
        )
        sp = step.setpoint
        assert isinstance(sp, AttitudeThrustSetpoint)
        # logged: the raw output kept as the law produced it, and the reason for the change
        assert np.array_equal(step.raw_setpoint.q_ned_frd, q, equal_nan=True)
        assert step.diagnostics.clamped and step.diagnostics.clamp_reason
        if not all(math.isfinite(v) for v in (*q, *omega, thrust)):
            # a safe hold: level, hover thrust, the measured yaw, no rate feed-forward
            assert sp.thrust_n == LIMITS.hover_thrust_n
            assert np.allclose(sp.q_ned_frd, state.q_ned_frd, atol=1e-9)
            assert not np.any(sp.omega_ff_frd_rad_s)
        assert LIMITS.min_thrust_n <= sp.thrust_n <= LIMITS.max_thrust_n
        cmd = FlightCore._command(CORE, sp, 0.1)
        for port in PORTS.values():
            encoded = PymavlinkPort.encode_setpoint(port, cmd)
            _check_attitude_frame(_on_the_wire(port, encoded, k % DECODE_EVERY == 0))


def bad_torque(rng: random.Random) -> tuple[float, list[float]]:
    """A raw torque-level output (smc4) with a non-finite or out-of-range value."""
    thrust = rng.uniform(LIMITS.min_thrust_n, LIMITS.max_thrust_n)
    torque = [rng.uniform(-1e-3, 1e-3) for _ in range(3)]
    where = rng.randrange(4)
    maxes = [LIMITS.max_thrust_n, *LIMITS.max_torque_frd_nm.tolist()]
    big = 10 ** rng.uniform(0.01, 300) * maxes[where] * rng.choice([1.0, -1.0])
    value = rng.choice([math.nan, math.inf, -math.inf, big, big])
    if where == 0:
        thrust = value
    else:
        torque[where - 1] = value
    return thrust, torque


def torque_batch(seed: int) -> None:
    """BATCH hostile torque-level outputs from `seed`: all made safe."""
    rng = random.Random(seed)
    measured_q = (1.0, 0.0, 0.0, 0.0)
    port = PORTS[AutopilotKind.PX4]
    for k, (thrust, torque) in enumerate(bad_torque(rng) for _ in range(BATCH)):
        step = finish_torque(thrust, torque, LIMITS, measured_q, None, DIAG)
        sp = step.setpoint
        assert isinstance(sp, TorqueThrustSetpoint)
        assert step.diagnostics.clamped and step.diagnostics.clamp_reason
        cmd = FlightCore._command(CORE, sp, 0.0)
        msg = _on_the_wire(port, PymavlinkPort.encode_setpoint(port, cmd), k % DECODE_EVERY == 0)
        controls = [float(c) for c in msg.controls[:4]]
        assert all(math.isfinite(c) for c in msg.controls), list(msg.controls)
        assert max(abs(c) for c in controls[:3]) <= 1.0 and 0.0 <= controls[3] <= 1.0
