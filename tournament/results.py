"""The JSON forms of a tournament's results, built from its stored sets.

Single pairing (the form of issue 4)::

    {"striker", "keeper", "seed", "sets": [{"index", "goals", "trials", "outcomes"}],
     "success_rate_mean", "success_rate_std", "block_size": 5, "block_rates"}

``success_rate_mean`` and ``success_rate_std`` are the mean and the sample
standard deviation (ddof = 1; 0 for a single set) of the per-set success rates,
as the paper's Table 1 reports them; ``block_rates[k]`` is the success rate of
trials 5k+1..5k+5, averaged over the sets (figure 7). A field of pairings gives
``{"seed", "pairings": [...each in the single form...], "summary"}``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from tournament.plan import TournamentSpec
from tournament.ratings import bootstrap_ratings, wilson_interval
from tournament.sets import SetRecord

BLOCK_SIZE = 5


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    n = len(values)
    if n == 0:
        return (0.0, 0.0)
    m = sum(values) / n
    if n == 1:
        return (m, 0.0)
    return (m, math.sqrt(sum((v - m) ** 2 for v in values) / (n - 1)))


def block_rates(sets: Sequence[SetRecord], block: int = BLOCK_SIZE) -> list[float]:
    """Success rate of each block of ``block`` trials, averaged over the sets."""
    if not sets:
        return []
    trials = max(s.trials for s in sets)
    out = []
    for k in range(math.ceil(trials / block)):
        rates = []
        for s in sets:
            chunk = s.outcomes[k * block : (k + 1) * block]
            if chunk:
                rates.append(sum(o == "goal" for o in chunk) / len(chunk))
        out.append(round(sum(rates) / len(rates), 6))
    return out


def pairing_json(
    striker: str, keeper: str, seed: int, sets: Sequence[SetRecord]
) -> dict[str, object]:
    ordered = sorted(sets, key=lambda s: s.set_index)
    mean, std = mean_std([s.goals / s.trials for s in ordered])
    return {
        "striker": striker,
        "keeper": keeper,
        "seed": seed,
        "sets": [
            {
                "index": s.set_index,
                "goals": s.goals,
                "trials": s.trials,
                "outcomes": list(s.outcomes),
            }
            for s in ordered
        ],
        "success_rate_mean": round(mean, 6),
        "success_rate_std": round(std, 6),
        "block_size": BLOCK_SIZE,
        "block_rates": block_rates(ordered),
    }


def grouped(
    spec: TournamentSpec, sets: Sequence[SetRecord]
) -> list[tuple[str, str, list[SetRecord]]]:
    by_pairing: dict[int, list[SetRecord]] = {}
    for s in sets:
        by_pairing.setdefault(s.pairing, []).append(s)
    return [(st, kp, by_pairing.get(p, [])) for p, (st, kp) in enumerate(spec.pairings)]


def summary_json(spec: TournamentSpec, sets: Sequence[SetRecord]) -> dict[str, object]:
    rows = []
    for striker, keeper, ss in grouped(spec, sets):
        goals = sum(s.goals for s in ss)
        trials = sum(s.trials for s in ss)
        lo, hi = wilson_interval(goals, trials) if trials else (0.0, 1.0)
        rows.append(
            {
                "striker": striker,
                "keeper": keeper,
                "goals": goals,
                "trials": trials,
                "success_rate": round(goals / trials, 6) if trials else None,
                "wilson95": [round(lo, 6), round(hi, 6)],
            }
        )
    point, strikers, keepers = bootstrap_ratings(
        [(s.striker, s.keeper, s.goals, s.trials) for s in sets], seed=spec.seed
    )
    return {
        "pairings": rows,
        "ratings": {
            "model": "bradley-terry: logit P(goal) = offset + striker - keeper",
            "offset": round(point.offset, 4),
            "strikers": [r.to_json() for r in strikers],
            "keepers": [r.to_json() for r in keepers],
        },
    }


def tournament_json(spec: TournamentSpec, sets: Sequence[SetRecord]) -> dict[str, object]:
    """The single-pairing form for one pairing, else pairings plus a summary."""
    groups = grouped(spec, sets)
    if len(groups) == 1:
        striker, keeper, ss = groups[0]
        return pairing_json(striker, keeper, spec.seed, ss)
    return {
        "seed": spec.seed,
        "pairings": [pairing_json(s, k, spec.seed, ss) for s, k, ss in groups],
        "summary": summary_json(spec, sets),
    }
