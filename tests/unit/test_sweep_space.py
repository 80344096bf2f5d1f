"""`gcs sweep`'s parameter space: term parsing (one-line errors naming the term), seeded
Latin-hypercube / uniform sampling, grids, per-sample seeds (gcs/sweep/space.py)."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.errors import UserError
from gcs.sweep.space import parse_space, sample_seed, sample_space


@pytest.mark.parametrize(
    ("vary", "needle"),
    [
        ("mass=-30..+30", "mass is relative: write it in percent"),
        ("wind=0..6%", "wind is absolute (m/s): no percent sign"),
        ("masss=+20%", "unknown parameter 'masss'"),
        ("mass=+30%..-30%", "range upside down"),
        ("mass=abc%", "'abc%' is not a number"),
        ("mass", "expected NAME=VALUE or NAME=LO..HI"),
        ("hover=sometimes", "expected one of nominal, true"),
        ("hover=nominal..true", "hover takes one value, not a range"),
        ("loss=0..1.5", "1.5 outside [0, 0.99]"),
        ("mass=-95%..0%", "-95% outside [-90, 900]%"),
        ("gains.smc2.nope=1..2", "gains.smc2.nope: unknown gains key"),
        ("gains.k=1", "gains terms are gains.LAW.KEY"),
        ("mass=+1%,mass=+2%", "mass is given twice"),
        ("delay_ms=nan", "'nan' is not finite"),
    ],
)
def test_bad_vary_terms_are_one_line_errors_naming_the_term(vary: str, needle: str) -> None:
    with pytest.raises(UserError) as exc:
        parse_space(vary)
    msg = str(exc.value)
    assert needle in msg
    assert "\n" not in msg
    assert msg.startswith("--vary")


def test_bad_grid_terms() -> None:
    with pytest.raises(UserError, match=r"a grid axis is NAME=LO\.\.HI:COUNT"):
        parse_space(None, "mass=-40%..+40%")
    with pytest.raises(UserError, match="expected two axes"):
        parse_space(None, "mass=-40%..+40%:5")
    with pytest.raises(UserError, match="count 1 outside"):
        parse_space(None, "mass=-40%..+40%:1,inertia=-40%..+40%:5")
    with pytest.raises(UserError, match="with --grid every --vary term must be one value"):
        parse_space("noise=0..1", "mass=-40%..+40%:5,inertia=-40%..+40%:5")


def test_values_are_stored_as_fractions_and_units() -> None:
    s = parse_space("mass=-30%..+30%,wind=0..6,noise=on,hover=true,delay_ms=12")
    by = {t.name: t for t in s.terms}
    assert (by["mass"].lo, by["mass"].hi) == (-0.3, 0.3)
    assert (by["wind"].lo, by["wind"].hi) == (0.0, 6.0)
    assert by["noise"].lo == 1.0 and by["noise"].fixed
    assert by["hover"].lo == "true"
    # wind without a direction gets a random one
    assert (by["wind_dir"].lo, by["wind_dir"].hi) == (0.0, 360.0)


def test_latin_hypercube_puts_one_sample_in_every_stratum() -> None:
    n = 50
    samples = sample_space(parse_space("mass=-30%..+30%,inertia=-10%..+10%,wind=0..5"), n, 3)
    for name, lo, hi in (("mass", -0.3, 0.3), ("inertia", -0.1, 0.1), ("wind", 0.0, 5.0)):
        u = (np.array([s.values[name] for s in samples]) - lo) / (hi - lo)
        assert sorted(np.floor(u * n).astype(int).tolist()) == list(range(n))


def test_sampling_is_seeded_and_independent_of_term_order() -> None:
    a = sample_space(parse_space("mass=-30%..+30%,wind=0..6,wind_dir=0..90"), 20, 11)
    b = sample_space(parse_space("wind_dir=0..90,wind=0..6,mass=-30%..+30%"), 20, 11)
    c = sample_space(parse_space("mass=-30%..+30%,wind=0..6,wind_dir=0..90"), 20, 12)
    assert [s.values for s in a] == [s.values for s in b]
    assert [s.seed for s in a] == [s.seed for s in b]
    assert [s.values for s in a] != [s.values for s in c]
    u = sample_space(parse_space("mass=-30%..+30%"), 20, 11, "uniform")
    assert [s.values for s in u] != [s.values for s in a[:20]]
    assert all(-0.3 <= s.values["mass"] <= 0.3 for s in u)


def test_per_sample_seed_depends_only_on_campaign_seed_and_index() -> None:
    a = sample_space(parse_space("mass=-30%..+30%"), 5, 7)
    b = sample_space(parse_space("wind=0..3"), 8, 7)
    assert [s.seed for s in a] == [s.seed for s in b[:5]] == [sample_seed(7, i) for i in range(5)]
    assert len({s.seed for s in b}) == 8


def test_grid_is_row_major_over_the_two_axes() -> None:
    s = sample_space(parse_space("noise=on", "mass=-40%..+40%:3,inertia=-20%..+20%:5"), 999, 1)
    assert len(s) == 15
    assert [x.values["mass"] for x in s[:5]] == [-0.4] * 5
    assert [x.values["inertia"] for x in s[:5]] == pytest.approx([-0.2, -0.1, 0.0, 0.1, 0.2])
    assert s[14].values["mass"] == pytest.approx(0.4)
    assert all(x.values["noise"] == 1.0 for x in s)


def test_gains_terms_reach_only_their_law() -> None:
    from gcs.sweep.scenario import gains_overrides

    (sample,) = sample_space(parse_space("gains.smc2.xy.k=2,gains.smc2.xy.poles_rad_s=1.2"), 1, 1)
    assert gains_overrides("smc2", sample) == {"smc2.xy.k": 2.0, "smc2.xy.poles_rad_s": [1.2, 1.2]}
    assert gains_overrides("se3", sample) == {}
