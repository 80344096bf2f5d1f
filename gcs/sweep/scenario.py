"""One sample of the space -> everything one flight needs (truth model, environment, law, link).

Every flight starts at rest on the ground at the mission origin (or, for a mission with a
takeoff altitude, hovering there with the rotors at the truth vehicle's hover thrust) at vehicle
time 0 and lasts the trajectory plus `hold_after_s` (the paper mission: 10 s + 1 s = 11 s).

How each parameter enters the truth model (the controller always keeps the nominal values):
- mass, inertia[_x|_y|_z]: `PlantParams` scaled (the autopilot's rate gains stay tuned for the
  nominal inertia, as `PlantParams.perturbed` does);
- thrust_k (rotor thrust per command x k): the dynamics with every rotor force and reaction
  torque scaled by k are exactly those of a vehicle with mass, inertia and drag divided by k
  (m v' = m g - k T R e3 - c v  <=>  (m/k) v' = (m/k) g - T R e3 - (c/k) v, likewise for the
  rotation), so it is applied that way, saturation and motor lag included;
- motor_tau, drag (linear and angular): scaled;
- com_x, com_y: the rotor arms seen from the true centre of mass (`ComOffsetParams`); the mixer
  keeps the nominal geometry, so a CoM offset is an unmodelled torque;
- wind, wind_dir, gust: `WindConfig` (mean from `wind_dir` degrees, 0 = from north, plus
  Gauss-Markov turbulence of std `gust` on each axis, correlation time 1 s);
- noise: the emulator's `DEFAULT_NOISE` standard deviations times the factor (`on` = 1);
- delay_ms, jitter_ms, loss: the measurement path (`gcs.sweep.linkmodel`);
- hover: see `hover_thrust_scale`;
- time_scale: the trajectory's time stretched by the factor (0.5 = twice as fast).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import numpy as np

from flightdefs.rotations import FloatArray
from gcs.errors import UserError
from gcs.laws import LAW_NAMES, make_law
from gcs.laws.base import ControlLaw
from gcs.laws.gains import load_gains
from gcs.mission import Mission, load_mission
from gcs.sweep.linkmodel import LinkConfig
from gcs.sweep.space import Sample
from sitl_plant.environment import NoiseConfig, WindConfig
from sitl_plant.params import PlantParams, load_plant_params
from sitl_plant.physics import RigidBodyState
from trajectories import FlatOutput, FlatOutputBatch, Trajectory

Plant = Literal["full", "paper"]
PLANTS: tuple[str, ...] = ("full", "paper")


@dataclass(frozen=True)
class CampaignConfig:
    """What every flight of a campaign shares."""

    mission_path: Path
    laws: tuple[str, ...]
    plant: Plant = "full"
    gains_file: Path | None = None
    control_rate_hz: float = 250.0
    physics_rate_hz: float = 1000.0
    hold_after_s: float = 1.0
    fail_error_m: float = 1.0  # a flight whose true error ever exceeds this has failed

    def __post_init__(self) -> None:
        for law in self.laws:
            if law not in LAW_NAMES:
                raise UserError(f"--laws {law!r}: expected one of {', '.join(LAW_NAMES)}")
        if self.plant not in PLANTS:
            raise UserError(f"--plant {self.plant!r}: expected one of {', '.join(PLANTS)}")
        if not self.laws:
            raise UserError("--laws: need at least one law")


@dataclass(frozen=True, eq=False)
class ComOffsetParams(PlantParams):
    """A truth model whose centre of mass is `com_offset_frd_m` (x, y) away from the rotor
    plane's centre: the physics sees every rotor arm from the true centre of mass."""

    com_offset_frd_m: tuple[float, float] = (0.0, 0.0)

    @property
    def rotor_positions_frd_m(self) -> FloatArray:
        r: FloatArray = super().rotor_positions_frd_m
        r[:, 0] -= self.com_offset_frd_m[0]
        r[:, 1] -= self.com_offset_frd_m[1]
        return r


class TimeScaled:
    """`base` flown `factor` times slower (factor 0.5: twice as fast), from `base.t0_s`.

    p(t) = base(t0 + (t - t0) / factor); the k-th derivative is divided by factor^k."""

    def __init__(self, base: Trajectory, factor: float) -> None:
        self.base = base
        self.factor = float(factor)

    @property
    def t0_s(self) -> float:
        return self.base.t0_s

    @property
    def duration_s(self) -> float:
        return self.base.duration_s * self.factor

    def sample(self, t_s: float) -> FlatOutput:
        return self.sample_many(np.array([t_s])).at(0)

    def sample_many(self, t_s: FloatArray) -> FlatOutputBatch:
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        f = np.full(t.shape, self.factor)
        return scaled_sample(self.base, t, f)


