from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from tournament.paper import (
    Experiment,
    d_star_histogram,
    experiments,
    run_experiments,
)
from tournament.paper_report import write_paper_report
from tournament.sets import d_star_series
from tournament.store import Records

from .conftest import arena


def test_d_star_heat_map_counts_each_trial_once_per_bin() -> None:
    # Trial A sits at d* = 0.12 for t = 0.0, 0.1, 0.2 (one bin: t in [0, 0.25), d in [0.10, 0.15))
    # then 0.31 at t = 0.3 (t bin 1, d bin 6). Trial B: 0.12 at t = 0.0 only.
    # Bin (d 2, t 0) was visited by both trials -> 100%; bin (d 6, t 1) by one -> 50%.
    a = [(0.0, 0.12), (0.1, 0.12), (0.2, 0.12), (0.3, 0.31)]
    b = [(0.0, 0.12)]
    pct, t_edges, _ = d_star_histogram([a, b], t_max=0.5)
    assert list(t_edges) == pytest.approx([0.0, 0.25, 0.5])
    assert pct[2, 0] == 100.0 and pct[6, 1] == 50.0
    assert pct.sum() == 150.0


def test_d_star_series_samples_up_to_the_kick() -> None:
    ts = [0.0, 0.02, 0.04, 0.06, 0.08, 0.10, 0.12]
    ds: list[float | int | bool | None] = [0.1, 0.2, None, 0.4, 0.5, 0.6, 0.7]
    # every 0.04 s: t = 0.0, 0.04 (undefined, dropped), 0.08; the kick at 0.09 stops it.
    assert d_star_series(list(ts), ds, 0.04, 0.09) == ((0.0, 0.1), (0.08, 0.5))


def test_experiments_match_the_paper() -> None:
    e = {x.key: x for x in experiments(quick=False)}
    assert len(e["hcs-hag"].strikers) == 30 and (e["hcs-hag"].sets, e["hcs-hag"].trials) == (1, 5)
    for key in ("bis-hag", "bis-strategic", "nou-hag", "nou-strategic", "rnd-hag"):
        assert (e[key].sets, e[key].trials) == (10, 25)
    paper = [(x.paper.goals, x.paper.trials) for x in e.values() if x.paper]
    assert paper == [(61, 150), (138, 250), (92, 250)]


def test_report_says_which_experiments_could_not_run(tmp_path: Path) -> None:
    plan = [e for e in experiments(quick=True) if e.key in ("bis-hag", "feint-strategic")]
    missing = Experiment("ghost-hag", "Ghost vs HAG", ("no-such-striker",), "hag", 1, 2)
    with Records(tmp_path / "r.sqlite3") as rec:
        outcomes = run_experiments(
            rec, quick=True, reuse=False, workers=1, progress=False,
            plan=[dataclasses.replace(plan[0], strikers=("no-such-striker",)), plan[1], missing],
        )  # fmt: skip
    assert [o.skipped is None for o in outcomes] == [False, True, False]
    assert "unknown agent 'no-such-striker'" in (outcomes[0].skipped or "")
    md = write_paper_report(tmp_path / "rep", outcomes, quick=True).read_text()
    assert "## Experiments that could not run" in md
    assert "- BIS vs HAG: unknown agent 'no-such-striker'" in md
    assert "- Ghost vs HAG: unknown agent" in md
    assert "| BIS vs HAG | not run |" in md
    assert "BIS vs HAG >= 55%: could not run" in md
    # The row counts the goals of the sets that were played, read from their stored outcomes.
    feint = outcomes[1].sets
    goals = sum(o == "goal" for s in feint for o in s.outcomes)
    trials = sum(len(s.outcomes) for s in feint)
    assert trials == plan[1].sets * plan[1].trials
    assert f"| feint vs strategic keeper | {goals}/{trials} |" in md


def test_report_refuses_an_unknown_experiment(tmp_path: Path) -> None:
    # the quick report is an example of docs/examples.md: tests/flows/test_readme_results.py
    bad = arena("report", "--only", "everything", "--db", str(tmp_path / "r.sqlite3"))
    assert bad.returncode == 2 and "unknown experiment 'everything'" in bad.stderr


def test_figure_7_with_intervals_pairs_bis_and_no_update_by_set(tmp_path: Path) -> None:
    from tournament.paper import Outcome
    from tournament.sets import SetRecord

    def sets(striker: str, rows: list[str]) -> list[SetRecord]:
        return [
            SetRecord("r", 0, striker, "hag", i, i, tuple(
                "goal" if c == "g" else "saved" for c in row), (), None, 0.0)
            for i, row in enumerate(rows)
        ]  # fmt: skip

    e = {x.key: x for x in experiments(quick=True)}
    # bis: 4/10, 6/10; no-update: 2/10, 3/10 -> paired effect mean +25 points.
    outcomes = [
        Outcome(e["bis-hag"], sets("bis", ["sssssggggs", "gssssggggg"])),
        Outcome(e["nou-hag"], sets("bis:no-update", ["gssssgssss", "gssssggsss"])),
    ]
    md = write_paper_report(tmp_path / "rep", outcomes, quick=True).read_text()
    assert "## Figure 7 with 95% intervals: `bis` and `bis:no-update`" in md
    row = next(line for line in md.splitlines() if line.startswith("| HAG | 2 |"))
    assert "| +25.0 [" in row  # the paired effect: ((40 - 20) + (60 - 30)) / 2
    assert (tmp_path / "rep" / "figure7_intervals.png").exists()
    assert "strategic keeper |" not in md.split("## Figure 7 with 95%")[1].split("## Figure 8")[0]
