"""Wind and sensor noise for the emulator (seeded, reproducible, no clock).

Wind: a constant mean plus turbulence, each NED axis an independent first-order Gauss-Markov
process (the simplest Dryden-like model: exponential autocorrelation, standard deviation
`turbulence_std_m_s`, correlation time `correlation_time_s`), sampled exactly at the physics
step:  w_{k+1} = a w_k + std sqrt(1 - a^2) n_k,  a = exp(-dt / T_c),  n_k ~ N(0, 1).
The process starts in its stationary distribution. Wind acts through the linear drag term.

Noise: independent zero-mean Gaussian errors on the measured position, velocity, attitude
(a small random rotation), body rates and specific force. The truth is never affected.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flightdefs.rotations import FloatArray

_BLOCK = 1024


def _vec3(value: Any, name: str) -> FloatArray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} = {value!r}: not finite")
    return arr


@dataclass(frozen=True, eq=False)
class WindConfig:
    """Mean wind (NED, m/s) plus Gauss-Markov turbulence per axis."""

    mean_ned_m_s: FloatArray = field(default_factory=lambda: np.zeros(3))
    turbulence_std_m_s: FloatArray = field(default_factory=lambda: np.zeros(3))
    correlation_time_s: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "mean_ned_m_s", _vec3(self.mean_ned_m_s, "mean_ned_m_s"))
        std = _vec3(self.turbulence_std_m_s, "turbulence_std_m_s")
        if np.any(std < 0.0):
            raise ValueError(f"turbulence_std_m_s = {std.tolist()!r}: must be >= 0")
        object.__setattr__(self, "turbulence_std_m_s", std)
        if not (math.isfinite(self.correlation_time_s) and self.correlation_time_s > 0.0):
            raise ValueError(f"correlation_time_s = {self.correlation_time_s!r}: must be > 0")

    @staticmethod
    def from_table(table: Mapping[str, Any], where: str = "[wind]") -> WindConfig:
        """From a TOML table with keys mean_ned_m_s, turbulence_std_m_s, correlation_time_s."""
        allowed = {"mean_ned_m_s", "turbulence_std_m_s", "correlation_time_s"}
        for key in table:
            if key not in allowed:
                raise ValueError(f"{where}.{key}: unknown key")
        try:
            return WindConfig(**dict(table))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {exc}") from None


@dataclass(frozen=True, eq=False)
class NoiseConfig:
    """Standard deviations of the measurement errors (all >= 0; 0 = exact)."""

    # Same shape as endpoint.EndpointStats's field list by coincidence (duplicates).

    pos_std_m: float = 0.0
    vel_std_m_s: float = 0.0
    att_std_rad: float = 0.0
    gyro_std_rad_s: float = 0.0
    accel_std_m_s2: float = 0.0

    def __post_init__(self) -> None:
        for name in ("pos_std_m", "vel_std_m_s", "att_std_rad", "gyro_std_rad_s", "accel_std_m_s2"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} = {v!r}: must be a finite number >= 0")

    @staticmethod
    def from_table(table: Mapping[str, Any], where: str = "[noise]") -> NoiseConfig:
        """From a TOML table with the field names as keys."""
        try:
            return NoiseConfig(**dict(table))
        except TypeError as exc:
            raise ValueError(f"{where}: {exc}") from None
        except ValueError as exc:
            raise ValueError(f"{where}.{exc}") from None


class WindField:
    """The wind a vehicle meets, one sample per physics step (seeded generator)."""

    def __init__(self, config: WindConfig, dt_s: float, rng: np.random.Generator) -> None:
        self._mean = tuple(float(x) for x in config.mean_ned_m_s)
        self._std = tuple(float(x) for x in config.turbulence_std_m_s)
        self._a = math.exp(-dt_s / config.correlation_time_s)
        self._b = math.sqrt(1.0 - self._a * self._a)
        self._rng = rng
        self._turbulent = any(s > 0.0 for s in self._std)
        self._gust = [s * float(rng.standard_normal()) for s in self._std]
        self._noise: list[list[float]] = []
        self._i = _BLOCK

    @property
    def current(self) -> tuple[float, float, float]:
        """Wind velocity (NED, m/s) for the current step."""
        m, g = self._mean, self._gust
        return (m[0] + g[0], m[1] + g[1], m[2] + g[2])

    def step(self) -> tuple[float, float, float]:
        """Advance the turbulence by one physics step; returns the new wind."""
        if self._turbulent:
            if self._i >= _BLOCK:
                self._noise = self._rng.standard_normal((_BLOCK, 3)).tolist()
                self._i = 0
            n = self._noise[self._i]
            self._i += 1
            a, b, s, g = self._a, self._b, self._std, self._gust
            for k in range(3):
                g[k] = a * g[k] + b * s[k] * n[k]
        return self.current
