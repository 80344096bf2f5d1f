"""The Simulator wrapper: time keeping, commands, models, wind, noise, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from flightdefs.rotations import quat_from_euler
from sitl_plant.environment import NoiseConfig, WindConfig, WindField
from sitl_plant.params import PlantParams, load_plant_params
from sitl_plant.physics import RigidBodyState
from sitl_plant.simulator import Simulator

MS = 1_000_000
S = 1_000_000_000


def _landed(sim: Simulator) -> bool:
    """Read the flag through a call (mypy would otherwise narrow the property)."""
    return sim.landed


@pytest.fixture(scope="module")
def ardrone() -> PlantParams:
    return load_plant_params("ardrone")


def _hover(p: PlantParams, **kw: object) -> Simulator:
    return Simulator(p, initial_state=RigidBodyState.hovering(p, np.array([0.0, 0.0, -10.0])), **kw)  # type: ignore[arg-type]


def test_time_is_exact_integer_steps_with_remainder(ardrone: PlantParams) -> None:
    sim = Simulator(ardrone)
    assert sim.t_ns == 0 and sim.dt_ns == MS
    sim.advance(1_500_000)
    assert sim.t_ns == MS and sim.pending_ns == 500_000
    sim.advance(1_500_000)
    assert sim.t_ns == 3 * MS and sim.pending_ns == 0
    for _ in range(1000):
        sim.advance(4 * MS)
    assert sim.t_ns == 4003 * MS
    assert sim.measure().t_ns == sim.t_ns
    fast = Simulator(ardrone, physics_rate_hz=400.0)
    fast.advance(S)
    assert fast.t_ns == S
    with pytest.raises(ValueError, match="duration_ns"):
        sim.advance(-1)
    with pytest.raises(TypeError, match="duration_ns"):
        sim.advance(0.5)  # type: ignore[arg-type]


def test_starts_landed_and_disarmed_on_the_ground(ardrone: PlantParams) -> None:
    sim = Simulator(ardrone)
    assert _landed(sim)
    sim.advance(S)
    assert _landed(sim)
    assert np.allclose(sim.truth.pos_ned_m, 0.0)
    m = sim.measure()
    assert m.landed
    assert np.allclose(m.specific_force_frd_m_s2, [0.0, 0.0, -ardrone.gravity_m_s2])


def test_take_off_hover_and_motors_off_fall(ardrone: PlantParams) -> None:
    sim = Simulator(ardrone)
    sim.command_attitude(np.array([1.0, 0.0, 0.0, 0.0]), 1.2 * ardrone.hover_thrust_n)
    sim.advance(S)
    assert not _landed(sim)
    assert sim.truth.pos_ned_m[2] < -0.5
    sim.command_motors_off()
    sim.advance(3 * S)
    assert _landed(sim)
    assert sim.truth.pos_ned_m[2] == 0.0
    assert np.allclose(sim.truth.motor_thrust_n, 0.0, atol=1e-9)


def test_commands_reject_non_finite_values(ardrone: PlantParams) -> None:
    sim = Simulator(ardrone)
    with pytest.raises(ValueError, match="thrust_n"):
        sim.command_torque(float("nan"), np.zeros(3))
    with pytest.raises(ValueError, match="torque_frd_nm"):
        sim.command_torque(1.0, np.array([0.0, np.inf, 0.0]))
    with pytest.raises(ValueError, match="q_ned_frd"):
        sim.command_attitude(np.zeros(4), 1.0)
    with pytest.raises(ValueError, match="omega_frd_rad_s"):
        sim.command_rates(np.array([1.0, 2.0]), 1.0)
    with pytest.raises(ValueError, match="model"):
        Simulator(ardrone, model="euler")  # type: ignore[arg-type]


def test_attitude_command_reaches_setpoint_in_both_models(ardrone: PlantParams) -> None:
    q_sp = quat_from_euler(0.1, -0.05, 0.2)
    finals = []
    for model in ("full", "paper"):
        sim = Simulator(
            ardrone,
            model=model,
            initial_state=RigidBodyState.hovering(ardrone, np.array([0.0, 0.0, -20.0])),
        )
        sim.command_attitude(q_sp, ardrone.hover_thrust_n)
        sim.advance(1500 * MS)
        finals.append(sim.truth.q_ned_frd)
        assert np.allclose(sim.truth.q_ned_frd, q_sp, atol=2e-3)
    assert np.allclose(finals[0], finals[1], atol=2e-3)


def test_paper_model_hovers_and_reads_like_an_imu(ardrone: PlantParams) -> None:
    sim = _hover(ardrone, model="paper")
    sim.command_torque(ardrone.hover_thrust_n, np.zeros(3))
    sim.advance(2 * S)
    assert np.allclose(sim.truth.pos_ned_m, [0.0, 0.0, -10.0], atol=1e-9)
    m = sim.measure()
    assert np.allclose(m.specific_force_frd_m_s2, [0.0, 0.0, -ardrone.gravity_m_s2], atol=1e-9)
    assert np.allclose(sim.truth.motor_thrust_n, ardrone.hover_thrust_n / 4.0)
    with pytest.raises(ValueError, match="wind"):
        Simulator(ardrone, model="paper", wind=WindConfig(mean_ned_m_s=np.array([1.0, 0, 0])))


def test_paper_model_pitch_forward_accelerates_north(ardrone: PlantParams) -> None:
    """Nose-down torque (negative FRD pitch torque) -> north acceleration, in both models."""
    for model in ("full", "paper"):
        sim = _hover(ardrone, model=model)
        sim.command_torque(ardrone.hover_thrust_n, np.array([0.0, -0.002, 0.0]))
        sim.advance(300 * MS)
        assert sim.truth.vel_ned_m_s[0] > 0.0, model
        assert abs(sim.truth.vel_ned_m_s[1]) < 1e-9, model


def test_constant_wind_drags_the_vehicle_along(ardrone: PlantParams) -> None:
    wind = WindConfig(mean_ned_m_s=np.array([3.0, -2.0, 0.0]))
    sim = _hover(ardrone, wind=wind)
    sim.command_attitude(np.array([1.0, 0.0, 0.0, 0.0]), ardrone.hover_thrust_n)
    sim.advance(2 * S)
    v = sim.truth.vel_ned_m_s
    assert v[0] > 0.1 and v[1] < -0.05
    assert np.allclose(sim.wind_ned_m_s, [3.0, -2.0, 0.0])


def test_turbulence_statistics_and_seeding() -> None:
    cfg = WindConfig(
        mean_ned_m_s=np.array([1.0, 0.0, 0.0]),
        turbulence_std_m_s=np.array([0.5, 1.0, 0.0]),
        correlation_time_s=0.2,
    )
    field = WindField(cfg, 0.01, np.random.default_rng(3))
    samples = np.array([field.step() for _ in range(40_000)])
    assert samples[:, 0].mean() == pytest.approx(1.0, abs=0.05)
    assert samples[:, 0].std() == pytest.approx(0.5, rel=0.1)
    assert samples[:, 1].std() == pytest.approx(1.0, rel=0.1)
    assert np.all(samples[:, 2] == 0.0)
    # Correlated over the correlation time, nearly independent well beyond it.
    x = samples[:, 1] - samples[:, 1].mean()
    lag = round(0.2 / 0.01)
    rho = float(np.mean(x[:-lag] * x[lag:]) / np.var(x))
    assert rho == pytest.approx(np.exp(-1.0), abs=0.1)


def test_same_seed_same_flight_different_seed_different(ardrone: PlantParams) -> None:
    wind = WindConfig(turbulence_std_m_s=np.array([1.0, 1.0, 0.3]), correlation_time_s=0.5)
    noise = NoiseConfig(
        pos_std_m=0.01, vel_std_m_s=0.02, att_std_rad=0.005, gyro_std_rad_s=0.01, accel_std_m_s2=0.1
    )

    def fly(seed: int) -> np.ndarray:
        sim = _hover(ardrone, wind=wind, noise=noise, seed=seed)
        sim.command_attitude(np.array([1.0, 0.0, 0.0, 0.0]), ardrone.hover_thrust_n)
        rows = []
        for _ in range(20):
            sim.advance(50 * MS)
            m = sim.measure()
            rows.append(np.concatenate([m.pos_ned_m, m.q_ned_frd, m.omega_frd_rad_s]))
        return np.array(rows)

    a, b, c = fly(1), fly(1), fly(2)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_noise_leaves_truth_alone_and_has_the_configured_size(ardrone: PlantParams) -> None:
    noise = NoiseConfig(pos_std_m=0.1, gyro_std_rad_s=0.05, att_std_rad=0.02)
    sim = _hover(ardrone, noise=noise, seed=5)
    sim.command_torque(ardrone.hover_thrust_n, np.zeros(3))
    sim.advance(10 * MS)
    meas = [sim.measure() for _ in range(2000)]
    pos = np.array([m.pos_ned_m for m in meas])
    gyro = np.array([m.omega_frd_rad_s for m in meas])
    assert np.allclose(pos.std(axis=0), 0.1, rtol=0.1)
    assert np.allclose(gyro.std(axis=0), 0.05, rtol=0.1)
    assert np.allclose([np.linalg.norm(m.q_ned_frd) for m in meas], 1.0)
    assert np.allclose(sim.truth.pos_ned_m, [0.0, 0.0, -10.0], atol=1e-9)
    with pytest.raises(ValueError, match="pos_std_m"):
        NoiseConfig(pos_std_m=-1.0)


def test_wind_and_noise_from_toml_tables() -> None:
    wind = WindConfig.from_table(
        {"mean_ned_m_s": [1.0, 2.0, 0.0], "turbulence_std_m_s": 0.5, "correlation_time_s": 2.0}
    )
    assert np.allclose(wind.turbulence_std_m_s, 0.5)
    with pytest.raises(ValueError, match=r"\[wind\]\.gust"):
        WindConfig.from_table({"gust": 1.0})
    assert NoiseConfig.from_table({"pos_std_m": 0.2}).pos_std_m == 0.2


def test_rate_integrators_do_not_wind_up_while_landed() -> None:
    """A vehicle resting on the ground under an attitude setpoint it cannot reach must lift off
    level: the rate integrators are frozen while landed (as PX4 does)."""
    import numpy as np

    from flightdefs.rotations import quat_from_euler, tilt_angle_rad
    from sitl_plant.params import load_plant_params
    from sitl_plant.simulator import Simulator

    params = load_plant_params("ardrone")
    sim = Simulator(params)
    # Ask for a 10 deg roll with too little thrust to lift off, for 2 s on the ground.
    sim.command_attitude(quat_from_euler(np.radians(10.0), 0.0, 0.0), 0.3 * params.hover_thrust_n)
    sim.advance(2_000_000_000)
    assert sim.landed
    # Then a level setpoint with climb thrust: it must leave the ground nearly level.
    sim.command_attitude(np.array([1.0, 0.0, 0.0, 0.0]), 1.3 * params.hover_thrust_n)
    max_tilt_deg = 0.0
    for _ in range(1000):
        sim.advance(1_000_000)
        max_tilt_deg = max(max_tilt_deg, float(np.degrees(tilt_angle_rad(sim.truth.q_ned_frd))))
    assert not sim.landed
    assert sim.truth.pos_ned_m[2] < -0.2
    assert max_tilt_deg < 1.0  # a wound-up roll integrator tips it by ~3.6 deg
    assert abs(sim.truth.pos_ned_m[1]) < 0.05  # and drifts it ~0.3 m sideways


def test_the_autopilot_decides_when_the_rate_integrators_freeze() -> None:
    """`freeze_rate_integrators(False)` (an autopilot whose land detector says "flying") lets
    them wind up against the ground: the same lift-off as above then tips the vehicle."""
    import numpy as np

    from flightdefs.rotations import quat_from_euler, tilt_angle_rad
    from sitl_plant.params import load_plant_params
    from sitl_plant.simulator import Simulator

    params = load_plant_params("ardrone")
    sim = Simulator(params)
    sim.freeze_rate_integrators(False)
    sim.command_attitude(quat_from_euler(np.radians(10.0), 0.0, 0.0), 0.3 * params.hover_thrust_n)
    sim.advance(2_000_000_000)
    assert sim.landed
    sim.command_attitude(np.array([1.0, 0.0, 0.0, 0.0]), 1.3 * params.hover_thrust_n)
    max_tilt_deg = 0.0
    for _ in range(1000):
        sim.advance(1_000_000)
        max_tilt_deg = max(max_tilt_deg, float(np.degrees(tilt_angle_rad(sim.truth.q_ned_frd))))
    assert max_tilt_deg > 2.0


def test_a_simulator_can_start_on_a_vehicle_that_has_been_up_for_a_while() -> None:
    """`start_ns`: the vehicle clock at creation (an autopilot booted minutes ago)."""
    from sitl_plant.params import load_plant_params
    from sitl_plant.simulator import Simulator

    params = load_plant_params("ardrone")
    sim = Simulator(params, start_ns=3_600_123_000_000)
    assert sim.t_ns == sim.start_ns == 3_600_123_000_000
    sim.advance(2_500_000)
    assert sim.t_ns == 3_600_125_000_000 and sim.pending_ns == 500_000
    assert sim.measure().t_ns == sim.t_ns
    with pytest.raises(ValueError, match="start_ns"):
        Simulator(params, start_ns=-1)


def _bits(sim: Simulator) -> tuple[bytes, bool, int]:
    truth = sim.truth
    arrays = (truth.pos_ned_m, truth.vel_ned_m_s, truth.q_ned_frd, truth.omega_frd_rad_s,
              truth.motor_thrust_n)  # fmt: skip
    return b"".join(np.asarray(a, dtype=float).tobytes() for a in arrays), sim.landed, sim.t_ns


@pytest.mark.parametrize("drop_m", [0.0, 0.05])
def test_motors_off_rest_skip_is_bit_identical(
    ardrone: PlantParams, drop_m: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A parked, motors-off, windless step is skipped once the previous one returned its input
    unchanged (the estimator warm-up); the flight it gives must be the stepped one bit for bit:
    at rest, after falling from `drop_m` and settling, and through a take-off after it."""

    engaged = []

    def fly(skip: bool) -> list[tuple[bytes, bool, int]]:
        if not skip:
            monkeypatch.setattr("sitl_plant.simulator._same_bits", lambda a, b: False)
        start = RigidBodyState.at_rest(np.array([0.0, 0.0, -drop_m]), yaw_rad=0.3)
        sim = Simulator(ardrone, initial_state=start)
        seen = []
        for _ in range(40):
            sim.advance(50_000_000)
            seen.append(_bits(sim))
        engaged.append(sim._s is sim._rest_s)
        sim.command_attitude(np.array([1.0, 0.0, 0.0, 0.0]), 1.5 * ardrone.mass_kg * 9.81)
        for _ in range(10):
            sim.advance(50_000_000)
            seen.append(_bits(sim))
        sim.command_motors_off()
        for _ in range(10):
            sim.advance(50_000_000)
            seen.append(_bits(sim))
        monkeypatch.undo()
        return seen

    stepped = fly(skip=False)
    skipped = fly(skip=True)
    assert skipped == stepped
    assert engaged == [False, True]  # the skip was taken (parked, motors off) only when allowed
    assert stepped[39][1]  # parked before the take-off
    assert not stepped[49][1]  # airborne after it


@pytest.mark.parametrize("model", ["full", "paper"])
def test_truth_floats_are_the_truth_bit_for_bit(ardrone: PlantParams, model: str) -> None:
    """The truth stream's fast read (`truth_floats`) carries `truth`'s values exactly."""
    sim = Simulator(ardrone, model=model, initial_state=RigidBodyState.at_rest(yaw_rad=0.4))  # type: ignore[arg-type]
    sim.command_attitude(np.array([0.99, 0.1, 0.05, 0.0]), 1.3 * ardrone.mass_kg * 9.81)
    sim.advance(300_000_000)
    truth = sim.truth
    arrays = (truth.pos_ned_m, truth.vel_ned_m_s, truth.q_ned_frd, truth.omega_frd_rad_s)
    expected = np.concatenate([np.asarray(a, dtype=float) for a in arrays])
    assert not sim.landed and expected[2] < -0.01  # flying: every field moves
    assert np.array(sim.truth_floats()).tobytes() == expected.tobytes()
