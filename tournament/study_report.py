"""``arena study report``: the paper's Table 1 and figures 7 and 8 from a study's records alone.

``study_report(conn)`` counts (``tournament.study_stats``) over the data trials that
``server.study_data`` selects, and ``write_study_report`` writes report.md, the PNGs
and, if asked, the JSON (its ``table1`` is one row per condition). Nothing is played:
the report reads the SQLite file the server wrote.
"""

from __future__ import annotations

import json
import re
import sqlite3
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from server.study_data import Run, runs, trial_rows
from tournament.markdown import save
from tournament.paper_report import plot_d_star_series
from tournament.results import BLOCK_SIZE
from tournament.study_stats import (
    PAPER_AGENTS_ONLY,
    BlockPoint,
    Table1Row,
    block_points,
    by_condition,
    stored_d_star,
    table1_row,
)


@dataclass(frozen=True, slots=True)
class StudyReport:
    trials_read: int  # every trial of a participant, practice and excluded ones too
    data_trials: int
    practice_trials: int
    excluded_trials: int  # not practice, not data: a seat not held
    protocol_digests: tuple[str, ...]
    table1: tuple[Table1Row, ...]
    figure7: dict[str, list[BlockPoint]]  # keeper conditions (BIS striking) by name
    figure8: dict[str, list[tuple[tuple[float, float], ...]]]  # d* series by condition
    runs: tuple[Run, ...]

    def mhcs(self) -> float | None:
        """The mean success of the people as strikers (figure 7's MHCS line)."""
        rows = [r for r in self.table1 if r.role == "striker" and r.interval]
        if not rows:
            return None
        rates = [v for r in rows for v in r.rates]
        return sum(rates) / len(rates)

    def to_json(self) -> dict[str, Any]:
        return {
            "trials_read": self.trials_read,
            "data_trials": self.data_trials,
            "practice_trials": self.practice_trials,
            "excluded_trials": self.excluded_trials,
            "protocol_digests": list(self.protocol_digests),
            "table1": [r.to_json() for r in self.table1],
            "figure7": {
                cond: [
                    {
                        "trials": [BLOCK_SIZE * p.block + 1, BLOCK_SIZE * (p.block + 1)],
                        "runs": len(p.rates),
                        "mean_pct": None if p.interval is None else round(100 * p.interval.mean, 4),
                        "ci95_pct": None
                        if p.interval is None
                        else [round(100 * p.interval.low, 4), round(100 * p.interval.high, 4)],
                        "ci_method": None if p.interval is None else p.interval.method,
                    }
                    for p in pts
                ]
                for cond, pts in self.figure7.items()
            },
            "figure8": {cond: {"trials": len(s)} for cond, s in self.figure8.items()},
            "mhcs_pct": None if self.mhcs() is None else round(100 * (self.mhcs() or 0.0), 4),
            "runs": [
                {
                    "participant": r.participant,
                    "condition": r.condition,
                    "session": r.session,
                    "block": r.block,
                    "trials": len(r.outcomes),
                    "goals": r.goals,
                }
                for r in self.runs
            ],
        }


def study_report(conn: sqlite3.Connection) -> StudyReport:
    rows = trial_rows(conn)
    data = [r for r in rows if r["data"]]
    all_runs = runs(rows)
    conds = by_condition(all_runs)
    table1 = tuple(table1_row(c, rs) for c, rs in conds.items())
    figure7 = {c: block_points(rs) for c, rs in conds.items() if rs[0].role == "keeper"}
    kick = {(r["match_id"], r["match_trial"]): r["kick_time_s"] for r in data}
    figure8: dict[str, list[tuple[tuple[float, float], ...]]] = {}
    for c, rs in conds.items():
        series = []
        for run in rs:
            for mid, idx in run.match_trials:
                s = stored_d_star(conn, mid, idx, kick[(mid, idx)])
                if s is not None:
                    series.append(s)
        figure8[c] = series
    return StudyReport(
        trials_read=len(rows),
        data_trials=len(data),
        practice_trials=sum(bool(r["practice"]) for r in rows),
        excluded_trials=sum(not r["practice"] and not r["data"] for r in rows),
        protocol_digests=tuple(
            sorted({r["protocol_digest"] for r in rows if r["protocol_digest"]})
        ),
        table1=table1,
        figure7=figure7,
        figure8=figure8,
        runs=tuple(all_runs),
    )


def _pct(v: float) -> str:
    return f"{100 * v:.2f}%"


