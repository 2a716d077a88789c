"""``GET /api/matches`` as JSON bytes, built in a worker thread, ended matches from a cache.

The listing was built on the event loop that ticks the matches: FastAPI runs a
plain ``def`` handler in its thread pool but serializes the returned models on
the loop, and each recorded match cost a query of its trials and a model (51 ms
for 400 matches; a client polling it flat out raised every match's tick
lateness p99 from 0.94 to 36 ms). Now the handler returns the bytes made here:

- an ended match does not change, so its JSON is made once and kept (the newest
  ``MAX_CACHED`` of them): a listing reads only the ids of the recorded matches,
  and builds the rows it has not seen;
- a live match's JSON is made again only when what it shows changed (its
  status, trial, results, seats, spectators: ``_live_key``);
- a whole listing is kept for its ``limit`` while nothing changed: the live
  matches' keys and the records' count and newest creation time
  (one ``SELECT``), so a client polling it flat out costs a few attribute reads
  and one query a request, where Python work in the worker thread took the GIL
  from the tick loop at every one of its system calls;
- a request whose listing was made less than ``KEEP_S`` ago, and whose live
  matches show what they showed then, is answered on the loop from the kept
  bytes (``kept``: a few attribute reads a live match, no query, no thread);
  only the others go to a worker thread (``json``). The hop to a thread and
  back was most of what a poller cost the loop: each wake-up of the worker
  took the GIL from the tick loop (issue 23: +1.3 ms of realtime p99, polled
  flat out). Matches change only through this server, and a live match stays in
  ``hub.matches`` for ``ended_match_linger_s`` after it ended, so the live keys
  see every change the server makes at once; what another program writes to
  the records shows within ``KEEP_S``.
"""

from __future__ import annotations

import sqlite3
import threading
import time
from collections import OrderedDict
from collections.abc import Callable

from arena_core.protocol import MatchInfo
from server import match_views
from server.hub import MatchHub
from server.matches import Match

MAX_CACHED = 4096  # ended matches' JSON kept (about 1-2 KB each)
LIVE_STATUSES = ("waiting", "running")  # a row in these may still change
KEEP_S = 1.0  # a kept listing is answered on the loop for this long (if its live keys hold)


def _encode(info: MatchInfo) -> bytes:
    data: bytes = info.__pydantic_serializer__.to_json(info)
    return data


def _live_key(m: Match) -> tuple[object, ...]:
    """What a live match's ``MatchInfo`` shows that changes while it runs."""
    r = m.rules
    seats = tuple((s.claimed, s.client is not None, s.total_misses) for s in r.seats.values())
    return (r.status, r.trial_index, len(r.results), r.ended_at, r.paused, len(r.spectators), seats)


def _shown(hub: MatchHub) -> tuple[object, ...]:
    """What the in-memory matches show: the hub's count of matches created, ended and let go
    (an ended match shows the same until it goes), and each live match's key."""
    return (hub.version, tuple((m.id, _live_key(m)) for m in list(hub.live.values())))


class MatchListing:
    """The listing's JSON; ``info_of_row`` builds a recorded match's ``MatchInfo``."""

    def __init__(self, info_of_row: Callable[[MatchHub, sqlite3.Row], MatchInfo]) -> None:
        self.info_of_row = info_of_row
        self._ended: OrderedDict[str, bytes] = OrderedDict()
        self._live: dict[str, tuple[tuple[object, ...], float, bytes]] = {}  # key, created, JSON
        # limit -> (what it showed, body, when it was made or found unchanged)
        self._bodies: dict[int, tuple[tuple[object, tuple[object, ...]], bytes, float]] = {}
        self._lock = threading.Lock()
        self.built = 0  # rows built from the records (the rest came from the cache)
        self.bodies_built = 0  # whole listings made (the rest were kept ones)
        self.answered_on_loop = 0  # requests answered by ``kept``

    def _recorded(self, hub: MatchHub, match_id: str) -> bytes | None:
        with self._lock:
            got = self._ended.get(match_id)
            if got is not None:
                self._ended.move_to_end(match_id)
                return got
        row = hub.records.match_row(match_id)
        if row is None:
            return None
        data = _encode(self.info_of_row(hub, row))
        self.built += 1
        if row["status"] not in LIVE_STATUSES:
            with self._lock:
                self._ended[match_id] = data
                while len(self._ended) > MAX_CACHED:
                    self._ended.popitem(last=False)
        return data

    def _live_entries(self, matches: list[Match]) -> dict[str, tuple[float, bytes]]:
        out = {}
        with self._lock:
            for m in matches:
                key = _live_key(m)
                got = self._live.get(m.id)
                if got is None or got[0] != key:
                    info = match_views.info(m.rules)
                    got = self._live[m.id] = (key, info.created_at, _encode(info))
                out[m.id] = (got[1], got[2])
            for gone in self._live.keys() - out.keys():
                del self._live[gone]
        return out

    def entries(self, hub: MatchHub, limit: int) -> list[tuple[float, bytes]]:
        """(created_at, JSON) of the newest ``limit`` matches, live or recorded, newest first."""
        live = self._live_entries(list(hub.matches.values()))
        with hub.records.reading() as c:
            ids = c.execute(
                "SELECT id, created_at FROM matches ORDER BY created_at DESC LIMIT ?", (limit,)
            ).fetchall()
        out = list(live.values())
        for match_id, created_at in ids:
            if match_id in live:
                continue
            data = self._recorded(hub, match_id)
            if data is not None:
                out.append((created_at, data))
        out.sort(key=lambda e: e[0], reverse=True)
        return out[:limit]

    def kept(self, hub: MatchHub, limit: int) -> bytes | None:
        """(On the loop) The body kept for ``limit`` if it is younger than ``KEEP_S`` and the
        live matches show what they showed; None: build it with ``json`` (in a thread)."""
        kept = self._bodies.get(limit)
        if kept is None or time.monotonic() - kept[2] > KEEP_S or kept[0][1] != _shown(hub):
            return None
        self.answered_on_loop += 1
        return kept[1]

    def json(self, hub: MatchHub, limit: int) -> bytes:
        """The body of ``GET /api/matches?limit=``: a JSON array of ``MatchInfo``."""
        live = _shown(hub)  # before the build: a change meanwhile makes the next one build
        with hub.records.reading() as c:
            recorded = tuple(c.execute("SELECT count(*), max(created_at) FROM matches").fetchone())
        shown = (recorded, live)
        kept = self._bodies.get(limit)
        if kept is not None and kept[0] == shown:
            body = kept[1]
        else:
            body = b"[" + b",".join(data for _, data in self.entries(hub, limit)) + b"]"
            self.bodies_built += 1
        with self._lock:
            if len(self._bodies) >= 16 and limit not in self._bodies:
                self._bodies.clear()  # limits asked for: 1..1000, a few in practice
            self._bodies[limit] = (shown, body, time.monotonic())
        return body


def listing_of(
    state: object, info_of_row: Callable[[MatchHub, sqlite3.Row], MatchInfo]
) -> MatchListing:
    """The app's one ``MatchListing`` (``app.state.listing``), made on first use."""
    listing: MatchListing | None = getattr(state, "listing", None)
    if listing is None:
        listing = MatchListing(info_of_row)
        setattr(state, "listing", listing)  # noqa: B010 (starlette's State)
    return listing
