"""The per-step fast paths (plain-float maths) agree with straightforward numpy references.

The flatness map, the tilt limit, the rotation helpers, the one-sample trajectory evaluation and
the unrolled RK4 step are checked on random inputs against small readable numpy versions of the
same equations, to ~1e-12.
"""

from __future__ import annotations

import bisect
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flightdefs.rotations import (
    euler_from_quat,
    euler_rates_to_omega_frd,
    quat_from_euler_f,
    quat_from_rotmat,
    quat_from_rotmat_f,
    rotmat_from_quat,
    rotmat_from_quat_f,
)
from gcs.flatness import flat_attitude_f, flat_state
from gcs.laws.validation import limit_tilt
from gcs.mission import BUNDLED_MISSIONS_DIR, load_mission
from gcs.types import FloatArray
from sitl_plant.paper_model import (
    PaperCoeffs,
    ned_from_paper_f,
    paper_coeffs,
    rk4_step_paper_f,
)
from sitl_plant.paper_model import _deriv as paper_deriv
from sitl_plant.params import load_plant_params
from sitl_plant.physics import RigidBodyState, motor_lag, physics_coeffs, rk4_step_f
from trajectories import (
    BezierTrajectory,
    FixedYaw,
    FlatOutput,
    FlatOutputBatch,
    Shifted,
    Trajectory,
)
from trajectories.bezier import Bezier
from trajectories.polynomial import PiecewisePolynomial

TOL = 1e-12
E3 = np.array([0.0, 0.0, 1.0])


# ----------------------------------------------------------------------------- references


