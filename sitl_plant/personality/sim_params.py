"""The emulator's own SIM_* parameters (perturbation, wind, noise, link, arming knobs), listed
beside each personality's autopilot parameters."""

from __future__ import annotations

from flightdefs.mavlink_ids import MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32
from sitl_plant.params_store import ParamSpec


def emulator_param_specs() -> list[ParamSpec]:
    """SIM_* parameters: the emulator's own knobs (perturbation, wind, noise, link, arming)."""
    i32 = MAV_PARAM_TYPE_INT32
    f32 = MAV_PARAM_TYPE_REAL32
    return [
        ParamSpec("SIM_MASS_PCT", 0.0, f32, -90, 500, True, "truth mass offset, % (start-up)"),
        ParamSpec("SIM_INERTIA_PCT", 0.0, f32, -90, 500, True, "truth inertia offset, %"),
        ParamSpec("SIM_WIND_N", 0.0, f32, read_only=True, description="mean wind north, m/s"),
        ParamSpec("SIM_WIND_E", 0.0, f32, read_only=True, description="mean wind east, m/s"),
        ParamSpec("SIM_WIND_D", 0.0, f32, read_only=True, description="mean wind down, m/s"),
        ParamSpec("SIM_NOISE", 0, i32, 0, 1, True, "sensor noise on (start-up)"),
        ParamSpec("SIM_SEED", 0, i32, read_only=True, description="RNG seed"),
        ParamSpec("SIM_MAX_THRUST", 0.0, f32, read_only=True, description="max thrust, N"),
        ParamSpec("SIM_MAX_TRQ_X", 0.0, f32, read_only=True, description="max roll torque, Nm"),
        ParamSpec("SIM_MAX_TRQ_Y", 0.0, f32, read_only=True, description="max pitch torque"),
        ParamSpec("SIM_MAX_TRQ_Z", 0.0, f32, read_only=True, description="max yaw torque, Nm"),
        ParamSpec("SIM_LOSS_UP", 0.0, f32, 0, 1, description="uplink loss probability"),
        ParamSpec("SIM_LOSS_DN", 0.0, f32, 0, 1, description="downlink loss probability"),
        ParamSpec("SIM_DELAY_MS", 0.0, f32, 0, 10_000, description="one-way delay, ms"),
        ParamSpec("SIM_JITTER_MS", 0.0, f32, 0, 10_000, description="extra random delay, ms"),
        ParamSpec("SIM_DUP", 0.0, f32, 0, 1, description="duplication probability"),
        ParamSpec("SIM_CUT", 0, i32, 0, 1, description="1 = link cut (both directions)"),
        ParamSpec("SIM_ARM_DELAY", 0.0, f32, 0, 3600, description="s before arming is allowed"),
        ParamSpec("SIM_EKF_OK", 1, i32, 0, 1, description="0 = arming refused (not ready)"),
        ParamSpec("SIM_HOVER_TRUE", 0, i32, 0, 1, True, "1 = hover param = true hover thrust"),
        ParamSpec("SIM_BAT_SAG", 0.0, f32, 0, 100, description="thrust lost, % per armed minute"),
        ParamSpec("SIM_EKF_WARMUP", 0.0, f32, 0, 86400, True, "estimator warm-up, s (start-up)"),
        ParamSpec("SIM_GPS", 1, i32, 0, 1, True, "0 = no GPS (motion capture; start-up)"),
        ParamSpec("SIM_EST_ERR", 0, i32, 0, 1, True, "1 = estimator errors (start-up)"),
        ParamSpec("SIM_UPTIME", 0.0, f32, 0, 1e7, True, "vehicle clock at start, s (start-up)"),
        ParamSpec("SIM_MOT_ARM_DLY", 0.0, f32, 0, 60, True, "ArduCopter ARMING_DELAY_SEC, s"),
    ]
