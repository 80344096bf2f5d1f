"""Gains for every law from TOML: loading, checking, pole placement and switching functions.

The bundled `gains/default.toml` holds every key with its documented default. A user's gains
file is laid over it key by key (so it may set only what it changes); an unknown table or key,
a wrong type or a non-positive gain is a `UserError` naming the file, key and value.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flightdefs.paths import bundled_data_dir
from gcs.errors import UserError
from gcs.toml_files import as_float, key_text, load_toml, short_repr
from gcs.types import FloatArray

DEFAULT_GAINS_FILE = bundled_data_dir("gains") / "default.toml"

SWITCHING_NAMES = ("sgn", "boundary", "tanh")


def switching_function(name: str, tau: float) -> Callable[[float], float]:
    """The reaching law's switching function: sgn(s), s/(|s|+tau) or tanh(s/tau)."""
    if name == "sgn":
        return _sgn
    if name == "boundary":
        return lambda s: s / (abs(s) + tau)
    if name == "tanh":
        return lambda s: math.tanh(s / tau)
    raise ValueError(f"unknown switching function {name!r}")


def _sgn(s: float) -> float:
    """sgn(s) as numpy's sign: +-1, and s itself for 0, -0 and NaN."""
    return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else s)


def poly_from_poles(poles_rad_s: FloatArray) -> FloatArray:
    """Coefficients [c_{n-1}, ..., c_0] of prod (s + p_i), highest power (1) dropped.

    E.g. poles (lambda, lambda, lambda) give (3 lambda, 3 lambda^2, lambda^3): the paper's
    (b23, b22, b21) for the x/y chains.
    """
    coeffs = np.poly(-np.asarray(poles_rad_s, dtype=float))
    return np.asarray(np.real(coeffs[1:]), dtype=float)


@dataclass(frozen=True)
class GainsDoc:
    """The merged gains document plus where each value came from (for error messages)."""

    tables: dict[str, Any]
    source: dict[str, Path]

    def where(self, key: str) -> str:
        return f"{self.source.get(key, DEFAULT_GAINS_FILE)}: {key}"

    def table(self, name: str) -> dict[str, Any]:
        node: Any = self.tables
        for part in name.split("."):
            node = node[part]
        if not isinstance(node, dict):
            raise UserError(f"{self.where(name)}: expected a table")
        return node

    def number(self, key: str, *, positive: bool = True, allow_zero: bool = False) -> float:
        table, _, leaf = key.rpartition(".")
        value = self.table(table)[leaf]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise UserError(f"{self.where(key)} = {short_repr(value)}: expected a number")
        v = as_float(value)
        if not math.isfinite(v):
            raise UserError(f"{self.where(key)} = {short_repr(value)}: not finite")
        if positive and (v < 0.0 or (v == 0.0 and not allow_zero)):
            need = "must be >= 0" if allow_zero else "must be > 0"
            raise UserError(f"{self.where(key)} = {short_repr(value)}: {need}")
        return v

    def poles(self, key: str, count: int) -> FloatArray:
        table, _, leaf = key.rpartition(".")
        value = self.table(table)[leaf]
        if (
            not isinstance(value, list)
            or len(value) != count
            or not all(isinstance(p, int | float) and not isinstance(p, bool) for p in value)
        ):
            raise UserError(
                f"{self.where(key)} = {short_repr(value)}: expected {count} numbers (rad/s)"
            )
        arr = np.array([as_float(p) for p in value])
        if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
            raise UserError(
                f"{self.where(key)} = {short_repr(value)}: "
                "poles are given as positive rates p in (s + p)"
            )
        return arr

    def choice(self, key: str, options: tuple[str, ...]) -> str:
        table, _, leaf = key.rpartition(".")
        value = self.table(table)[leaf]
        if value not in options:
            raise UserError(
                f"{self.where(key)} = {short_repr(value)}: expected one of {', '.join(options)}"
            )
        return str(value)

    def flag(self, key: str) -> bool:
        table, _, leaf = key.rpartition(".")
        value = self.table(table)[leaf]
        if not isinstance(value, bool):
            raise UserError(f"{self.where(key)} = {short_repr(value)}: expected true or false")
        return value


def _overlay(
    base: dict[str, Any], top: dict[str, Any], path: Path, prefix: str, source: dict[str, Path]
) -> None:
    for key, value in top.items():
        dotted = f"{prefix}{key_text(key)}"
        if key not in base:
            raise UserError(f"{path}: {dotted}: unknown gains key")
        if isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise UserError(f"{path}: {dotted} = {short_repr(value)}: expected a table")
            _overlay(base[key], value, path, f"{dotted}.", source)
        else:
            if isinstance(value, dict):
                raise UserError(f"{path}: {dotted}: expected a value, not a table")
            base[key] = value
            source[dotted] = path


def load_gains(gains_file: Path | None = None, overrides: dict[str, Any] | None = None) -> GainsDoc:
    """The bundled defaults, overlaid with `gains_file` if given, then with `overrides`
    (dotted keys, e.g. {"smc4.switching": "sgn"}: for sweeps that vary one gain)."""
    tables = load_toml(DEFAULT_GAINS_FILE, "gains")
    source: dict[str, Path] = {}
    if gains_file is not None:
        _overlay(tables, load_toml(Path(gains_file), "gains"), Path(gains_file), "", source)
    for dotted, value in (overrides or {}).items():
        nested: dict[str, Any] = {}
        node = nested
        parts = dotted.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
        _overlay(tables, nested, Path("<override>"), "", source)
    return GainsDoc(tables, source)