def ref_quat_from_rotmat(R: FloatArray) -> FloatArray:
    """Shepperd's method, the textbook way."""
    m = R
    tr = np.trace(m)
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = np.array([0.25 * s, m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
        q[1:] /= s
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = np.zeros(4)
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0.0 else -q


def ref_flat_state(
    acc: FloatArray,
    jerk: FloatArray,
    snap: FloatArray,
    yaw: float,
    yaw1: float,
    yaw2: float,
    m: float,
    g: float,
    J: FloatArray,
) -> tuple[float, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """The NED flatness map in numpy: thrust, q, R, omega, alpha, torque (gcs.flatness)."""
    f = g * E3 - acc
    c = float(np.linalg.norm(f))
    z_b = f / c
    y_c = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    x_b = np.cross(y_c, z_b)
    x_b /= np.linalg.norm(x_b)
    y_b = np.cross(z_b, x_b)
    R = np.column_stack((x_b, y_b, z_b))
    q = ref_quat_from_rotmat(R)
    # z_b' and z_b'' (derivatives of f/|f| with f' = -jerk, f'' = -snap).
    f1, f2 = -jerk, -snap
    c1 = z_b @ f1
    z1 = (f1 - z_b * c1) / c
    c2 = z1 @ f1 + z_b @ f2
    z2 = (f2 - c2 * z_b - 2.0 * c1 * z1) / c
    roll, pitch, _ = euler_from_quat(q)
    sr, cr, sp, cp = math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch)
    wx, wy = -(y_b @ z1), x_b @ z1
    phi1 = wx + yaw1 * sp
    th1 = (wy - yaw1 * cp * sr) / cr
    wz = -th1 * sr + yaw1 * cp * cr
    ax, ay = -(y_b @ z2) + wy * wz, (x_b @ z2) - wx * wz
    th2 = ay + th1 * phi1 * sr - yaw2 * cp * sr + yaw1 * th1 * sp * sr - yaw1 * phi1 * cp * cr
    th2 /= cr
    az = -th2 * sr - th1 * phi1 * cr + yaw2 * cp * cr - yaw1 * th1 * sp * cr - yaw1 * phi1 * cp * sr
    omega, alpha = np.array([wx, wy, wz]), np.array([ax, ay, az])
    return m * c, q, R, omega, alpha, J * alpha + np.cross(omega, J * omega)


def ref_limit_tilt(q: FloatArray, max_tilt: float) -> FloatArray:
    """Same yaw, thrust axis tilted to at most max_tilt, via matrices."""
    z_b = rotmat_from_quat(q)[:, 2]
    if math.acos(np.clip(z_b[2], -1.0, 1.0)) <= max_tilt:
        return q
    d = np.array([z_b[0], z_b[1], 0.0])
    d /= np.linalg.norm(d)
    z_new = math.sin(max_tilt) * d + math.cos(max_tilt) * E3
    yaw = euler_from_quat(q)[2]
    x_b = np.cross(np.array([-math.sin(yaw), math.cos(yaw), 0.0]), z_new)
    x_b /= np.linalg.norm(x_b)
    return ref_quat_from_rotmat(np.column_stack((x_b, np.cross(z_new, x_b), z_new)))


def ref_rk4(
    s: FloatArray, motors: FloatArray, cmd: FloatArray, dt: float, wind: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Classic RK4 of the 13-state rigid body with first-order rotor lag, vectorised."""
    p = load_plant_params("ardrone")
    r, signs, km = p.rotor_positions_frd_m, p.rotor_yaw_signs, p.yaw_moment_coefficient_m
    J, m, k = p.inertia_kg_m2, p.mass_kg, p.linear_drag_coefficient_n_s_m / p.mass_kg
    cw = p.angular_drag_coefficient_nm_s_rad
    cmd = np.clip(cmd, 0.0, p.max_motor_thrust_n)

    def thrusts(t: float) -> FloatArray:
        out: FloatArray = cmd + (motors - cmd) * math.exp(-t / p.motor_time_constant_s)
        return out

    def deriv(y: FloatArray, f: FloatArray) -> FloatArray:
        v, q, w = y[3:6], y[6:10], y[10:13]
        tau = np.array([-r[:, 1] @ f, r[:, 0] @ f, (signs * km) @ f])
        acc = g_vec - f.sum() / m * rotmat_from_quat(q)[:, 2] - k * (v - wind)
        qd = 0.5 * np.array(
            [
                -q[1] * w[0] - q[2] * w[1] - q[3] * w[2],
                q[0] * w[0] + q[2] * w[2] - q[3] * w[1],
                q[0] * w[1] + q[3] * w[0] - q[1] * w[2],
                q[0] * w[2] + q[1] * w[1] - q[2] * w[0],
            ]
        )
        wd = (tau - np.cross(w, J * w) - cw * w) / J
        return np.concatenate((v, acc, qd, wd))

    g_vec = p.gravity_m_s2 * E3
    k1 = deriv(s, thrusts(0.0))
    k2 = deriv(s + 0.5 * dt * k1, thrusts(0.5 * dt))
    k3 = deriv(s + 0.5 * dt * k2, thrusts(0.5 * dt))
    k4 = deriv(s + dt * k3, thrusts(dt))
    out = s + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    out[6:10] /= np.linalg.norm(out[6:10])
    if out[6] < 0.0:
        out[6:10] *= -1.0
    return out, thrusts(dt)


# ----------------------------------------------------------------------------- helpers


def random_unit_quat(rng: np.random.Generator) -> FloatArray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0.0 else -q


def close(a: object, b: object, scale: float = 1.0) -> bool:
    return bool(np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=TOL, atol=TOL * scale))


# ----------------------------------------------------------------------------- tests


def test_rotation_fast_variants_match_the_matrix_forms() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        q = random_unit_quat(rng)
        R = rotmat_from_quat(q)
        assert close(rotmat_from_quat_f(*q.tolist()), R.ravel())
        assert close(quat_from_rotmat_f(*R.ravel().tolist()), ref_quat_from_rotmat(R))
        assert close(quat_from_rotmat(R), q)


def test_flatness_map_matches_the_numpy_reference() -> None:
    rng = np.random.default_rng(2)
    m, g, J = 0.5, 9.81, np.array([0.002, 0.003, 0.004])
    for _ in range(300):
        acc = rng.normal(0.0, 4.0, 3)
        acc[2] = min(acc[2], 6.0)  # keep thrust > 0 and the tilt below 90 deg
        jerk, snap = rng.normal(0.0, 5.0, 3), rng.normal(0.0, 20.0, 3)
        yaw, yaw1, yaw2 = rng.uniform(-3.0, 3.0), rng.normal(), rng.normal()
        want = ref_flat_state(acc, jerk, snap, yaw, yaw1, yaw2, m, g, J)
        got = flat_state(
            acc, jerk, snap, yaw, yaw1, yaw2, mass_kg=m, gravity_m_s2=g, inertia_kg_m2=J
        )
        assert got.thrust_n == pytest.approx(want[0], rel=TOL)
        for fast, ref in zip(
            (got.q_ned_frd, got.rotmat_ned_frd, got.omega_frd_rad_s),
            want[1:4],
            strict=True,
        ):
            assert close(fast, ref, 10.0)
        assert close(got.alpha_frd_rad_s2, want[4], 1e3)
        assert close(got.torque_frd_nm, want[5], 1.0)
        thrust, q, omega = flat_attitude_f(acc.tolist(), jerk.tolist(), yaw, yaw1, m, g)
        assert (thrust, q, omega) == (got.thrust_n, tuple(got.q_ned_frd), tuple(omega))


def test_tilt_limit_matches_the_numpy_reference() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        q = random_unit_quat(rng)
        if abs(rotmat_from_quat(q)[2, 2]) > 0.999:  # no horizontal direction to tilt along
            continue
        assert close(limit_tilt(q, math.radians(35.0)), ref_limit_tilt(q, math.radians(35.0)))


def test_one_sample_matches_the_vectorised_evaluation() -> None:
    rng = np.random.default_rng(4)
    knots = np.cumsum(rng.uniform(0.3, 2.0, 6))
    poly = PiecewisePolynomial(knots, rng.normal(size=(5, 9, 4)))
    bez = BezierTrajectory(Bezier(rng.normal(size=(9, 3)) * 3.0, 7.0, 1.0), 0.4)
    for traj, t0, t1 in ((poly, knots[0], knots[-1]), (bez, 1.0, 8.0)):
        ts = np.concatenate(([t0 - 1.0, t0, t1, t1 + 1.0], rng.uniform(t0, t1, 50)))
        batch = traj.sample_many(ts)
        for i, t in enumerate(ts):
            one, want = traj.sample(float(t)), batch.at(i)
            for k in range(5):
                assert close(one.derivative(k), want.derivative(k), 10.0 ** (k + 1))
            for name in ("yaw_rad", "yaw_rate_rad_s", "yaw_acc_rad_s2"):
                assert getattr(one, name) == pytest.approx(getattr(want, name), rel=TOL, abs=1e-10)


def test_unrolled_rk4_matches_the_numpy_reference() -> None:
    rng = np.random.default_rng(5)
    params = load_plant_params("ardrone")
    c = physics_coeffs(params)
    dt = 1e-3
    lag = motor_lag(c, dt)
    for _ in range(100):
        q = random_unit_quat(rng)
        state = RigidBodyState(
            rng.normal(size=3),
            rng.normal(size=3),
            q,
            rng.normal(0.0, 2.0, 3),
            rng.uniform(0.0, params.max_motor_thrust_n, 4),
        )
        cmd = rng.uniform(-0.5, 1.2 * params.max_motor_thrust_n, 4)
        wind = rng.normal(size=3)
        s = np.concatenate(
            (state.pos_ned_m, state.vel_ned_m_s, state.q_ned_frd, state.omega_frd_rad_s)
        )
        want_s, want_f = ref_rk4(s, state.motor_thrust_n, cmd, dt, wind)
        got_s, got_f = rk4_step_f(
            s.tolist(), state.motor_thrust_n.tolist(), cmd.tolist(), c, lag, dt, *wind.tolist()
        )
        assert close(got_s, want_s, 10.0) and close(got_f, want_f)


# ----------------------------------------------------------------------------- bit-identical
# The single-point paths that promise `sample_many`'s values must give the same bits (a lockstep
# flight digest or a replay would otherwise move): compared as raw float64 bytes, so even the
# sign of a zero counts.


def bits(sample: FlatOutput) -> bytes:
    """Every float of a flat output as raw bytes (t, derivatives 0..4, yaw and its rates)."""
    parts = [np.float64(sample.t_s).tobytes()]
    parts += [
        np.ascontiguousarray(sample.derivative(k), dtype=np.float64).tobytes() for k in range(5)
    ]
    parts += [
        np.float64(v).tobytes()
        for v in (sample.yaw_rad, sample.yaw_rate_rad_s, sample.yaw_acc_rad_s2)
    ]
    return b"".join(parts)


def bundled_trajectories() -> list[tuple[str, Trajectory]]:
    """Every bundled mission's trajectory, as loaded and as placed (Shifted) for a flight."""
    out: list[tuple[str, Trajectory]] = []
    for path in sorted(BUNDLED_MISSIONS_DIR.glob("*.toml")):
        mission = load_mission(path)
        out.append((path.stem, mission.trajectory))
        out.append((f"{path.stem} placed", mission.placed([1.5, -2.25, -0.75], 1234.5678)))
    return out


def times_over(traj: Trajectory, rng: np.random.Generator, n: int) -> list[float]:
    t0, t1 = traj.t0_s, traj.t0_s + traj.duration_s
    edges = [
        t0 - 1.0,
        t0,
        t1,
        t1 + 1.0,
        math.nextafter(t0, -math.inf),
        math.nextafter(t1, math.inf),
    ]
    return edges + rng.uniform(t0, t1, n).tolist()


def test_bundled_missions_sample_exactly_like_sample_many() -> None:
    rng = np.random.default_rng(11)
    trajs = bundled_trajectories()
    assert {type(t).__name__ for _, t in trajs} >= {
        "BezierTrajectory",
        "PiecewisePolynomial",
        "FixedYaw",
        "Shifted",
    }
    for name, traj in trajs:
        ts = times_over(traj, rng, 400)
        batch = traj.sample_many(np.array(ts))
        exact = traj.sample_exact
        wrapper = isinstance(traj, Shifted | FixedYaw)
        for i, t in enumerate(ts):
            want = bits(batch.at(i))
            assert bits(exact(t)) == want, (name, t)
            if wrapper:  # the wrappers' own `sample` is the exact path (it always was)
                assert bits(traj.sample(t)) == want, (name, t)


class _BatchOnly:
    """A Trajectory with no single-point path of its own: the wrappers must fall back."""

    def __init__(self, inner: PiecewisePolynomial) -> None:
        self.inner = inner

    @property
    def t0_s(self) -> float:
        return self.inner.t0_s

    @property
    def duration_s(self) -> float:
        return self.inner.duration_s

    def sample(self, t_s: float) -> FlatOutput:
        raise AssertionError("the wrappers must not use a base's `sample` (not bit-exact)")

    def sample_many(self, t_s: FloatArray) -> FlatOutputBatch:
        return self.inner.sample_many(t_s)


def test_wrappers_fall_back_to_sample_many_for_other_trajectories() -> None:
    rng = np.random.default_rng(12)
    poly = PiecewisePolynomial([0.0, 1.0, 2.5], rng.normal(size=(2, 6, 4)))
    for traj in (Shifted(_BatchOnly(poly), [1.0, 2.0, 3.0], 10.0), FixedYaw(_BatchOnly(poly), 0.3)):
        for t in times_over(traj, rng, 50):
            assert bits(traj.sample(t)) == bits(traj.sample_many(np.array([t])).at(0))


# Coefficients with exact zeros of both signs (the Horner shortcut skips leading +0.0 only).
_coeff = st.one_of(
    st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False),
    st.sampled_from([0.0, -0.0, 1.0, -1.0]),
)


@st.composite
def polynomials(draw: st.DrawFn) -> PiecewisePolynomial:
    n_seg = draw(st.integers(1, 4))
    deg = draw(st.integers(0, 9))
    durations = draw(st.lists(st.floats(0.05, 20.0), min_size=n_seg, max_size=n_seg))
    t0 = draw(st.floats(-1e4, 1e4))
    coeffs = draw(st.lists(_coeff, min_size=n_seg * (deg + 1) * 4, max_size=n_seg * (deg + 1) * 4))
    knots = t0 + np.concatenate(([0.0], np.cumsum(durations)))
    if np.any(np.diff(knots) <= 0.0):  # durations lost to rounding at a large t0
        knots = t0 + np.arange(n_seg + 1, dtype=float)
    return PiecewisePolynomial(knots, np.array(coeffs).reshape(n_seg, deg + 1, 4))


@settings(max_examples=300, deadline=None)
@given(poly=polynomials(), u=st.lists(st.floats(-0.2, 1.2), min_size=1, max_size=8))
def test_piecewise_polynomial_sample_exact_is_sample_many(
    poly: PiecewisePolynomial, u: list[float]
) -> None:
    ts = [poly.t0_s + x * poly.duration_s for x in u] + poly.knots_s.tolist()
    batch = poly.sample_many(np.array(ts))
    for i, t in enumerate(ts):
        assert bits(poly.sample_exact(t)) == bits(batch.at(i)), t
    shifted = Shifted(FixedYaw(poly, -0.7), [0.25, -0.5, 3.0], poly.t0_s + 17.0)
    batch = shifted.sample_many(np.array(ts) + 17.0)
    for i, t in enumerate(ts):
        assert bits(shifted.sample(t + 17.0)) == bits(batch.at(i)), t


def test_non_finite_times_follow_sample_many() -> None:
    poly = PiecewisePolynomial([0.0, 1.0], np.arange(24.0).reshape(1, 6, 4))
    for t in (math.inf, -math.inf):
        assert bits(poly.sample_exact(t)) == bits(poly.sample_many(np.array([t])).at(0))
    assert np.isnan(poly.sample_exact(math.nan).pos_ned_m).all()


def ref_rk4_paper(
    s: list[float], u: tuple[float, float, float, float], c: PaperCoeffs, dt_s: float
) -> list[float]:
    """RK4 of eqs. (1)-(6) in loop form over `_deriv` (the paper model's step before it was
    unrolled)."""
    h, h2 = dt_s, 0.5 * dt_s
    k1 = paper_deriv(s, u, c)
    k2 = paper_deriv([s[i] + h2 * k1[i] for i in range(12)], u, c)
    k3 = paper_deriv([s[i] + h2 * k2[i] for i in range(12)], u, c)
    k4 = paper_deriv([s[i] + h * k3[i] for i in range(12)], u, c)
    h6 = h / 6.0
    return [s[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) for i in range(12)]


def ref_ned_from_paper(s: list[float]) -> list[float]:
    """`ned_from_paper_f` through its two helpers (before they were written out in place)."""
    x, y, z, xd, yd, zd, phi, th, psi, phid, thd, psid = s
    roll, pitch, yaw = phi, -th, -psi
    qw, qx, qy, qz = quat_from_euler_f(roll, pitch, yaw)
    p, q, r = euler_rates_to_omega_frd(roll, pitch, phid, -thd, -psid)
    return [x, -y, -z, xd, -yd, -zd, qw, qx, qy, qz, p, q, r]


def float_bits(values: list[float]) -> bytes:
    return np.array(values, dtype=np.float64).tobytes()


@pytest.mark.parametrize("scale", [0.0, 0.05, 1.0, 4.0])
def test_paper_model_fast_paths_are_bit_identical(scale: float) -> None:
    rng = np.random.default_rng(21)
    params = load_plant_params("ardrone")
    for perturbed in (params, params.perturbed(1.2, np.array([1.2, 0.8, 1.5]))):
        c = paper_coeffs(perturbed)
        for _ in range(300):
            s = (rng.normal(0.0, 1.0, 12) * scale).tolist()
            u = (float(rng.uniform(0.0, 12.0)), *rng.normal(0.0, 0.05, 3).tolist())
            dt = float(rng.choice([1e-3, 2e-3, 1.0 / 1024.0]))
            assert float_bits(rk4_step_paper_f(s, u, c, dt)) == float_bits(
                ref_rk4_paper(s, u, c, dt)
            )
            assert float_bits(ned_from_paper_f(s)) == float_bits(ref_ned_from_paper(s))


def _matmul_sample(poly: PiecewisePolynomial, t: float) -> list[float]:
    """PiecewisePolynomial.sample's row as it was computed before issue 18 (`@`), flat."""
    knots, durs = poly._knot_list, poly._dur_list
    i = min(max(bisect.bisect_right(knots, t) - 1, 0), len(durs) - 1)
    tau = min(max((t - knots[i]) / durs[i], 0.0), 1.0)
    out = tau**poly._tau_pow @ poly._sample_rows[i]
    if t < knots[0] or t > knots[-1]:
        out[4:] = 0.0
    return list(out[0:3]) + list(out[4:7]) + list(out[8:11]) + list(out[12:15])


def test_one_sample_product_is_the_matmul_one_bit_for_bit() -> None:
    """`sample` computes its row with np.dot (less dispatch than `@`); both are the same BLAS
    product, so every flight's reference is bit-identical to what `@` gave (the flight digests
    pin it end to end; this pins it where it is computed, on every bundled mission)."""
    rng = np.random.default_rng(18)
    checked = 0
    for name, traj in bundled_trajectories():
        poly = getattr(traj, "_poly", traj)
        if not isinstance(poly, PiecewisePolynomial):
            continue
        checked += 1
        for t in times_over(poly, rng, 300):
            s = poly.sample(t)
            got = [*s.pos_ned_m, *s.vel_ned_m_s, *s.acc_ned_m_s2, *s.jerk_ned_m_s3]
            assert got == _matmul_sample(poly, t), (name, t)
    assert checked >= 2  # the Bezier missions' polynomial and a min-snap one at least
