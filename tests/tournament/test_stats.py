from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tournament.ratings import Game, bootstrap_ratings, fit_bradley_terry, wilson_interval


def test_wilson_interval_hand_checked() -> None:
    # 5/10: p = 0.5, z^2 = 3.8415, z^2/n = 0.38415, centre = (0.5 + 0.19207) / 1.38415 = 0.5,
    # half = 1.95996 / 1.38415 * sqrt(0.025 + 3.8415 / 400) = 1.41600 * 0.186021 = 0.26341.
    lo, hi = wilson_interval(5, 10)
    assert lo == pytest.approx(0.23659, abs=1e-4) and hi == pytest.approx(0.76341, abs=1e-4)
    # 0/10: centre = 0.19207 / 1.38415 = 0.13877 and half = 1.41600 * 0.098000 = 0.13877.
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.27753, abs=1e-4)
    # 138/250 (the paper's BIS vs HAG): p = 0.552, z^2/n = 0.015366,
    # centre = (0.552 + 0.0076830) / 1.015366 = 0.551208,
    # half = 1.95996 / 1.015366 * sqrt(0.552 * 0.448 / 250 + 3.8415 / 250000)
    #      = 1.930298 * sqrt(0.00098918 + 0.00001537) = 1.930298 * 0.031695 = 0.061180.
    lo, hi = wilson_interval(138, 250)
    assert lo == pytest.approx(0.49003, abs=2e-4) and hi == pytest.approx(0.61239, abs=2e-4)
    with pytest.raises(ValueError):
        wilson_interval(3, 0)
    with pytest.raises(ValueError):
        wilson_interval(4, 3)


@given(st.integers(1, 500).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_interval_contains_the_estimate(kn: tuple[int, int]) -> None:
    k, n = kn
    lo, hi = wilson_interval(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0


def test_bradley_terry_hand_checked() -> None:
    # One striker, two keepers: 3 goals in 4 against K1, 1 in 4 against K2.
    # The MLE solves c + a - b1 = logit(3/4) = ln 3 and c + a - b2 = logit(1/4) = -ln 3;
    # with a = 0 (one striker, centred) and b1 = -b2 (keepers centred): c = 0,
    # b1 = -ln 3 = -1.0986 (the weaker keeper), b2 = +1.0986. The tiny ridge shrinks
    # these by well under 0.01.
    r = fit_bradley_terry([Game("S", "K1", 3, 4), Game("S", "K2", 1, 4)])
    assert r.offset == pytest.approx(0.0, abs=1e-6)
    assert r.strikers["S"] == pytest.approx(0.0, abs=1e-9)
    assert r.keepers["K1"] == pytest.approx(-math.log(3), abs=0.01)
    assert r.keepers["K2"] == pytest.approx(math.log(3), abs=0.01)


def test_bradley_terry_two_by_two_additive_case() -> None:
    # A 2x2 table that the model fits exactly: logit p_ij = c + a_i - b_j with
    # c = 0, a = (+0.5, -0.5), b = (-1, +1); p_11 = expit(1.5) = 0.8176 etc.
    # With 10 000 trials per pairing and goals rounded, the MLE recovers them to ~0.03.
    def expit(x: float) -> float:
        return 1 / (1 + math.exp(-x))

    a = {"A": 0.5, "B": -0.5}
    b = {"X": -1.0, "Y": 1.0}
    games = [Game(s, k, round(10_000 * expit(a[s] - b[k])), 10_000) for s in a for k in b]
    r = fit_bradley_terry(games)
    assert r.offset == pytest.approx(0.0, abs=0.03)
    for s in a:
        assert r.strikers[s] == pytest.approx(a[s], abs=0.03)
    for k in b:
        assert r.keepers[k] == pytest.approx(b[k], abs=0.03)


def test_bradley_terry_stays_finite_on_a_whitewash() -> None:
    r = fit_bradley_terry([Game("S", "K1", 5, 5), Game("S", "K2", 0, 5)])
    assert all(math.isfinite(v) for v in (r.offset, *r.keepers.values()))
    assert r.keepers["K2"] > r.keepers["K1"]


def test_bootstrap_intervals_cover_the_estimate_and_are_reproducible() -> None:
    sets = [("S1", "K", g, 5) for g in (1, 2, 3, 2)] + [("S2", "K", g, 5) for g in (4, 5, 3, 4)]
    first = bootstrap_ratings(sets, replicates=50, seed=3)
    second = bootstrap_ratings(sets, replicates=50, seed=3)
    assert first == second
    _, strikers, keepers = first
    assert [r.name for r in strikers] == ["S2", "S1"]
    for r in strikers:
        assert r.low <= r.rating <= r.high
    # S2 scored more against the same keeper: its whole interval lies above S1's rating
    assert strikers[0].low > strikers[1].rating
    assert [k.name for k in keepers] == ["K"]
