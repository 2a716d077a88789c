"""Match records in SQLite: matches, trials with traces, demonstrations, seat events.

One writer thread owns the only writing connection and runs every write in
order, each in its own transaction; ``submit`` returns a future that resolves
once the transaction is committed, which is when the server acknowledges a
trial. The tick loop only hands over references (the trace of a finished trial
is never mutated again), so encoding, compression and disk waits all happen
off the loop. Readers open their own connections; WAL lets them read while the
writer writes. The schema is documented in docs/server.md.
"""

from __future__ import annotations

import json
import queue
import sqlite3
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar

from arena_core.packed_trace import pack_trace, unpack_trace
from server.record_types import PackedTrace, TrialRow  # the rows, pure: the rules make them

SCHEMA_VERSION = 1
SERVER_STOPPED = "server stopped"  # as server/match_effects.py says it
T = TypeVar("T")

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS matches (
    id TEXT PRIMARY KEY,
    created_at REAL NOT NULL,
    label TEXT NOT NULL,
    clock TEXT NOT NULL,
    trials INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    striker_kind TEXT NOT NULL,
    striker_agent TEXT,
    keeper_kind TEXT NOT NULL,
    keeper_agent TEXT,
    config_json TEXT NOT NULL,
    trial_config_json TEXT NOT NULL,
    study_json TEXT,
    participant TEXT,
    keep_traces INTEGER NOT NULL,
    status TEXT NOT NULL,
    ended_at REAL,
    end_reason TEXT,
    templates_json TEXT
);
CREATE TABLE IF NOT EXISTS trials (
    match_id TEXT NOT NULL REFERENCES matches(id),
    idx INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    outcome TEXT NOT NULL,
    duration_s REAL NOT NULL,
    kick_time_s REAL,
    final_d_star_m REAL,
    striker_misses INTEGER NOT NULL,
    keeper_misses INTEGER NOT NULL,
    ticks INTEGER NOT NULL,
    annotations INTEGER NOT NULL,
    trace_gz BLOB,
    recorded_at REAL NOT NULL,
    PRIMARY KEY (match_id, idx)
);
CREATE TABLE IF NOT EXISTS demonstrations (
    match_id TEXT NOT NULL,
    trial INTEGER NOT NULL,
    role TEXT NOT NULL,
    successful INTEGER NOT NULL,
    source TEXT NOT NULL,
    updated_at REAL NOT NULL,
    PRIMARY KEY (match_id, trial, role),
    FOREIGN KEY (match_id, trial) REFERENCES trials(match_id, idx)
);
CREATE TABLE IF NOT EXISTS match_events (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    match_id TEXT NOT NULL REFERENCES matches(id),
    trial INTEGER NOT NULL,
    tick INTEGER NOT NULL,
    kind TEXT NOT NULL,
    detail_json TEXT NOT NULL,
    at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS study_sessions (
    id TEXT PRIMARY KEY,
    participant TEXT NOT NULL,
    protocol_digest TEXT NOT NULL,
    created_at REAL NOT NULL,
    state TEXT NOT NULL,
    position_block INTEGER NOT NULL,
    position_trial INTEGER NOT NULL,
    updated_at REAL NOT NULL,
    blocks INTEGER NOT NULL,
    plan_json TEXT NOT NULL,
    consented_at REAL
);
CREATE INDEX IF NOT EXISTS study_sessions_by_participant ON study_sessions (participant);
CREATE INDEX IF NOT EXISTS demonstrations_by_role ON demonstrations (role, successful);
CREATE INDEX IF NOT EXISTS match_events_by_match ON match_events (match_id, id);
"""


def connect(path: Path | str) -> sqlite3.Connection:
    conn = sqlite3.connect(str(path), timeout=30.0, isolation_level=None)
    conn.row_factory = sqlite3.Row
    conn.execute("PRAGMA foreign_keys = ON")
    return conn


# Columns added after a table was first created: (table, column, type). CREATE
# TABLE IF NOT EXISTS leaves an older file's table as it was, so they are added.
ADDED_COLUMNS = (
    ("matches", "templates_json", "TEXT"),
    # a protocol study's block (server/study_sessions.py, docs/study.md)
    ("matches", "study_session", "TEXT"),
    ("matches", "study_condition", "TEXT"),
    ("matches", "study_block", "INTEGER"),
    ("matches", "study_block_name", "TEXT"),
    ("matches", "study_first_trial", "INTEGER"),
    ("matches", "study_block_trials", "INTEGER"),
    ("matches", "study_practice", "INTEGER"),
    ("matches", "protocol_digest", "TEXT"),
    # 1: every human seat held by its player for the whole trial (server/match_rules.py)
    ("trials", "seat_held", "INTEGER"),
)


INDEXES_OF_ADDED = (
    "CREATE INDEX IF NOT EXISTS matches_by_study_session ON matches (study_session, study_block)",
)


def add_missing_columns(conn: sqlite3.Connection) -> None:
    for table, column, kind in ADDED_COLUMNS:
        have = {r[1] for r in conn.execute(f"PRAGMA table_info({table})")}
        if column not in have:
            conn.execute(f"ALTER TABLE {table} ADD COLUMN {column} {kind}")
    for sql in INDEXES_OF_ADDED:
        conn.execute(sql)


# A match the previous run left running was interrupted (a stop, a kill, a crash of
# the machine): its status says so, and its reason names the trial it had reached;
# a match that never started only ended. A study block goes on in a new match at the
# next trial (server/study_sessions.py).
_REACHED = "(SELECT COUNT(*) FROM trials t WHERE t.match_id = matches.id)"
MARK_INTERRUPTED = (
    "UPDATE matches SET status = 'interrupted', ended_at = ?, end_reason = CASE"
    f" WHEN {_REACHED} >= trials THEN 'interrupted: the server stopped after the last trial'"
    f" ELSE 'interrupted: the server stopped during trial ' || ({_REACHED} + 1) END"
    " WHERE status = 'running'"
)
MARK_NEVER_STARTED = (
    "UPDATE matches SET status = 'ended', ended_at = ?, end_reason = 'server stopped'"
    " WHERE status NOT IN ('ended', 'interrupted')"
)


def successful_by_default(role: str, outcome: str) -> bool:
    """A striker's demonstration succeeds with a goal, a keeper's with anything else but a
    conceded trial (given up by either player: nobody's success)."""
    return outcome == "goal" if role == "striker" else outcome not in ("goal", "conceded")


def _advance_session(
    c: sqlite3.Connection, study: sqlite3.Row, match_id: str, index: int, now: float
) -> None:
    """A study block's trial was recorded: its participant's position moves past it, in the
    trial's own transaction (so a restart finds neither a trial without its step nor a
    step without its trial). A trial whose seat was not held all along (trials.seat_held
    = 0) is not data: the position stays, and the block trial is played again."""
    trial = c.execute(
        "SELECT * FROM trials WHERE match_id = ? AND idx = ?", (match_id, index)
    ).fetchone()
    if "seat_held" in trial.keys() and trial["seat_held"] == 0:  # noqa: SIM118 (a Row)
        return
    block = study["study_block"]
    reached = (study["study_first_trial"] or 0) + index + 1
    # Only the block's next trial moves it (a match whose numbering went past the position,
    # after a trial that was not held, moves nothing: its block goes on in a new match).
    if reached >= study["study_block_trials"]:
        c.execute(
            "UPDATE study_sessions SET position_block = position_block + 1, position_trial = 0,"
            " state = CASE WHEN position_block + 1 >= blocks THEN 'done' ELSE state END,"
            " updated_at = ? WHERE id = ? AND position_block = ? AND position_trial = ?",
            (now, study["study_session"], block, reached - 1),
        )
    else:
        c.execute(
            "UPDATE study_sessions SET position_trial = ?, updated_at = ?"
            " WHERE id = ? AND position_block = ? AND position_trial = ?",
            (reached, now, study["study_session"], block, reached - 1),
        )


class RecordWriter:
    """The single writing connection, in a thread of its own."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._queue: queue.Queue[tuple[Callable[[sqlite3.Connection], Any], Future[Any]] | None]
        self._queue = queue.Queue()
        self._thread = threading.Thread(target=self._run, name="records-writer", daemon=True)
        self._ready: Future[None] = Future()

    def start(self) -> None:
        self._thread.start()
        self._ready.result(timeout=30)

    def submit(self, op: Callable[[sqlite3.Connection], T]) -> Future[T]:
        fut: Future[T] = Future()
        self._queue.put((op, fut))
        return fut

    def stop(self) -> None:
        """Finish every queued write, then close."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join(timeout=60)

    def _run(self) -> None:
        try:
            conn = connect(self.path)
            conn.execute("PRAGMA journal_mode = WAL")
            # FULL: an acknowledged trial survives an OS crash too, not only a killed process.
            conn.execute("PRAGMA synchronous = FULL")
            conn.executescript(SCHEMA)
            add_missing_columns(conn)
            conn.execute(
                "INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),)
            )
            now = time.time()
            conn.execute(MARK_INTERRUPTED, (now,))
            conn.execute(MARK_NEVER_STARTED, (now,))
        except Exception as e:  # the server cannot start without its records
            self._ready.set_exception(e)
            return
        self._ready.set_result(None)
        while (item := self._queue.get()) is not None:
            op, fut = item
            if not fut.set_running_or_notify_cancel():
                continue
            try:
                conn.execute("BEGIN IMMEDIATE")
                value = op(conn)
                conn.execute("COMMIT")
            except BaseException as e:
                if conn.in_transaction:
                    conn.execute("ROLLBACK")
                fut.set_exception(e)
            else:
                fut.set_result(value)
        conn.close()


class Records:
    """What the server writes and the REST API reads."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.writer = RecordWriter(path)
        # called in the writer's thread once a trial's row is committed (server/study_sessions.py)
        self.trial_listeners: list[Callable[[TrialRow], None]] = []

    def open(self) -> None:
        self.writer.start()

    def close(self) -> None:
        self.writer.stop()

    @contextmanager
    def reading(self) -> Iterator[sqlite3.Connection]:
        conn = connect(self.path)
        try:
            yield conn
        finally:
            conn.close()

    # --- writes (each returns a future of its commit) ----------------------------------

    def add_match(self, row: dict[str, Any]) -> Future[None]:
        cols = ", ".join(row)
        marks = ", ".join("?" for _ in row)
        values = tuple(row.values())

        def op(c: sqlite3.Connection) -> None:
            c.execute(f"INSERT INTO matches ({cols}) VALUES ({marks})", values)

        return self.writer.submit(op)

    def start_match(self, match_id: str) -> Future[None]:
        """Every open seat has joined: ``waiting`` becomes ``running``."""

        def op(c: sqlite3.Connection) -> None:
            c.execute(
                "UPDATE matches SET status = 'running' WHERE id = ? AND status = 'waiting'",
                (match_id,),
            )

        return self.writer.submit(op)

    def end_match(self, match_id: str, ended_at: float, reason: str) -> Future[None]:
        """The match is over; a study block's match stopped with the server is ``interrupted``
        (its participant goes on at the next trial after a restart)."""

        def op(c: sqlite3.Connection) -> None:
            c.execute(
                "UPDATE matches SET status = 'ended', ended_at = ?, end_reason = ? WHERE id = ?",
                (ended_at, reason, match_id),
            )
            if reason == SERVER_STOPPED:
                c.execute(
                    MARK_INTERRUPTED.replace("status = 'running'", "id = ?")
                    + " AND study_session IS NOT NULL",
                    (ended_at, match_id),
                )

        return self.writer.submit(op)

    def add_trial(self, row: TrialRow) -> Future[None]:
        def op(c: sqlite3.Connection) -> None:
            r = row.result
            j = row.result.to_json()  # rounded as on the wire, so records and messages agree
            trace = row.trace
            if isinstance(trace, PackedTrace):
                blob, ticks, notes = trace.blob, trace.ticks, trace.annotations
            else:
                blob = pack_trace(trace) if row.keep_trace else None
                ticks, notes = trace.ticks, len(trace.annotations)
            now = time.time()
            c.execute(
                "INSERT INTO trials (match_id, idx, seed, outcome, duration_s, kick_time_s,"
                " final_d_star_m, striker_misses, keeper_misses, ticks, annotations, trace_gz,"
                " recorded_at, seat_held) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    row.match_id,
                    r.index,
                    r.seed,
                    r.outcome.value,
                    j["duration_s"],
                    j["kick_time_s"],
                    j["final_d_star_m"],
                    row.misses.get("striker", 0),
                    row.misses.get("keeper", 0),
                    ticks,
                    notes,
                    blob,
                    now,
                    int(row.seat_held),
                ),
            )
            study = c.execute(
                "SELECT study_session, study_block, study_first_trial, study_block_trials,"
                " study_practice FROM matches WHERE id = ?",
                (row.match_id,),
            ).fetchone()
            if study is not None and study["study_session"] is not None:
                _advance_session(c, study, row.match_id, r.index, now)
                if study["study_practice"]:
                    return  # a practice trial is stored, never a demonstration
            # A trial whose seat was not held all along is not its participant's: no demonstration.
            for role in row.human_roles if row.seat_held else ():
                ok = successful_by_default(role, r.outcome.value)
                c.execute(
                    "INSERT INTO demonstrations VALUES (?, ?, ?, ?, 'outcome', ?)",
                    (row.match_id, r.index, role, int(ok), now),
                )

        fut = self.writer.submit(op)
        if self.trial_listeners:
            listeners = tuple(self.trial_listeners)

            def told(f: Future[None]) -> None:
                if f.exception() is None:
                    for hear in listeners:
                        hear(row)

            fut.add_done_callback(told)
        return fut

    def add_event(
        self, match_id: str, trial: int, tick: int, kind: str, detail: dict[str, Any]
    ) -> Future[None]:
        text = json.dumps(detail, separators=(",", ":"))

        def op(c: sqlite3.Connection) -> None:
            c.execute(
                "INSERT INTO match_events (match_id, trial, tick, kind, detail_json, at)"
                " VALUES (?, ?, ?, ?, ?, ?)",
                (match_id, trial, tick, kind, text, time.time()),
            )

        return self.writer.submit(op)

    def set_successful(self, match_id: str, trial: int, role: str, ok: bool) -> Future[int]:
        def op(c: sqlite3.Connection) -> int:
            cur = c.execute(
                "UPDATE demonstrations SET successful = ?, source = 'manual', updated_at = ?"
                " WHERE match_id = ? AND trial = ? AND role = ?",
                (int(ok), time.time(), match_id, trial, role),
            )
            return cur.rowcount

        return self.writer.submit(op)

    # --- reads --------------------------------------------------------------------------

    def match_row(self, match_id: str) -> sqlite3.Row | None:
        with self.reading() as c:
            row: sqlite3.Row | None = c.execute(
                "SELECT * FROM matches WHERE id = ?", (match_id,)
            ).fetchone()
            return row

    def match_rows(self, limit: int = 200) -> list[sqlite3.Row]:
        with self.reading() as c:
            return c.execute(
                "SELECT * FROM matches ORDER BY created_at DESC LIMIT ?", (limit,)
            ).fetchall()

    def trial_rows(self, match_id: str) -> list[sqlite3.Row]:
        with self.reading() as c:
            return c.execute(
                "SELECT t.*, m.striker_kind, m.keeper_kind, m.templates_json FROM trials t"
                " JOIN matches m ON m.id = t.match_id WHERE t.match_id = ? ORDER BY t.idx",
                (match_id,),
            ).fetchall()

    def trial_row(self, match_id: str, index: int) -> sqlite3.Row | None:
        """Trial ``index`` of ``match_id`` with its packed trace (``trace_gz``), or None."""
        with self.reading() as c:
            row: sqlite3.Row | None = c.execute(
                "SELECT * FROM trials WHERE match_id = ? AND idx = ?", (match_id, index)
            ).fetchone()
            return row

    def demonstration_rows(self, match_id: str | None = None) -> list[sqlite3.Row]:
        sql = (
            "SELECT d.*, t.outcome, m.participant FROM demonstrations d"
            " JOIN trials t ON t.match_id = d.match_id AND t.idx = d.trial"
            " JOIN matches m ON m.id = d.match_id"
        )
        args: tuple[Any, ...] = ()
        if match_id is not None:
            sql += " WHERE d.match_id = ?"
            args = (match_id,)
        with self.reading() as c:
            return c.execute(sql + " ORDER BY m.created_at, d.match_id, d.trial", args).fetchall()

    def trace(self, match_id: str, trial: int) -> tuple[sqlite3.Row, dict[str, Any] | None] | None:
        with self.reading() as c:
            row = c.execute(
                "SELECT * FROM trials WHERE match_id = ? AND idx = ?", (match_id, trial)
            ).fetchone()
        if row is None:
            return None
        blob = row["trace_gz"]
        return row, None if blob is None else unpack_trace(blob)

    def event_rows(self, match_id: str) -> list[sqlite3.Row]:
        with self.reading() as c:
            return c.execute(
                "SELECT * FROM match_events WHERE match_id = ? ORDER BY id", (match_id,)
            ).fetchall()

    # --- study sessions (server/study_sessions.py) ----------------------------------------

    def add_session(self, row: dict[str, Any]) -> Future[None]:
        cols = ", ".join(row)
        marks = ", ".join("?" for _ in row)
        values = tuple(row.values())

        def op(c: sqlite3.Connection) -> None:
            c.execute(f"INSERT INTO study_sessions ({cols}) VALUES ({marks})", values)

        return self.writer.submit(op)

    def update_session(self, session_id: str, **fields: Any) -> Future[int]:
        """Set ``fields`` (state, consented_at, position_block, position_trial) of a session."""
        sets = ", ".join(f"{k} = ?" for k in fields)
        values = (*fields.values(), time.time(), session_id)

        def op(c: sqlite3.Connection) -> int:
            sql = f"UPDATE study_sessions SET {sets}, updated_at = ? WHERE id = ?"
            return c.execute(sql, values).rowcount

        return self.writer.submit(op)

    def session_row(self, session_id: str) -> sqlite3.Row | None:
        with self.reading() as c:
            row: sqlite3.Row | None = c.execute(
                "SELECT * FROM study_sessions WHERE id = ?", (session_id,)
            ).fetchone()
            return row

    def session_rows(self, participant: str | None = None) -> list[sqlite3.Row]:
        sql = "SELECT * FROM study_sessions"
        args: tuple[Any, ...] = ()
        if participant is not None:
            sql += " WHERE participant = ?"
            args = (participant,)
        with self.reading() as c:
            return c.execute(sql + " ORDER BY created_at", args).fetchall()

    def session_trial_rows(self, session_id: str) -> list[sqlite3.Row]:
        """A session's recorded trials, with their match's block, in the order played."""
        with self.reading() as c:
            return c.execute(
                "SELECT t.match_id, t.idx, t.outcome, t.recorded_at, m.study_block,"
                " m.study_block_name, m.study_condition, m.study_first_trial, m.study_practice,"
                " m.study_first_trial + t.idx AS block_trial, t.* FROM trials t"
                " JOIN matches m ON m.id = t.match_id WHERE m.study_session = ?"
                " ORDER BY m.study_block, t.recorded_at",
                (session_id,),
            ).fetchall()

    def session_match_rows(self, session_id: str) -> list[sqlite3.Row]:
        with self.reading() as c:
            return c.execute(
                "SELECT * FROM matches WHERE study_session = ? ORDER BY created_at",
                (session_id,),
            ).fetchall()