def _table1_lines(rep: StudyReport) -> list[str]:
    lines = [
        "| condition | person as | vs | unit | n | goals | mean success | sd | 95% interval "
        "| interval | paper | paper: goals | paper: mean | paper: sd |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rep.table1:
        iv = r.interval
        sd = f"±{_pct(iv.sd)}" if iv and len(r.rates) > 1 else "-"
        ours = (
            f"{_pct(iv.mean)} | {sd} | {_pct(iv.low)}-{_pct(iv.high)} | {iv.method}"
            if iv
            else "- | - | - | -"
        )
        p = r.paper
        paper = (
            f"{p.label} | {p.goals}/{p.trials} | {p.mean_pct:.2f}% | ±{p.sd_pct:.2f}%"
            if p
            else "- | - | - | -"
        )
        lines.append(
            f"| {r.condition} | {r.role} | {r.opponent} | {r.unit} | {len(r.rates)} | "
            f"{r.goals}/{r.trials} | {ours} | {paper} |"
        )
    return lines


def plot_figure7(rep: StudyReport, path: Path) -> bool:
    if not rep.figure7:
        return False
    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    for j, (cond, pts) in enumerate(rep.figure7.items()):
        x = [p.block + 0.08 * (j - (len(rep.figure7) - 1) / 2) for p in pts]
        m = [100 * (p.interval.mean if p.interval else float("nan")) for p in pts]
        lo = [100 * (p.interval.mean - p.interval.low) if p.interval else 0.0 for p in pts]
        hi = [100 * (p.interval.high - p.interval.mean) if p.interval else 0.0 for p in pts]
        ax.errorbar(x, m, yerr=[lo, hi], marker="o", capsize=3, label=f"BIS, {cond}")
    mhcs = rep.mhcs()
    if mhcs is not None:
        ax.axhline(100 * mhcs, color="k", ls="--", lw=1, label="MHCS (people as strikers)")
    n = max(len(pts) for pts in rep.figure7.values())
    ax.set_xticks(range(n), [f"{BLOCK_SIZE * k + 1}-{BLOCK_SIZE * (k + 1)}" for k in range(n)])
    ax.set_xlabel("trials of the run")
    ax.set_ylabel("striker success (%), 95% interval")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("Figure 7: BIS per block of 5 trials, over the runs", fontsize=10)
    save(fig, path)
    return True


def plot_figure8(cond: str, series: Sequence[Sequence[tuple[float, float]]], path: Path) -> bool:
    return plot_d_star_series(series, cond, path)


def write_study_report(
    rep: StudyReport, out_dir: Path, db: str, json_path: Path | None = None
) -> Path:
    """report.md and the PNGs under ``out_dir`` (and the JSON at ``json_path``)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    p = PAPER_AGENTS_ONLY
    lines = [
        "# Study report: Table 1 and figures 7 and 8 from the participants' trials",
        "",
        f"Generated by `arena study report` from `{db}` alone. {rep.trials_read} trials of "
        f"participants read: {rep.data_trials} data trials, {rep.practice_trials} practice, "
        f"{rep.excluded_trials} excluded (a seat not held by its participant; "
        "docs/study.md, 'Records and exports').",
        "",
        "Protocol digests: " + (", ".join(f"`{d}`" for d in rep.protocol_digests) or "none"),
        "",
        "## Table 1",
        "",
        *_table1_lines(rep),
        "",
        "People as strikers: mean and sample sd of the per-person success rates; a person "
        "keeping goal against BIS: of the per-run rates (a run is one block). Intervals: "
        "Wilson over the trials for one unit or no spread, a seeded percentile bootstrap "
        "of the mean under 20 units, Student's t from 20.",
        f"The paper's {p.label} row ({p.goals}/{p.trials}, {p.mean_pct:.2f}% ±{p.sd_pct:.2f}) "
        "has no person in it: `arena report` plays it.",
        "",
    ]
    if plot_figure7(rep, out_dir / "figure7.png"):
        lines += [
            "## Figure 7: BIS per block of 5 trials",
            "",
            "![figure 7](figure7.png)",
            "",
            "| condition | block | runs | mean | 95% interval |",
            "|---|---|---|---|---|",
        ]
        for cond, pts in rep.figure7.items():
            for pt in pts:
                iv = pt.interval
                span = f"{BLOCK_SIZE * pt.block + 1}-{BLOCK_SIZE * (pt.block + 1)}"
                cells = f"{_pct(iv.mean)} | {_pct(iv.low)}-{_pct(iv.high)}" if iv else "- | -"
                lines.append(f"| {cond} | {span} | {len(pt.rates)} | {cells} |")
        lines.append("")
    lines += [
        "## Figure 8: d*, the keeper's distance from the optimal blocking position",
        "",
        "Colour: % of trials that recorded a (time, d*) pair, sampled every 0.1 s up to the "
        "kick, from the stored traces; dotted line: 270 mm.",
        "",
    ]
    for cond, series in rep.figure8.items():
        name = "figure8_" + re.sub(r"[^A-Za-z0-9_.-]", "_", cond) + ".png"
        if plot_figure8(cond, series, out_dir / name):
            lines += [f"![figure 8, {cond}]({name})", ""]
        else:
            lines += [f"- {cond}: no stored traces", ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(rep.to_json(), indent=1) + "\n", encoding="utf-8")
    return path
