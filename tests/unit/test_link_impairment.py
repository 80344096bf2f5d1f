"""Link impairment: seeded loss (independent and Gilbert-Elliott bursts), delay, jitter,
duplication and cuts behave as configured."""

from __future__ import annotations

import pytest

from sitl_plant.link_impairment import BurstLoss, ImpairedLink, ImpairmentConfig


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


def _loss_runs(cfg: ImpairmentConfig, seed: int, n: int) -> tuple[float, float]:
    """(fraction lost, mean length of a run of consecutive losses) over n packets."""
    delivered = {p for _, p in _run(cfg, seed, n)}
    runs, current = [], 0
    for i in range(n):
        if i in delivered:
            if current:
                runs.append(current)
            current = 0
        else:
            current += 1
    if current:
        runs.append(current)
    return 1.0 - len(delivered) / n, sum(runs) / len(runs)


@pytest.mark.parametrize(("loss", "burst"), [(0.01, 5.0), (0.05, 10.0), (0.2, 4.0)])
def test_gilbert_elliott_bursts_have_the_configured_mean_loss_and_length(
    loss: float, burst: float
) -> None:
    ge = BurstLoss.from_mean(loss, burst)
    assert ge.mean_loss == pytest.approx(loss) and ge.mean_burst_packets == pytest.approx(burst)
    n = 200_000
    got_loss, got_run = _loss_runs(ImpairmentConfig(burst=ge), seed=4, n=n)
    assert got_loss == pytest.approx(loss, rel=0.15)
    assert got_run == pytest.approx(burst, rel=0.15)
    # the same mean loss, independent: runs of 1 / (1 - loss) packets
    iid_loss, iid_run = _loss_runs(ImpairmentConfig(loss=loss), seed=4, n=n)
    assert iid_loss == pytest.approx(loss, rel=0.15)
    assert iid_run == pytest.approx(1.0 / (1.0 - loss), rel=0.05) and iid_run < got_run / 3


def test_gilbert_elliott_general_states_and_stats() -> None:
    # a lossy Good state (2 %) and a half-lossy Bad state (50 %), Bad 1/6 of the time
    ge = BurstLoss(p_good_to_bad=0.02, p_bad_to_good=0.1, loss_good=0.02, loss_bad=0.5)
    assert ge.bad_fraction == pytest.approx(1 / 6)
    assert ge.mean_loss == pytest.approx(5 / 6 * 0.02 + 1 / 6 * 0.5)
    link: ImpairedLink[int] = ImpairedLink(ImpairmentConfig(burst=ge), 9)
    for i in range(100_000):
        link.submit(i, i)
    st = link.stats
    assert st.lost == st.burst_lost and st.lost / st.submitted == pytest.approx(ge.mean_loss, 0.1)


def test_bursts_are_seeded_and_leave_the_independent_draws_alone() -> None:
    iid = ImpairmentConfig(loss=0.1, jitter_ns=2_000_000)
    both = ImpairmentConfig(loss=0.1, jitter_ns=2_000_000, burst=BurstLoss.from_mean(0.1, 8))
    assert _run(both, seed=3) == _run(both, seed=3)
    survivors_iid = {p for _, p in _run(iid, seed=3)}
    survivors_both = {p for _, p in _run(both, seed=3)}
    assert survivors_both < survivors_iid  # the same i.i.d. losses, plus the bursts
    assert 0.15 < 1.0 - len(survivors_both) / 2000 < 0.25


@pytest.mark.parametrize(
    ("loss", "burst"), [(1.0, 5.0), (-0.1, 5.0), (0.1, 0.5), (0.9, 1.0), (float("nan"), 3.0)]
)
def test_impossible_bursts_are_refused(loss: float, burst: float) -> None:
    with pytest.raises(ValueError):
        BurstLoss.from_mean(loss, burst)
