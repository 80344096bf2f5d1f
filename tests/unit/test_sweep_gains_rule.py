"""gains/equal_bandwidth.toml follows its rule (docs/robustness.md): every law's linearised
position-error poles (hover, ideal attitude loop, inside the boundary layer) at -w, integral
poles at -w/4, w = 3 rad/s. Built through gcs.laws.make_law, so the file is what the laws read."""

from __future__ import annotations

import numpy as np
import pytest

from flightdefs.paths import bundled_data_dir
from gcs.laws import make_law
from gcs.vehicle_model import load_controller_model

W = 3.0
FILE = bundled_data_dir("gains") / "equal_bandwidth.toml"


def _poles(coeffs: list[float]) -> list[float]:
    return sorted(float(-r.real) for r in np.roots(coeffs))


@pytest.fixture(scope="module")
def model():  # type: ignore[no-untyped-def]
    return load_controller_model("ardrone")


def test_smc2(model) -> None:  # type: ignore[no-untyped-def]
    g = make_law("smc2", model, FILE).gains  # type: ignore[attr-defined]
    for axis in range(3):
        c1, c0 = g.c1[axis], g.c0[axis]
        K = g.k[axis] + g.alpha[axis] / g.tau[axis]
        # e'' = -c1 e' - c0 e - K s, s = e' + c1 e + c0 int(e)
        assert _poles([1.0, c1 + K, c0 + K * c1, K * c0]) == pytest.approx([W / 4, W, W], abs=1e-6)


def test_pid(model) -> None:  # type: ignore[no-untyped-def]
    g = make_law("pid", model, FILE).gains  # type: ignore[attr-defined]
    for axis in range(3):
        kp, kvp, kvi, kvd = g.p[axis], g.vel_p[axis], g.vel_i[axis], g.vel_d[axis]
        coeffs = [1.0 + kvd, kvp, kvp * kp + kvi, kvi * kp]
        assert _poles(coeffs) == pytest.approx([W / 4, W, W], abs=1e-4)


def test_se3(model) -> None:  # type: ignore[no-untyped-def]
    law = make_law("se3", model, FILE)
    m = model.mass_kg
    assert _poles([1.0, law.kv / m, law.kx / m]) == pytest.approx([W, W], abs=1e-4)  # type: ignore[attr-defined]


def test_smc4(model) -> None:  # type: ignore[no-untyped-def]
    g = make_law("smc4", model, FILE).gains  # type: ignore[attr-defined]
    b23, b22, b21 = g.b2
    assert _poles([1.0, b23, b22, b21]) == pytest.approx([W, W, W], abs=1e-3)
    assert g.alpha[1] / g.tau[1] == pytest.approx(W)
    assert (g.b11, g.alpha[0] / g.tau[0]) == pytest.approx((W, W))
