"""What the batched laws take and give: N vehicles' states, references and setpoints.

A batched law is built from the N scalar law objects of a batch (`gcs.laws.make_law` with each
sample's gains), so gains parsing and checking stay in one place and any gains term of a
sample reaches its vehicle; it then steps all N at once with the scalar law's maths on arrays
(`gcs.sweep.laws.vmath`). A new law or law variant is one more entry in
`gcs.sweep.laws.BATCHED_LAWS`; a law without a batched form runs on the one-by-one engine.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from gcs.sweep.laws.vmath import V3, A, B, Q
from trajectories import FlatOutput, FlatOutputBatch


@dataclass(frozen=True, eq=False)
class BatchState:
    """What the law sees of N vehicles at time `t_s` (NED, FRD; one (N,) array per component)."""

    t_s: float
    pos: V3
    vel: V3
    q: Q
    omega: V3


@dataclass(frozen=True, eq=False)
class BatchRef:
    """N flat-output references (one (N,) array per component)."""

    pos: V3
    vel: V3
    acc: V3
    jerk: V3
    snap: V3
    yaw: A
    yaw_rate: A
    yaw_acc: A

    @staticmethod
    def from_flat(ref: FlatOutput, n: int) -> BatchRef:
        """One reference shared by N vehicles."""

        def v3(v: Any) -> V3:
            a = np.asarray(v, dtype=float)
            return (np.full(n, a[0]), np.full(n, a[1]), np.full(n, a[2]))

        return BatchRef(
            v3(ref.pos_ned_m),
            v3(ref.vel_ned_m_s),
            v3(ref.acc_ned_m_s2),
            v3(ref.jerk_ned_m_s3),
            v3(ref.snap_ned_m_s4),
            np.full(n, ref.yaw_rad),
            np.full(n, ref.yaw_rate_rad_s),
            np.full(n, ref.yaw_acc_rad_s2),
        )

    @staticmethod
    def from_batch(b: FlatOutputBatch) -> BatchRef:
        """One reference per vehicle (row i for vehicle i)."""

        def v3(a: A) -> V3:
            return (a[:, 0].copy(), a[:, 1].copy(), a[:, 2].copy())

        return BatchRef(
            v3(b.pos_ned_m),
            v3(b.vel_ned_m_s),
            v3(b.acc_ned_m_s2),
            v3(b.jerk_ned_m_s3),
            v3(b.snap_ned_m_s4),
            b.yaw_rad.copy(),
            b.yaw_rate_rad_s.copy(),
            b.yaw_acc_rad_s2.copy(),
        )

    def derivative(self, k: int) -> V3:
        return (self.pos, self.vel, self.acc, self.jerk, self.snap)[k]


@dataclass(frozen=True, eq=False)
class BatchOut:
    """The validated setpoints of N vehicles (attitude laws: q, omega_ff; torque: torque)."""

    thrust_n: A
    raw_thrust_n: A
    clamped: B
    q: Q | None = None
    omega_ff: V3 | None = None
    torque: V3 | None = None


class BatchLaw(Protocol):
    name: str
    output_kind: str

    def initial_state(self) -> Any: ...

    def step(self, law_state: Any, state: BatchState, ref: BatchRef) -> tuple[BatchOut, Any]: ...


def time_step(prev_t_s: float | None, t_s: float) -> float:
    """`gcs.laws.common.time_step` (every vehicle of a batch shares the clock)."""
    if prev_t_s is None:
        return 0.0
    dt = t_s - prev_t_s
    return dt if dt > 0.0 and np.isfinite(dt) else 0.0


def stack(values: list[Any]) -> tuple[A, ...]:
    """Per-vehicle gain vectors (each (k,)) as k arrays of shape (N,)."""
    arr = np.array([np.asarray(v, dtype=float) for v in values])
    return tuple(arr[:, j].copy() for j in range(arr.shape[1]))


def switch(name: str, s: A, tau: A) -> A:
    """`gcs.laws.gains.switching_function` on arrays."""
    if name == "boundary":
        out: A = s / (np.abs(s) + tau)
        return out
    if name == "tanh":
        return np.tanh(s / tau)
    return np.where(s > 0.0, 1.0, np.where(s < 0.0, -1.0, s))
