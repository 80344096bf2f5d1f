"""Link impairment: seeded loss, delay, jitter, duplication and cuts behave as configured."""

from __future__ import annotations

import pytest

from sitl_plant.link_impairment import ImpairedLink, ImpairmentConfig


def _run(cfg: ImpairmentConfig, seed: int, n: int = 2000) -> list[tuple[int, int]]:
    link: ImpairedLink[int] = ImpairedLink(cfg, seed)
    out: list[tuple[int, int]] = []
    for i in range(n):
        t = i * 1_000_000
        link.submit(i, t)
        out.extend((t, p) for p in link.pop_due(t))
    out.extend((10**15, p) for p in link.pop_due(10**15))
    return out


def test_transparent_link_delivers_everything_at_once_in_order() -> None:
    out = _run(ImpairmentConfig(), seed=1, n=100)
    assert [p for _, p in out] == list(range(100))
    assert all(t == p * 1_000_000 for t, p in out)


def test_loss_rate_is_close_to_probability_and_seeded() -> None:
    cfg = ImpairmentConfig(loss=0.2)
    a, b = _run(cfg, seed=7), _run(cfg, seed=7)
    assert a == b
    assert 0.15 < 1.0 - len(a) / 2000 < 0.25
    assert _run(cfg, seed=8) != a


def test_delay_and_jitter_bound_the_delivery_time() -> None:
    cfg = ImpairmentConfig(delay_ns=5_000_000, jitter_ns=3_000_000)
    link: ImpairedLink[int] = ImpairedLink(cfg, 3)
    link.submit(1, 0)
    assert link.pop_due(4_999_999) == []
    assert link.pop_due(8_000_000) == [1]


def test_duplication_doubles_some_packets() -> None:
    out = _run(ImpairmentConfig(duplicate=0.5), seed=2)
    extra = len(out) - 2000
    assert 800 < extra < 1200


def test_cut_windows_lose_everything_inside() -> None:
    cfg = ImpairmentConfig(cuts_ns=((100_000_000, 200_000_000),))
    got = {p for _, p in _run(cfg, seed=0, n=300)}
    assert not any(100 <= p < 200 for p in got)
    assert {0, 99, 200, 299} <= got


@pytest.mark.parametrize("bad", [{"loss": 1.5}, {"duplicate": -0.1}, {"delay_ns": -1}])
def test_bad_configuration_is_refused(bad: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        ImpairmentConfig(**bad)  # type: ignore[arg-type]
