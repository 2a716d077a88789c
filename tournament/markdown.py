"""A tournament's markdown report: the striker-by-keeper table, ratings and plots.

Plots are drawn with matplotlib's Agg backend (no display) at a low DPI so each
PNG stays well under 200 KB.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from tournament.plan import TournamentSpec
from tournament.ratings import wilson_interval
from tournament.results import BLOCK_SIZE, block_rates, grouped, summary_json
from tournament.sets import SetRecord

DPI = 80


def save(fig: plt.Figure, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def plot_rate_matrix(spec: TournamentSpec, sets: Sequence[SetRecord], path: Path) -> None:
    m = np.full((len(spec.strikers), len(spec.keepers)), np.nan)
    for striker, keeper, ss in grouped(spec, sets):
        trials = sum(s.trials for s in ss)
        if trials:
            m[spec.strikers.index(striker), spec.keepers.index(keeper)] = (
                sum(s.goals for s in ss) / trials
            )
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * len(spec.keepers), 1.2 + 0.45 * len(spec.strikers)))
    im = ax.imshow(m * 100, cmap="viridis", vmin=0, vmax=100, aspect="auto")
    ax.set_xticks(range(len(spec.keepers)), spec.keepers)
    ax.set_yticks(range(len(spec.strikers)), spec.strikers)
    ax.set_xlabel("keeper")
    ax.set_ylabel("striker")
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            if not np.isnan(m[i, j]):
                ax.text(j, i, f"{m[i, j]:.0%}", ha="center", va="center", color="w", fontsize=8)
    fig.colorbar(im, ax=ax, label="success rate (%)")
    save(fig, path)


def plot_learning_curves(
    curves: Sequence[tuple[str, list[float]]],
    path: Path,
    reference: tuple[str, float] | None = None,
    title: str = "",
) -> None:
    """Success rate per block of five trials (figure 7)."""
    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    for label, rates in curves:
        blocks = [f"{BLOCK_SIZE * k + 1}-{BLOCK_SIZE * (k + 1)}" for k in range(len(rates))]
        ax.plot(blocks, [100 * r for r in rates], marker="o", label=label)
    if reference is not None:
        ax.axhline(100 * reference[1], color="k", ls="--", lw=1, label=reference[0])
    ax.set_xlabel("trials")
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 100)
    if title:
        ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    save(fig, path)


def write_tournament_report(
    out_dir: str | Path, name: str, spec: TournamentSpec, sets: Sequence[SetRecord]
) -> Path:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summary_json(spec, sets)
    plot_rate_matrix(spec, sets, out / "success_rates.png")
    curves = [(f"{s} vs {k}", block_rates(ss)) for s, k, ss in grouped(spec, sets)]
    plot_learning_curves(curves, out / "learning_curves.png")
    totals = {
        (st, kp): (sum(x.goals for x in ss), sum(x.trials for x in ss))
        for st, kp, ss in grouped(spec, sets)
    }
    lines = [
        f"# Tournament {name}",
        "",
        f"{len(spec.strikers)} strikers x {len(spec.keepers)} keepers, {spec.sets} sets of "
        f"{spec.trials} trials per pairing, seed {spec.seed}.",
        "",
        "## Success rate of the striker (goals / trials, 95% Wilson interval)",
        "",
        "| striker \\ keeper | " + " | ".join(spec.keepers) + " |",
        "|---|" + "---|" * len(spec.keepers),
    ]
    for s in spec.strikers:
        cells = []
        for k in spec.keepers:
            goals, trials = totals[(s, k)]
            if not trials:
                cells.append("-")
                continue
            lo, hi = wilson_interval(goals, trials)
            cells.append(
                f"{goals}/{trials} ({100 * goals / trials:.1f}%, {100 * lo:.1f}-{100 * hi:.1f})"
            )
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    ratings = summary["ratings"]
    assert isinstance(ratings, dict)
    lines += [
        "",
        "![success rates](success_rates.png)",
        "",
        "## Ratings (Bradley-Terry, 95% bootstrap intervals over sets)",
        "",
        f"logit P(goal) = {ratings['offset']} + striker - keeper; each role centred on 0.",
        "",
        "| role | agent | rating | 95% interval |",
        "|---|---|---|---|",
    ]
    for role in ("strikers", "keepers"):
        for r in ratings[role]:
            lo, hi = r["ci95"]
            lines.append(
                f"| {role[:-1]} | {r['name']} | {r['rating']:+.2f} | {lo:+.2f} to {hi:+.2f} |"
            )
    lines += [
        "",
        "## Learning curves (success rate per block of 5 trials, averaged over sets)",
        "",
        "![learning curves](learning_curves.png)",
        "",
    ]
    path = out / "tournament.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
