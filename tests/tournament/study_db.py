"""A hand-made study database, written by the server's own records writer.

Participants and outcomes are chosen so that Table 1 and figure 7 can be worked out
by hand (the numbers are in test_study_report.py):

- hcs-vs-hag (people as strikers vs HAG, block 1 of 5 trials; P01 also has a practice
  block 0 of 2 goals): P01 scores 1/5, P02 2/5 plus a goal whose seat was not held
  (excluded), P03 4/5 over a block resumed in a second match (trials 0-2, then 3-4),
  one of its misses conceded;
- bis-vs-person (P04 keeps goal against BIS, two runs of 10): run 0 goals at trials
  0, 1, 2, 7 (4/10), run 1 at 3, 5, 6, 7, 8, 9 (6/10);
- an exhibition match of agents with no participant, which no table reads.
"""

from __future__ import annotations

import json
import sqlite3
import time
from pathlib import Path
from typing import Any

from arena_core.trace import COLUMNS, WIDTH, Trace
from arena_core.types import Outcome, TrialResult
from server.records import Records, TrialRow

# The columns issue 22 adds (H22a: matches, H22b: trials.seat_held), for a records.py
# that does not add them yet; a no-op once it does.
STUDY_COLUMNS = (
    ("matches", "study_session", "TEXT"),
    ("matches", "study_condition", "TEXT"),
    ("matches", "study_block", "INTEGER"),
    ("matches", "study_block_name", "TEXT"),
    ("matches", "study_first_trial", "INTEGER"),
    ("matches", "study_block_trials", "INTEGER"),
    ("matches", "study_practice", "INTEGER"),
    ("matches", "protocol_digest", "TEXT"),
    ("trials", "seat_held", "INTEGER"),
)
DIGEST = "sha256:" + "ab" * 32


def ensure_study_columns(path: Path) -> None:
    conn = sqlite3.connect(path)
    for table, col, kind in STUDY_COLUMNS:
        have = {r[1] for r in conn.execute(f"PRAGMA table_info({table})")}
        if col not in have:
            conn.execute(f"ALTER TABLE {table} ADD COLUMN {col} {kind}")
    conn.commit()
    conn.close()


def d_star_trace(d_values: list[float], dt: float = 0.1) -> Trace:
    """A trace whose only meaningful columns are t and d* (one row per value)."""
    flat: list[float | int | None] = []
    ti, di = COLUMNS.index("t"), COLUMNS.index("d_star")
    for k, d in enumerate(d_values):
        row: list[float | int | None] = [0.0] * WIDTH
        row[0] = k
        row[ti] = round(k * dt, 6)
        row[di] = d
        flat += row
    return Trace(flat=flat)


class Builder:
    def __init__(self, path: Path) -> None:
        self.records = Records(path)
        self.records.open()
        self.n = 0
        self.held: list[tuple[str, int, int]] = []

    def match(
        self,
        participant: str | None,
        role: str,
        opponent: str,
        outcomes: str,
        *,
        condition: str | None = None,
        block: int = 0,
        first: int = 0,
        practice: int = 0,
        not_held: tuple[int, ...] = (),
        block_trials: int | None = None,
    ) -> str:
        """A match of ``outcomes`` (g goal, s saved, c conceded, t timeout), stored."""
        self.n += 1
        mid = f"m_test{self.n:04d}"
        human = "human" if participant else "agent"
        row: dict[str, Any] = {
            "id": mid,
            "created_at": time.time() + self.n,
            "label": "hand-made",
            "clock": "realtime",
            "trials": len(outcomes),
            "seed": 0,
            "striker_kind": human if role == "striker" else "agent",
            "striker_agent": None if role == "striker" and participant else opponent,
            "keeper_kind": human if role == "keeper" else "agent",
            "keeper_agent": None if role == "keeper" and participant else opponent,
            "config_json": "{}",
            "trial_config_json": "{}",
            "participant": participant,
            "keep_traces": 1,
            "status": "ended",
            "study_session": None if participant is None else f"s_{participant}",
            "study_condition": condition,
            "study_block": block,
            "study_block_name": None if condition is None else f"{condition}-{block}",
            "study_first_trial": first,
            "study_block_trials": block_trials or len(outcomes),
            "study_practice": practice,
            "protocol_digest": DIGEST if participant else None,
        }
        if opponent.startswith("bis"):
            row["templates_json"] = json.dumps({"striker": {"file": "shipped", "sha256": "0" * 12}})
        self.records.add_match(row).result()
        kinds = {"g": Outcome.GOAL, "s": Outcome.SAVED, "c": Outcome.CONCEDED, "t": Outcome.TIMEOUT}
        for i, o in enumerate(outcomes):
            d = [0.05 * k for k in range(6 + i)]  # d* rising 5 cm every 0.1 s
            result = TrialResult(i, 100 + i, kinds[o], 0.1 * len(d), 0.1 * (len(d) - 1), d[-1])
            trace = d_star_trace(d)
            humans = (role,) if participant else ()
            self.records.add_trial(TrialRow(mid, result, trace, {}, humans, True)).result()
            self.held.append((mid, i, 0 if i in not_held else 1))
        return mid

    def close(self) -> None:
        self.records.close()


def build_study_db(path: Path) -> Path:
    b = Builder(path)
    b.records.writer.submit(lambda c: None).result()  # the schema exists
    b.close()
    ensure_study_columns(path)
    b = Builder(path)
    b.match("P01", "striker", "hag", "gg", condition="hcs-vs-hag", block=0, practice=1)
    b.match("P01", "striker", "hag", "gssss", condition="hcs-vs-hag", block=1)
    b.match("P02", "striker", "hag", "sgsgsg", condition="hcs-vs-hag", block=1, not_held=(5,))
    b.match("P03", "striker", "hag", "ggg", condition="hcs-vs-hag", block=1, block_trials=5)
    b.match("P03", "striker", "hag", "gc", condition="hcs-vs-hag", block=1, first=3, block_trials=5)
    b.match("P04", "keeper", "bis", "gggssssgss", condition="bis-vs-person", block=0)
    b.match("P04", "keeper", "bis", "sssgsggggg", condition="bis-vs-person", block=1)
    b.match(None, "striker", "hag", "gsg")
    b.close()
    conn = sqlite3.connect(path)
    conn.executemany(
        "UPDATE trials SET seat_held = ? WHERE match_id = ? AND idx = ?",
        [(h, m, i) for m, i, h in b.held],
    )
    conn.commit()
    conn.close()
    return path
