"""The controller's nominal vehicle model, read from the `[vehicle]` table of a vehicle TOML.

The emulator reads the same file for its truth model (and may perturb it); the controller only
ever sees these nominal values, as on a real vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from flightdefs.paths import resolve_vehicle_path
from gcs.errors import UserError
from gcs.toml_files import as_float, has_control_chars, load_toml, short_repr
from gcs.types import FloatArray


@dataclass(frozen=True, eq=False)
class ControllerModel:
    """Nominal physical parameters the control laws use (SI units, FRD body axes)."""

    name: str
    mass_kg: float
    gravity_m_s2: float
    arm_length_m: float
    inertia_kg_m2: FloatArray  # principal moments [Ixx, Iyy, Izz]
    max_collective_thrust_n: float
    thrust_model_factor: float  # PX4 THR_MDL_FAC convention
    max_torque_frd_nm: FloatArray
    max_tilt_deg: float
    max_body_rate_rad_s: float

    @property
    def hover_thrust_n(self) -> float:
        return self.mass_kg * self.gravity_m_s2

    @property
    def hover_thrust_norm(self) -> float:
        """Normalised throttle that hovers, by inverting the thrust curve at m g."""
        return thrust_norm_from_force(
            self.hover_thrust_n, self.max_collective_thrust_n, self.thrust_model_factor
        )


def thrust_norm_from_force(thrust_n: float, max_thrust_n: float, model_factor: float) -> float:
    """Invert F/F_max = (1-k) t + k t^2 (PX4's THR_MDL_FAC model) for t in [0, 1]."""
    ratio = thrust_n / max_thrust_n
    k = model_factor
    if k <= 1e-9:
        return ratio
    # k t^2 + (1-k) t - ratio = 0, positive root
    return (-(1.0 - k) + math.sqrt((1.0 - k) ** 2 + 4.0 * k * max(ratio, 0.0))) / (2.0 * k)


_VECTOR_KEYS = {"inertia_kg_m2", "max_torque_frd_nm"}
# Every [vehicle] number but thrust_model_factor is a positive SI value in this range (a 10 g
# micro drone's inertia is ~1e-5 kg m^2); past it the model's products and quotients overflow.
MIN_VALUE = 1e-6
MAX_VALUE = 1e6


def load_controller_model(name_or_path: str | Path) -> ControllerModel:
    """Load `[vehicle]` from a TOML path, or from a bundled vehicle by name (e.g. "ardrone")."""
    path = resolve_vehicle_path(name_or_path)
    doc = load_toml(path, "vehicle")
    table = doc.get("vehicle", {})
    if not isinstance(table, dict):
        raise UserError(f"{path}: [vehicle] = {short_repr(table)}: expected a table")
    wanted = {f.name for f in fields(ControllerModel)}
    values: dict[str, Any] = {}
    for key in sorted(wanted):
        if key not in table:
            raise UserError(f"{path}: [vehicle].{key} is missing")
        value = table[key]
        if key == "name":
            if not isinstance(value, str) or has_control_chars(value):
                raise UserError(
                    f"{path}: [vehicle].name = {short_repr(value)}: expected a string "
                    "without control characters"
                )
            values[key] = value
            continue
        values[key] = _vehicle_number(path, key, value)
    if not 0.0 <= values["thrust_model_factor"] <= 1.0:
        raise UserError(
            f"{path}: [vehicle].thrust_model_factor = {values['thrust_model_factor']}: "
            "must be in [0, 1]"
        )
    return ControllerModel(**values)


def _vehicle_number(path: Path, key: str, value: Any) -> Any:
    """One checked `[vehicle]` value: a number, or 3 numbers for the vector keys."""
    where = f"{path}: [vehicle].{key} = {short_repr(value)}"
    if key in _VECTOR_KEYS:
        if not (isinstance(value, list) and len(value) == 3 and all(map(_is_number, value))):
            raise UserError(f"{where}: expected 3 numbers")
    elif not _is_number(value):
        raise UserError(f"{where}: expected a number")
    arr = np.asarray([as_float(v) for v in value] if key in _VECTOR_KEYS else as_float(value))
    if not np.all(np.isfinite(arr)):
        raise UserError(f"{where}: not finite")
    if key != "thrust_model_factor" and np.any((arr < MIN_VALUE) | (arr > MAX_VALUE)):
        raise UserError(f"{where}: must be in [{MIN_VALUE:g}, {MAX_VALUE:g}]")
    return arr if key in _VECTOR_KEYS else float(arr)


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)
