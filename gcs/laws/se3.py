"""se3: the geometric tracking controller of Lee, Leok and McClamroch (CDC 2010), attitude out.

In NED with thrust along body -z: A = -kx e_x - kv e_v - m g e3 + m a_d (kx, kv diagonal:
horizontal and vertical gains), desired body z
b3d = -A/|A|, heading b1d = (cos psi, sin psi, 0), b2d = b3d x b1d / |.|,
R_d = [b2d x b3d, b2d, b3d], thrust f = -A . (R e3) (projected on the current body axis, as
in the paper). The autopilot's attitude loop plays the role of Lee's attitude controller; the
body-rate feed-forward is the reference's flatness rates (Lee's Omega_d without the feedback
terms' derivatives).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from flightdefs.rotations import quat_from_rotmat_f
from gcs.flatness import attitude_projected_heading_f, flat_attitude_f
from gcs.laws.base import LawStep
from gcs.laws.common import (
    MemorylessLaw,
    MemorylessState,
    finish_memoryless,
    law_inputs,
)
from gcs.laws.gains import GainsDoc
from gcs.laws.validation import ThrustIntent
from gcs.types import VehicleState
from gcs.vehicle_model import ControllerModel
from trajectories import FlatOutput


@dataclass(frozen=True)
class Se3(MemorylessLaw):
    """Lee et al.'s position loop on SE(3), with diagonal gains (horizontal, vertical) as
    RotorPy's SE3Control has them; `kx`, `kv` are the horizontal ones."""

    kx: float
    kv: float
    name: str = "se3"
    kx_z: float | None = None  # None: the same as kx (Lee's scalar gains)
    kv_z: float | None = None

    @staticmethod
    def gains_fields(model: ControllerModel, doc: GainsDoc) -> dict[str, float]:
        """The gains per kilogram of the gains document, times the nominal mass."""
        keys = ("kx", "kv", "kx_z", "kv_z")
        return {k: doc.number(f"se3.{k}_per_kg") * model.mass_kg for k in keys}

    def step(self, law_state: MemorylessState, state: VehicleState, ref: FlatOutput) -> LawStep:
        m, g = self.model.mass_kg, self.model.gravity_m_s2
        kx, kv = self.kx, self.kv
        kx_z = kx if self.kx_z is None else self.kx_z
        kv_z = kv if self.kv_z is None else self.kv_z
        p, v, q_meas, rp, rv, ra, jerk = law_inputs(state, ref)
        # errors_of(p, v, rp, rv), written out (per step)
        e = (p[0] - rp[0], p[1] - rp[1], p[2] - rp[2])
        ed = (v[0] - rv[0], v[1] - rv[1], v[2] - rv[2])
        # A = -kx e_x - kv e_v - m g e3 + m a_d.
        Ax = -kx * e[0] - kv * ed[0] + m * ra[0]
        Ay = -kx * e[1] - kv * ed[1] + m * ra[1]
        Az = -kx_z * e[2] - kv_z * ed[2] - m * g + m * ra[2]
        n = math.sqrt(Ax * Ax + Ay * Ay + Az * Az)
        # b3d = -A/|A|, b1d = (cos psi, sin psi, 0), b2d = b3d x b1d / |.|, b1 = b2d x b3d.
        b3x, b3y, b3z = (-Ax / n, -Ay / n, -Az / n) if n > 1e-9 else (0.0, 0.0, 1.0)
        q = quat_from_rotmat_f(*attitude_projected_heading_f(b3x, b3y, b3z, ref.yaw_rad))
        # f = -A . (R e3): the thrust projected on the current body down axis.
        w, x, y, z = q_meas
        thrust = -(
            Ax * (2.0 * (x * z + w * y))
            + Ay * (2.0 * (y * z - w * x))
            + Az * (1.0 - 2.0 * (x * x + y * y))
        )
        _, _, omega_ff = flat_attitude_f(
            ra,
            jerk,
            ref.yaw_rad,
            ref.yaw_rate_rad_s,
            m,
            g,
        )
        return finish_memoryless(
            q,
            omega_ff,
            thrust,
            self.limits,
            state,
            (e, ed),
            ThrustIntent((-Ax, -Ay, -Az), ref.yaw_rad, ref.yaw_rate_rad_s, lee=True),
        )
