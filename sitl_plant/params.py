"""The emulator's truth-model parameters, read from a vehicle TOML.

A vehicle file has three tables:
- `[vehicle]`: the nominal model the controller also reads (`gcs/vehicle_model.py`); every key
  of it appears here with the same name and unit.
- `[plant]`: what only the truth model needs (motor lag, rotor drag torque, aerodynamic drag,
  frame layout).
- `[attitude_control]`: the emulated autopilot's attitude/rate gains, written as angular
  accelerations per error so one set of numbers reads the same on any vehicle; they are turned
  into torque gains here with the *nominal* inertia, once.

No physical parameter has a default: a missing key is a `PlantConfigError` naming the file and
the key.
"""

from __future__ import annotations

import math
import os
import reprlib
import stat
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from flightdefs.paths import resolve_vehicle_path
from flightdefs.rotations import FloatArray
from sitl_plant.attitude_control import AttitudeControlGains

FRAMES = ("quad_x",)
"""Supported frame layouts. `quad_x`: PX4 motor order 1 front-right (CCW), 2 rear-left (CCW),
3 front-left (CW), 4 rear-right (CW), arms at +-45 degrees from the nose."""

# Per-motor sign patterns of the PX4 quad X (motor 1..4): position signs (x fwd, y right) and
# yaw reaction sign (+1: rotor turns counter-clockwise seen from above, body yaw torque +k F).
_QUAD_X_POS_SIGNS = ((1.0, 1.0), (-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0))
_QUAD_X_YAW_SIGNS = (1.0, 1.0, -1.0, -1.0)


_MAX_TOML_BYTES = 1 << 20
_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxstring, _REPR.maxother, _REPR.maxlong = 3, 6, 48, 48, 40


def _in_range(x: float, strict: bool) -> bool:
    """Within the bounds gcs/vehicle_model.py also applies: at most 1e6, and a strictly positive
    value at least 1e-6 (SI units; the products and quotients of the model then stay finite)."""
    return abs(x) <= 1e6 and (not strict or abs(x) >= 1e-6)


_RANGE_TEXT = "1e-06 <= value <= 1e+06"


