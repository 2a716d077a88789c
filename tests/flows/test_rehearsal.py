"""The dress rehearsal end to end: ``arena study rehearse`` as a user runs it.

Two participants (P01, a human-model striker against HAG; K01, the expert keeper against
BIS) play tests/flows/rehearsal_tiny.toml through real headless Chromium pages, two at
once, against one ``arena serve --study``; then the records hold exactly the data trials
the protocol asks for, the report is written from them, and the server's log is clean.
"""

from __future__ import annotations

import json
import sqlite3
import subprocess
from pathlib import Path

from arena_core.study_protocol import load_protocol
from server.study_data import trial_rows
from tests.flows.readme import readme_argv

REPO = Path(__file__).resolve().parents[2]
PROTOCOL = REPO / "tests" / "flows" / "rehearsal_tiny.toml"


def test_two_participant_rehearsal(tmp_path: Path) -> None:
    """README example 24 as written (its database in a temporary directory)."""
    db, out = tmp_path / "rehearsal.sqlite3", tmp_path / "report"  # --out's default: beside --db
    argv = readme_argv(24, subs={"data/rehearsal.sqlite3": str(db)})
    assert argv[argv.index("--protocol") + 1] == str(PROTOCOL.relative_to(REPO))
    done = subprocess.run(argv, capture_output=True, text=True, timeout=240, cwd=REPO)
    assert done.returncode == 0, done.stderr + done.stdout
    assert "4/4 data trials stored (0 missing, 0 twice)" in done.stdout
    summary = json.loads((out / "rehearsal.json").read_text())
    assert summary["exact"] and summary["expected_data_trials"] == 4
    # the server's CPU per realtime tick it played, from the stats' reset (not its start-up)
    assert isinstance(summary["server_us_per_tick"], int) and summary["server_us_per_tick"] > 0
    pages = {p["code"]: p for p in summary["pages"]}
    assert set(pages) == {"P01", "K01"} and not any(p["failures"] for p in pages.values())
    assert pages["P01"]["trials"] == 3 and pages["K01"]["trials"] == 2  # practice included
    assert pages["P01"]["pad_changes"] > 10  # the model's stick reached the page

    conn = sqlite3.connect(db)
    conn.row_factory = sqlite3.Row
    rows = trial_rows(conn)
    kinds = {r["participant"]: (r["striker_kind"], r["keeper_kind"]) for r in conn.execute(
        "SELECT participant, striker_kind, keeper_kind FROM matches WHERE participant IS NOT NULL"
    )}  # fmt: skip
    conn.close()
    digest = load_protocol(PROTOCOL).digest
    assert {r["protocol_digest"] for r in rows} == {digest}
    assert sorted((r["participant"], r["block_name"], r["trial"], r["data"]) for r in rows) == [
        ("K01", "bis-run", 0, 1),
        ("K01", "bis-run", 1, 1),
        ("P01", "hcs", 0, 1),
        ("P01", "hcs", 1, 1),
        ("P01", "hcs-practice", 0, 0),
    ]
    assert kinds == {"P01": ("human", "agent"), "K01": ("agent", "human")}
    # The striker's trials were played by the model through the page: it walked and kicked.
    assert any(r["kick_time_s"] is not None for r in rows if r["participant"] == "P01")

    report = json.loads((out / "report.json").read_text())
    assert report["trials_read"] == 5 and report["data_trials"] == 4
    assert sorted(r["condition"] for r in report["table1"]) == ["bis-vs-person", "hcs-vs-hag"]
    assert (out / "report.md").is_file() and (out / "figure7.png").is_file()
    log = (out / "serve.log").read_text()
    assert "Traceback" not in log, log
