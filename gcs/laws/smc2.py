"""smc2: flatness + sliding mode one level up, producing attitude/thrust for an autopilot.

Per NED axis the surface s = e' + c1 e + c0 int(e) (relative degree 2 with the acceleration,
i.e. the attitude and thrust, as the virtual input) and the reaching law s' = -k s - alpha sw(s)
give the corrected acceleration a = a_d - c1 e' - c0 e - k s - alpha sw(s). The exact flatness
map turns (a, reference jerk, reference yaw) into the attitude quaternion, the body-rate
feed-forward and the thrust (nominal mass). The integral term absorbs constant disturbances
(a wrong mass is a constant vertical acceleration error) that a boundary layer alone leaves
as an offset.

Against chattering under sensor noise (issue 17; docs/theory.md Part III section 4.1) the
gains select, alone or together: a first-order low-pass on the sliding variable
(`smc2.xy/z.surface_filter_hz`; the reaching law acts on the filtered s), a noise-scaled boundary
layer (`smc2.boundary = "adaptive"`: tau widened to `boundary_noise_gain` times an online
estimate of the noise in s), and the super-twisting reaching law (`smc2.switching =
"super_twisting"`: s' = -k s - k1 |s|^(1/2) sgn(s) + v, v' = -k2 sgn(s)).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from flightdefs.rotations import Quat
from gcs.errors import UserError
from gcs.flatness import Vec3, flat_attitude_f
from gcs.laws.base import LawStep
from gcs.laws.common import (
    GainedLaw,
    build,
    finish_attitude,
    floats,
    law_inputs,
    time_step,
)
from gcs.laws.gains import SWITCHING_NAMES, GainsDoc, poly_from_poles, switching_function
from gcs.laws.validation import ThrustIntent
from gcs.types import FloatArray, VehicleState
from trajectories import FlatOutput

SMC2_SWITCHING_NAMES = (*SWITCHING_NAMES, "super_twisting")
BOUNDARY_NAMES = ("fixed", "adaptive")


@dataclass(frozen=True, eq=False)
class Smc2State:
    """Last state time and the integral of the position error (NED, m s)."""

    t_s: float | None = None
    integral_ned_m_s: FloatArray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True, eq=False)
class Smc2SmoothState(Smc2State):
    """`Smc2State` plus what the anti-chattering options remember, per NED axis: the filtered
    sliding variable (None before the first step), the super-twisting integral v (m/s^2), the
    estimated noise variance of s and the last s the reaching law saw (None before)."""

    surface_filtered: FloatArray | None = None
    twist_m_s2: FloatArray = field(default_factory=lambda: np.zeros(3))
    surface_noise_var: FloatArray = field(default_factory=lambda: np.zeros(3))
    prev_surface: FloatArray | None = None


@dataclass(frozen=True, eq=False)
class Smc2Gains:
    """Per NED axis (x, y, z): surface coefficients c1, c0, reaching gains k, alpha, tau and the
    super-twisting gains k1, k2; the anti-chattering options (see the module docstring)."""

    c1: FloatArray
    c0: FloatArray
    k: FloatArray
    alpha: FloatArray
    tau: FloatArray
    switching: str
    max_integral_m_s: float
    st_k1: FloatArray = field(default_factory=lambda: np.zeros(3))
    st_k2: FloatArray = field(default_factory=lambda: np.zeros(3))
    max_twist_m_s2: float = 0.0
    surface_filter_hz: FloatArray = field(default_factory=lambda: np.zeros(3))
    boundary: str = "fixed"
    boundary_noise_gain: float = 0.0
    boundary_noise_time_s: float = 1.0
    gravity_term: str = "command"

    @property
    def smooth(self) -> bool:
        """Whether any anti-chattering option is on (then the law keeps `Smc2SmoothState`)."""
        return (
            self.switching == "super_twisting"
            or bool(np.any(self.surface_filter_hz > 0.0))
            or self.boundary == "adaptive"
        )

    @staticmethod
    def from_doc(doc: GainsDoc) -> Smc2Gains:
        integral = doc.flag("smc2.integral")
        per_axis: dict[str, list[float]] = {n: [] for n in ("c1", "c0", "k", "alpha", "tau")}
        per_axis.update(k1=[], k2=[], f=[])
        for axis in ("xy", "xy", "z"):
            # (s + p1)(s + p2) with the integral term; one pole (c1 = p1, c0 = 0) without it
            try:
                poles = doc.poles(f"smc2.{axis}.poles_rad_s", 2 if integral else 1)
            except UserError as exc:
                mode = "true takes two poles" if integral else "false takes one pole"
                raise UserError(f"{exc} (smc2.integral = {mode})") from None
            a1, a0 = poly_from_poles(poles) if integral else (float(poles[0]), 0.0)
            per_axis["c1"].append(float(a1))
            per_axis["c0"].append(float(a0))
            for key in ("k", "alpha", "k1", "k2"):
                name = f"st_{key}" if key in ("k1", "k2") else key
                per_axis[key].append(doc.number(f"smc2.{axis}.{name}", allow_zero=True))
            per_axis["tau"].append(doc.number(f"smc2.{axis}.tau"))
            per_axis["f"].append(doc.number(f"smc2.{axis}.surface_filter_hz", allow_zero=True))
        arr = {name: np.array(v) for name, v in per_axis.items()}
        return Smc2Gains(
            arr["c1"],
            arr["c0"],
            arr["k"],
            arr["alpha"],
            arr["tau"],
            doc.choice("smc2.switching", SMC2_SWITCHING_NAMES),
            doc.number("smc2.max_integral_m_s"),
            st_k1=arr["k1"],
            st_k2=arr["k2"],
            max_twist_m_s2=doc.number("smc2.max_twist_m_s2"),
            surface_filter_hz=arr["f"],
            boundary=doc.choice("smc2.boundary", BOUNDARY_NAMES),
            boundary_noise_gain=doc.number("smc2.boundary_noise_gain", allow_zero=True),
            boundary_noise_time_s=doc.number("smc2.boundary_noise_time_s"),
            gravity_term=doc.choice("smc2.gravity_term", ("command", "reference")),
        )


@dataclass(frozen=True)
class Smc2(GainedLaw[Smc2Gains]):
    """Position sliding mode -> nonlinear flatness map -> attitude setpoint."""

    name: str = "smc2"
    gains_type = Smc2Gains

    def initial_state(self) -> Smc2State:
        return Smc2SmoothState() if self.gains.smooth else Smc2State()

    @cached_property
    def _gain_floats(self) -> tuple[list[float], list[float], list[float], list[float]]:
        """(c1, c0, k, alpha) as plain-float (x, y, z) triples, built once."""
        gk = self.gains
        return gk.c1.tolist(), gk.c0.tolist(), gk.k.tolist(), gk.alpha.tolist()

    @cached_property
    def _switching(self) -> tuple[Callable[[float], float], ...]:
        """The switching function of each NED axis, built once (super-twisting: the boundary
        layer's, unused)."""
        name = "boundary" if self.gains.switching == "super_twisting" else self.gains.switching
        return tuple(switching_function(name, t) for t in self.gains.tau.tolist())

    @cached_property
    def _boundary_tau(self) -> tuple[float, float, float] | None:
        """tau per axis when the switching is the boundary layer s/(|s| + tau) (the default),
        which the step then computes in place (the same expression, no call); else None."""
        if self.gains.switching != "boundary":
            return None
        tx, ty, tz = self.gains.tau.tolist()
        return tx, ty, tz

    def step(self, law_state: Smc2State, state: VehicleState, ref: FlatOutput) -> LawStep:
        (c1x, c1y, c1z), (c0x, c0y, c0z), (kx, ky, kz), (alx, aly, alz) = self._gain_floats
        lim = self.gains.max_integral_m_s
        dt = time_step(law_state.t_s, state.t_s)
        (px, py, pz), (vx, vy, vz), _, rp, rv, ra, jerk = law_inputs(state, ref)
        (rpx, rpy, rpz), (rvx, rvy, rvz), (rax, ray, raz) = rp, rv, ra
        ix, iy, iz = floats(law_state.integral_ned_m_s)  # float64 arrays: one tolist
        # Errors e, e' and the (clamped) integral of e, per NED axis.
        ex, ey, ez = px - rpx, py - rpy, pz - rpz
        edx, edy, edz = vx - rvx, vy - rvy, vz - rvz
        ix, iy, iz = ix + ex * dt, iy + ey * dt, iz + ez * dt
        # min(max(i, -lim), lim) without six builtin calls (the same value for every float:
        # max/min keep their first argument unless a later one is strictly greater/smaller)
        nlim = -lim
        ix, iy, iz = nlim if nlim > ix else ix, nlim if nlim > iy else iy, nlim if nlim > iz else iz
        ix, iy, iz = lim if lim < ix else ix, lim if lim < iy else iy, lim if lim < iz else iz
        # Surfaces s = e' + c1 e + c0 int(e).
        sx = edx + c1x * ex + c0x * ix
        sy = edy + c1y * ey + c0y * iy
        sz = edz + c1z * ez + c0z * iz
        # Corrected acceleration a = a_d - c1 e' - c0 e - k s - alpha sw(s).
        boundary = self._boundary_tau
        options = None
        if isinstance(law_state, Smc2SmoothState):
            if self._filter_consts is not None:  # the bundled options: low-pass, fixed layer
                options, (sx, sy, sz), (rx, ry, rz) = self._filtered_reaching(
                    law_state, sx, sy, sz, dt
                )
            else:
                options, (sx, sy, sz), (rx, ry, rz) = self._smooth_reaching(
                    law_state, (sx, sy, sz), dt
                )
            ax = rax - c1x * edx - c0x * ex - rx
            ay = ray - c1y * edy - c0y * ey - ry
            az = raz - c1z * edz - c0z * ez - rz
        else:
            if boundary is not None:
                tx, ty, tz = boundary
                wx, wy, wz = sx / (abs(sx) + tx), sy / (abs(sy) + ty), sz / (abs(sz) + tz)
            else:
                swx, swy, swz = self._switching
                wx, wy, wz = swx(sx), swy(sy), swz(sz)
            ax = rax - c1x * edx - c0x * ex - kx * sx - alx * wx
            ay = ray - c1y * edy - c0y * ey - ky * sy - aly * wy
            az = raz - c1z * edz - c0z * ez - kz * sz - alz * wz
        m = self.model
        if self._reference_gravity and m.gravity_m_s2 - raz > 0.1 * m.gravity_m_s2:
            thrust, q, omega, intent = self._map_reference_gravity((ax, ay, az), raz, jerk, ref)
        else:
            thrust, q, omega = flat_attitude_f(
                (ax, ay, az),
                jerk,
                ref.yaw_rad,
                ref.yaw_rate_rad_s,
                m.mass_kg,
                m.gravity_m_s2,
            )
            g_az = m.mass_kg * (m.gravity_m_s2 - az)
            vec = (-m.mass_kg * ax, -m.mass_kg * ay, g_az)
            intent = ThrustIntent(vec, ref.yaw_rad, ref.yaw_rate_rad_s)
        nan = math.nan
        return finish_attitude(
            q,
            omega,
            thrust,
            self.limits,
            state,
            _next_state(state.t_s, (ix, iy, iz), options),
            ((ex, ey, ez), (edx, edy, edz), (sx, sy, sz, nan), (ax, ay, az, nan)),
            intent,
        )

    def _map_reference_gravity(
        self, acc: Vec3, ref_az: float, jerk: list[float], ref: FlatOutput
    ) -> tuple[float, Quat, Vec3, ThrustIntent]:
        """`gravity_term = "reference"`: the thrust axis from (a_x, a_y, a_z,ref), the flatness
        map of the horizontal command with the reference's vertical acceleration, and the
        collective thrust that meets the commanded vertical acceleration along that axis,
        T = m (g - a_z) / z_b,z (PX4's projection). The vertical feedback (the integral that
        absorbs a mass error above all) then scales the thrust without shrinking the tilt."""
        m = self.model
        _, q, omega = flat_attitude_f(
            (acc[0], acc[1], ref_az),
            jerk,
            ref.yaw_rad,
            ref.yaw_rate_rad_s,
            m.mass_kg,
            m.gravity_m_s2,
        )
        g = m.gravity_m_s2
        fx, fy, fz = -acc[0], -acc[1], g - ref_az
        norm = math.sqrt(fx * fx + fy * fy + fz * fz)
        thrust = m.mass_kg * (g - acc[2]) * norm / fz
        t_min = self.limits.min_thrust_n  # max(thrust, t_min), without the builtin call
        t = (t_min if t_min > thrust else thrust) / norm
        intent = ThrustIntent((t * fx, t * fy, t * fz), ref.yaw_rad, ref.yaw_rate_rad_s)
        return thrust, q, omega, intent

    @cached_property
    def _reference_gravity(self) -> bool:
        """`gravity_term = "reference"` (one string comparison, not one per step)."""
        return self.gains.gravity_term == "reference"

    @cached_property
    def _filter_consts(self) -> tuple[Vec3, Vec3, Vec3, Vec3] | None:
        """(filter Hz, tau, k, alpha) per NED axis when the only anti-chattering option on is
        the low-pass (boundary-layer switching, fixed layer: the bundled gains), for
        `_filtered_reaching`; else None (`_smooth_reaching` handles every combination)."""
        g = self.gains
        if g.switching != "boundary" or g.boundary != "fixed":
            return None
        f, t, k, a = (tuple(v.tolist()) for v in (g.surface_filter_hz, g.tau, g.k, g.alpha))
        return (f[0], f[1], f[2]), (t[0], t[1], t[2]), (k[0], k[1], k[2]), (a[0], a[1], a[2])

    def _filtered_reaching(
        self, law_state: Smc2SmoothState, sx: float, sy: float, sz: float, dt: float
    ) -> tuple[_Options, Vec3, Vec3]:
        """`_smooth_reaching` for the low-pass alone (see `_filter_consts`), per axis written
        out: the same expressions in the same order, so the same bits (law goldens).

        Twin of `_smooth_reaching`'s filter and "boundary" branches, pinned bit for bit on
        random inputs by tests/unit/test_law_records.py
        (`test_filtered_reaching_is_its_smooth_reaching_twin`)."""
        consts = self._filter_consts
        assert consts is not None
        (fx, fy, fz), (tau_x, tau_y, tau_z), (k_x, k_y, k_z), (alpha_x, alpha_y, alpha_z) = consts
        prev = law_state.surface_filtered
        if prev is not None:
            s0x, s0y, s0z = prev.tolist()  # the previous filtered sliding variable
            two_pi = 2.0 * math.pi
            if fx > 0.0:
                sx = s0x + (1.0 - math.exp(-two_pi * fx * dt)) * (sx - s0x)
            if fy > 0.0:
                sy = s0y + (1.0 - math.exp(-two_pi * fy * dt)) * (sy - s0y)
            if fz > 0.0:
                sz = s0z + (1.0 - math.exp(-two_pi * fz * dt)) * (sz - s0z)
        r = (
            k_x * sx + alpha_x * (sx / (abs(sx) + tau_x)),
            k_y * sy + alpha_y * (sy / (abs(sy) + tau_y)),
            k_z * sz + alpha_z * (sz / (abs(sz) + tau_z)),
        )
        options = (np.array((sx, sy, sz)), law_state.twist_m_s2, law_state.surface_noise_var)
        return options, (sx, sy, sz), r

    @cached_property
    def _smooth_consts(self) -> tuple[list[float], ...]:
        """(filter Hz, tau, k, alpha, st_k1, st_k2) per NED axis as plain floats, built once."""
        g = self.gains
        return tuple(
            a.tolist() for a in (g.surface_filter_hz, g.tau, g.k, g.alpha, g.st_k1, g.st_k2)
        )

    def _smooth_reaching(
        self, law_state: Smc2SmoothState, s: Vec3, dt: float
    ) -> tuple[_Options, Vec3, Vec3]:
        """The reaching term r (a = a_d - c1 e' - c0 e - r) with the anti-chattering options,
        the next option state (`_Options`) and the sliding variable the reaching law used,
        per axis.

        Filter: s_f <- s_f + (1 - exp(-2 pi f dt)) (s - s_f) (exact for a first-order lag
        under a zero-order hold; s_f = s on the first step). Adaptive layer: the noise variance
        of the used s from its increments, var <- var + (1 - exp(-dt/T)) ((ds)^2/2 - var),
        tau_eff = max(tau, kappa sqrt(var)). Super-twisting: v <- clamp(v - k2 sgn(s) dt),
        r = k s + k1 |s|^(1/2) sgn(s) - v; otherwise r = k s + alpha sw(s; tau_eff).
        The option state a step leaves unchanged (the noise variance with a fixed layer, v
        without super-twisting) is passed on as the same array.

        `_filtered_reaching` is the twin of its filter and "boundary" branches for the bundled
        gains (low-pass, fixed layer), pinned bit for bit on random inputs by
        tests/unit/test_law_records.py (`test_filtered_reaching_is_its_smooth_reaching_twin`)."""
        g = self.gains
        f_hz, taus, k_lin, alpha, st_k1, st_k2 = self._smooth_consts
        used = list(s)
        prev = law_state.surface_filtered
        if prev is not None:
            for i, p in enumerate(prev.tolist()):
                if f_hz[i] > 0.0:
                    used[i] = p + (1.0 - math.exp(-2.0 * math.pi * f_hz[i] * dt)) * (used[i] - p)
        var_arr = law_state.surface_noise_var
        if g.boundary == "adaptive":
            var = var_arr.tolist()
            last = law_state.prev_surface
            if last is not None and dt > 0.0:
                b = 1.0 - math.exp(-dt / g.boundary_noise_time_s)
                var = [
                    v + b * (0.5 * (x - p) ** 2 - v)
                    for v, x, p in zip(var, used, last.tolist(), strict=True)
                ]
                var_arr = np.array(var)
            taus = [
                max(t, g.boundary_noise_gain * math.sqrt(v)) for t, v in zip(taus, var, strict=True)
            ]
        twist_arr = law_state.twist_m_s2
        r = []
        if g.switching == "super_twisting":
            twist = twist_arr.tolist()
            lim = g.max_twist_m_s2
            for i, x in enumerate(used):
                sign = 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)
                twist[i] = min(max(twist[i] - st_k2[i] * sign * dt, -lim), lim)
                r.append(k_lin[i] * x + st_k1[i] * math.sqrt(abs(x)) * sign - twist[i])
            twist_arr = np.array(twist)
        elif g.switching == "boundary":  # switching_function's s/(|s| + tau), written in place
            for x, k, al, t in zip(used, k_lin, alpha, taus, strict=True):
                r.append(k * x + al * (x / (abs(x) + t)))
        else:
            for x, k, al, t in zip(used, k_lin, alpha, taus, strict=True):
                r.append(k * x + al * switching_function(g.switching, t)(x))
        # the filtered s is also the last s: one read-only array for both
        options = (np.array(used), twist_arr, var_arr)
        return options, (used[0], used[1], used[2]), (r[0], r[1], r[2])


_Options = tuple[FloatArray, FloatArray, FloatArray]
"""The next anti-chattering state: (filtered = last sliding variable, v, noise variance)."""


def _next_state(t_s: float, integral: Vec3, options: _Options | None) -> Smc2State:
    """The next law state: time and integral, plus the option state when there is one."""
    if options is not None:
        used, twist, var = options
        out = object.__new__(Smc2SmoothState)  # `build`, written out item by item (per step)
        d = out.__dict__
        d["t_s"] = t_s
        d["integral_ned_m_s"] = np.array(integral)
        d["surface_filtered"] = used
        d["twist_m_s2"] = twist
        d["surface_noise_var"] = var
        d["prev_surface"] = used
        return out
    return build(Smc2State, t_s=t_s, integral_ned_m_s=np.array(integral))
