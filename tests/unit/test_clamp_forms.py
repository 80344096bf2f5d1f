"""The per-step clamps written as conditional expressions (issue 18's speed work) give what the
builtin `min`/`max` form they replaced gives, to the bit, for every float: NaN, +-0.0, +-inf
and the neighbours of the bounds included.

`max(a, b)` keeps `a` unless `b > a`, `min(a, b)` keeps `a` unless `b < a`; a conditional that
tests the other way round, or with `>=`, differs exactly at NaN or at a signed zero, which
ordinary flights never show and which then moves a flight digest or lets a NaN through. Each
site below is the code's own text: the test first checks that every line is still in the
function's source (so an edit there fails here, to be re-checked), then runs those lines
against the builtin form on hypothesis-drawn floats.
"""

from __future__ import annotations

import inspect
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs import flatness
from gcs.laws import pid, smc2
from sitl_plant import attitude_control
from trajectories import polynomial

OUT = "out = "
"""A line starting so is an expression of the source (e.g. inside a call or a return)."""


@dataclass(frozen=True)
class Site:
    """One clamp: the function it is in, its lines, what they read and the builtin form."""

    where: Callable[..., Any]
    lines: tuple[str, ...]
    inputs: tuple[str, ...]
    output: str
    builtin: Callable[..., Any]


def _clamp(v: float, lim: float) -> float:
    return min(max(v, -lim), lim)


INTEGRAL = (
    "nlim = -lim",
    "ix, iy, iz = nlim if nlim > ix else ix, nlim if nlim > iy else iy, nlim if nlim > iz else iz",
    "ix, iy, iz = lim if lim < ix else ix, lim if lim < iy else iy, lim if lim < iz else iz",
)
SITES = {
    "flatness heading norm floor": Site(
        flatness.attitude_projected_heading_f,
        ("nb = 1e-9 if nb < 1e-9 else nb",),
        ("nb",),
        "nb",
        lambda nb: max(nb, 1e-9),
    ),
    "flatness pitch": Site(
        flatness._first_order,
        ("sin_p = sin_p if sin_p < 1.0 else 1.0", OUT + "sin_p if sin_p > -1.0 else -1.0"),
        ("sin_p",),
        "out",
        lambda sin_p: max(-1.0, min(1.0, sin_p)),
    ),
    "attitude_control yaw w": Site(
        attitude_control.attitude_rate_setpoint_f,
        ("mw = (mw if mw < 1.0 else 1.0) if mw > -1.0 else -1.0",),
        ("mw",),
        "mw",
        lambda mw: min(1.0, max(-1.0, mw)),
    ),
    "attitude_control yaw z": Site(
        attitude_control.attitude_rate_setpoint_f,
        ("mz = (mz if mz < 1.0 else 1.0) if mz > -1.0 else -1.0",),
        ("mz",),
        "mz",
        lambda mz: min(1.0, max(-1.0, mz)),
    ),
    "attitude_control rates": Site(
        attitude_control.attitude_rate_setpoint_f,
        (
            "lo, hi = -max_rate, max_rate",
            "p, qr_, r = p if p > lo else lo, qr_ if qr_ > lo else lo, r if r > lo else lo",
            OUT + "(p if p < hi else hi, qr_ if qr_ < hi else hi, r if r < hi else hi)",
        ),
        ("max_rate", "p", "qr_", "r"),
        "out",
        lambda m, p, q, r: tuple(min(m, max(-m, v)) for v in (p, q, r)),
    ),
    "pid integral": Site(
        pid.Pid.step,
        INTEGRAL,
        ("lim", "ix", "iy", "iz"),
        "(ix, iy, iz)",
        lambda lim, x, y, z: (_clamp(x, lim), _clamp(y, lim), _clamp(z, lim)),
    ),
    "pid minimum thrust": Site(
        pid.Pid.step,
        ("t = t_min if t_min > thrust else thrust",),
        ("t_min", "thrust"),
        "t",
        lambda t_min, thrust: max(thrust, t_min),
    ),
    "smc2 integral": Site(
        smc2.Smc2.step,
        INTEGRAL,
        ("lim", "ix", "iy", "iz"),
        "(ix, iy, iz)",
        lambda lim, x, y, z: (_clamp(x, lim), _clamp(y, lim), _clamp(z, lim)),
    ),
    "smc2 minimum thrust": Site(
        smc2.Smc2._map_reference_gravity,
        (OUT + "(t_min if t_min > thrust else thrust)",),
        ("t_min", "thrust"),
        "out",
        lambda t_min, thrust: max(thrust, t_min),
    ),
    "polynomial sample tau": Site(
        polynomial.PiecewisePolynomial.sample,
        ("x = 0.0 if x < 0.0 else x", "tau = 1.0 if x > 1.0 else x"),
        ("x",),
        "tau",
        lambda x: min(max(x, 0.0), 1.0),
    ),
}

