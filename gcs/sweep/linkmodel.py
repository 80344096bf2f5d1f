"""The in-process link: telemetry delay, jitter and loss, modelled on the measurement path.

Model (the same in the one-by-one and the batched engine; all times on the vehicle clock):
- the vehicle's estimator produces one measurement at every control instant t_j (truth plus the
  configured sensor noise, `Simulator.measure`);
- measurement j reaches the ground station after `delay_s + jitter_s * U_j` (U_j uniform in
  [0, 1)) unless it is lost (probability `loss`, i.i.d.); latencies are rounded to whole ns;
- at control instant t_k the law gets the newest measurement (largest t_j) that has arrived
  by t_k, or the first measurement while none has; as `gcs fly` does (latency hiding,
  `gcs.flight.extrapolate`), it is moved forward to t_k at constant velocity and body rate,
  by at most `MAX_EXTRAPOLATION_S`, and stamped t_k;
- the setpoint computed at t_k acts at once (the uplink is not modelled: `delay_ms` is the
  whole measurement-to-actuation latency).
U_j and the loss draws come from the sample's own stream (`link_rng`), one (U, loss) pair per
control step drawn up front, so a flight does not depend on how it is batched.

With delay, jitter and loss all zero the link is transparent: the law sees exactly what the
simulator measured (same object), so the one-by-one path is today's `gcs.sim` unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.types import FloatArray
from sitl_plant.simulator import Measurement

MAX_EXTRAPOLATION_S = 0.2  # as gcs.flight.MAX_EXTRAPOLATION_S


@dataclass(frozen=True)
class LinkConfig:
    """Telemetry latency `delay_s` + U(0, `jitter_s`), loss probability `loss`."""

    delay_s: float = 0.0
    jitter_s: float = 0.0
    loss: float = 0.0

    @property
    def transparent(self) -> bool:
        return self.delay_s == 0.0 and self.jitter_s == 0.0 and self.loss == 0.0


def link_rng(seed: int) -> np.random.Generator:
    """The sample's link stream: the third child of its seed (the simulator uses the first two
    for wind and noise)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,)))


def used_indices(link: LinkConfig, seed: int, n: int, dt_ns: int) -> np.ndarray[Any, Any]:
    """For each control step k < n, the index of the measurement the law gets (see module)."""
    if link.transparent:
        return np.arange(n)
    draws = link_rng(seed).random((n, 2))
    latency_ns = np.rint((link.delay_s + link.jitter_s * draws[:, 0]) * 1e9).astype(np.int64)
    arrival_ns = np.arange(n, dtype=np.int64) * dt_ns + latency_ns
    ok = draws[:, 1] >= link.loss
    step = -(-arrival_ns // dt_ns)  # first control instant at or after the arrival
    newest = np.full(n, -1, dtype=np.int64)
    j = np.nonzero(ok & (step < n))[0]
    np.maximum.at(newest, step[j], j)
    out: np.ndarray[Any, Any] = np.maximum(np.maximum.accumulate(newest), 0)
    return out


def extrapolate_f(
    pos: list[float], vel: list[float], q: list[float], w: list[float], dt: float
) -> tuple[list[float], list[float]]:
    """(pos, q) moved forward by dt at constant velocity and body rate (q exact for a constant
    rate: q * (cos(|w| dt/2), sin(|w| dt/2) w/|w|), renormalised)."""
    p = [pos[0] + vel[0] * dt, pos[1] + vel[1] * dt, pos[2] + vel[2] * dt]
    wn = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    if wn < 1e-12:
        return p, list(q)
    half = 0.5 * wn * dt
    c, s = math.cos(half), math.sin(half) / wn
    bx, by, bz = s * w[0], s * w[1], s * w[2]
    aw, ax, ay, az = q
    rw = aw * c - ax * bx - ay * by - az * bz
    rx = aw * bx + ax * c + ay * bz - az * by
    ry = aw * by - ax * bz + ay * c + az * bx
    rz = aw * bz + ax * by - ay * bx + az * c
    inv = 1.0 / math.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
    if rw < 0.0:
        inv = -inv
    return p, [rw * inv, rx * inv, ry * inv, rz * inv]


@dataclass
class LinkedSimulator:
    """A `gcs.sim.SimulatorLike` around a `sitl_plant` Simulator applying the link model to
    `measure()` and the hover thrust scale to attitude setpoints. It passes the simulator's
    `truth` through, so `gcs.sim.run_closed_loop` records the true state next to each
    measurement (`SimResult.truth_*`). One `measure()` per control step."""

    sim: Any
    link: LinkConfig
    seed: int
    n_steps: int
    dt_ns: int
    thrust_scale: float = 1.0

    def __post_init__(self) -> None:
        self._used = used_indices(self.link, self.seed, self.n_steps, self.dt_ns)
        self._history: list[Measurement] = []

    @property
    def t_ns(self) -> int:
        return int(self.sim.t_ns)

    @property
    def truth(self) -> Any:
        """The simulator's true state now (what the vehicle really does)."""
        return self.sim.truth

    def measure(self) -> Any:
        m = self.sim.measure()
        if self.link.transparent:
            return m
        k = len(self._history)
        self._history.append(m)
        j = int(self._used[min(k, self.n_steps - 1)])
        src = self._history[j]
        dt = min((m.t_ns - src.t_ns) * 1e-9, MAX_EXTRAPOLATION_S)
        if dt <= 0.0:
            return src
        pos, q = extrapolate_f(
            src.pos_ned_m.tolist(),
            src.vel_ned_m_s.tolist(),
            src.q_ned_frd.tolist(),
            src.omega_frd_rad_s.tolist(),
            dt,
        )
        return Measurement(
            m.t_ns,
            np.array(pos),
            src.vel_ned_m_s,
            np.array(q),
            src.omega_frd_rad_s,
            src.specific_force_frd_m_s2,
            src.landed,
        )

    def advance(self, duration_ns: int) -> None:
        self.sim.advance(duration_ns)

    def command_torque(self, thrust_n: float, torque_frd_nm: FloatArray) -> None:
        self.sim.command_torque(thrust_n, torque_frd_nm)

    def command_attitude(
        self, q_ned_frd: FloatArray, thrust_n: float, omega_ff_frd_rad_s: FloatArray | None = None
    ) -> None:
        if self.thrust_scale != 1.0:
            thrust_n = thrust_n * self.thrust_scale
        self.sim.command_attitude(q_ned_frd, thrust_n, omega_ff_frd_rad_s)
