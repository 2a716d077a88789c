"""Does BIS's online learning help? ``arena experiment learning`` (issue 13).

For each striker variant V the harness plays ``bis:V`` (learning, equations 13
and 14) and ``bis:V+no-update`` (the same striker with the updates off)
against every keeper, in one tournament: set i of every pairing has the same
seed (``plan.set_seed``), so the two strikers meet the same random streams and
the per-set difference of their success rates is a paired measurement. The
learning effect of V against a keeper is the mean of those differences over
the sets with its 95 % Student-t interval; figure 7's block curves get the same
interval per block of 5 trials.

``diagnose`` replays the first sets of each pairing in-process (the same seeds,
so the same trials; the outcomes are checked against the stored ones) and
reads BIS's per-trial counters: sampled sequences that reach a target region,
decisions taken by the fallback, tactics whose reached region was the expected
one. The variant ``default`` is plain ``bis``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from scipy.stats import t as student_t

from tournament.plan import SetTask, TournamentSpec, tasks_of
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


# --- diagnostics: BIS's counters over the set ------------------------------------------


def diagnose_set(task: SetTask) -> tuple[str, str, int, tuple[str, ...], list[dict[str, int]]]:
    """Replay one set in this process; the outcomes and BIS's per-trial counters."""
    from agents.bis.striker import BisStriker
    from agents.registry import make_agent
    from arena_core.rollout import iter_set
    from arena_core.types import Role
    from tournament.sets import set_config

    striker = make_agent(task.striker, Role.STRIKER)
    keeper = make_agent(task.keeper, Role.KEEPER)
    cfg = set_config(task, striker, keeper)
    outcomes = tuple(
        p.result.outcome.value
        for p in iter_set(striker, keeper, task.trials, task.seed, cfg, keep_annotations=False)
    )
    assert isinstance(striker, BisStriker)
    return task.striker, task.keeper, task.set_index, outcomes, list(striker.diagnostics)


@dataclass(frozen=True, slots=True)
class Diagnostics:
    """BIS's counters per block of 5 trials, summed over the replayed sets of one pairing."""

    striker: str
    keeper: str
    sets: int
    blocks: tuple[dict[str, float], ...]  # reaching (of N_S), fallback, expected_reached
    matches_stored: bool

    def to_json(self) -> dict[str, object]:
        return {
            "striker": self.striker,
            "keeper": self.keeper,
            "sets": self.sets,
            "blocks": [{k: round(v, 4) for k, v in b.items()} for b in self.blocks],
            "outcomes_match_stored_sets": self.matches_stored,
        }


def diagnose(
    name: str,
    spec: TournamentSpec,
    stored: Sequence[SetRecord],
    n_sets: int,
    workers: int,
    n_s: int = 20,
) -> list[Diagnostics]:
    """Replay sets 0..n_sets-1 of every pairing (``workers`` processes) and sum the counters."""
    tasks = [t for t in tasks_of(name, spec) if t.set_index < n_sets]
    if not tasks:
        return []
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            rows = list(pool.map(diagnose_set, tasks))
    else:
        rows = [diagnose_set(t) for t in tasks]
    outcomes = {(s.striker, s.keeper, s.set_index): s.outcomes for s in stored}
    by: dict[tuple[str, str], list[tuple[int, tuple[str, ...], list[dict[str, int]]]]] = {}
    for striker, keeper, index, outs, diag in rows:
        by.setdefault((striker, keeper), []).append((index, outs, diag))
    out = []
    for (striker, keeper), played in by.items():
        same = all(outcomes.get((striker, keeper, i), outs) == outs for i, outs, _ in played)
        n_blocks = math.ceil(spec.trials / BLOCK_SIZE)
        blocks = []
        for k in range(n_blocks):
            tot: dict[str, int] = {}
            for _, _, diag in played:
                for trial in diag[k * BLOCK_SIZE : (k + 1) * BLOCK_SIZE]:
                    for key, v in trial.items():
                        tot[key] = tot.get(key, 0) + v
            dec = max(1, tot.get("decisions", 0))
            tac = max(1, tot.get("tactics", 0))
            blocks.append(
                {
                    "reaching": tot.get("reaching", 0) / dec,
                    "reaching_of": float(n_s),
                    "fallback": tot.get("fallbacks", 0) / dec,
                    "expected_reached": tot.get("reached", 0) / tac,
                    "tactics_per_trial": tot.get("tactics", 0) / max(1, BLOCK_SIZE * len(played)),
                }
            )
        out.append(Diagnostics(striker, keeper, len(played), tuple(blocks), same))
    return sorted(out, key=lambda d: (spec.strikers.index(d.striker), d.keeper))


