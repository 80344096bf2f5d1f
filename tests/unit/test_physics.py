"""Truth-model physics: rigid body, rotors, mixer, ground, paper model, parameters."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from flightdefs.rotations import quat_from_euler, rotmat_from_quat
from sitl_plant.ground_contact import ground_contact
from sitl_plant.mixer import mix
from sitl_plant.paper_model import ned_from_paper_f, paper_from_ned_f
from sitl_plant.params import (
    PlantConfigError,
    PlantParams,
    hover_thrust_norm,
    load_plant_params,
    thrust_n_from_norm,
    thrust_norm_from_n,
)
from sitl_plant.physics import (
    RigidBodyState,
    body_wrench,
    rk4_step,
)
from sitl_plant.simulator import Simulator

MS = 1_000_000
S = 1_000_000_000


def _landed(sim: Simulator) -> bool:
    """Read the flag through a call (mypy would otherwise narrow the property)."""
    return sim.landed


@pytest.fixture(scope="module")
def ardrone() -> PlantParams:
    return load_plant_params("ardrone")


def _no_drag(p: PlantParams) -> PlantParams:
    return replace(p, linear_drag_coefficient_n_s_m=0.0, angular_drag_coefficient_nm_s_rad=0.0)


def test_bundled_vehicles_load_and_hover_near_half_throttle() -> None:
    for name in ("ardrone", "x500"):
        p = load_plant_params(name)
        assert p.name == name
        assert 0.45 <= hover_thrust_norm(p) <= 0.55
    x500 = load_plant_params("x500")
    assert 1.8 <= x500.mass_kg <= 2.2


def test_thrust_curve_round_trip_and_clipping() -> None:
    p = load_plant_params("x500")
    for t in (0.0, 0.1, 0.5, 0.9, 1.0):
        assert thrust_norm_from_n(p, thrust_n_from_norm(p, t)) == pytest.approx(t, abs=1e-12)
    assert thrust_n_from_norm(p, 1.7) == pytest.approx(p.max_collective_thrust_n)
    assert thrust_n_from_norm(p, -0.2) == 0.0
    # THR_MDL_FAC = 0.3 bends the curve below the straight line.
    assert thrust_n_from_norm(p, 0.5) < 0.5 * p.max_collective_thrust_n


def test_hover_at_hover_thrust_stays_put(ardrone: PlantParams) -> None:
    start = np.array([1.0, -2.0, -5.0])
    sim = Simulator(ardrone, initial_state=RigidBodyState.hovering(ardrone, start))
    sim.command_torque(ardrone.hover_thrust_n, np.zeros(3))
    sim.advance(2 * S)
    truth = sim.truth
    assert np.allclose(truth.pos_ned_m, start, atol=1e-9)
    assert np.allclose(truth.vel_ned_m_s, 0.0, atol=1e-9)
    assert np.allclose(truth.q_ned_frd, [1, 0, 0, 0], atol=1e-12)
    assert not _landed(sim)


def test_free_fall_accelerates_at_g(ardrone: PlantParams) -> None:
    p = _no_drag(ardrone)
    sim = Simulator(p, initial_state=RigidBodyState.at_rest(np.array([0.0, 0.0, -100.0])))
    sim.command_motors_off()
    sim.advance(2 * S)
    g = p.gravity_m_s2
    assert sim.truth.pos_ned_m[2] == pytest.approx(-100.0 + 0.5 * g * 4.0, abs=1e-9)
    assert sim.truth.vel_ned_m_s[2] == pytest.approx(2.0 * g, abs=1e-9)
    # An accelerometer in free fall reads nothing.
    assert np.allclose(sim.measure().specific_force_frd_m_s2, 0.0, atol=1e-12)


@pytest.mark.parametrize(
    ("axis", "check"),
    [
        # positive roll torque -> right wing down: body y axis points partly down (NED z > 0)
        (0, lambda R: R[2, 1] > 0.0),
        # positive pitch torque -> nose up: body x axis points partly up (NED z < 0)
        (1, lambda R: R[2, 0] < 0.0),
        # positive yaw torque -> nose turns east
        (2, lambda R: R[1, 0] > 0.0),
    ],
)
def test_torque_signs_in_frd(ardrone: PlantParams, axis: int, check: object) -> None:
    sim = Simulator(
        ardrone, initial_state=RigidBodyState.hovering(ardrone, np.array([0.0, 0.0, -5.0]))
    )
    torque = np.zeros(3)
    torque[axis] = 0.01
    sim.command_torque(ardrone.hover_thrust_n, torque)
    sim.advance(100 * MS)
    assert sim.truth.omega_frd_rad_s[axis] > 0.0
    assert callable(check) and check(rotmat_from_quat(sim.truth.q_ned_frd))


def test_torque_free_body_conserves_energy_and_angular_momentum(ardrone: PlantParams) -> None:
    p = replace(_no_drag(ardrone), inertia_kg_m2=np.array([0.002, 0.003, 0.005]))
    J = p.inertia_kg_m2
    w0 = np.array([3.0, -1.0, 2.0])
    state = replace(RigidBodyState.at_rest(np.array([0.0, 0.0, -1e4])), omega_frd_rad_s=w0)

    def invariants(s: RigidBodyState) -> tuple[float, np.ndarray]:
        w = s.omega_frd_rad_s
        return 0.5 * float(w @ (J * w)), rotmat_from_quat(s.q_ned_frd) @ (J * w)

    e0, h0 = invariants(state)
    for _ in range(2000):
        state = rk4_step(state, np.zeros(4), p, 1e-3, np.zeros(3))
    e1, h1 = invariants(state)
    assert e1 == pytest.approx(e0, rel=1e-9)
    assert np.allclose(h1, h0, rtol=0, atol=1e-9 * np.linalg.norm(h0))
    # It really tumbled (intermediate axis is not stationary).
    assert not np.allclose(state.omega_frd_rad_s, w0, atol=0.1)


def test_motor_lag_time_constant(ardrone: PlantParams) -> None:
    tau = ardrone.motor_time_constant_s
    state = RigidBodyState.at_rest(np.array([0.0, 0.0, -50.0]))
    cmd = np.full(4, 1.0)
    dt = 1e-3
    n = round(tau / dt)
    for _ in range(n):
        state = rk4_step(state, cmd, ardrone, dt, np.zeros(3))
    assert np.allclose(state.motor_thrust_n, 1.0 - math.exp(-n * dt / tau), atol=1e-12)


def test_rotor_saturation(ardrone: PlantParams) -> None:
    fm = ardrone.max_motor_thrust_n
    state = RigidBodyState.at_rest(np.array([0.0, 0.0, -50.0]))
    for _ in range(1000):
        state = rk4_step(state, np.array([100.0, -5.0, fm, 0.5 * fm]), ardrone, 1e-3, np.zeros(3))
    assert np.allclose(state.motor_thrust_n, [fm, 0.0, fm, 0.5 * fm], atol=1e-9)


def test_mixer_inverts_geometry_when_unsaturated(ardrone: PlantParams) -> None:
    torque = np.array([0.05, -0.03, 0.01])
    cmd = mix(ardrone, 4.0, torque)
    thrust, tau = body_wrench(ardrone, cmd)
    assert thrust == pytest.approx(4.0)
    assert np.allclose(tau, torque, atol=1e-12)


def test_mixer_saturation_priority(ardrone: PlantParams) -> None:
    fm = ardrone.max_motor_thrust_n
    # Full throttle plus roll: collective is reduced so the roll torque is delivered.
    roll = np.array([0.3, 0.0, 0.0])
    cmd = mix(ardrone, ardrone.max_collective_thrust_n, roll)
    thrust, tau = body_wrench(ardrone, cmd)
    assert np.all(cmd <= fm + 1e-12) and np.all(cmd >= 0.0)
    assert np.allclose(tau, roll, atol=1e-12)
    assert thrust < ardrone.max_collective_thrust_n
    # Roll and a large yaw near hover: roll/pitch and thrust kept, yaw reduced to fit.
    demand = np.array([0.4, 0.2, 0.07])
    cmd = mix(ardrone, ardrone.hover_thrust_n, demand)
    thrust, tau = body_wrench(ardrone, cmd)
    assert np.all(cmd <= fm + 1e-12) and np.all(cmd >= -1e-12)
    assert thrust == pytest.approx(ardrone.hover_thrust_n)
    assert np.allclose(tau[:2], demand[:2], atol=1e-12)
    assert 0.0 <= tau[2] < demand[2]
    # Near zero thrust: roll is scaled down, thrust never raised.
    cmd = mix(ardrone, 0.2, np.array([0.3, 0.0, 0.0]))
    thrust, tau = body_wrench(ardrone, cmd)
    assert np.all(cmd >= -1e-12)
    assert thrust == pytest.approx(0.2)
    assert 0.0 < tau[0] < 0.3


def _lowest_point_down_m(p: PlantParams, state: RigidBodyState) -> float:
    """World down coordinate of the lowest contact point (feet under the hubs, motor tops)."""
    R = rotmat_from_quat(state.q_ned_frd)
    hubs = p.rotor_positions_frd_m
    feet = hubs + np.array([0.0, 0.0, p.contact_height_m])
    tops = hubs - np.array([0.0, 0.0, 0.5 * p.contact_height_m])
    pts = np.vstack([tops, feet]) @ R.T + state.pos_ned_m
    return float(pts[:, 2].max())


def _tilt_deg(state: RigidBodyState) -> float:
    return math.degrees(math.acos(min(1.0, rotmat_from_quat(state.q_ned_frd)[2, 2])))


def test_ground_contact_no_penetration_and_landed(ardrone: PlantParams) -> None:
    sim = Simulator(ardrone, initial_state=RigidBodyState.at_rest(np.array([0.0, 0.0, -1.0])))
    sim.command_motors_off()
    assert not _landed(sim)
    ground = ardrone.contact_height_m  # the centre of mass rests at down = 0 on its feet
    deepest = -1.0
    for _ in range(100):
        sim.advance(10 * MS)
        deepest = max(deepest, _lowest_point_down_m(ardrone, sim.truth))
    assert deepest <= ground + 1e-9  # no point ever below the ground
    assert _landed(sim) and sim.measure().landed
    assert np.allclose(sim.truth.vel_ned_m_s, 0.0)  # inelastic: no bounce left after 1 s
    assert sim.truth.pos_ned_m[2] == 0.0
    parked = sim.truth
    assert np.allclose(parked.pos_ned_m, 0.0, atol=1e-4)
    assert np.allclose(parked.q_ned_frd, [1, 0, 0, 0], atol=1e-4)
    # Parked, with thrust below weight and a torque the feet can take: it keeps its pose exactly.
    sim.command_torque(0.8 * ardrone.hover_thrust_n, np.array([0.05, -0.02, 0.0]))
    sim.advance(1 * S)
    assert _landed(sim)
    assert np.array_equal(sim.truth.pos_ned_m, parked.pos_ned_m)
    assert np.array_equal(sim.truth.q_ned_frd, parked.q_ned_frd)
    assert np.allclose(sim.measure().specific_force_frd_m_s2, [0, 0, -ardrone.gravity_m_s2])
    # More thrust than weight: it lifts off.
    sim.command_torque(1.3 * ardrone.hover_thrust_n, np.zeros(3))
    sim.advance(1 * S)
    assert not _landed(sim)
    assert sim.truth.pos_ned_m[2] < -0.1


def test_a_tilt_commanded_on_the_ground_pivots_on_the_feet(ardrone: PlantParams) -> None:
    """The ground does not hold the vehicle level: 30 deg of roll asked for at 30 % thrust (too
    little to fly) pivots it onto its two right feet, which stay on the ground."""
    sim = Simulator(ardrone)
    sim.command_attitude(quat_from_euler(math.radians(30.0), 0.0, 0.0), 0.3 * 9.81)
    sim.advance(1 * S)
    assert _landed(sim)
    assert _tilt_deg(sim.truth) == pytest.approx(30.0, abs=3.0)
    R = rotmat_from_quat(sim.truth.q_ned_frd)
    right_feet = [0, 3]  # quad-x motors 1 (front right) and 4 (rear right)
    feet = ardrone.rotor_positions_frd_m + np.array([0.0, 0.0, ardrone.contact_height_m])
    down = (feet @ R.T + sim.truth.pos_ned_m)[:, 2]
    assert np.allclose(down[right_feet], ardrone.contact_height_m, atol=1e-6)  # on the ground
    assert np.all(down[[1, 2]] < ardrone.contact_height_m - 0.05)  # left feet in the air


def test_past_its_tipping_angle_it_falls_over_and_stays(ardrone: PlantParams) -> None:
    """Tipping angle atan(half span / contact height): below it the vehicle falls back on its
    feet when the motors stop, past it over onto its side or back, where it stays."""
    d = ardrone.arm_length_m / math.sqrt(2.0)
    tip = math.atan2(d, ardrone.contact_height_m)
    for start, side in ((tip - 0.15, False), (tip + 0.15, True)):
        # Balanced on its two right feet at `start` of roll, still, motors off.
        q = quat_from_euler(start, 0.0, 0.0)
        R = rotmat_from_quat(q)
        foot = np.array([0.0, d, ardrone.contact_height_m])
        pos = np.array([0.0, 0.0, ardrone.contact_height_m]) - R @ foot
        sim = Simulator(ardrone, initial_state=replace(RigidBodyState.at_rest(pos), q_ned_frd=q))
        sim.command_motors_off()
        sim.advance(3 * S)
        assert _landed(sim)
        assert np.allclose(sim.truth.omega_frd_rad_s, 0.0, atol=1e-6)
        tilt = _tilt_deg(sim.truth)
        assert tilt > 89.0 if side else tilt < 0.5


def test_rk4_is_fourth_order(ardrone: PlantParams) -> None:
    p = replace(ardrone, inertia_kg_m2=np.array([0.002, 0.0025, 0.004]))
    start = replace(
        RigidBodyState.hovering(p, np.array([0.0, 0.0, -20.0])),
        omega_frd_rad_s=np.array([1.0, -0.5, 0.8]),
        vel_ned_m_s=np.array([1.0, 0.5, -0.2]),
    )
    cmd = mix(p, 1.1 * p.hover_thrust_n, np.array([0.004, -0.003, 0.002]))
    wind = np.array([2.0, -1.0, 0.0])

    def run(dt: float) -> np.ndarray:
        s = start
        for _ in range(round(0.4 / dt)):
            s = rk4_step(s, cmd, p, dt, wind)
        return np.concatenate([s.pos_ned_m, s.vel_ned_m_s, s.q_ned_frd, s.omega_frd_rad_s])

    ref = run(0.4 / 800)
    e1 = np.linalg.norm(run(0.4 / 50) - ref)
    e2 = np.linalg.norm(run(0.4 / 100) - ref)
    assert 12.0 < e1 / e2 < 20.0


def test_paper_conversion_round_trip() -> None:
    ned = [1.0, 2.0, -3.0, 0.1, -0.2, 0.3, *quat_from_euler(0.2, -0.3, 0.7), 0.4, -0.5, 0.6]
    back = ned_from_paper_f(paper_from_ned_f(ned))
    assert np.allclose(back, ned, atol=1e-12)
    paper = paper_from_ned_f(ned)
    # x forward / y left / z up; roll = phi, pitch = -theta, yaw = -psi.
    assert paper[0:3] == pytest.approx([1.0, -2.0, 3.0])
    assert paper[6:9] == pytest.approx([0.2, 0.3, -0.7])


def test_paper_and_full_models_agree_for_small_angles(ardrone: PlantParams) -> None:
    p = replace(_no_drag(ardrone), motor_time_constant_s=0.0)
    start = RigidBodyState.hovering(p, np.array([0.0, 0.0, -5.0]))
    sims = [Simulator(p, model=m, initial_state=start) for m in ("full", "paper")]
    for k in range(50):
        torque = 2e-4 * np.array([math.sin(0.3 * k), math.cos(0.2 * k), 0.0])
        for sim in sims:
            sim.command_torque(p.hover_thrust_n * (1.0 + 0.02 * math.sin(0.1 * k)), torque)
            sim.advance(20 * MS)
    full, paper = (s.truth for s in sims)
    assert np.linalg.norm(full.pos_ned_m - start.pos_ned_m) > 0.01  # it moved
    assert np.allclose(full.pos_ned_m, paper.pos_ned_m, atol=1e-4)
    assert np.allclose(full.vel_ned_m_s, paper.vel_ned_m_s, atol=1e-4)
    assert np.allclose(full.q_ned_frd, paper.q_ned_frd, atol=1e-4)
    assert np.allclose(full.omega_frd_rad_s, paper.omega_frd_rad_s, atol=1e-4)


def test_perturbed_scales_mass_and_inertia_only(ardrone: PlantParams) -> None:
    p = ardrone.perturbed(1.2, np.array([1.2, 1.2, 1.0]))
    assert p.mass_kg == pytest.approx(0.6)
    assert np.allclose(p.inertia_kg_m2, [0.0024, 0.0024, 0.004])
    assert p.max_collective_thrust_n == ardrone.max_collective_thrust_n
    assert p.attitude_control is ardrone.attitude_control
    assert np.allclose(ardrone.inertia_kg_m2, [0.002, 0.002, 0.004])  # original untouched
    assert np.allclose(ardrone.perturbed(inertia_scale=0.8).inertia_kg_m2, [0.0016, 0.0016, 0.0032])
    with pytest.raises(ValueError, match="mass_scale"):
        ardrone.perturbed(0.0)


def _write_variant(tmp_path: Path, old: str, new: str) -> Path:
    text = (Path(__file__).resolve().parents[2] / "vehicles" / "ardrone.toml").read_text()
    assert old in text
    path = tmp_path / "v.toml"
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ("motor_time_constant_s = 0.015", "", "[plant].motor_time_constant_s is missing"),
        ("motor_time_constant_s = 0.015", "motor_time_constant_s = -1.0", "= -1.0"),
        ("mass_kg = 0.5", 'mass_kg = "heavy"', "[vehicle].mass_kg = 'heavy'"),
        ('frame = "quad_x"', 'frame = "hexa"', "[plant].frame = 'hexa'"),
        ("rate_d_cutoff_hz = 40.0", "rate_d_cutoff_hz = 40.0\nrate_ff = 1.0", "rate_ff"),
        ("rate_p_1_s = [80.0, 80.0, 25.0]", "rate_p_1_s = [80.0, 80.0]", "rate_p_1_s"),
        (
            "max_torque_frd_nm = [0.607, 0.607, 0.0785]",
            "max_torque_frd_nm = [1.0, 1.0, 0.0785]",
            "[vehicle].max_torque_frd_nm",
        ),
        ("[attitude_control]", "[attitude_controls]", "[attitude_control] table is missing"),
    ],
)
def test_toml_errors_name_file_and_key(tmp_path: Path, old: str, new: str, needle: str) -> None:
    path = _write_variant(tmp_path, old, new)
    with pytest.raises(PlantConfigError) as info:
        load_plant_params(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert str(path) in msg
    assert needle in msg


def test_missing_vehicle_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(PlantConfigError, match="not found"):
        load_plant_params(tmp_path / "nope.toml")


def test_batch_matches_single_vehicle_steps(ardrone: PlantParams) -> None:
    from sitl_plant.batch import BatchSimulator, BatchState, batch_mix

    rng = np.random.default_rng(0)
    n = 6
    states = [
        replace(
            RigidBodyState.hovering(ardrone, np.array([0.0, 0.0, -0.02 if i == 0 else -5.0])),
            q_ned_frd=quat_from_euler(*(0.2 * rng.standard_normal(3))),
            omega_frd_rad_s=rng.standard_normal(3),
            vel_ned_m_s=np.array([0.0, 0.0, 1.0]) if i == 0 else rng.standard_normal(3),
        )
        for i in range(n)
    ]
    thrust = ardrone.hover_thrust_n * (0.3 + 1.6 * rng.random(n))
    torque = 0.3 * rng.standard_normal((n, 3)) * np.array([1.0, 1.0, 0.1])
    # Mixer: vectorised == scalar to the bit, including the saturated cases drawn here.
    cmds = batch_mix(ardrone, thrust, torque)
    for i in range(n):
        assert np.array_equal(cmds[i], mix(ardrone, thrust[i], torque[i]))
    wind = np.array([1.0, -2.0, 0.5])
    batch = BatchSimulator(ardrone, n, initial_state=BatchState.from_states(states))
    batch.set_wind(wind)
    batch.command_torque(thrust, torque)
    batch.advance(50 * MS)
    for i, s in enumerate(states):
        single = s
        for _ in range(50):
            prev = single
            single = rk4_step(single, cmds[i], ardrone, 1e-3, wind)
            single, _ = ground_contact(single, ardrone, prev)
        got = batch.state.vehicle(i)
        for a, b in (
            (got.pos_ned_m, single.pos_ned_m),
            (got.vel_ned_m_s, single.vel_ned_m_s),
            (got.q_ned_frd, single.q_ned_frd),
            (got.omega_frd_rad_s, single.omega_frd_rad_s),
            (got.motor_thrust_n, single.motor_thrust_n),
        ):
            assert np.array_equal(a, b)  # the batched cores are the scalar ones, bit for bit
    assert batch.landed[0] and not batch.landed[1:].any()
    assert batch.t_ns == 50 * MS
