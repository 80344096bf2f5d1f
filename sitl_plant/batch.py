"""Vectorised truth model for N vehicles of one type at once (numpy arrays, leading axis N).

`BatchSimulator`: N vehicles with torque-level commands (thrust + body torque per vehicle), the
benchmark's batched row; the same numbers per vehicle as `physics.rk4_step_f`,
`ground_contact.ground_contact_f` and `mixer.mix_f` (the batched cores below do the work).

`BatchVehicles` (re-exported here, the import path `gcs sweep` uses) is the whole `Simulator`
for N vehicles at once: `sitl_plant/batch_vehicles.py`, with its inner loops in
`batch_control.py`, its integration steps in `batch_rigid_body.py`, its ground contact in
`batch_contact.py` and its wind and noise in `batch_environment.py`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flightdefs.rotations import FloatArray
from sitl_plant.batch_contact import BatchContactCoeffs, Mask, ground_contact_many
from sitl_plant.batch_control import batch_mix_f
from sitl_plant.batch_rigid_body import batch_rk4_f
from sitl_plant.batch_vehicles import BatchVehicles, coeff_arrays
from sitl_plant.ground_contact import contact_coeffs
from sitl_plant.mixer import mixer_coeffs
from sitl_plant.params import PlantParams
from sitl_plant.physics import RigidBodyState

__all__ = [
    "BatchSimulator",
    "BatchState",
    "BatchVehicles",
    "batch_mix",
]


@dataclass(frozen=True, eq=False)
class BatchState:
    """N rigid-body states: pos/vel (N, 3) NED, q (N, 4) q_ned_frd, omega (N, 3) FRD,
    rotor thrusts (N, 4)."""

    # RigidBodyState's fields on purpose (duplicates: deliberate; N rows each), see `vehicle`.

    pos_ned_m: FloatArray
    vel_ned_m_s: FloatArray
    q_ned_frd: FloatArray
    omega_frd_rad_s: FloatArray
    motor_thrust_n: FloatArray

    @staticmethod
    def from_states(states: list[RigidBodyState]) -> BatchState:
        return BatchState(
            np.array([s.pos_ned_m for s in states], dtype=float),
            np.array([s.vel_ned_m_s for s in states], dtype=float),
            np.array([s.q_ned_frd for s in states], dtype=float),
            np.array([s.omega_frd_rad_s for s in states], dtype=float),
            np.array([s.motor_thrust_n for s in states], dtype=float),
        )

    def vehicle(self, i: int) -> RigidBodyState:
        """Vehicle i as a single `RigidBodyState` (copies)."""
        return RigidBodyState(
            self.pos_ned_m[i].copy(),
            self.vel_ned_m_s[i].copy(),
            self.q_ned_frd[i].copy(),
            self.omega_frd_rad_s[i].copy(),
            self.motor_thrust_n[i].copy(),
        )


def batch_mix(params: PlantParams, thrust_n: FloatArray, torque_frd_nm: FloatArray) -> FloatArray:
    """`mixer.mix_f` for N demands: thrust (N,), torque (N, 3) -> rotor commands (N, 4)
    (`batch_control.batch_mix_f`: the scalar mixer's numbers, vehicle by vehicle)."""
    m = mixer_coeffs(params)
    t = np.asarray(thrust_n, dtype=float)
    tau = np.asarray(torque_frd_nm, dtype=float)
    n = t.shape[0]
    inv_4d, inv_4km, fm = (np.full(n, x) for x in (m.inv_4d, m.inv_4km, m.max_motor_n))
    out: FloatArray = batch_mix_f(t, tau[:, 0], tau[:, 1], tau[:, 2], inv_4d, inv_4km, fm).T
    return out


class BatchSimulator:
    """N vehicles of one type stepped together at a fixed rate with held torque commands.

    Stepped by the cores of `BatchVehicles` on (13, N) rows (`batch_rigid_body.batch_rk4_f`,
    `batch_contact.ground_contact_many`, `batch_control.batch_mix_f`): each vehicle gets the
    scalar float cores' numbers (`physics.rk4_step_f`, `ground_contact_f`, `mixer.mix_f`)."""

    def __init__(
        self,
        params: PlantParams,
        n: int,
        *,
        physics_rate_hz: float = 1000.0,
        initial_state: BatchState | None = None,
    ) -> None:
        if n < 1:
            raise ValueError(f"n = {n}: need at least one vehicle")
        if not (math.isfinite(physics_rate_hz) and physics_rate_hz > 0.0):
            raise ValueError(f"physics_rate_hz = {physics_rate_hz!r}: must be > 0")
        self._dt_ns = max(1, round(1e9 / physics_rate_hz))
        self._dt_s = self._dt_ns * 1e-9
        self._c = coeff_arrays([params] * n, self._dt_s)
        self._cc = BatchContactCoeffs([contact_coeffs(params)] * n)
        self._steps = 0
        self._pending_ns = 0
        if initial_state is None:
            initial_state = BatchState.from_states([RigidBodyState.at_rest()] * n)
        if initial_state.pos_ned_m.shape != (n, 3):
            raise ValueError(f"initial_state: expected {n} vehicles")
        st = initial_state
        rows = (st.pos_ned_m, st.vel_ned_m_s, st.q_ned_frd, st.omega_frd_rad_s)
        self._s = np.concatenate([np.asarray(r, dtype=float).T for r in rows])  # (13, N)
        self._f = np.array(st.motor_thrust_n, dtype=float).T.copy()  # (4, N)
        # The initial state's contact resolved with itself as the state before (as before).
        self._landed = ground_contact_many(self._s, self._cc, self._s.copy())
        self._cmd = np.zeros((4, n))
        self._wind = np.zeros((3, n))

    @property
    def n(self) -> int:
        return int(self._s.shape[1])

    @property
    def dt_ns(self) -> int:
        return self._dt_ns

    @property
    def t_ns(self) -> int:
        return self._steps * self._dt_ns

    @property
    def state(self) -> BatchState:
        """The vehicles' states (copies, (N, k) arrays)."""
        s = self._s
        return BatchState(
            s[0:3].T.copy(), s[3:6].T.copy(), s[6:10].T.copy(), s[10:13].T.copy(), self._f.T.copy()
        )

    @property
    def landed(self) -> Mask:
        return self._landed.copy()

    def command_torque(self, thrust_n: FloatArray, torque_frd_nm: FloatArray) -> None:
        """Hold thrust (N,) and body torques (N, 3) for every vehicle."""
        t = np.broadcast_to(np.asarray(thrust_n, dtype=float), (self.n,))
        tau = np.broadcast_to(np.asarray(torque_frd_nm, dtype=float), (self.n, 3))
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(tau))):
            raise ValueError("command_torque: thrust/torque not finite")
        c = self._c
        self._cmd = batch_mix_f(
            t, tau[:, 0], tau[:, 1], tau[:, 2], c["inv_4d"], c["inv_4km"], c["mix_fm"]
        )

    def command_motors_off(self) -> None:
        self._cmd = np.zeros((4, self.n))

    def set_wind(self, wind_ned_m_s: FloatArray) -> None:
        """Constant wind (3,) or per vehicle (N, 3)."""
        wind = np.broadcast_to(np.asarray(wind_ned_m_s, dtype=float), (self.n, 3))
        self._wind = wind.T.copy()

    def advance(self, duration_ns: int) -> None:
        """Whole physics steps covering `duration_ns`; the remainder is carried over."""
        if duration_ns < 0:
            raise ValueError(f"duration_ns = {duration_ns}: must be >= 0")
        steps, self._pending_ns = divmod(self._pending_ns + int(duration_ns), self._dt_ns)
        for _ in range(steps):
            new, self._f = batch_rk4_f(self._s, self._f, self._cmd, self._c, self._dt_s, self._wind)
            self._landed = ground_contact_many(new, self._cc, self._s)
            self._s = new
        self._steps += steps
