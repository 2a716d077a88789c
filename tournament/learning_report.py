"""The learning experiment's output: its JSON, its markdown table and figure 7 with intervals.

``learning_json`` and ``write_outputs`` (``learning.md`` and one figure per variant)
are what ``arena experiment learning`` and ``learning-pool`` write;
``plot_block_intervals`` and ``rate_pct`` are also the paper report's
(``tournament.paper_report``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tournament.learning import Cell, Interval, striker_pair
from tournament.learning_diagnostics import Diagnostics
from tournament.plan import TournamentSpec
from tournament.results import BLOCK_SIZE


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
