"""The campaign's parameter space: `--vary` / `--grid` terms, their parsing and seeded sampling.

A term is `NAME=VALUE` (fixed) or `NAME=LO..HI` (drawn), or on `--grid` `NAME=LO..HI:COUNT`.
Relative parameters (mass, inertia, ...) are written in percent (`-30%..+30%`) and stored as
fractions (0.3 = +30 %); absolute ones in their unit (`wind=0..6` m/s, `delay_ms=0..40`).
Every error is a `UserError` naming the bad term (exit 2).

Sampling (`sample_space`): Latin hypercube by default (each drawn dimension split into N equal
strata, one draw per stratum, strata paired by independent random permutations), or independent
uniform draws (`sampler="uniform"`); both seeded by the campaign seed alone. Dimensions are
drawn in name order, so the order of the terms on the command line does not change the samples.
Each sample also gets its own seed (for sensor noise, turbulence and link loss), a function of
the campaign seed and the sample index only: every law flies the same N samples with the same
noise (a paired comparison), and a sample re-flown alone is the same flight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from gcs.errors import UserError

Kind = Literal["relative", "absolute", "choice"]
Value = float | str


@dataclass(frozen=True)
class ParamDef:
    """One variable of the truth model, environment, link or mission."""

    name: str
    kind: Kind
    unit: str
    nominal: Value
    lo: float = -math.inf  # allowed range of the stored value (fraction for relative)
    hi: float = math.inf
    choices: tuple[str, ...] = ()
    doc: str = ""


PARAMS: dict[str, ParamDef] = {
    p.name: p
    for p in (
        ParamDef("mass", "relative", "%", 0.0, -0.9, 9.0, doc="true mass error"),
        ParamDef("inertia", "relative", "%", 0.0, -0.9, 9.0, doc="all three inertia axes"),
        ParamDef("inertia_x", "relative", "%", 0.0, -0.9, 9.0, doc="Ixx only (times inertia)"),
        ParamDef("inertia_y", "relative", "%", 0.0, -0.9, 9.0, doc="Iyy only (times inertia)"),
        ParamDef("inertia_z", "relative", "%", 0.0, -0.9, 9.0, doc="Izz only (times inertia)"),
        ParamDef("thrust_k", "relative", "%", 0.0, -0.9, 9.0, doc="rotor thrust per command"),
        ParamDef("motor_tau", "relative", "%", 0.0, -1.0, 20.0, doc="rotor time constant"),
        ParamDef("drag", "relative", "%", 0.0, -1.0, 20.0, doc="linear and angular drag"),
        ParamDef("com_x", "absolute", "m", 0.0, -0.5, 0.5, doc="centre of mass, body forward"),
        ParamDef("com_y", "absolute", "m", 0.0, -0.5, 0.5, doc="centre of mass, body right"),
        ParamDef("wind", "absolute", "m/s", 0.0, 0.0, 50.0, doc="mean horizontal wind speed"),
        ParamDef("wind_dir", "absolute", "deg", 0.0, -360.0, 720.0, doc="wind from, 0 = north"),
        ParamDef("gust", "absolute", "m/s", 0.0, 0.0, 20.0, doc="turbulence std per axis"),
        ParamDef("noise", "absolute", "x", 0.0, 0.0, 100.0, doc="sensor noise, x the emulator's"),
        ParamDef("delay_ms", "absolute", "ms", 0.0, 0.0, 1000.0, doc="telemetry latency"),
        ParamDef("jitter_ms", "absolute", "ms", 0.0, 0.0, 1000.0, doc="extra latency U(0, J)"),
        ParamDef("loss", "absolute", "", 0.0, 0.0, 0.99, doc="telemetry loss probability"),
        ParamDef("hover", "choice", "", "nominal", choices=("nominal", "true")),
        ParamDef("time_scale", "absolute", "x", 1.0, 0.1, 10.0, doc="trajectory time factor"),
    )
}
ALIASES = {"noise": {"on": 1.0, "off": 0.0}}
GAIN_PREFIX = "gains."
SAMPLERS = ("lhs", "uniform")


@dataclass(frozen=True)
class Term:
    """A parsed term: a fixed value, a range to draw from, or a grid axis."""

    name: str
    lo: Value
    hi: Value
    count: int = 0  # grid points (0: not a grid axis)

    @property
    def fixed(self) -> bool:
        return self.lo == self.hi and self.count == 0


@dataclass(frozen=True)
class Space:
    """What the campaign varies: drawn terms (or grid axes) and fixed terms."""

    terms: tuple[Term, ...]
    grid: tuple[Term, ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        """Every parameter named (terms then grid axes), the CSV's sample columns."""
        return tuple(sorted({t.name for t in (*self.terms, *self.grid)}))