def _as_float(value: float) -> float:
    """float(value); an integer past the float range (tomllib's are unbounded) is +-inf."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


class PlantConfigError(ValueError):
    """A vehicle file is missing a key or has a bad value (one-line message: file, key, value)."""


@dataclass(frozen=True, eq=False)
class PlantParams:
    """Truth-model parameters (SI units, FRD body axes, PX4 quad-X motor order)."""

    # [vehicle], as in gcs.vehicle_model.ControllerModel
    name: str
    description: str
    mass_kg: float
    gravity_m_s2: float
    arm_length_m: float
    inertia_kg_m2: FloatArray  # principal moments [Ixx, Iyy, Izz]
    max_collective_thrust_n: float
    thrust_model_factor: float  # PX4 THR_MDL_FAC
    max_tilt_deg: float
    max_body_rate_rad_s: float
    max_torque_frd_nm: FloatArray  # nominal torque authority the torque commands normalise by
    # [plant]
    frame: str
    yaw_moment_coefficient_m: float  # rotor reaction torque per newton of thrust
    motor_time_constant_s: float  # first-order lag of each rotor's thrust; 0 = instant
    linear_drag_coefficient_n_s_m: float  # F_drag = -c (v - wind), isotropic, NED
    angular_drag_coefficient_nm_s_rad: float  # tau_drag = -c omega
    contact_height_m: float  # CoG height above the feet (under the rotor hubs) when resting level
    ground_friction: float  # Coulomb friction coefficient between the feet/arms and the ground
    # [attitude_control], converted with the nominal inertia
    attitude_control: AttitudeControlGains

    @property
    def max_motor_thrust_n(self) -> float:
        """Thrust limit of one rotor (F_max / 4)."""
        return self.max_collective_thrust_n / 4.0

    @property
    def rotor_positions_frd_m(self) -> FloatArray:
        """(4, 3) rotor hub positions in FRD, PX4 quad-X motor order."""
        d = self.arm_length_m / math.sqrt(2.0)
        return np.array([[sx * d, sy * d, 0.0] for sx, sy in _QUAD_X_POS_SIGNS])

    @property
    def rotor_yaw_signs(self) -> FloatArray:
        """(4,) +1 for a counter-clockwise rotor (positive FRD yaw reaction), -1 otherwise."""
        return np.array(_QUAD_X_YAW_SIGNS)

    @property
    def hover_thrust_n(self) -> float:
        return self.mass_kg * self.gravity_m_s2

    def perturbed(
        self, mass_scale: float = 1.0, inertia_scale: float | FloatArray = 1.0
    ) -> PlantParams:
        """A truth model with mass and inertia scaled (e.g. 1.2 and [1.2, 1.2, 1.0]).

        Everything else, including the autopilot's gains (already in torque units from the
        nominal inertia) and the nominal torque authority, is unchanged: the controller keeps
        believing the nominal values.
        """
        scale = np.broadcast_to(np.asarray(inertia_scale, dtype=float), (3,))
        if not (math.isfinite(mass_scale) and mass_scale > 0.0):
            raise ValueError(f"mass_scale = {mass_scale!r}: must be a positive number")
        if not np.all(np.isfinite(scale)) or np.any(scale <= 0.0):
            raise ValueError(f"inertia_scale = {inertia_scale!r}: must be positive")
        return replace(
            self,
            mass_kg=self.mass_kg * mass_scale,
            inertia_kg_m2=np.asarray(self.inertia_kg_m2, dtype=float) * scale,
        )


# ----------------------------------------------------------------------------- thrust curve


def thrust_n_from_norm(params: PlantParams, thrust_norm: float) -> float:
    """PX4 THR_MDL_FAC curve: F = F_max ((1 - k) t + k t^2), t clipped to [0, 1]."""
    t = min(1.0, max(0.0, float(thrust_norm)))
    k = params.thrust_model_factor
    return params.max_collective_thrust_n * ((1.0 - k) * t + k * t * t)


def thrust_norm_from_n(params: PlantParams, thrust_n: float) -> float:
    """Inverse of `thrust_n_from_norm`; the result is clipped to [0, 1]."""
    ratio = min(1.0, max(0.0, float(thrust_n) / params.max_collective_thrust_n))
    k = params.thrust_model_factor
    if k <= 1e-9:
        return ratio
    return (-(1.0 - k) + math.sqrt((1.0 - k) ** 2 + 4.0 * k * ratio)) / (2.0 * k)


def hover_thrust_norm(params: PlantParams) -> float:
    """Normalised command that hovers the (possibly perturbed) truth vehicle."""
    return thrust_norm_from_n(params, params.hover_thrust_n)


# ----------------------------------------------------------------------------- loading

_VEHICLE_SCALARS = (
    "mass_kg",
    "gravity_m_s2",
    "arm_length_m",
    "max_collective_thrust_n",
    "thrust_model_factor",
    "max_tilt_deg",
    "max_body_rate_rad_s",
)
_VEHICLE_VECTORS = ("inertia_kg_m2", "max_torque_frd_nm")
_PLANT_SCALARS = (
    "yaw_moment_coefficient_m",
    "motor_time_constant_s",
    "linear_drag_coefficient_n_s_m",
    "angular_drag_coefficient_nm_s_rad",
    "contact_height_m",
    "ground_friction",
)
_PLANT_STRICT = ("yaw_moment_coefficient_m", "contact_height_m", "ground_friction")
_PLANT_KEYS = {"frame", *_PLANT_SCALARS}
_ATT_VECTORS = (
    "attitude_p_1_s",
    "rate_p_1_s",
    "rate_i_1_s2",
    "rate_d",
    "rate_integrator_limit_frac",
)
_ATT_KEYS = {*_ATT_VECTORS, "rate_d_cutoff_hz"}
_TORQUE_CONSISTENCY_TOL = 0.02


class _Reader:
    """Typed access to one TOML table with errors naming file, table, key and value."""

    def __init__(self, path: Path, table_name: str, table: dict[str, Any]) -> None:
        self.path = path
        self.table_name = table_name
        self.table = table

    def where(self, key: str) -> str:
        return f"{self.path}: [{self.table_name}].{key}"

    def raw(self, key: str) -> Any:
        if key not in self.table:
            raise PlantConfigError(f"{self.where(key)} is missing")
        return self.table[key]

    def number(self, key: str, *, minimum: float = 0.0, strict: bool = True) -> float:
        value = self.raw(key)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise PlantConfigError(f"{self.where(key)} = {_REPR.repr(value)}: expected a number")
        x = _as_float(value)
        bad = x <= minimum if strict else x < minimum
        if not math.isfinite(x) or bad or not _in_range(x, strict):
            rel = ">" if strict else ">="
            raise PlantConfigError(
                f"{self.where(key)} = {_REPR.repr(value)}: must be finite and {rel} {minimum:g}"
                f" ({_RANGE_TEXT})"
            )
        return x

    def vector(self, key: str, *, strict: bool = True) -> FloatArray:
        value = self.raw(key)
        ok = (
            isinstance(value, list)
            and len(value) == 3
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        )
        if not ok:
            raise PlantConfigError(f"{self.where(key)} = {_REPR.repr(value)}: expected 3 numbers")
        arr = np.array([_as_float(v) for v in value])
        bad = np.any(arr <= 0.0) if strict else np.any(arr < 0.0)
        if not np.all(np.isfinite(arr)) or bad or not all(_in_range(v, strict) for v in arr):
            rel = "positive" if strict else "non-negative"
            raise PlantConfigError(
                f"{self.where(key)} = {_REPR.repr(value)}: must be finite and {rel} ({_RANGE_TEXT})"
            )
        return arr

    def no_unknown(self, allowed: set[str]) -> None:
        for key in self.table:
            if key not in allowed:
                shown = key if key.isprintable() and len(key) <= 48 else _REPR.repr(key)
                raise PlantConfigError(
                    f"{self.where(shown)}: unknown key "
                    f"(expected one of {', '.join(sorted(allowed))})"
                )


def load_plant_params(name_or_path: str | Path) -> PlantParams:
    """Load a vehicle's truth model from a bundled name or a TOML path."""
    path = resolve_vehicle_path(name_or_path)
    try:
        # bounded like gcs/toml_files.py (same 1 MiB; a FIFO or /dev/zero is refused)
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise PlantConfigError(f"{path}: cannot read vehicle file: not a regular file")
        with os.fdopen(fd, "rb") as fh:
            data = fh.read(_MAX_TOML_BYTES + 1)
        if len(data) > _MAX_TOML_BYTES:
            raise PlantConfigError(f"{path}: cannot read vehicle file: larger than 1024 KiB")
        doc = tomllib.loads(data.decode("utf-8"))
    except FileNotFoundError:
        raise PlantConfigError(f"{path}: vehicle file not found") from None
    except OSError as exc:
        raise PlantConfigError(f"{path}: cannot read vehicle file: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise PlantConfigError(
            f"{path}: cannot read vehicle file: not UTF-8 (byte {exc.start})"
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise PlantConfigError(f"{path}: invalid TOML: {exc}") from None
    except RecursionError:
        raise PlantConfigError(f"{path}: invalid TOML: arrays nested too deeply") from None
    tables: dict[str, _Reader] = {}
    for name in ("vehicle", "plant", "attitude_control"):
        table = doc.get(name)
        if not isinstance(table, dict):
            raise PlantConfigError(f"{path}: [{name}] table is missing")
        tables[name] = _Reader(path, name, table)
    return _params_from_tables(tables["vehicle"], tables["plant"], tables["attitude_control"])


def _params_from_tables(veh: _Reader, plant: _Reader, att: _Reader) -> PlantParams:
    name = veh.raw("name")
    if not isinstance(name, str) or not name:
        raise PlantConfigError(
            f"{veh.where('name')} = {_REPR.repr(name)}: expected a non-empty string"
        )
    description = veh.raw("description")
    if not isinstance(description, str):
        raise PlantConfigError(
            f"{veh.where('description')} = {_REPR.repr(description)}: expected a string"
        )
    vs: dict[str, Any] = {}
    for key in _VEHICLE_SCALARS:
        strict = key != "thrust_model_factor"
        vs[key] = veh.number(key, strict=strict)
    if vs["thrust_model_factor"] > 1.0:
        raise PlantConfigError(
            f"{veh.where('thrust_model_factor')} = {vs['thrust_model_factor']!r}: must be in [0, 1]"
        )
    for key in _VEHICLE_VECTORS:
        vs[key] = veh.vector(key)

    plant.no_unknown(_PLANT_KEYS)
    frame = plant.raw("frame")
    if frame not in FRAMES:
        raise PlantConfigError(
            f"{plant.where('frame')} = {_REPR.repr(frame)}: expected one of {FRAMES}"
        )
    ps: dict[str, Any] = {"frame": frame}
    for key in _PLANT_SCALARS:
        ps[key] = plant.number(key, strict=key in _PLANT_STRICT)

    # The nominal torque authority must match the frame the plant actually has.
    fm = vs["max_collective_thrust_n"] / 4.0
    expected = np.array(
        [
            math.sqrt(2.0) * vs["arm_length_m"] * fm,
            math.sqrt(2.0) * vs["arm_length_m"] * fm,
            2.0 * ps["yaw_moment_coefficient_m"] * fm,
        ]
    )
    rel = np.abs(vs["max_torque_frd_nm"] - expected) / expected
    if np.any(rel > _TORQUE_CONSISTENCY_TOL):
        raise PlantConfigError(
            f"{veh.where('max_torque_frd_nm')} = {vs['max_torque_frd_nm'].tolist()!r}: "
            f"inconsistent with the quad_x geometry and [plant].yaw_moment_coefficient_m "
            f"(expected about {np.round(expected, 4).tolist()!r})"
        )

    att.no_unknown(_ATT_KEYS)
    inertia = vs["inertia_kg_m2"]
    gains = AttitudeControlGains(
        attitude_p_1_s=att.vector("attitude_p_1_s"),
        rate_p_nm_s_rad=att.vector("rate_p_1_s") * inertia,
        rate_i_nm_rad=att.vector("rate_i_1_s2", strict=False) * inertia,
        rate_d_nm_s2_rad=att.vector("rate_d", strict=False) * inertia,
        rate_integrator_limit_nm=att.vector("rate_integrator_limit_frac", strict=False)
        * vs["max_torque_frd_nm"],
        rate_d_cutoff_hz=att.number("rate_d_cutoff_hz"),
        max_body_rate_rad_s=vs["max_body_rate_rad_s"],
    )
    return PlantParams(name=name, description=description, **vs, **ps, attitude_control=gains)