def scaled_sample(base: Trajectory, t_s: FloatArray, factor: FloatArray) -> FlatOutputBatch:
    """`base` sampled at times `t_s` (n,) with per-time factors (n,): the batched engine calls
    this with one factor per vehicle, `TimeScaled` with one."""
    t0 = base.t0_s
    b = base.sample_many(t0 + (t_s - t0) / factor)
    inv = 1.0 / factor
    c1 = inv[:, None]
    c2 = (inv * inv)[:, None]
    return FlatOutputBatch(
        t_s=t_s,
        pos_ned_m=b.pos_ned_m,
        vel_ned_m_s=b.vel_ned_m_s * c1,
        acc_ned_m_s2=b.acc_ned_m_s2 * c2,
        jerk_ned_m_s3=b.jerk_ned_m_s3 * (c2 * c1),
        snap_ned_m_s4=b.snap_ned_m_s4 * (c2 * c2),
        yaw_rad=b.yaw_rad,
        yaw_rate_rad_s=b.yaw_rate_rad_s * inv,
        yaw_acc_rad_s2=b.yaw_acc_rad_s2 * (inv * inv),
    )


@dataclass(frozen=True, eq=False)
class FlightSetup:
    """Everything one flight of one law on one sample needs."""

    law_name: str
    sample: Sample
    law: ControlLaw
    gains_overrides: dict[str, Any]
    params: PlantParams
    initial_state: RigidBodyState
    wind: WindConfig | None
    noise: NoiseConfig | None
    link: LinkConfig
    thrust_scale: float  # attitude-setpoint force -> true force (hover=true), else 1
    trajectory: Trajectory  # placed, possibly time-scaled
    time_scale: float
    duration_s: float
    seed: int


@lru_cache(maxsize=8)
def _mission(path: Path) -> Mission:
    return load_mission(path)


@lru_cache(maxsize=8)
def _base_params(vehicle: str) -> PlantParams:
    return load_plant_params(vehicle)


def mission_of(cfg: CampaignConfig) -> Mission:
    return _mission(Path(cfg.mission_path))


@lru_cache(maxsize=1)
def _default_gains() -> dict[str, Any]:
    return load_gains(None).tables


@lru_cache(maxsize=4096)
def _law(name: str, mission_path: Path, gains_file: Path | None,
         overrides: tuple[tuple[str, Any], ...]) -> ControlLaw:  # fmt: skip
    """One law object per (law, gains, overrides): laws are immutable, so the flights of a
    campaign that share their gains share the object (and its gains file is parsed once)."""
    model = _mission(mission_path).vehicle_model
    values = {k: list(v) if isinstance(v, tuple) else v for k, v in overrides}
    return make_law(name, model, gains_file, overrides=values or None)


def gains_overrides(law: str, sample: Sample) -> dict[str, Any]:
    """The sample's gains terms that concern `law` (its own table and `validation`), with a
    single number broadcast over a list-valued key (e.g. poles_rad_s = 2 -> [2, 2])."""
    if not any(k.startswith("gains.") for k in sample.values):
        return {}
    defaults = _default_gains()
    out: dict[str, Any] = {}
    for key, value in sample.gains().items():
        if key.split(".")[0] not in (law, "validation"):
            continue
        node: Any = defaults
        for part in key.split("."):
            node = node[part]
        out[key] = [value] * len(node) if isinstance(node, list) else value
    return out


def truth_params(cfg: CampaignConfig, sample: Sample) -> PlantParams:
    """The truth model of `sample` (see the module docstring)."""
    base = _base_params(mission_of(cfg).vehicle)
    k = 1.0 + sample.number("thrust_k")
    inertia = 1.0 + sample.number("inertia")
    axes = np.array([inertia * (1.0 + sample.number(f"inertia_{a}")) for a in "xyz"], dtype=float)
    drag = 1.0 + sample.number("drag")
    p = base.perturbed((1.0 + sample.number("mass")) / k, axes / k)
    p = replace(
        p,
        motor_time_constant_s=p.motor_time_constant_s * (1.0 + sample.number("motor_tau")),
        linear_drag_coefficient_n_s_m=p.linear_drag_coefficient_n_s_m * drag / k,
        angular_drag_coefficient_nm_s_rad=p.angular_drag_coefficient_nm_s_rad * drag / k,
    )
    com = (sample.number("com_x"), sample.number("com_y"))
    if com != (0.0, 0.0):
        fields = {f: getattr(p, f) for f in p.__dataclass_fields__}
        p = ComOffsetParams(**fields, com_offset_frd_m=com)
    return p