# --- output --------------------------------------------------------------------------


def learning_json(
    spec: TournamentSpec,
    variants: Sequence[str],
    found: Sequence[Cell],
    diagnostics: Sequence[Diagnostics] = (),
) -> dict[str, Any]:
    return {
        "experiment": "learning",
        "variants": list(variants),
        "keepers": list(spec.keepers),
        "sets": spec.sets,
        "trials": spec.trials,
        "seed": spec.seed,
        "block_size": BLOCK_SIZE,
        "interval": "95% Student-t over sets; effect = paired per-set difference",
        "cells": [c.to_json() for c in found],
        "diagnostics": [d.to_json() for d in diagnostics],
    }


def rate_pct(i: Interval) -> str:
    if math.isnan(i.low):
        return f"{100 * i.mean:.1f}%"
    return f"{100 * i.mean:.1f}% [{100 * i.low:.1f}, {100 * i.high:.1f}]"


def markdown(
    spec: TournamentSpec,
    variants: Sequence[str],
    found: Sequence[Cell],
    diagnostics: Sequence[Diagnostics] = (),
    figures: Sequence[str] = (),
) -> str:
    lines = [
        "# BIS online learning: learning minus no-update, paired over sets",
        "",
        f"{spec.sets} sets of {spec.trials} trials per cell, seed {spec.seed}; set i of every "
        "pairing has the same seed. Intervals: 95% Student-t over the sets; the effect is the "
        "mean per-set difference (learning minus no-update) in points.",
        "",
        "| variant | keeper | learning | no-update | effect (points) | 95% above 0 | "
        "last - first block, learning | last - first, no-update | timeouts |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in found:
        e = c.effect()
        lines.append(
            f"| {c.variant} | {c.keeper} | {rate_pct(c.rate('learn'))} | "
            f"{rate_pct(c.rate('control'))} "
            f"| {e.pct()} | {'yes' if e.above_zero else 'no'} | {c.rise('learn').pct()} | "
            f"{c.rise('control').pct()} | {c.timeouts('learn')}, {c.timeouts('control')} |"
        )
    lines += ["", "## Figure 7: success per block of 5 trials (learning / no-update)", ""]
    if found:
        n_blocks = len(found[0].blocks("learn"))
        head = " | ".join(f"{BLOCK_SIZE * k + 1}-{BLOCK_SIZE * (k + 1)}" for k in range(n_blocks))
        lines += [f"| variant | keeper | {head} |", "|---|---|" + "---|" * n_blocks]
        for c in found:
            cols = [
                f"{100 * a.mean:.0f} / {100 * b.mean:.0f}"
                for a, b in zip(c.blocks("learn"), c.blocks("control"), strict=True)
            ]
            lines.append(f"| {c.variant} | {c.keeper} | " + " | ".join(cols) + " |")
        lines.append("")
    lines += [f"![{f}]({f})" for f in figures]
    if diagnostics:
        lines += [
            "",
            "## Diagnostics per block of 5 trials (replayed sets)",
            "",
            "reaching: sampled sequences (of N_S = 20) whose last expected region is a target; "
            "fallback: decisions taken by the fallback; expected = reached: tactics whose reached "
            "region was the expected one.",
            "",
            "| striker | keeper | sets | reaching | fallback | expected = reached | "
            "tactics per trial |",
            "|---|---|---|---|---|---|---|",
        ]
        for d in diagnostics:

            def col(key: str, scale: float, fmt: str, d: Diagnostics = d) -> str:
                return ", ".join(format(scale * b[key], fmt) for b in d.blocks)

            lines.append(
                f"| {d.striker} | {d.keeper} | {d.sets} | {col('reaching', 1, '.1f')} | "
                f"{col('fallback', 100, '.0f')}% | {col('expected_reached', 1, '.2f')} | "
                f"{col('tactics_per_trial', 1, '.0f')} |"
            )
        if not all(d.matches_stored for d in diagnostics):
            lines += ["", "WARNING: a replayed set did not give its stored outcomes."]
    return "\n".join(lines) + "\n"


def plot_block_intervals(
    panels: Sequence[tuple[str, Sequence[tuple[str, Sequence[Interval]]]]],
    path: Path,
    title: str = "",
) -> None:
    """Figure 7 with intervals: one panel per keeper, a curve with 95% bars per striker."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tournament.markdown import save

    fig, axes = plt.subplots(
        1, len(panels), figsize=(3.2 * len(panels) + 0.6, 3.3), sharey=True, squeeze=False
    )
    for ax, (panel, curves) in zip(axes[0], panels, strict=True):
        for j, (label, ivs) in enumerate(curves):
            x = [k + (j - (len(curves) - 1) / 2) * 0.08 for k in range(len(ivs))]
            m = [100 * i.mean for i in ivs]
            lo = [0.0 if math.isnan(i.low) else 100 * (i.mean - i.low) for i in ivs]
            hi = [0.0 if math.isnan(i.high) else 100 * (i.high - i.mean) for i in ivs]
            ax.errorbar(x, m, yerr=[lo, hi], marker="o", capsize=3, label=label)
        n = max(len(ivs) for _, ivs in curves)
        ax.set_xticks(range(n), [f"{BLOCK_SIZE * k + 1}-{BLOCK_SIZE * (k + 1)}" for k in range(n)])
        ax.set_title(panel, fontsize=9)
        ax.set_xlabel("trials")
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("success rate (%), 95% interval")
    axes[0][0].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    save(fig, path)


def write_outputs(
    out_dir: Path,
    spec: TournamentSpec,
    variants: Sequence[str],
    found: Sequence[Cell],
    diagnostics: Sequence[Diagnostics] = (),
) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = []
    for v in variants:
        vc = [c for c in found if c.variant == v]
        if not vc:
            continue
        learn, control = striker_pair(v)
        name = f"learning_{v.replace('+', '_')}.png"
        plot_block_intervals(
            [(c.keeper, [(learn, c.blocks("learn")), (control, c.blocks("control"))]) for c in vc],
            out_dir / name,
            f"Figure 7, {learn} and {control}",
        )
        figures.append(name)
    path = out_dir / "learning.md"
    path.write_text(markdown(spec, variants, found, diagnostics, figures), encoding="utf-8")
    return path


def pool_main(argv: Sequence[str] | None = None) -> int:
    """``python -m tournament.learning DB... --variants V --keepers K``: cells from stored sets.

    Plays nothing: pairs the sets that ``arena experiment learning`` or
    ``arena tournament`` runs stored in the given databases (``pooled_sets``)
    and writes the same JSON and markdown as the harness.
    """
    import argparse
    import json
    import sys

    p = argparse.ArgumentParser(prog="python -m tournament.learning", description=pool_main.__doc__)
    p.add_argument("db", nargs="+", help="databases to read the sets from")
    p.add_argument("--variants", required=True, help="comma-separated, as the harness's")
    p.add_argument("--keepers", default=",".join(DEFAULT_KEEPERS))
    p.add_argument("--sets", type=int, default=20)
    p.add_argument("--trials", type=int, default=25)
    p.add_argument("--seed", type=int, default=2026)
    p.add_argument("--json", metavar="PATH")
    p.add_argument("--out", metavar="DIR")
    args = p.parse_args(argv)
    variants, keepers = args.variants.split(","), args.keepers.split(",")
    try:
        pooled = pooled_sets(args.db, args.seed, args.trials, args.sets)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    found = cells(variants, keepers, pooled)
    spec = TournamentSpec(
        tuple(dict.fromkeys(n for v in variants for n in striker_pair(v))),
        tuple(keepers),
        args.sets,
        args.trials,
        args.seed,
    )
    for c in found:
        short = " (fewer sets)" if len(c.learn) < args.sets else ""
        print(f"{c.variant} vs {c.keeper}: {len(c.learn)} sets{short}, learning "
              f"{100 * c.rate('learn').mean:.1f}%, no-update {100 * c.rate('control').mean:.1f}%, "
              f"effect {c.effect().pct()} points")  # fmt: skip
    if args.json:
        text = json.dumps(learning_json(spec, variants, found), indent=2)
        Path(args.json).write_text(text + "\n", encoding="utf-8")
    if args.out:
        print(f"report: {write_outputs(Path(args.out), spec, variants, found)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(pool_main())
