"""The tournament and the paper's report examples (docs/examples.md), run as written but for
their scratch paths."""

from __future__ import annotations

import json
import sqlite3
import subprocess
from pathlib import Path

from tests.flows.readme import readme_argv
from tests.loopback import REPO


def test_tournament_example_plays_every_pairing_and_stores_its_sets(tmp_path: Path) -> None:
    db = tmp_path / "t.sqlite3"
    argv = readme_argv(47, subs={"/tmp/tournament-example.sqlite3": str(db)})
    res = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    pairings = {(p["striker"], p["keeper"]): p for p in out["pairings"]}
    assert set(pairings) == {(s, k) for s in ("feint", "corner") for k in ("hag", "strategic")}
    for (s, k), p in pairings.items():
        assert [x["trials"] for x in p["sets"]] == [5, 5]
        goals = sum(x["goals"] for x in p["sets"])
        assert goals == sum(o == "goal" for x in p["sets"] for o in x["outcomes"])
        assert f"{s} vs {k}: {goals}/10 goals" in res.stderr  # the summary it prints
    with sqlite3.connect(db) as con:
        (sets,) = con.execute("SELECT COUNT(*) FROM tournament_sets").fetchone()
    assert sets == 8


def test_report_example_writes_table_1_with_the_papers_values_and_the_figures(
    tmp_path: Path,
) -> None:
    out = tmp_path / "rep"
    argv = readme_argv(49, subs={"/tmp/arena-report": str(out)})
    res = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    md = (out / "report.md").read_text()
    assert "61/150" in md and "138/250" in md and "40.67%" in md and "36.80%" in md  # the paper's
    assert "| Human-model strikers vs HAG | " in md
    assert (out / "figure7_learning.png").exists() and (out / "figure8_hcs-hag.png").exists()
    for png in out.glob("*.png"):
        assert 0 < png.stat().st_size < 200_000
    assert Path(str(out) + ".sqlite3").exists()  # its records, where the command put them