@dataclass(frozen=True)
class Sample:
    """One point of the space: a value for each named parameter, its index and seed."""

    index: int
    seed: int
    values: dict[str, Value] = field(default_factory=dict)

    def get(self, name: str) -> Value:
        """The value of `name` here, or its nominal value when the campaign does not set it."""
        if name in self.values:
            return self.values[name]
        return PARAMS[name].nominal

    def number(self, name: str) -> float:
        v = self.get(name)
        assert isinstance(v, float), name
        return v

    def gains(self) -> dict[str, float]:
        """The gains overrides (dotted keys without the `gains.` prefix)."""
        return {
            k[len(GAIN_PREFIX) :]: float(v)
            for k, v in sorted(self.values.items())
            if k.startswith(GAIN_PREFIX)
        }


def _bad(option: str, term: str, why: str) -> UserError:
    return UserError(f"{option} {term!r}: {why}")


def _value(option: str, term: str, name: str, text: str) -> Value:
    """One value of a term, converted to its stored form (fractions for relative terms)."""
    text = text.strip()
    if name.startswith(GAIN_PREFIX):
        kind: Kind = "absolute"
        pdef = None
    else:
        pdef = PARAMS[name]
        kind = pdef.kind
    if kind == "choice":
        assert pdef is not None
        if text not in pdef.choices:
            raise _bad(option, term, f"expected one of {', '.join(pdef.choices)}")
        return text
    alias = ALIASES.get(name, {})
    if text in alias:
        return alias[text]
    percent = text.endswith("%")
    if kind == "relative" and not percent:
        raise _bad(option, term, f"{name} is relative: write it in percent, e.g. {name}=+20%")
    if kind == "absolute" and percent:
        unit = pdef.unit if pdef is not None else "the gain's unit"
        raise _bad(option, term, f"{name} is absolute ({unit}): no percent sign")
    try:
        x = float(text[:-1] if percent else text)
    except ValueError:
        raise _bad(option, term, f"{text!r} is not a number") from None
    if not math.isfinite(x):
        raise _bad(option, term, f"{text!r} is not finite")
    if percent:
        x /= 100.0
    if pdef is not None and not pdef.lo <= x <= pdef.hi:
        shown = f"{100 * x:+g}%" if percent else f"{x:g}"
        lo, hi = (100 * pdef.lo, 100 * pdef.hi) if percent else (pdef.lo, pdef.hi)
        suffix = "%" if percent else f" {pdef.unit}".rstrip()
        raise _bad(option, term, f"{shown} outside [{lo:g}, {hi:g}]{suffix}")
    return x


def _check_gain_key(option: str, term: str, key: str) -> None:
    from gcs.laws.gains import load_gains

    try:
        load_gains(None, {key: 1.0})
    except UserError as exc:
        if "unknown gains key" in str(exc):
            raise _bad(option, term, f"{GAIN_PREFIX}{key}: unknown gains key") from None
        # a known key whose type differs (a list of poles, a string): checked per law later


def parse_term(option: str, term: str, *, grid: bool = False) -> Term:
    """One `NAME=VALUE`, `NAME=LO..HI` or (grid) `NAME=LO..HI:COUNT` term."""
    name, eq, rhs = term.partition("=")
    name = name.strip()
    if not eq or not rhs.strip():
        raise _bad(option, term, "expected NAME=VALUE or NAME=LO..HI")
    if name.startswith(GAIN_PREFIX):
        if name.count(".") < 2:
            raise _bad(option, term, "gains terms are gains.LAW.KEY, e.g. gains.smc2.xy.k=1..5")
        _check_gain_key(option, term, name[len(GAIN_PREFIX) :])
    elif name not in PARAMS:
        known = ", ".join([*PARAMS, "gains.LAW.KEY"])
        raise _bad(option, term, f"unknown parameter {name!r} (known: {known})")
    count = 0
    if grid:
        rhs, colon, n_text = rhs.rpartition(":")
        if not colon:
            raise _bad(option, term, "a grid axis is NAME=LO..HI:COUNT")
        try:
            count = int(n_text)
        except ValueError:
            raise _bad(option, term, f"count {n_text!r} is not an integer") from None
        if not 2 <= count <= 1000:
            raise _bad(option, term, f"count {count} outside [2, 1000]")
    lo_text, dots, hi_text = rhs.partition("..")
    lo = _value(option, term, name, lo_text)
    hi = _value(option, term, name, hi_text) if dots else lo
    if isinstance(lo, str) or isinstance(hi, str):
        if dots:
            raise _bad(option, term, f"{name} takes one value, not a range")
        if grid:
            raise _bad(option, term, f"{name} cannot be a grid axis")
        return Term(name, lo, hi)
    if hi < lo:
        raise _bad(option, term, "range upside down (LO..HI needs LO <= HI)")
    if grid and lo == hi:
        raise _bad(option, term, "a grid axis needs LO < HI")
    return Term(name, lo, hi, count)


