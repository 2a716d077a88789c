"""Does BIS's online learning help? ``arena experiment learning`` (issue 13).

For each striker variant V the harness plays ``bis:V`` (learning, equations 13
and 14) and ``bis:V+no-update`` (the same striker with the updates off)
against every keeper, in one tournament: set i of every pairing has the same
seed (``plan.set_seed``), so the two strikers meet the same random streams and
the per-set difference of their success rates is a paired measurement. The
learning effect of V against a keeper is the mean of those differences over
the sets with its 95 % Student-t interval; figure 7's block curves get the same
interval per block of 5 trials.

The variant ``default`` is plain ``bis``. This module is the experiment and its
statistics (the spec, the paired cells, the intervals, ``pooled_sets`` for cells
stored by separate commands); ``tournament.learning_diagnostics`` replays sets for
BIS's counters, ``tournament.learning_report`` writes the JSON, markdown and figures.
The commands are ``arena experiment learning`` and ``arena experiment learning-pool``
(``arena_cli/commands/experiment.py``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from scipy.stats import t as student_t

from tournament.plan import TournamentSpec
from tournament.results import BLOCK_SIZE
from tournament.sets import SetRecord

DEFAULT_KEEPERS = (
    "hag",
    "strategic",
    "keeper-slow",
    "keeper-late",
    "keeper-hedge",
    "keeper-eager",
    # The keepers a person would try against BIS (issue 21).
    "keeper-still",
    "keeper-still-dive",
    "keeper-centre",
    "keeper-wander",
)
LEVEL = 0.95


def striker_pair(variant: str) -> tuple[str, str]:
    """The learning striker and its no-update control for a variant name.

    A part that changes only how beliefs are updated (``LEARNING_ONLY``: m8,
    exec-dt) does nothing without updates, so the control leaves it out: the
    control of ``m8`` is ``bis:no-update`` itself, played once.
    """
    from agents.bis.striker import LEARNING_ONLY

    if variant == "default":
        return ("bis", "bis:no-update")
    kept = [t for t in variant.split("+") if t not in LEARNING_ONLY]
    return (f"bis:{variant}", "bis:" + "+".join([*kept, "no-update"]))


def tournament_spec(
    variants: Sequence[str], keepers: Sequence[str], sets: int, trials: int, seed: int
) -> TournamentSpec:
    strikers = tuple(dict.fromkeys(name for v in variants for name in striker_pair(v)))
    return TournamentSpec(strikers, tuple(keepers), sets, trials, seed)


@dataclass(frozen=True, slots=True)
class Interval:
    """A mean with its two-sided Student-t interval over ``n`` values (nan when n < 2)."""

    mean: float
    low: float
    high: float
    n: int

    def to_json(self) -> dict[str, object]:
        def r(v: float) -> float | None:
            return None if math.isnan(v) else round(v, 6)

        return {"mean": r(self.mean), "ci95": [r(self.low), r(self.high)], "n": self.n}

    def pct(self) -> str:
        if math.isnan(self.low):
            return f"{100 * self.mean:+.1f}"
        return f"{100 * self.mean:+.1f} [{100 * self.low:+.1f}, {100 * self.high:+.1f}]"

    @property
    def above_zero(self) -> bool:
        return not math.isnan(self.low) and self.low > 0.0


def mean_interval(values: Sequence[float], level: float = LEVEL) -> Interval:
    """Mean and ``level`` Student-t interval: mean -+ t(n-1) * sd / sqrt(n)."""
    n = len(values)
    if n == 0:
        raise ValueError("no values")
    m = sum(values) / n
    if n < 2:
        return Interval(m, math.nan, math.nan, n)
    sd = math.sqrt(sum((v - m) ** 2 for v in values) / (n - 1))
    half = float(student_t.ppf(0.5 + level / 2, n - 1)) * sd / math.sqrt(n)
    return Interval(m, m - half, m + half, n)


def paired_difference(a: Sequence[float], b: Sequence[float], level: float = LEVEL) -> Interval:
    """The mean of a_i - b_i (paired by index) with its Student-t interval."""
    if len(a) != len(b):
        raise ValueError(f"paired samples differ in length: {len(a)} and {len(b)}")
    return mean_interval([x - y for x, y in zip(a, b, strict=True)], level)


def block_goals(s: SetRecord, block: int = BLOCK_SIZE) -> list[float]:
    """One set's success rate in each block of ``block`` trials."""
    return [
        sum(o == "goal" for o in s.outcomes[k : k + block]) / len(s.outcomes[k : k + block])
        for k in range(0, s.trials, block)
    ]


