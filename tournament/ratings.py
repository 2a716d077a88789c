"""Statistics of a tournament: Wilson intervals and per-role Bradley-Terry ratings.

Ratings. A trial is a game between striker i and keeper j that the striker wins
by scoring. The Bradley-Terry model for two separate populations (a Rasch
model) is

    logit P(goal | i, j) = c + a_i - b_j,    sum_i a_i = 0,  sum_j b_j = 0,

so strikers are rated among strikers (a_i), keepers among keepers (b_j, higher
is a better keeper), and c is the log-odds of a goal between an average striker
and an average keeper. It is fitted by maximum likelihood with a tiny ridge
term (``RIDGE``) that keeps the fit finite when a pairing is all goals or all
saves; the sums are then centred, which leaves every prediction unchanged.
Intervals come from a bootstrap that resamples the sets of each pairing (the
set is the independent unit: an agent learns within a set).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from scipy.special import expit

Z95 = 1.959963984540054  # the 97.5% quantile of the standard normal
RIDGE = 1e-3
BOOTSTRAP = 200


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval for a binomial proportion (95% by default)."""
    if n <= 0:
        raise ValueError("n must be >= 1")
    if not 0 <= successes <= n:
        raise ValueError("successes must be in 0..n")
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n))
    # At 0 or n successes the bound is exactly 0 or 1; rounding would leave a speck.
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


@dataclass(frozen=True, slots=True)
class Ratings:
    offset: float  # c
    strikers: dict[str, float]  # a_i
    keepers: dict[str, float]  # b_j


@dataclass(frozen=True, slots=True)
class Game:
    """Aggregated trials of one pairing."""

    striker: str
    keeper: str
    goals: int
    trials: int


def fit_bradley_terry(games: Sequence[Game], ridge: float = RIDGE) -> Ratings:
    strikers = sorted({g.striker for g in games})
    keepers = sorted({g.keeper for g in games})
    si = {n: i for i, n in enumerate(strikers)}
    ki = {n: i for i, n in enumerate(keepers)}
    ns, nk = len(strikers), len(keepers)
    s_idx = np.array([si[g.striker] for g in games])
    k_idx = np.array([ki[g.keeper] for g in games])
    wins = np.array([g.goals for g in games], dtype=float)
    n = np.array([g.trials for g in games], dtype=float)

    def nll(theta: np.ndarray) -> tuple[float, np.ndarray]:
        c, a, b = theta[0], theta[1 : 1 + ns], theta[1 + ns :]
        eta = c + a[s_idx] - b[k_idx]
        # -log L = sum n*log(1+e^eta) - wins*eta, written stably.
        f = float(np.sum(n * np.logaddexp(0.0, eta) - wins * eta))
        r = n * expit(eta) - wins  # d(-log L)/d eta
        grad = np.empty_like(theta)
        grad[0] = r.sum()
        grad[1 : 1 + ns] = np.bincount(s_idx, weights=r, minlength=ns)
        grad[1 + ns :] = -np.bincount(k_idx, weights=r, minlength=nk)
        f += 0.5 * ridge * float(theta @ theta)
        grad += ridge * theta
        return f, grad

    res = minimize(nll, np.zeros(1 + ns + nk), jac=True, method="L-BFGS-B")
    c, a, b = res.x[0], res.x[1 : 1 + ns], res.x[1 + ns :]
    c = c + a.mean() - b.mean()
    a = a - a.mean()
    b = b - b.mean()
    return Ratings(
        float(c),
        {n_: float(v) for n_, v in zip(strikers, a, strict=True)},
        {n_: float(v) for n_, v in zip(keepers, b, strict=True)},
    )


@dataclass(frozen=True, slots=True)
class RatedAgent:
    name: str
    rating: float
    low: float
    high: float

    def to_json(self) -> dict[str, object]:
        return {
            "name": self.name,
            "rating": round(self.rating, 4),
            "ci95": [round(self.low, 4), round(self.high, 4)],
        }


def bootstrap_ratings(
    sets: Sequence[tuple[str, str, int, int]],
    replicates: int = BOOTSTRAP,
    seed: int = 0,
) -> tuple[Ratings, list[RatedAgent], list[RatedAgent]]:
    """Fit on ``sets`` of (striker, keeper, goals, trials); 95% percentile intervals by bootstrap.

    Each replicate resamples, with replacement, the sets of every pairing.
    """
    by_pair: dict[tuple[str, str], list[tuple[int, int]]] = {}
    for s, k, goals, trials in sets:
        by_pair.setdefault((s, k), []).append((goals, trials))

    def games_of(sample: dict[tuple[str, str], list[tuple[int, int]]]) -> list[Game]:
        return [
            Game(s, k, sum(g for g, _ in v), sum(t for _, t in v)) for (s, k), v in sample.items()
        ]

    point = fit_bradley_terry(games_of(by_pair))
    rng = np.random.default_rng(seed)
    draws_s: dict[str, list[float]] = {n: [] for n in point.strikers}
    draws_k: dict[str, list[float]] = {n: [] for n in point.keepers}
    for _ in range(replicates):
        sample = {
            pair: [v[int(i)] for i in rng.integers(0, len(v), len(v))]
            for pair, v in by_pair.items()
        }
        fit = fit_bradley_terry(games_of(sample))
        for n_, v in fit.strikers.items():
            draws_s[n_].append(v)
        for n_, v in fit.keepers.items():
            draws_k[n_].append(v)

    def rated(point_map: dict[str, float], draws: dict[str, list[float]]) -> list[RatedAgent]:
        out = []
        for n_, v in point_map.items():
            lo, hi = np.percentile(draws[n_], [2.5, 97.5]) if replicates else (v, v)
            out.append(RatedAgent(n_, v, float(lo), float(hi)))
        return sorted(out, key=lambda r: (-r.rating, r.name))

    return point, rated(point.strikers, draws_s), rated(point.keepers, draws_k)