def hover_thrust_scale(
    cfg: CampaignConfig, law: ControlLaw, sample: Sample, params: PlantParams
) -> float:
    """What an attitude setpoint's thrust force becomes on the vehicle.

    Over MAVLink the ground station sends F / (m_nom g) * c(t_hover) and the vehicle makes
    F_max c(t) (c the THR_MDL_FAC curve): the true force is F * F_max c(t_hover) / (m_nom g).
    hover=nominal (the paper's claim: the thrust map believes the nominal vehicle) makes that F;
    hover=true (an autopilot publishing the true vehicle's hover command, as a converged hover
    estimator would) makes it F * m_true / m_nom: the mass error is absorbed downstream. Torque
    laws (smc4) normalise thrust by the declared maximum, not the hover thrust: no effect."""
    if sample.get("hover") != "true" or law.output_kind != "attitude":
        return 1.0
    return params.mass_kg / mission_of(cfg).vehicle_model.mass_kg


def noise_config(sample: Sample) -> NoiseConfig | None:
    from sitl_plant.endpoint import DEFAULT_NOISE

    k = sample.number("noise")
    if k == 0.0:
        return None
    d = DEFAULT_NOISE
    return NoiseConfig(
        pos_std_m=d.pos_std_m * k,
        vel_std_m_s=d.vel_std_m_s * k,
        att_std_rad=d.att_std_rad * k,
        gyro_std_rad_s=d.gyro_std_rad_s * k,
        accel_std_m_s2=d.accel_std_m_s2 * k,
    )


def wind_config(cfg: CampaignConfig, sample: Sample) -> WindConfig | None:
    speed, gust = sample.number("wind"), sample.number("gust")
    if speed == 0.0 and gust == 0.0:
        return None
    if cfg.plant == "paper":
        raise UserError("--vary wind/gust: the paper plant has no aerodynamics (use --plant full)")
    d = math.radians(sample.number("wind_dir"))
    mean = np.array([-speed * math.cos(d), -speed * math.sin(d), 0.0])
    return WindConfig(mean_ned_m_s=mean, turbulence_std_m_s=np.full(3, gust))


def build_setup(cfg: CampaignConfig, law_name: str, sample: Sample) -> FlightSetup:
    """The flight of `law_name` on `sample`."""
    mission = mission_of(cfg)
    overrides = gains_overrides(law_name, sample)
    frozen = tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in overrides.items())
    law = _law(law_name, Path(cfg.mission_path), cfg.gains_file, frozen)
    params = truth_params(cfg, sample)
    alt = mission.takeoff_altitude_m
    start = np.array([0.0, 0.0, -alt])
    if alt > 0.0:
        initial = RigidBodyState.hovering(params, start, mission.yaw_rad or 0.0)
    else:
        initial = RigidBodyState.at_rest(start, mission.yaw_rad or 0.0)
    trajectory: Trajectory = mission.placed(start, 0.0)
    scale = sample.number("time_scale")
    if scale != 1.0:
        trajectory = TimeScaled(trajectory, scale)
    link = LinkConfig(
        sample.number("delay_ms") * 1e-3, sample.number("jitter_ms") * 1e-3, sample.number("loss")
    )
    return FlightSetup(
        law_name=law_name,
        sample=sample,
        law=law,
        gains_overrides=overrides,
        params=params,
        initial_state=initial,
        wind=wind_config(cfg, sample),
        noise=noise_config(sample),
        link=link,
        thrust_scale=hover_thrust_scale(cfg, law, sample, params),
        trajectory=trajectory,
        time_scale=scale,
        duration_s=trajectory.duration_s + cfg.hold_after_s,
        seed=sample.seed,
    )


def control_steps(cfg: CampaignConfig, duration_s: float) -> tuple[int, int]:
    """(control period in ns, number of control steps), exactly as `gcs.sim.run_closed_loop`."""
    dt_ns = round(1e9 / cfg.control_rate_hz)
    return dt_ns, max(1, round(duration_s * 1e9 / dt_ns))
