"""The in-process closed loop (gcs.sim.run_closed_loop) and its metrics (compute_metrics).

Closed-loop cases are short (2 s at 250 Hz); the metric cases use hand-built SimResults whose
figures are known exactly, so a wrong RMS, a wrong chattering normalisation or a lost sample
shows up as a number, not as a plot that looks odd.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from gcs.laws import make_law
from gcs.sim import SimResult, compute_metrics, control_channels, run_closed_loop
from gcs.vehicle_model import ControllerModel, load_controller_model
from sitl_plant.environment import NoiseConfig
from sitl_plant.params import PlantParams, load_plant_params
from sitl_plant.physics import RigidBodyState
from sitl_plant.simulator import Simulator
from trajectories import FlatOutput, FlatOutputBatch

RATE_HZ = 250.0
HOVER_NED_M = np.array([1.0, -2.0, -3.0])


class Hover:
    """A Trajectory that stays at one point (all derivatives zero)."""

    def __init__(self, pos_ned_m: np.ndarray[Any, Any], duration_s: float = 2.0) -> None:
        self.pos_ned_m = np.asarray(pos_ned_m, dtype=float)
        self._duration_s = duration_s

    @property
    def t0_s(self) -> float:
        return 0.0

    @property
    def duration_s(self) -> float:
        return self._duration_s

    def sample(self, t_s: float) -> FlatOutput:
        return FlatOutput.hover(self.pos_ned_m, t_s=t_s)

    def sample_many(self, t_s: np.ndarray[Any, Any]) -> FlatOutputBatch:
        n = len(t_s)
        z3, z1 = np.zeros((n, 3)), np.zeros(n)
        pos = np.tile(self.pos_ned_m, (n, 1))
        return FlatOutputBatch(np.asarray(t_s, float), pos, z3, z3, z3, z3, z1, z1, z1)


@pytest.fixture(scope="module")
def model() -> ControllerModel:
    return load_controller_model("ardrone")


@pytest.fixture(scope="module")
def plant() -> PlantParams:
    return load_plant_params("ardrone")


def hovering_sim(plant: PlantParams, pos_ned_m: np.ndarray[Any, Any]) -> Simulator:
    return Simulator(plant, initial_state=RigidBodyState.hovering(plant, pos_ned_m))


# ---------------------------------------------------------------------------- closed loop
@pytest.mark.parametrize("law_name", ["smc4", "smc2"])
def test_hover_reference_keeps_a_hovering_vehicle_in_place(
    law_name: str, model: ControllerModel, plant: PlantParams
) -> None:
    law = make_law(law_name, model)
    res = run_closed_loop(
        law, Hover(HOVER_NED_M), hovering_sim(plant, HOVER_NED_M),
        control_rate_hz=RATE_HZ, duration_s=2.0,
    )  # fmt: skip
    assert len(res) == 500 and res.law == law_name
    assert np.allclose(np.diff(res.t_s), 1.0 / RATE_HZ, atol=1e-9)
    assert np.allclose(res.ref_pos_ned_m, HOVER_NED_M)
    err = np.linalg.norm(res.pos_err_ned_m, axis=1)
    assert err.max() < 0.01, err.max()  # a centimetre: nothing to correct but the plant's lag
    assert np.all(np.linalg.norm(res.vel_ned_m_s, axis=1) < 0.05)
    # holding costs the weight, nothing more, and needs no clamping
    assert np.allclose(res.thrust_n, model.hover_thrust_n, rtol=0.05)
    assert not res.clamped.any() and res.clamp_reasons == ()
    m = compute_metrics(res, model)
    assert m.rms_pos_err_m < 0.01 and m.max_pos_err_m == pytest.approx(err.max())
    assert m.effort == pytest.approx(model.hover_thrust_n, rel=0.05)


def test_output_kind_decides_which_setpoint_columns_are_nan(
    model: ControllerModel, plant: PlantParams
) -> None:
    kw: dict[str, Any] = {"control_rate_hz": RATE_HZ, "duration_s": 0.1}
    torque = run_closed_loop(
        make_law("smc4", model), Hover(HOVER_NED_M), hovering_sim(plant, HOVER_NED_M), **kw
    )
    attitude = run_closed_loop(
        make_law("smc2", model), Hover(HOVER_NED_M), hovering_sim(plant, HOVER_NED_M), **kw
    )
    assert torque.output_kind == "torque" and attitude.output_kind == "attitude"
    assert np.isnan(torque.q_sp_ned_frd).all() and np.isnan(torque.omega_ff_frd_rad_s).all()
    assert np.isfinite(torque.torque_frd_nm).all()
    assert np.isnan(attitude.torque_frd_nm).all()
    assert np.allclose(np.linalg.norm(attitude.q_sp_ned_frd, axis=1), 1.0)


def test_offset_vehicle_converges_onto_the_hover_point(
    model: ControllerModel, plant: PlantParams
) -> None:
    start = HOVER_NED_M + np.array([0.3, -0.2, 0.1])
    res = run_closed_loop(
        make_law("smc2", model), Hover(HOVER_NED_M, 4.0), hovering_sim(plant, start),
        control_rate_hz=RATE_HZ, duration_s=4.0,
    )  # fmt: skip
    err = np.linalg.norm(res.pos_err_ned_m, axis=1)
    assert err[0] == pytest.approx(math.sqrt(0.3**2 + 0.2**2 + 0.1**2), abs=1e-3)
    assert err[-1] < 0.02  # 37 cm to under 2 cm in 4 s (about 8 mm measured)
    m = compute_metrics(res, model)
    assert m.final_pos_err_m == pytest.approx(err[-1])
    assert m.max_pos_err_m == pytest.approx(err.max()) and m.max_pos_err_m >= err[0]


def test_rejects_a_non_positive_control_rate(model: ControllerModel, plant: PlantParams) -> None:
    with pytest.raises(ValueError, match="control_rate_hz"):
        run_closed_loop(
            make_law("smc2", model), Hover(HOVER_NED_M), hovering_sim(plant, HOVER_NED_M),
            control_rate_hz=0.0, duration_s=1.0,
        )  # fmt: skip


# ---------------------------------------------------------------------------- metrics
N = 101
DT_S = 0.01


def synthetic(
    *,
    pos_err_ned_m: np.ndarray[Any, Any] | None = None,
    thrust_n: np.ndarray[Any, Any] | float = 4.9,
    torque_frd_nm: np.ndarray[Any, Any] | None = None,
) -> SimResult:
    """A torque-law SimResult of N steps at 100 Hz with chosen error and commands."""
    t = np.arange(N, dtype=np.float64) * DT_S
    ref = np.tile([2.0, -8.0, -1.0], (N, 1))
    err = np.zeros((N, 3)) if pos_err_ned_m is None else np.broadcast_to(pos_err_ned_m, (N, 3))
    z3, nan3, nan4 = np.zeros((N, 3)), np.full((N, 3), np.nan), np.full((N, 4), np.nan)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (N, 1))
    return SimResult(
        law="smc4", output_kind="torque", t_s=t, pos_ned_m=ref + err, vel_ned_m_s=z3,
        q_ned_frd=q, omega_frd_rad_s=z3, ref_pos_ned_m=ref, ref_vel_ned_m_s=z3,
        ref_acc_ned_m_s2=z3, ref_yaw_rad=np.zeros(N),
        thrust_n=np.broadcast_to(np.asarray(thrust_n, dtype=float), (N,)).copy(),
        torque_frd_nm=z3 if torque_frd_nm is None else torque_frd_nm,
        q_sp_ned_frd=nan4, omega_ff_frd_rad_s=nan3, raw_thrust_n=np.full(N, 4.9),
        sliding_surface=np.zeros((N, 4)), v=np.zeros((N, 4)), clamped=np.zeros(N, dtype=bool),
        clamp_reasons=(),
    )  # fmt: skip


def test_rms_max_final_of_a_constant_error_are_that_error(model: ControllerModel) -> None:
    m = compute_metrics(synthetic(pos_err_ned_m=np.array([0.03, -0.04, 0.0])), model)
    assert m.rms_pos_err_m == pytest.approx(0.05, rel=1e-12)
    assert m.max_pos_err_m == pytest.approx(0.05, rel=1e-12)
    assert m.final_pos_err_m == pytest.approx(0.05, rel=1e-12)


def test_rms_weights_every_step_and_max_final_pick_the_right_ones(
    model: ControllerModel,
) -> None:
    err = np.zeros((N, 3))
    err[::2, 2] = 0.2  # 51 of 101 steps at 0.2 m, the others on the reference
    err[N // 2, 0] = 0.5  # one spike
    err[-1] = [0.0, 0.01, 0.0]
    norms = np.linalg.norm(err, axis=1)
    m = compute_metrics(synthetic(pos_err_ned_m=err), model)
    assert m.rms_pos_err_m == pytest.approx(math.sqrt(np.mean(norms**2)), rel=1e-12)
    assert m.rms_pos_err_m < m.max_pos_err_m
    assert m.max_pos_err_m == pytest.approx(float(np.hypot(0.5, 0.2)), rel=1e-12)
    assert m.final_pos_err_m == pytest.approx(0.01, rel=1e-12)


def test_effort_is_rms_thrust(model: ControllerModel) -> None:
    thrust = np.where(np.arange(N) % 2 == 0, 3.0, 4.0)
    m = compute_metrics(synthetic(thrust_n=thrust), model)
    assert m.effort == pytest.approx(math.sqrt(np.mean(thrust**2)), rel=1e-12)
    assert compute_metrics(synthetic(thrust_n=5.0), model).effort == pytest.approx(5.0)


def test_chattering_of_a_constant_command_is_zero(model: ControllerModel) -> None:
    torque = np.tile([0.01, -0.02, 0.003], (N, 1))
    m = compute_metrics(synthetic(thrust_n=4.9, torque_frd_nm=torque), model)
    assert m.chattering == 0.0


def test_chattering_of_an_alternating_command_is_its_total_variation_per_second(
    model: ControllerModel,
) -> None:
    """Thrust flipping +-10 % of F_max every step: |du| = 0.2 per 10 ms step, i.e. 20 /s."""
    f_max = model.max_collective_thrust_n
    thrust = np.where(np.arange(N) % 2 == 0, 0.4 * f_max, 0.6 * f_max)
    m = compute_metrics(synthetic(thrust_n=thrust), model)
    assert m.chattering == pytest.approx(0.2 / DT_S, rel=1e-9)
    # a torque flipping over its whole range (-max .. +max) on roll adds 2 per step
    torque = np.zeros((N, 3))
    torque[:, 0] = np.where(np.arange(N) % 2 == 0, -1.0, 1.0) * model.max_torque_frd_nm[0]
    both = compute_metrics(synthetic(thrust_n=thrust, torque_frd_nm=torque), model)
    assert both.chattering == pytest.approx((0.2 + 2.0) / DT_S, rel=1e-9)
    # the same variation once over the run (a single step change) is tiny by comparison
    step = np.where(np.arange(N) < N // 2, 0.4 * f_max, 0.6 * f_max)
    once = compute_metrics(synthetic(thrust_n=step), model)
    assert once.chattering == pytest.approx(0.2 / (DT_S * (N - 1)), rel=1e-9)
    assert once.chattering < m.chattering / 50


def test_attitude_channels_are_normalised_by_tilt_and_rate_limits(
    model: ControllerModel,
) -> None:
    """For an attitude law the channels are thrust/F_max, roll and pitch/max tilt, yaw rate."""
    tilt = math.radians(model.max_tilt_deg)
    roll = np.where(np.arange(N) % 2 == 0, 0.5, -0.5) * tilt
    q = np.column_stack((np.cos(roll / 2), np.sin(roll / 2), np.zeros(N), np.zeros(N)))
    base = synthetic()
    res = SimResult(**{**base.__dict__, "output_kind": "attitude", "law": "smc2",
                       "q_sp_ned_frd": q, "omega_ff_frd_rad_s": np.zeros((N, 3)),
                       "torque_frd_nm": np.full((N, 3), np.nan)})  # fmt: skip
    u = control_channels(res, model)
    assert u.shape == (N, 4)
    assert np.allclose(u[:, 1], np.where(np.arange(N) % 2 == 0, 0.5, -0.5))
    assert np.allclose(u[:, 2:], 0.0, atol=1e-12)
    assert compute_metrics(res, model).chattering == pytest.approx(1.0 / DT_S, rel=1e-9)


# ---------------------------------------------------------------------------- truth vs estimate
def test_truth_is_recorded_and_equals_the_measurement_without_noise(
    model: ControllerModel, plant: PlantParams
) -> None:
    res = run_closed_loop(
        make_law("smc2", model), Hover(HOVER_NED_M), hovering_sim(plant, HOVER_NED_M),
        control_rate_hz=RATE_HZ, duration_s=0.5,
    )  # fmt: skip
    assert res.truth_pos_ned_m is not None and res.truth_pos_ned_m.shape == (len(res), 3)
    assert res.truth_q_ned_frd is not None and res.truth_q_ned_frd.shape == (len(res), 4)
    # no noise configured: the estimate is the truth, bit for bit, and so are the metrics
    assert np.array_equal(res.truth_pos_ned_m, res.pos_ned_m)
    assert np.array_equal(res.truth_vel_ned_m_s, res.vel_ned_m_s)
    assert np.array_equal(res.truth_omega_frd_rad_s, res.omega_frd_rad_s)
    m = compute_metrics(res, model)
    assert m.rms_pos_err_truth_m == m.rms_pos_err_est_m == m.rms_pos_err_m
    assert m.max_pos_err_truth_m == m.max_pos_err_m
    assert m.final_pos_err_truth_m == m.final_pos_err_m


def test_noisy_estimate_and_truth_are_reported_apart(
    model: ControllerModel, plant: PlantParams
) -> None:
    """5 cm of position noise: the law sees ~5 cm of error per axis, the vehicle holds better."""
    sim = Simulator(
        plant,
        initial_state=RigidBodyState.hovering(plant, HOVER_NED_M),
        noise=NoiseConfig(pos_std_m=0.05),
        seed=3,
    )
    res = run_closed_loop(
        make_law("smc2", model), Hover(HOVER_NED_M), sim, control_rate_hz=RATE_HZ, duration_s=2.0
    )
    truth_err = res.pos_err_truth_ned_m
    assert truth_err is not None
    # the recorded estimate is the truth plus the noise the simulator added (std 5 cm)
    noise = res.pos_ned_m - res.truth_pos_ned_m
    assert float(np.std(noise)) == pytest.approx(0.05, rel=0.1)
    m = compute_metrics(res, model)
    assert m.rms_pos_err_est_m == m.rms_pos_err_m  # the historical field is the estimate's
    assert m.rms_pos_err_est_m == pytest.approx(math.sqrt(3) * 0.05, rel=0.25)
    assert m.rms_pos_err_truth_m < 0.5 * m.rms_pos_err_est_m
    assert m.rms_pos_err_truth_m == pytest.approx(
        float(np.sqrt(np.mean(np.sum(truth_err**2, axis=1)))), rel=1e-12
    )


def test_a_simulator_without_truth_gives_nan_truth_metrics(
    model: ControllerModel, plant: PlantParams
) -> None:
    class MeasuredOnly:
        """Only the SimulatorLike protocol (no `truth`), as an external plant might offer."""

        def __init__(self, sim: Simulator) -> None:
            self._sim = sim

        @property
        def t_ns(self) -> int:
            return self._sim.t_ns

        def measure(self) -> Any:
            return self._sim.measure()

        def advance(self, duration_ns: int) -> None:
            self._sim.advance(duration_ns)

        def command_torque(self, thrust_n: float, torque_frd_nm: Any) -> None:
            self._sim.command_torque(thrust_n, torque_frd_nm)

        def command_attitude(self, q: Any, thrust_n: float, omega: Any = None) -> None:
            self._sim.command_attitude(q, thrust_n, omega)

    res = run_closed_loop(
        make_law("smc2", model), Hover(HOVER_NED_M),
        MeasuredOnly(hovering_sim(plant, HOVER_NED_M)), control_rate_hz=RATE_HZ, duration_s=0.2,
    )  # fmt: skip
    assert res.truth_pos_ned_m is None and res.pos_err_truth_ned_m is None
    m = compute_metrics(res, model)
    assert math.isfinite(m.rms_pos_err_m) and math.isnan(m.rms_pos_err_truth_m)
