"""Tournament records in SQLite: the server's database file, tables of our own.

Tables (created here, ``tournament_`` prefix, so they sit beside the server's
tables in data/arena.sqlite3 without touching them):
  - ``tournament_runs``: one row per named tournament with its spec as JSON;
  - ``tournament_sets``: one row per played set, UNIQUE on (tournament,
    pairing, set_index, seed). Rows are written with INSERT OR IGNORE, so a set
    that a retried task or a resumed run plays again is stored once, and the
    first stored result stands.
Only the process that runs the tournament writes; workers return records to it.
"""

from __future__ import annotations

import json
import sqlite3
from datetime import UTC, datetime
from pathlib import Path

from tournament.plan import TournamentSpec
from tournament.sets import SetRecord

DEFAULT_DB = "data/arena.sqlite3"

SCHEMA = """
CREATE TABLE IF NOT EXISTS tournament_runs (
    name TEXT PRIMARY KEY,
    spec TEXT NOT NULL,
    created_at TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS tournament_sets (
    tournament TEXT NOT NULL REFERENCES tournament_runs(name),
    pairing INTEGER NOT NULL,
    striker TEXT NOT NULL,
    keeper TEXT NOT NULL,
    set_index INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    trials INTEGER NOT NULL,
    goals INTEGER NOT NULL,
    outcomes TEXT NOT NULL,
    results TEXT NOT NULL,
    d_star TEXT,
    elapsed_s REAL NOT NULL,
    UNIQUE (tournament, pairing, set_index, seed)
);
"""


class RecordError(RuntimeError):
    """The database cannot be used: one line for the user."""


class Records:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            if self.path.parent != Path(""):
                self.path.parent.mkdir(parents=True, exist_ok=True)
            self.db = sqlite3.connect(self.path, timeout=30.0)
            self.db.executescript(SCHEMA)
        except (OSError, sqlite3.Error) as e:
            raise RecordError(f"cannot use the database {self.path}: {e}") from None

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> Records:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def spec_of(self, name: str) -> TournamentSpec | None:
        row = self.db.execute("SELECT spec FROM tournament_runs WHERE name = ?", (name,)).fetchone()
        if row is None:
            return None
        return TournamentSpec.from_json(json.loads(row[0]))

    def begin(self, name: str, spec: TournamentSpec, fresh: bool) -> None:
        """Register ``name`` for ``spec``; ``fresh`` drops any sets stored under that name."""
        text = json.dumps(spec.to_json(), sort_keys=True)
        with self.db:
            if fresh:
                self.db.execute("DELETE FROM tournament_sets WHERE tournament = ?", (name,))
                self.db.execute("DELETE FROM tournament_runs WHERE name = ?", (name,))
            stored = self.db.execute(
                "SELECT spec FROM tournament_runs WHERE name = ?", (name,)
            ).fetchone()
            if stored is None:
                now = datetime.now(UTC).isoformat(timespec="seconds")
                self.db.execute(
                    "INSERT INTO tournament_runs (name, spec, created_at) VALUES (?, ?, ?)",
                    (name, text, now),
                )
            elif json.loads(stored[0]) != json.loads(text):
                raise RecordError(
                    f"tournament {name!r} exists with another spec; pick another --name "
                    "or drop --resume to replace it"
                )

    def store(self, records: list[SetRecord]) -> int:
        """Store sets once each; returns how many were new."""
        rows = [
            (
                r.tournament,
                r.pairing,
                r.striker,
                r.keeper,
                r.set_index,
                r.seed,
                r.trials,
                r.goals,
                json.dumps(list(r.outcomes)),
                json.dumps(list(r.results)),
                None if r.d_star is None else json.dumps(r.d_star),
                r.elapsed_s,
            )
            for r in records
        ]
        with self.db:
            before = self.db.total_changes
            self.db.executemany(
                "INSERT OR IGNORE INTO tournament_sets (tournament, pairing, striker, keeper, "
                "set_index, seed, trials, goals, outcomes, results, d_star, elapsed_s) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                rows,
            )
            return self.db.total_changes - before

    def done_keys(self, name: str) -> set[tuple[int, int, int]]:
        rows = self.db.execute(
            "SELECT pairing, set_index, seed FROM tournament_sets WHERE tournament = ?", (name,)
        )
        return {(p, i, s) for p, i, s in rows}

    def sets_of(self, name: str) -> list[SetRecord]:
        rows = self.db.execute(
            "SELECT pairing, striker, keeper, set_index, seed, outcomes, results, d_star, "
            "elapsed_s FROM tournament_sets WHERE tournament = ? ORDER BY pairing, set_index",
            (name,),
        ).fetchall()
        out = []
        for p, s, k, i, seed, outcomes, results, d_star, elapsed in rows:
            series = None
            if d_star is not None:
                series = tuple(
                    tuple((float(t), float(d)) for t, d in tr) for tr in json.loads(d_star)
                )
            out.append(
                SetRecord(
                    name,
                    p,
                    s,
                    k,
                    i,
                    seed,
                    tuple(json.loads(outcomes)),
                    tuple(json.loads(results)),
                    series,
                    float(elapsed),
                )
            )
        return out
