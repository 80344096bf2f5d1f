"""`BatchVehicles`: the whole `Simulator` for N vehicles at once, the batched truth model of
`gcs sweep` (moved out of `sitl_plant.batch`, which re-exports it).

Inner loops (`sitl_plant.batch_control`), rigid body and the paper's model
(`sitl_plant.batch_rigid_body`), ground contact (`sitl_plant.batch_contact`), wind and noise
(`sitl_plant.batch_environment`), each written operation for operation like the scalar float
cores so that each vehicle flies the same numbers.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sitl_plant.attitude_control import d_filter_alpha
from sitl_plant.batch_contact import Arr, BatchContactCoeffs, ground_contact_many
from sitl_plant.batch_control import batch_attitude_rate_setpoint, batch_mix_f, batch_rate_pid
from sitl_plant.batch_environment import BatchEnvironment
from sitl_plant.batch_rigid_body import (
    batch_ned_from_paper,
    batch_paper_ground_contact,
    batch_rk4_f,
    batch_rk4_paper,
)
from sitl_plant.environment import NoiseConfig, WindConfig
from sitl_plant.ground_contact import contact_coeffs
from sitl_plant.mixer import mixer_coeffs
from sitl_plant.paper_model import paper_coeffs, paper_from_ned_f
from sitl_plant.params import PlantParams
from sitl_plant.physics import RigidBodyState, motor_lag, physics_coeffs, state_to_floats

_TORQUE, _ATTITUDE = 1, 3


def coeff_arrays(params: list[PlantParams], dt_s: float) -> dict[str, Any]:
    """Per-vehicle (N,) arrays of everything the float cores read from their coefficients."""
    cs = [physics_coeffs(p) for p in params]
    lags = [motor_lag(c, dt_s) for c in cs]
    mixs = [mixer_coeffs(p) for p in params]

    def col(vals: list[float]) -> Arr:
        return np.array(vals, dtype=float)

    out: dict[str, Any] = {
        name: col([getattr(c, name) for c in cs])
        for name in ("inv_mass", "ix", "iy", "iz", "drag_per_mass", "ang_drag", "max_motor_n")
    }
    out["gravity"] = cs[0].gravity
    for name in ("tqx", "tqy", "tqz"):
        out[name] = tuple(col([getattr(c, name)[i] for c in cs]) for i in range(4))
    out["tq"] = np.array([out["tqx"], out["tqy"], out["tqz"]])  # (axis, motor, N)
    out["inertia"] = np.array([out["ix"], out["iy"], out["iz"]])
    out["gyro"] = np.array([out["iz"] - out["iy"], out["ix"] - out["iz"], out["iy"] - out["ix"]])
    out["ef"] = col([lag.decay_full for lag in lags])
    out["eh"] = col([lag.decay_half for lag in lags])
    out["inv_4d"] = col([m.inv_4d for m in mixs])
    out["inv_4km"] = col([m.inv_4km for m in mixs])
    out["mix_fm"] = col([m.max_motor_n for m in mixs])
    out["arm"] = col([p.arm_length_m for p in params])
    pcs = [paper_coeffs(p) for p in params]
    for name in ("mass", "ix", "iy", "iz"):
        out[f"paper_{name}"] = col([getattr(c, name) for c in pcs])
    return out


class BatchVehicles:
    """N emulated vehicles stepped together, each with its own truth parameters, wind, noise and
    seed, with the `Simulator`'s inner loops: the same maths as `sitl_plant.simulator.Simulator`
    (attitude P + rate PID at physics rate with the rate integrators frozen while the ground
    carries the vehicle, mixer, exact motor lag, RK4, rigid ground contact on feet and motor
    tops (`sitl_plant.batch_contact`); or the paper's eqs. 1-6), the same seeded wind and noise
    streams, written on (N,) arrays in the same operation order (see `batch_rk4_f` and friends).
    The attitude setpoint is tracked as given on the ground too (no levelling), as `Simulator`.

    One command kind for all vehicles (torque or attitude, the first command decides). Commands
    are not checked for finiteness (the campaign's laws validate their outputs).
    """

    def __init__(
        self,
        params: list[PlantParams],
        initial_states: list[RigidBodyState],
        *,
        model: str = "full",
        physics_rate_hz: float = 1000.0,
        winds: list[WindConfig | None] | None = None,
        noises: list[NoiseConfig | None] | None = None,
        seeds: list[int] | None = None,
    ) -> None:
        n = len(params)
        if n < 1 or len(initial_states) != n:
            raise ValueError("BatchVehicles: one initial state per vehicle, at least one")
        self.n = n
        self.model = model
        self.dt_ns = round(1e9 / physics_rate_hz)
        self.dt_s = self.dt_ns * 1e-9
        self.steps = 0
        self._pending_ns = 0
        self.c = coeff_arrays(params, self.dt_s)
        g = [p.attitude_control for p in params]
        self.att_p = (
            np.array([x.attitude_p_1_s[0] for x in g]),
            np.array([x.attitude_p_1_s[1] for x in g]),
        )
        self.yaw_w = np.array([x.yaw_weight for x in g])
        self.max_rate = np.array([x.max_body_rate_rad_s for x in g])
        self.kp = tuple(np.array([x.rate_p_nm_s_rad[i] for x in g]) for i in range(3))
        self.ki = tuple(np.array([x.rate_i_nm_rad[i] for x in g]) for i in range(3))
        self.kd = tuple(np.array([x.rate_d_nm_s2_rad[i] for x in g]) for i in range(3))
        self.ilim = tuple(np.array([x.rate_integrator_limit_nm[i] for x in g]) for i in range(3))
        self.d_alpha = np.array([d_filter_alpha(x.rate_d_cutoff_hz, self.dt_s) for x in g])
        st = [state_to_floats(s) for s in initial_states]
        self.s = np.array([[x[0][i] for x in st] for i in range(13)])  # (13, N)
        self.f = np.array([[x[1][i] for x in st] for i in range(4)])  # (4, N)
        if model == "paper":
            pss = [paper_from_ned_f(x[0]) for x in st]
            self.ps = [np.array([x[i] for x in pss]) for i in range(12)]
        self.mode = 0
        z = np.zeros(n)
        self.thrust = z.copy()
        self.torque = (z.copy(), z.copy(), z.copy())
        self.q_sp = (z + 1.0, z.copy(), z.copy(), z.copy())
        self.omega_ff = (z.copy(), z.copy(), z.copy())
        self.pid = [z.copy() for _ in range(10)]
        self.cc = BatchContactCoeffs([contact_coeffs(p) for p in params])
        # As `Simulator`: the initial state's contact resolved in place (no previous state).
        if model == "paper":
            self.landed = batch_paper_ground_contact(self.ps, None)
        else:
            self.landed = ground_contact_many(self.s, self.cc)
        self._env = BatchEnvironment(
            winds or [None] * n, noises or [None] * n, seeds or [0] * n, self.dt_s
        )

    # -------------------------------------------------------------- state access
    @property
    def t_ns(self) -> int:
        return self.steps * self.dt_ns

    def rigid_body(self) -> Any:
        """The 13 truth floats per vehicle (NED/FRD), as 13 rows of N."""
        return batch_ned_from_paper(self.ps) if self.model == "paper" else self.s

    def truth(self) -> tuple[Arr, Arr]:
        """True position (N, 3) and attitude q_ned_frd (N, 4)."""
        s = self.rigid_body()
        return np.stack(s[0:3], axis=1), np.stack(s[6:10], axis=1)

    def measure(self) -> list[Arr]:
        """pos, vel (3 each), q (4), omega (3) as measured: 13 (N,) arrays (`Simulator.measure`)."""
        return self._env.measure(self.rigid_body())

    # -------------------------------------------------------------- commands
    def command_torque(self, thrust_n: Arr, torque: tuple[Arr, Arr, Arr]) -> None:
        self.thrust = thrust_n
        self.torque = torque
        self.mode = _TORQUE

    def command_attitude(
        self, q: tuple[Arr, Arr, Arr, Arr], thrust_n: Arr, omega_ff: tuple[Arr, Arr, Arr]
    ) -> None:
        w, x, y, z = q
        nq = np.sqrt(w * w + x * x + y * y + z * z)
        self.thrust = thrust_n
        self.q_sp = (w / nq, x / nq, y / nq, z / nq)
        self.omega_ff = omega_ff
        self.mode = _ATTITUDE

    # -------------------------------------------------------------- time
    def advance(self, duration_ns: int) -> None:
        total = self._pending_ns + int(duration_ns)
        steps, self._pending_ns = divmod(total, self.dt_ns)
        for _ in range(steps):
            if self.model == "paper":
                self._step_paper()
            else:
                self._step_full()
        self.steps += steps

    def _loop_torque(self, s: Any) -> tuple[Arr, Arr, Arr]:
        landed = self.landed
        if self.mode == _ATTITUDE:
            rate_sp = batch_attitude_rate_setpoint(
                (s[6], s[7], s[8], s[9]),
                self.q_sp,
                self.omega_ff,
                self.att_p[0],
                self.att_p[1],
                self.yaw_w,
                self.max_rate,
            )
        else:  # pragma: no cover - rates mode is not used by the campaign
            raise RuntimeError("BatchVehicles: only torque and attitude commands")
        pid = self.pid
        frozen = (pid[0], pid[1], pid[2])
        torque = batch_rate_pid(
            pid,
            rate_sp,
            (s[10], s[11], s[12]),
            self.kp,
            self.ki,
            self.kd,
            self.ilim,
            self.d_alpha,
            self.dt_s,
        )
        if np.any(landed):
            for i in range(3):
                pid[i] = np.where(landed, frozen[i], pid[i])
        return torque

    def _command_torque_now(self, s: Any) -> tuple[Arr, Arr, Arr]:
        if self.mode == _TORQUE:
            return self.torque
        return self._loop_torque(s)

    def _step_full(self) -> None:
        s = self.s
        c = self.c
        if self.mode == 0:
            cmd = np.zeros((4, self.n))
        else:
            tx, ty, tz = self._command_torque_now(s)
            cmd = batch_mix_f(self.thrust, tx, ty, tz, c["inv_4d"], c["inv_4km"], c["mix_fm"])
        new, self.f = batch_rk4_f(s, self.f, cmd, c, self.dt_s, self._env.wind_step())
        self.landed = ground_contact_many(new, self.cc, s)
        self.s = new

    def _step_paper(self) -> None:
        c = self.c
        if self.mode == 0:
            z = np.zeros(self.n)
            u = (z, z, z, z)
        else:
            if self.mode == _TORQUE:
                tx, ty, tz = self.torque
            else:
                tx, ty, tz = self._loop_torque(batch_ned_from_paper(self.ps))
            arm = c["arm"]
            u = (self.thrust, -ty / arm, tx / arm, -tz / arm)
        ps = batch_rk4_paper(self.ps, u, c, self.dt_s)
        self.landed = batch_paper_ground_contact(ps, self.ps)
        self.ps = ps