def _split(text: str) -> list[str]:
    return [t for t in (s.strip() for s in text.split(",")) if t]


def parse_space(vary: str | None, grid: str | None = None) -> Space:
    """The space of `--vary TERMS` and `--grid AXES` (comma-separated)."""
    terms = [parse_term("--vary", t) for t in _split(vary or "")]
    axes = [parse_term("--grid", t, grid=True) for t in _split(grid or "")]
    seen: set[str] = set()
    for t, option in [*((t, "--vary") for t in terms), *((a, "--grid") for a in axes)]:
        if t.name in seen:
            raise UserError(f"{option}: {t.name} is given twice")
        seen.add(t.name)
    if grid is not None:
        if len(axes) != 2:
            raise UserError(
                f"--grid {grid!r}: expected two axes (a robustness map), e.g. "
                "mass=-40%..+40%:17,inertia=-40%..+40%:17"
            )
        drawn = [t for t in terms if not t.fixed]
        if drawn:
            raise UserError(
                f"--vary {drawn[0].name}: with --grid every --vary term must be one value"
            )
    names = {t.name for t in (*terms, *axes)}
    if "wind" in names and "wind_dir" not in names:
        wind = next(t for t in (*terms, *axes) if t.name == "wind")
        if wind.hi != 0.0 and grid is None:
            terms.append(Term("wind_dir", 0.0, 360.0))  # a random direction unless given
    return Space(tuple(terms), tuple(axes))


def sample_seed(campaign_seed: int, index: int) -> int:
    """The per-sample seed (noise, turbulence, link): a function of (campaign seed, index)."""
    state = np.random.SeedSequence([campaign_seed, index]).generate_state(1)
    return int(state[0])


def _draw(lo: float, hi: float, u: Any) -> Any:
    return lo + u * (hi - lo)


def sample_space(space: Space, n: int, seed: int, sampler: str = "lhs") -> list[Sample]:
    """N samples of the space (a grid gives its own count and ignores N)."""
    if sampler not in SAMPLERS:
        raise UserError(f"--sampler {sampler!r}: expected one of {', '.join(SAMPLERS)}")
    fixed = {t.name: t.lo for t in space.terms if t.fixed}
    if space.grid:
        a, b = space.grid
        assert isinstance(a.lo, float) and isinstance(a.hi, float)
        assert isinstance(b.lo, float) and isinstance(b.hi, float)
        va = np.linspace(a.lo, a.hi, a.count)
        vb = np.linspace(b.lo, b.hi, b.count)
        points = [(float(x), float(y)) for x in va for y in vb]
        return [
            Sample(i, sample_seed(seed, i), {**fixed, a.name: x, b.name: y})
            for i, (x, y) in enumerate(points)
        ]
    if n < 1:
        raise UserError(f"--n {n}: need at least one sample")
    drawn = sorted((t for t in space.terms if not t.fixed), key=lambda t: t.name)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EED]))
    u = np.empty((n, len(drawn)))
    for j in range(len(drawn)):
        if sampler == "lhs":
            u[:, j] = (rng.permutation(n) + rng.random(n)) / n
        else:
            u[:, j] = rng.random(n)
    out: list[Sample] = []
    for i in range(n):
        values: dict[str, Value] = dict(fixed)
        for j, t in enumerate(drawn):
            assert isinstance(t.lo, float) and isinstance(t.hi, float)
            values[t.name] = float(_draw(t.lo, t.hi, u[i, j]))
        out.append(Sample(i, sample_seed(seed, i), values))
    return out
