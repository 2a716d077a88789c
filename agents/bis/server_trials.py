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

from collections.abc import Iterator
from typing import Any

import httpx

from agents.bis.demonstrations import DemonstrationError, Selection, select, sqlite_trials
from arena_core.protocol import admin_headers
from arena_core.records_format import (
    NO_TRACE,
    NOT_HELD,
    NOT_THE_MATCH,
    NOT_THE_PARTICIPANT,
    NOT_THE_SEAT_KIND,
    UNREADABLE,
    UNSUCCESSFUL,
    StoredTrial,
    TrialFilter,
)

__all__ = [
    "NOT_HELD",
    "NOT_THE_MATCH",
    "NOT_THE_PARTICIPANT",
    "NOT_THE_SEAT_KIND",
    "NO_TRACE",
    "REST_MATCH_LIMIT",
    "SEAT_KINDS",
    "UNREADABLE",
    "UNSUCCESSFUL",
    "Selection",
    "StoredTrial",
    "TrialFilter",
    "rest_trials",
    "select",
    "sqlite_trials",
]

SEAT_KINDS = ("human", "remote_agent", "agent")
REST_MATCH_LIMIT = 1000  # the most GET /api/matches answers with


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
