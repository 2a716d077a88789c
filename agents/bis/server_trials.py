"""Demonstrations from what the match server records: its SQLite file or its REST API.

Every trial the server stored with a trace can be a demonstration of the
striker, whoever played it: a person in the browser or with a pad (``human``),
a program in an open seat (``remote_agent``, e.g. ``arena agent --agent
feint``) or an in-process agent (``agent``). A trial's success is its striker
annotation in the ``demonstrations`` table when it has one (set from the
outcome, or by hand: ``PATCH .../annotation``, the pad's Y/X), else whether it
scored. ``select`` applies the filters and says why each dropped trial was
dropped, so ``arena learn`` can print it.

    sel = select(sqlite_trials(path), TrialFilter(participant="P07"))
    sel = select(rest_trials("http://127.0.0.1:8000"), TrialFilter())
"""

from __future__ import annotations

import sqlite3
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

from agents.bis.demonstrations import Demonstration, DemonstrationError, from_trace_json
from arena_core.packed_trace import unpack_trace
from arena_core.protocol import admin_headers

SEAT_KINDS = ("human", "remote_agent", "agent")
REST_MATCH_LIMIT = 1000  # the most GET /api/matches answers with

# Why a trial was not kept, in the order the checks run.
NOT_THE_MATCH = "not the match asked for"
NOT_THE_SEAT_KIND = "striker seat of another kind"
NOT_THE_PARTICIPANT = "another participant or none"
NOT_HELD = "the participant did not hold the seat for the whole trial (a drop): not data"
UNSUCCESSFUL = "unsuccessful (annotated so, or no goal; --all keeps them)"
NO_TRACE = "no trace stored (a results-only match, e.g. the exhibition)"
UNREADABLE = "trace unreadable"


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


@dataclass(slots=True)
class Selection:
    source: str
    read: int = 0
    kept: list[Demonstration] = field(default_factory=list)
    dropped: Counter[str] = field(default_factory=Counter)
    matches: set[str] = field(default_factory=set)

    def lines(self) -> list[str]:
        """What ``arena learn`` prints: trials read, kept, and each reason for dropping."""
        out = [
            f"read {self.read} trials of {len(self.matches)} matches from {self.source}",
            f"kept {len(self.kept)} as demonstrations",
        ]
        if self.dropped:
            out.append(f"dropped {sum(self.dropped.values())}:")
            out += [f"  {n} {why}" for why, n in self.dropped.most_common()]
        return out


def select(trials: Iterator[StoredTrial], flt: TrialFilter, source: str) -> Selection:
    """Read each trial's trace only when it passes the filter (a trace is 100-300 kB)."""
    sel = Selection(source)
    for t in trials:
        sel.read += 1
        sel.matches.add(t.match_id)
        why = flt.drop_reason(t)
        if why is None:
            doc = t.load_trace()
            if doc is None:
                why = NO_TRACE
            else:
                where = f"{source}: {t.match_id} trial {t.index}"
                try:
                    sel.kept.append(
                        from_trace_json(
                            {**doc, "outcome": t.outcome, "successful": t.successful}, where
                        )
                    )
                except DemonstrationError as e:
                    why = f"{UNREADABLE} ({e})"
        if why is not None:
            sel.dropped[why] += 1
    return sel


# --- the server's SQLite file -------------------------------------------------------------

_TRIALS_SQL = """
SELECT t.match_id, t.idx, t.outcome, m.striker_kind, m.participant, d.successful, {held}
FROM trials t
JOIN matches m ON m.id = t.match_id
LEFT JOIN demonstrations d ON d.match_id = t.match_id AND d.trial = t.idx AND d.role = 'striker'
ORDER BY m.created_at, t.match_id, t.idx
"""


def sqlite_trials(path: Path) -> Iterator[StoredTrial]:
    """Trials of a database written by ``server/records.py`` (read-only; the server may run)."""
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    except sqlite3.Error as e:
        raise DemonstrationError(f"{path}: not a readable SQLite database: {e}") from None
    try:
        missing = {"matches", "trials", "demonstrations"} - tables
        if missing:
            raise DemonstrationError(
                f"{path}: not the match server's records (no {', '.join(sorted(missing))} table)"
            )

        def loader(match_id: str, idx: int) -> Callable[[], dict[str, Any] | None]:
            def load() -> dict[str, Any] | None:
                row = con.execute(
                    "SELECT trace_gz FROM trials WHERE match_id = ? AND idx = ?", (match_id, idx)
                ).fetchone()
                if row is None or row[0] is None:
                    return None
                return unpack_trace(row[0])

            return load

        try:
            columns = {r[1] for r in con.execute("PRAGMA table_info(trials)")}
            held_sql = "t.seat_held" if "seat_held" in columns else "NULL"  # older files
            rows = con.execute(_TRIALS_SQL.format(held=held_sql)).fetchall()
            for match_id, idx, outcome, kind, participant, ok, held in rows:
                annotated = None if ok is None else bool(ok)
                yield StoredTrial(
                    match_id,
                    idx,
                    outcome,
                    kind,
                    participant,
                    annotated,
                    loader(match_id, idx),
                    None if held is None else bool(held),
                )
        except sqlite3.DatabaseError as e:
            raise DemonstrationError(f"{path}: not a readable SQLite database: {e}") from None
    finally:
        con.close()


# --- a running server's REST API ----------------------------------------------------------


def _get(http: httpx.Client, url: str) -> Any:
    try:
        r = http.get(url)
    except httpx.HTTPError as e:
        raise DemonstrationError(f"{url}: cannot reach the server: {e}") from None
    if r.status_code == 404:
        return None
    if r.status_code == 401:
        raise DemonstrationError(
            f"{url}: the server asks for its admin token: set ARENA_ADMIN_TOKEN"
            " (or read its SQLite file)"
        )
    if r.status_code != 200:
        raise DemonstrationError(f"{url}: HTTP {r.status_code}: {r.text[:200]}")
    try:
        return r.json()
    except ValueError:
        raise DemonstrationError(f"{url}: the answer is not JSON") from None


def rest_trials(base: str, timeout_s: float = 30.0) -> Iterator[StoredTrial]:
    """Trials of the newest ``REST_MATCH_LIMIT`` matches of the server at ``base``.

    A match's participant is known from ``GET /api/demonstrations``, that is for
    matches with a human seat (a study's matches always have one).
    """
    base = base.rstrip("/")
    with httpx.Client(timeout=timeout_s, headers=admin_headers()) as http:
        demos = _get(http, f"{base}/api/demonstrations") or []
        if not isinstance(demos, list):
            raise DemonstrationError(f"{base}: not a Shaping Arena server (/api/demonstrations)")
        participants = {d["match_id"]: d.get("participant") for d in demos}
        annotated = {
            (d["match_id"], d["trial"]): bool(d["successful"])
            for d in demos
            if d["role"] == "striker"
        }
        matches = _get(http, f"{base}/api/matches?limit={REST_MATCH_LIMIT}") or []
        for m in sorted(matches, key=lambda m: m["created_at"]):
            mid = m["id"]
            for rec in _get(http, f"{base}/api/matches/{mid}/trials") or []:
                idx = int(rec["index"])
                url = f"{base}/api/matches/{mid}/trials/{idx}/trace"

                def load(url: str = url) -> dict[str, Any] | None:
                    got = _get(http, url)
                    return None if got is None else got["trace"]

                yield StoredTrial(
                    mid,
                    idx,
                    rec["outcome"],
                    m["seats"]["striker"]["kind"],
                    participants.get(mid),
                    annotated.get((mid, idx)),
                    load,
                    rec.get("seat_held"),
                )
