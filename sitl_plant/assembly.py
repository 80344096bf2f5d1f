"""The vehicle an `EmulatorConfig` describes, built before anything runs: the perturbed truth,
the simulator (wind, noise, vehicle clock at start), the estimator and the personality with the
SIM_ parameters' start-up values. `sitl_plant.endpoint.Emulator` wires it to the link.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sitl_plant.emulator_config import DEFAULT_NOISE, EmulatorConfig, EmulatorError
from sitl_plant.environment import WindConfig
from sitl_plant.estimator import Estimator, EstimatorConfig
from sitl_plant.params import PlantParams, load_plant_params
from sitl_plant.personality import PERSONALITIES, Personality
from sitl_plant.personality.base import emulator_param_specs
from sitl_plant.personality.telemetry import GPS_FIELD_LLA
from sitl_plant.simulator import Simulator


@dataclass(frozen=True, eq=False)
class AssembledVehicle:
    """What `assemble_vehicle` built (the emulator owns it from then on)."""

    truth: PlantParams
    sim: Simulator
    personality: Personality
    startup_params: dict[str, float]  # SIM_* at start (also the log's metadata)
    start_ns: int  # vehicle clock at start, on the physics grid


def assemble_vehicle(config: EmulatorConfig) -> AssembledVehicle:
    """Build the vehicle of `config` (one-line EmulatorError for what the config got wrong);
    `params` overrides (SIM_MASS_PCT, SIM_NOISE, SIM_WIND_*, ...) win over the options."""
    overrides = dict(config.params)
    truth, mass_pct, inertia_pct = build_truth(config)
    noise_on = bool(overrides.get("SIM_NOISE", 1.0 if config.noise else 0.0))
    wind, wind_cfg = _wind(config, overrides)
    dt_ns = max(1, round(1e9 / config.physics_rate_hz))
    start_ns = round(config.uptime_s() * 1e9 / dt_ns) * dt_ns  # on the physics grid
    try:
        sim = Simulator(
            truth,
            model="paper" if config.model == "paper" else "full",
            physics_rate_hz=config.physics_rate_hz,
            wind=wind_cfg,
            noise=DEFAULT_NOISE if noise_on else None,
            seed=config.seed,
            start_ns=start_ns,
        )
    except ValueError as exc:
        raise EmulatorError(str(exc)) from None
    estimator = Estimator(
        EstimatorConfig(config.warmup_s(), config.gps, config.estimator_error, config.seed),
        start_ns,
        GPS_FIELD_LLA,
    )
    cls = PERSONALITIES[config.autopilot]
    startup = startup_params(config, truth, (mass_pct, inertia_pct), wind, noise_on)
    startup["SIM_UPTIME"] = start_ns * 1e-9
    startup.update(overrides)
    try:
        personality: Personality = cls(
            sim,
            truth,
            sysid=config.sysid,
            compid=config.compid,
            param_overrides=startup,
            emulator_params=emulator_param_specs(),
            estimator=estimator,
        )
    except ValueError as exc:
        raise EmulatorError(str(exc)) from None
    return AssembledVehicle(truth, sim, personality, startup, start_ns)


def _wind(config: EmulatorConfig, overrides: dict[str, float]) -> tuple[Any, WindConfig | None]:
    """(mean wind NED m/s, the wind model or None when calm) from the options and SIM_WIND_*."""
    wind = np.array(config.wind_ned_m_s, dtype=float)
    wind[0] = overrides.get("SIM_WIND_N", wind[0])
    wind[1] = overrides.get("SIM_WIND_E", wind[1])
    wind[2] = overrides.get("SIM_WIND_D", wind[2])
    wind_cfg = None
    if np.any(wind != 0.0) or config.wind_turbulence_m_s > 0.0:
        try:
            wind_cfg = WindConfig(
                mean_ned_m_s=wind, turbulence_std_m_s=np.full(3, config.wind_turbulence_m_s)
            )
        except ValueError as exc:
            raise EmulatorError(f"wind: {exc}") from None
    return wind, wind_cfg


def build_truth(config: EmulatorConfig) -> tuple[PlantParams, float, float]:
    """Truth-model parameters with the configured perturbation (mass %, inertia %)."""
    overrides = dict(config.params)
    mass_pct = overrides.get("SIM_MASS_PCT", config.perturb_mass_pct)
    inertia_pct = overrides.get("SIM_INERTIA_PCT", config.perturb_inertia_pct)
    try:
        nominal = load_plant_params(config.vehicle)
    except (OSError, ValueError) as exc:
        raise EmulatorError(str(exc)) from None
    truth = nominal.perturbed(1.0 + mass_pct / 100.0, 1.0 + inertia_pct / 100.0)
    return truth, mass_pct, inertia_pct


def startup_params(
    config: EmulatorConfig,
    truth: PlantParams,
    perturbation_pct: tuple[float, float],
    wind: Any,
    noise_on: bool,
) -> dict[str, float]:
    """The SIM_ parameters' start-up values from the configuration (read back by clients)."""
    return {
        "SIM_MASS_PCT": perturbation_pct[0],
        "SIM_INERTIA_PCT": perturbation_pct[1],
        "SIM_WIND_N": float(wind[0]),
        "SIM_WIND_E": float(wind[1]),
        "SIM_WIND_D": float(wind[2]),
        "SIM_NOISE": 1.0 if noise_on else 0.0,
        "SIM_SEED": float(config.seed),
        "SIM_MAX_THRUST": truth.max_collective_thrust_n,
        "SIM_MAX_TRQ_X": float(truth.max_torque_frd_nm[0]),
        "SIM_MAX_TRQ_Y": float(truth.max_torque_frd_nm[1]),
        "SIM_MAX_TRQ_Z": float(truth.max_torque_frd_nm[2]),
        "SIM_LOSS_UP": config.uplink.loss,
        "SIM_LOSS_DN": config.downlink.loss,
        "SIM_DELAY_MS": config.uplink.delay_ns / 1e6,
        "SIM_JITTER_MS": config.uplink.jitter_ns / 1e6,
        "SIM_DUP": config.uplink.duplicate,
        "SIM_CUT": 1.0 if config.uplink.cut else 0.0,
        "SIM_HOVER_TRUE": 1.0 if config.hover_param == "true" else 0.0,
        "SIM_BAT_SAG": config.battery_sag_pct_per_min,
        "SIM_EKF_WARMUP": config.warmup_s(),
        "SIM_MOT_ARM_DLY": config.motor_arming_delay_s(),
        "SIM_GPS": 1.0 if config.gps else 0.0,
        "SIM_EST_ERR": 1.0 if config.estimator_error else 0.0,
    }
