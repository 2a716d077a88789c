"""The match server's records as their readers see them: the SQL that reads a trial.

``server/records.py`` writes the SQLite file (``matches``, ``trials``,
``demonstrations``); ``arena learn`` and ``load_demonstrations`` read it back
as ``StoredTrial`` rows, and ``TrialFilter`` says which are demonstrations and
why each other one is not. This module holds that format and no I/O: the reader
opens the database (read-only, the server may be running) and hands over the
connection, anything with ``execute`` as ``sqlite3.Connection`` has it, so a
layer-0 module needs no ``sqlite3``. The database's own errors pass through.

    con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    for t in read_trials(con, str(path)): ...
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from arena_core.packed_trace import unpack_trace

# the tables read; a file without them is not the match server's records
TABLES = frozenset({"matches", "trials", "demonstrations"})
TABLES_SQL = "SELECT name FROM sqlite_master WHERE type='table'"
TRIAL_COLUMNS_SQL = "PRAGMA table_info(trials)"
# a trial with its match's striker seat and participant, and the striker annotation if any;
# ``{held}`` is ``t.seat_held``, or NULL for files older than that column
TRIALS_SQL = """
SELECT t.match_id, t.idx, t.outcome, m.striker_kind, m.participant, d.successful, {held}
FROM trials t
JOIN matches m ON m.id = t.match_id
LEFT JOIN demonstrations d ON d.match_id = t.match_id AND d.trial = t.idx AND d.role = 'striker'
ORDER BY m.created_at, t.match_id, t.idx
"""
TRACE_SQL = "SELECT trace_gz FROM trials WHERE match_id = ? AND idx = ?"

# Why a trial is not a demonstration, in the order the checks run.
NOT_THE_MATCH = "not the match asked for"
NOT_THE_SEAT_KIND = "striker seat of another kind"
NOT_THE_PARTICIPANT = "another participant or none"
NOT_HELD = "the participant did not hold the seat for the whole trial (a drop): not data"
UNSUCCESSFUL = "unsuccessful (annotated so, or no goal; --all keeps them)"
NO_TRACE = "no trace stored (a results-only match, e.g. the exhibition)"
UNREADABLE = "trace unreadable"


class RecordsFormatError(ValueError):
    """The database is readable but is not the match server's records."""


class Cursor(Protocol):
    def fetchall(self) -> list[Any]: ...
    def fetchone(self) -> Any: ...


class Connection(Protocol):
    """What is read of a database connection (``sqlite3.Connection`` has it)."""

    def execute(self, sql: str, parameters: Sequence[Any] = ..., /) -> Cursor: ...


@dataclass(frozen=True, slots=True)
class StoredTrial:
    """What the records say about one trial, before its trace is read."""

    match_id: str
    index: int
    outcome: str
    seat_kind: str  # of the striker seat
    participant: str | None
    annotated: bool | None  # the striker annotation, None when there is none
    load_trace: Callable[[], dict[str, Any] | None]  # the trace document, None if not kept
    seat_held: bool | None = None  # False: a human seat was left for a moment; None: unknown

    @property
    def successful(self) -> bool:
        return self.outcome == "goal" if self.annotated is None else self.annotated


@dataclass(frozen=True, slots=True)
class TrialFilter:
    participant: str | None = None
    match_id: str | None = None
    seat_kinds: frozenset[str] | None = None  # None: every kind
    include_unsuccessful: bool = False

    def drop_reason(self, t: StoredTrial) -> str | None:
        if self.match_id is not None and t.match_id != self.match_id:
            return NOT_THE_MATCH
        if self.seat_kinds is not None and t.seat_kind not in self.seat_kinds:
            return NOT_THE_SEAT_KIND
        if self.participant is not None and t.participant != self.participant:
            return NOT_THE_PARTICIPANT
        if t.seat_held is False:
            return NOT_HELD
        if not self.include_unsuccessful and not t.successful:
            return UNSUCCESSFUL
        return None


def read_trials(con: Connection, where: str) -> Iterator[StoredTrial]:
    """Every trial in the records behind ``con``, oldest match first; each trace is read
    (and unpacked) only when its ``load_trace`` is called, while ``con`` is open.

    Raises ``RecordsFormatError`` naming ``where`` when a table is missing.
    """
    tables = {r[0] for r in con.execute(TABLES_SQL).fetchall()}
    missing = TABLES - tables
    if missing:
        raise RecordsFormatError(
            f"{where}: not the match server's records (no {', '.join(sorted(missing))} table)"
        )

    def loader(match_id: str, idx: int) -> Callable[[], dict[str, Any] | None]:
        def load() -> dict[str, Any] | None:
            row = con.execute(TRACE_SQL, (match_id, idx)).fetchone()
            return None if row is None or row[0] is None else unpack_trace(row[0])

        return load

    columns = {r[1] for r in con.execute(TRIAL_COLUMNS_SQL).fetchall()}
    held = "t.seat_held" if "seat_held" in columns else "NULL"  # older files
    for match_id, idx, outcome, kind, participant, ok, seat_held in con.execute(
        TRIALS_SQL.format(held=held)
    ).fetchall():
        yield StoredTrial(
            match_id,
            idx,
            outcome,
            kind,
            participant,
            None if ok is None else bool(ok),
            loader(match_id, idx),
            None if seat_held is None else bool(seat_held),
        )
