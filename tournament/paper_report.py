"""``arena report``'s markdown and plots: our Table 1 beside the paper's, figures 7 and 8."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from tournament.learning import Cell
from tournament.learning_report import plot_block_intervals, rate_pct
from tournament.markdown import plot_learning_curves, save
from tournament.paper import DIVE_REACH_M, Outcome, d_star_histogram, experiments
from tournament.ratings import wilson_interval


def _by_key(outcomes: Sequence[Outcome]) -> dict[str, Outcome]:
    return {o.experiment.key: o for o in outcomes}


def plot_d_star(o: Outcome, path: Path) -> bool:
    return plot_d_star_series(o.d_star_series(), o.experiment.label, path)


def plot_d_star_series(
    series: Sequence[Sequence[tuple[float, float]]], label: str, path: Path
) -> bool:
    """Figure 8: the heat map of d* over time of ``series`` ((t, d*) per trial); False if empty."""
    series = [s for s in series if s]
    if not series:
        return False
    t_last = max(s[-1][0] for s in series)
    pct, t_edges, d_edges = d_star_histogram(series, t_max=min(30.0, t_last + 0.25))
    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    mesh = ax.pcolormesh(t_edges, d_edges, pct, cmap="hot_r", vmin=0, vmax=max(1.0, pct.max()))
    ax.axhline(DIVE_REACH_M, color="k", ls=":", lw=1.5, label="d = 270 mm")
    ax.set_xlabel("time in trial, until the kick (s)")
    ax.set_ylabel("d* (m)")
    ax.set_title(f"{label} ({len(series)} trials)", fontsize=10)
    ax.legend(fontsize=7, loc="upper right")
    fig.colorbar(mesh, ax=ax, label="% of trials")
    save(fig, path)
    return True


def _table1(by: dict[str, Outcome]) -> list[str]:
    lines = [
        "| interaction (striker vs keeper) | ours: goals | ours: mean success | ours: std | "
        "paper | paper: goals | paper: mean | paper: std |",
        "|---|---|---|---|---|---|---|---|",
    ]
    paper_names = {
        "hcs-hag": "HCSs vs HAG",
        "bis-hag": "ISS vs HAG",
        "bis-strategic": "ISS vs EHCG",
    }
    plan = {e.key: e for e in experiments(quick=False)}
    for key, paper_name in paper_names.items():
        p = plan[key].paper
        assert p is not None
        paper_cells = f"{paper_name} | {p.goals}/{p.trials} | {p.mean_pct:.2f}% | ±{p.std_pct:.2f}%"
        o = by.get(key)
        if o is None or o.skipped or not o.trials:
            why = "not selected" if o is None else "not run"
            lines.append(f"| {plan[key].label} | {why} | - | - | {paper_cells} |")
            continue
        m, s = o.mean_std_pct()
        lines.append(
            f"| {o.experiment.label} | {o.goals}/{o.trials} | {m:.2f}% | ±{s:.2f}% "
            f"| {paper_cells} |"
        )
    return lines


def _rows(outcomes: Sequence[Outcome]) -> list[str]:
    lines = [
        "| experiment | goals | mean success | std | 95% Wilson | mean final d* | d* > 270 mm |",
        "|---|---|---|---|---|---|---|",
    ]
    for o in outcomes:
        if o.skipped or not o.trials:
            lines.append(f"| {o.experiment.label} | not run | | | | | |")
            continue
        m, s = o.mean_std_pct()
        lo, hi = wilson_interval(o.goals, o.trials)
        ds = o.final_d_stars()
        d_mean = f"{sum(ds) / len(ds):.3f} m" if ds else "-"
        d_over = f"{100 * sum(d > DIVE_REACH_M for d in ds) / len(ds):.0f}%" if ds else "-"
        lines.append(
            f"| {o.experiment.label} | {o.goals}/{o.trials} | {m:.2f}% | ±{s:.2f}% | "
            f"{100 * lo:.1f}-{100 * hi:.1f}% | {d_mean} | {d_over} |"
        )
    return lines


def _targets(by: dict[str, Outcome]) -> list[str]:
    def ran(*keys: str) -> bool:
        return all(k in by and not by[k].skipped and by[k].trials for k in keys)

    lines = []
    if ran("bis-hag"):
        m, s = by["bis-hag"].mean_std_pct()
        ok = m >= 55.0 and s <= 8.0
        lines.append(
            f"- BIS vs HAG mean >= 55% with std <= 8 points: {m:.2f}% ±{s:.2f} -> "
            f"{'met' if ok else 'NOT met'}"
        )
    else:
        lines.append("- BIS vs HAG >= 55%: could not run (BIS not registered)")
    if ran("bis-hag", "hcs-hag"):
        b, h = by["bis-hag"].mean_std_pct()[0], by["hcs-hag"].mean_std_pct()[0]
        lines.append(
            f"- BIS above the human-model mean: {b:.2f}% vs {h:.2f}% -> "
            f"{'met' if b > h else 'NOT met'}"
        )
    else:
        lines.append("- BIS above the human-model mean: could not run")
    for key in ("nou-hag", "rnd-hag"):
        if ran("bis-hag", key):
            b, a = by["bis-hag"].mean_std_pct()[0], by[key].mean_std_pct()[0]
            lines.append(
                f"- BIS above '{by[key].experiment.label}': {b:.2f}% vs {a:.2f}% -> "
                f"{'met' if b > a else 'NOT met'}"
            )
        else:
            lines.append(f"- BIS above ablation {key}: could not run")
    for key in ("bis-hag", "bis-strategic"):
        if ran(key):
            br = by[key].block_rates()
            ok = len(br) >= 2 and br[-1] > br[0]
            lines.append(
                f"- learning, {by[key].experiment.label}: first block {100 * br[0]:.1f}%, last "
                f"block {100 * br[-1]:.1f}% -> {'met' if ok else 'NOT met'}"
            )
        else:
            lines.append(f"- learning, {key}: could not run")
    return lines


LEARNING_PAIRS = (
    ("HAG", "bis-hag", "nou-hag"),
    ("strategic keeper", "bis-strategic", "nou-strategic"),
)


def _learning_intervals(by: dict[str, Outcome], out: Path) -> list[str]:
    """Figure 7 with 95% intervals: bis and bis:no-update side by side, per keeper.

    The experiments share the seed, so set i of ``bis`` and of ``bis:no-update``
    against a keeper have the same seed: their difference is paired by set.
    """
    panels = []
    rows = []
    for keeper, learn_key, control_key in LEARNING_PAIRS:
        a, b = by.get(learn_key), by.get(control_key)
        if a is None or b is None or a.skipped or b.skipped or not a.sets or not b.sets:
            continue
        ia = {s.set_index: s for s in a.sets}
        ib = {s.set_index: s for s in b.sets}
        common = sorted(set(ia) & set(ib))
        cell = Cell("default", keeper, tuple(ia[i] for i in common), tuple(ib[i] for i in common))
        panels.append(
            (keeper, [("bis", cell.blocks("learn")), ("bis:no-update", cell.blocks("control"))])
        )
        rows.append(
            f"| {keeper} | {len(common)} | {rate_pct(cell.rate('learn'))} | "
            f"{rate_pct(cell.rate('control'))} | {cell.effect().pct()} | "
            f"{cell.rise('learn').pct()} | {cell.rise('control').pct()} |"
        )
    if not panels:
        return []
    plot_block_intervals(
        panels, out / "figure7_intervals.png", "Figure 7: bis and bis:no-update, 95% intervals"
    )
    return [
        "## Figure 7 with 95% intervals: `bis` and `bis:no-update`",
        "",
        "![figure 7 with intervals](figure7_intervals.png)",
        "",
        "Points: success (%) with 95% Student-t intervals over the sets; set i of both strikers "
        "has the same seed, so the learning effect is the paired per-set difference. "
        "`arena experiment learning` measures it with more sets and more keepers.",
        "",
        "| keeper | sets | `bis` | `bis:no-update` | learning effect (points) | "
        "last - first block, `bis` | last - first, `bis:no-update` |",
        "|---|---|---|---|---|---|---|",
        *rows,
        "",
    ]


def write_paper_report(out_dir: str | Path, outcomes: Sequence[Outcome], quick: bool) -> Path:
    """The paper's report (markdown, figures) under ``out_dir``; returns the markdown's path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    by = _by_key(outcomes)
    skipped = [o for o in outcomes if o.skipped]
    lines = [
        "# Reproduction of the paper's results in simulation"
        + (" (quick version)" if quick else ""),
        "",
        "Generated by `arena report" + (" --quick" if quick else "") + "`. Valtazanos and "
        "Ramamoorthy (AAMAS 2013), Table 1 and figures 7 and 8, with our agents in the simulated "
        "penalty game: human-model strikers stand in for the paper's 30 human subjects and the "
        "strategic keeper (docs/strategic_keeper.md) for its expert human goalkeeper (EHCG).",
        "",
    ]
    if skipped:
        lines += ["## Experiments that could not run", ""]
        lines += [f"- {o.experiment.label}: {o.skipped}" for o in skipped]
        lines.append("")
    lines += ["## Table 1", "", *_table1(by), ""]
    lines += [
        "Mean and standard deviation: over the 5-trial runs of the subjects for the human-model "
        "row, over the sets of 25 for the others (sample standard deviation).",
        "",
        "## All experiments, with ablations and reference strikers",
        "",
        *_rows(outcomes),
        "",
        "## Targets (issue 4)",
        "",
        *_targets(by),
        "",
    ]
    curves = [
        (o.experiment.label, o.block_rates())
        for o in outcomes
        if not o.skipped and o.trials and not o.experiment.per_subject
    ]
    hcs = by.get("hcs-hag")
    ref = None
    if hcs is not None and not hcs.skipped and hcs.trials:
        ref = ("mean human-model striker vs HAG (MHCS)", hcs.mean_std_pct()[0] / 100)
    if curves:
        main = [
            c
            for c in curves
            if c[0]
            in {
                by[k].experiment.label
                for k in ("bis-hag", "bis-strategic", "nou-hag", "nou-strategic", "rnd-hag")
                if k in by
            }
        ]
        plot_learning_curves(
            main or curves,
            out / "figure7_learning.png",
            ref,
            "Figure 7: success per block of 5 trials",
        )
        lines += [
            "## Figure 7: success rate per block of 5 trials, averaged over the sets",
            "",
            "![figure 7](figure7_learning.png)",
            "",
            "| experiment | "
            + " | ".join(
                f"trials {5 * k + 1}-{5 * k + 5}" for k in range(max(len(r) for _, r in curves))
            )
            + " |",
            "|---|" + "---|" * max(len(r) for _, r in curves),
        ]
        lines += [
            f"| {label} | " + " | ".join(f"{100 * r:.0f}%" for r in rates) + " |"
            for label, rates in curves
        ]
        lines.append("")
    lines += _learning_intervals(by, out)
    lines += [
        "## Figure 8: d*, the keeper's distance from the optimal blocking position, over time",
        "",
        "Colour: % of trials that recorded a (time, d*) pair, sampled every 0.1 s up to the "
        "kick; dotted line: 270 mm, the reach of the keeper's leg after a dive.",
        "",
    ]
    for o in outcomes:
        if o.skipped or o.experiment.group == "reference":
            continue
        name = f"figure8_{o.experiment.key}.png"
        if plot_d_star(o, out / name):
            lines += [f"![figure 8, {o.experiment.label}]({name})", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