_EDGES = [0.0, -0.0, math.inf, -math.inf, 1.0, -1.0, 1e-9, -1e-9, 5e-324, -5e-324, 1e308]
_EDGES += [math.nextafter(e, d) for e in (1.0, -1.0, 1e-9) for d in (math.inf, -math.inf)]
FLOATS = st.sampled_from(_EDGES) | st.floats(allow_nan=False)
WITH_NAN = FLOATS | st.just(math.nan) | st.just(-math.nan)


def _bits(value: Any) -> Any:
    """IEEE bits of a float or a tuple of floats; every NaN as one token."""
    if isinstance(value, tuple):
        return tuple(_bits(v) for v in value)
    assert type(value) is float, type(value)
    return "nan" if math.isnan(value) else struct.pack("<d", value)


def _program(site: Site) -> Any:
    text = "\n".join(line.replace(OUT, "out = ", 1) for line in site.lines)
    return compile(text + f"\nresult = {site.output}\n", "<clamp site>", "exec")


@pytest.mark.parametrize("name", sorted(SITES))
def test_the_site_is_the_code_s_own_text(name: str) -> None:
    site = SITES[name]
    source = inspect.getsource(site.where)
    for line in site.lines:
        assert line.removeprefix(OUT) in source, (name, line)


@pytest.mark.parametrize("name", sorted(SITES))
@settings(max_examples=400, deadline=None)
@given(data=st.data())
def test_the_conditional_clamp_is_the_builtin_min_max(name: str, data: st.DataObject) -> None:
    site = SITES[name]
    values = [data.draw(WITH_NAN) for _ in site.inputs]
    scope: dict[str, Any] = dict(zip(site.inputs, values, strict=True))
    exec(_program(site), {}, scope)  # the site's own lines (checked above)
    assert _bits(scope["result"]) == _bits(site.builtin(*values)), (name, values)


def test_a_wrong_form_is_caught() -> None:
    """The comparison has teeth: `x if x > 0.0 else 0.0` (np.clip's tie rule) is not
    `max(x, 0.0)` at -0.0, and `>=` for `>` changes which of two equal zeros is kept."""
    assert _bits(-0.0 if -0.0 > 0.0 else 0.0) != _bits(max(-0.0, 0.0))
    nb = -0.0
    assert _bits(0.0 if nb <= 0.0 else nb) != _bits(max(nb, 0.0))
    nan = math.nan
    assert _bits(1.0 if nan < 1.0 else nan) != _bits(min(1.0, nan))  # a NaN let through


@settings(max_examples=200, deadline=None)
@given(
    coeffs=st.lists(st.sampled_from([0.0, -0.0, 1.0, -2.0, 0.5]), min_size=24, max_size=24),
    t0=st.sampled_from([0.0, -0.0, 1.0]),
    t=st.sampled_from([0.0, -0.0, 5e-324, -5e-324, 1.0, 1.5, 2.0, 3.0]),
)
def test_sample_exact_at_signed_zeros_is_sample_many_s(
    coeffs: list[float], t0: float, t: float
) -> None:
    """`PiecewisePolynomial.sample_exact` promises `sample_many([t]).at(0)`'s bits; its tau
    clamp is np.clip's, which keeps -0.0 (t = -0.0 on a trajectory starting at +0.0), and the
    lanes' zero skipping assumes tau >= +0.0: that point takes evaluate_all (before this test,
    signed-zero coefficients gave positions and accelerations of the other sign of zero)."""
    p = polynomial.PiecewisePolynomial([t0, t0 + 1.5], np.array(coeffs).reshape(1, 6, 4))
    a, b = p.sample_exact(t), p.sample_many(np.array([t])).at(0)
    for name in ("pos_ned_m", "vel_ned_m_s", "acc_ned_m_s2", "jerk_ned_m_s3", "snap_ned_m_s4"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    for name in ("yaw_rad", "yaw_rate_rad_s", "yaw_acc_rad_s2"):
        assert _bits(getattr(a, name)) == _bits(getattr(b, name)), name
