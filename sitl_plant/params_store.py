"""Autopilot parameter table and its MAVLink PARAM_VALUE encodings.

PX4 sends integer parameters byte-wise inside the float field (the float's bits are the
int32); ArduPilot sends every parameter as a float whose value is the integer. Both encodings
live here so the personalities only declare which parameters they have.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Literal

from flightdefs.mavlink_ids import (
    MAV_PARAM_TYPE_REAL32,
)

ParamEncoding = Literal["px4", "ardupilot"]


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name (<= 16 chars), default, MAVLink type, limits, writability."""

    name: str
    default: float
    mav_type: int = MAV_PARAM_TYPE_REAL32
    minimum: float = -math.inf
    maximum: float = math.inf
    read_only: bool = False
    description: str = ""

    @property
    def is_int(self) -> bool:
        return self.mav_type != MAV_PARAM_TYPE_REAL32


class ParamError(ValueError):
    """A parameter name or value the store refuses."""


def float_bits_from_int(value: int) -> float:
    """PX4 encoding: reinterpret an int32 as the bits of a float32."""
    return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])


def int_from_float_bits(value: float) -> int:
    """Inverse of `float_bits_from_int` (reads the float32's bits as an int32)."""
    return int(struct.unpack("<i", struct.pack("<f", value))[0])


class ParamStore:
    """Ordered parameter table with validation, change callbacks and wire encoding."""

    def __init__(self, specs: Iterable[ParamSpec], encoding: ParamEncoding) -> None:
        self._specs: dict[str, ParamSpec] = {}
        for spec in specs:
            if len(spec.name) > 16:
                raise ValueError(f"parameter name {spec.name!r} longer than 16 characters")
            if spec.name in self._specs:
                raise ValueError(f"duplicate parameter {spec.name!r}")
            self._specs[spec.name] = spec
        self._names = list(self._specs)
        self._values = {name: float(spec.default) for name, spec in self._specs.items()}
        self.encoding: ParamEncoding = encoding
        self._listeners: list[Callable[[str, float], None]] = []

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def __len__(self) -> int:
        return len(self._names)

    @property
    def names(self) -> list[str]:
        return list(self._names)

    def spec(self, name: str) -> ParamSpec:
        try:
            return self._specs[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def index(self, name: str) -> int:
        self.spec(name)
        return self._names.index(name)

    def name_at(self, index: int) -> str:
        if not 0 <= index < len(self._names):
            raise ParamError(f"parameter index {index} out of range")
        return self._names[index]

    def get(self, name: str) -> float:
        self.spec(name)
        return self._values[name]

    def get_int(self, name: str) -> int:
        return round(self.get(name))

    def on_change(self, listener: Callable[[str, float], None]) -> None:
        self._listeners.append(listener)

    def set(self, name: str, value: float, *, force: bool = False) -> float:
        """Validate and store a value; `force` bypasses read-only (start-up overrides)."""
        spec = self.spec(name)
        if spec.read_only and not force:
            raise ParamError(f"{name} is read-only")
        if not math.isfinite(value):
            raise ParamError(f"{name}: value {value!r} is not finite")
        if spec.is_int:
            value = float(round(value))
        if not spec.minimum <= value <= spec.maximum:
            raise ParamError(f"{name}: {value:g} outside [{spec.minimum:g}, {spec.maximum:g}]")
        old = self._values[name]
        self._values[name] = float(value)
        if old != value:
            for listener in self._listeners:
                listener(name, float(value))
        return float(value)

    def encode(self, name: str) -> tuple[float, int]:
        """(param_value, param_type) as this autopilot puts them in PARAM_VALUE."""
        spec = self.spec(name)
        value = self._values[name]
        if spec.is_int and self.encoding == "px4":
            return float_bits_from_int(round(value)), spec.mav_type
        return float(value), spec.mav_type

    def decode(self, name: str, wire_value: float, wire_type: int = MAV_PARAM_TYPE_REAL32) -> float:
        """The value a PARAM_SET carries, read the way this autopilot reads it."""
        spec = self.spec(name)
        if self.encoding == "px4" and spec.is_int:
            # PX4 copies the four bytes into the parameter whatever param_type says.
            return float(int_from_float_bits(wire_value))
        return float(wire_value)