@dataclass(frozen=True, slots=True)
class Cell:
    """One variant against one keeper: its learning and no-update sets, paired by set index."""

    variant: str
    keeper: str
    learn: tuple[SetRecord, ...]
    control: tuple[SetRecord, ...]

    def rates(self, which: str) -> list[float]:
        sets = self.learn if which == "learn" else self.control
        return [s.goals / s.trials for s in sets]

    def effect(self) -> Interval:
        return paired_difference(self.rates("learn"), self.rates("control"))

    def rate(self, which: str) -> Interval:
        return mean_interval(self.rates(which))

    def blocks(self, which: str) -> list[Interval]:
        sets = self.learn if which == "learn" else self.control
        per_set = [block_goals(s) for s in sets]
        return [mean_interval([b[k] for b in per_set]) for k in range(len(per_set[0]))]

    def block_effect(self) -> list[Interval]:
        a = [block_goals(s) for s in self.learn]
        b = [block_goals(s) for s in self.control]
        return [paired_difference([x[k] for x in a], [y[k] for y in b]) for k in range(len(a[0]))]

    def rise(self, which: str) -> Interval:
        """Last block minus first block, paired within each set."""
        sets = self.learn if which == "learn" else self.control
        per_set = [block_goals(s) for s in sets]
        return paired_difference([b[-1] for b in per_set], [b[0] for b in per_set])

    def timeouts(self, which: str) -> int:
        sets = self.learn if which == "learn" else self.control
        return sum(o == "timeout" for s in sets for o in s.outcomes)

    def to_json(self) -> dict[str, object]:
        return {
            "variant": self.variant,
            "keeper": self.keeper,
            "strikers": list(striker_pair(self.variant)),
            "sets": len(self.learn),
            "learn": self.rate("learn").to_json(),
            "no_update": self.rate("control").to_json(),
            "effect": self.effect().to_json(),
            "blocks_learn": [i.to_json() for i in self.blocks("learn")],
            "blocks_no_update": [i.to_json() for i in self.blocks("control")],
            "blocks_effect": [i.to_json() for i in self.block_effect()],
            "rise_learn": self.rise("learn").to_json(),
            "rise_no_update": self.rise("control").to_json(),
            "timeouts": {"learn": self.timeouts("learn"), "no_update": self.timeouts("control")},
        }


def cells(variants: Sequence[str], keepers: Sequence[str], sets: Sequence[SetRecord]) -> list[Cell]:
    """Pair the stored sets: per (variant, keeper), learning and control by set index."""
    by: dict[tuple[str, str], dict[int, SetRecord]] = {}
    for s in sets:
        by.setdefault((s.striker, s.keeper), {})[s.set_index] = s
    out = []
    for v in variants:
        learn_name, control_name = striker_pair(v)
        for k in keepers:
            a, b = by.get((learn_name, k), {}), by.get((control_name, k), {})
            common = sorted(set(a) & set(b))
            if not common:
                continue
            out.append(Cell(v, k, tuple(a[i] for i in common), tuple(b[i] for i in common)))
    return out


def pooled_sets(paths: Sequence[str | Path], seed: int, trials: int, sets: int) -> list[SetRecord]:
    """Every stored set of seed ``seed`` (``trials`` a set, index < ``sets``) in these databases.

    Set i of any tournament seeded ``seed`` has the seed ``set_seed(seed, i)``,
    so cells played by separate commands (or a control stored by an earlier
    run) pair up. A pairing stored twice must have the same outcomes, else
    ValueError: the two were not played by the same code. Tournaments with a
    time limit or their own templates are other conditions and are left out.
    """
    from tournament.store import Records

    by: dict[tuple[str, str, int], SetRecord] = {}
    for path in paths:
        with Records(path) as records:
            names = [row[0] for row in records.db.execute("SELECT name FROM tournament_runs")]
            for name in names:
                spec = records.spec_of(name)
                if spec is None or (spec.seed, spec.trials) != (seed, trials):
                    continue
                if spec.time_limit_s is not None or spec.templates is not None:
                    continue  # other conditions than the experiment's
                for s in records.sets_of(name):
                    if s.set_index >= sets:
                        continue
                    key = (s.striker, s.keeper, s.set_index)
                    old = by.setdefault(key, s)
                    if old.outcomes != s.outcomes:
                        raise ValueError(
                            f"{s.striker} vs {s.keeper}, set {s.set_index}: stored twice with "
                            f"different outcomes ({old.tournament} and {s.tournament} in {path})"
                        )
    return sorted(by.values(), key=lambda s: (s.striker, s.keeper, s.set_index))
