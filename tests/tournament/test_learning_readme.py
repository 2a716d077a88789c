"""README examples 50 to 54 (the learning experiment, its keepers and variants), as written."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

from tests.flows.readme import readme_argv
from tests.loopback import REPO


def run(argv: list[str]) -> str:
    res = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, f"{argv}: exit {res.returncode}\n{res.stdout}\n{res.stderr}"
    return res.stdout


def test_examples_50_to_52_the_learning_experiment(tmp_path: Path) -> None:
    db = {"/tmp/learning-example.sqlite3": str(tmp_path / "l.sqlite3")}
    out = run(readme_argv(50, subs=db))
    assert re.search(r"^default vs hag: learning \d+\.\d%, no-update \d+\.\d%, effect ", out, re.M)
    doc = json.loads(run(readme_argv(51, subs=db)))
    (cell,) = doc["cells"]
    assert cell["strikers"] == ["bis", "bis:no-update"] and cell["sets"] == 2
    assert [d["outcomes_match_stored_sets"] for d in doc["diagnostics"]] == [True, True]
    assert f"effect {100 * cell['effect']['mean']:+.1f}" in out  # read back: the same sets
    folder = {**db, "/tmp/learning-report": str(tmp_path / "rep")}
    out = run(readme_argv(52, subs=folder))
    text = (tmp_path / "rep" / "learning.md").read_text()
    for row in ("| mean | strategic |", "| mean | keeper-late |", "| m8+exec-dt | strategic |"):
        assert row in text
    assert (tmp_path / "rep" / "learning_mean.png").exists()
    assert (tmp_path / "rep" / "learning_m8_exec-dt.png").exists()


def test_examples_53_and_54_keepers_and_variants_by_name() -> None:
    assert re.search(r"feint vs keeper-hedge: \d/5 goals", run(readme_argv(53)))
    assert re.search(r"bis:m8\+exec-dt vs keeper-eager: \d/5 goals", run(readme_argv(54)))
