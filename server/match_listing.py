"""``GET /api/matches`` as JSON bytes, built in a worker thread, ended matches from a cache.

The listing was built on the event loop that ticks the matches: FastAPI runs a
plain ``def`` handler in its thread pool but serializes the returned models on
the loop, and each recorded match cost a query of its trials and a model (51 ms
for 400 matches; a client polling it flat out raised every match's tick
lateness p99 from 0.94 to 36 ms). Now the handler returns the bytes made here:

- an ended match does not change, so its JSON is made once and kept (the newest
  ``MAX_CACHED`` of them): a listing reads only the ids of the recorded matches,
  and builds the rows it has not seen;
- the live matches (a few dozen at most) are encoded afresh each time;
- everything runs in the caller's thread (a worker), nothing on the loop but the
  write of the bytes.
"""

from __future__ import annotations

import sqlite3
import threading
from collections import OrderedDict
from collections.abc import Callable

from arena_core.protocol import MatchInfo
from server.hub import MatchHub

MAX_CACHED = 4096  # ended matches' JSON kept (about 1-2 KB each)
LIVE_STATUSES = ("waiting", "running")  # a row in these may still change


def _encode(info: MatchInfo) -> bytes:
    data: bytes = info.__pydantic_serializer__.to_json(info)
    return data


class MatchListing:
    """The listing's JSON; ``info_of_row`` builds a recorded match's ``MatchInfo``."""

    def __init__(self, info_of_row: Callable[[MatchHub, sqlite3.Row], MatchInfo]) -> None:
        self.info_of_row = info_of_row
        self._ended: OrderedDict[str, bytes] = OrderedDict()
        self._lock = threading.Lock()
        self.built = 0  # rows built from the records (the rest came from the cache)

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

    def entries(self, hub: MatchHub, limit: int) -> list[tuple[float, bytes]]:
        """(created_at, JSON) of the newest ``limit`` matches, live or recorded, newest first."""
        live = {m.id: m.info() for m in list(hub.matches.values())}
        with hub.records.reading() as c:
            ids = c.execute(
                "SELECT id, created_at FROM matches ORDER BY created_at DESC LIMIT ?", (limit,)
            ).fetchall()
        out = [(i.created_at, _encode(i)) for i in live.values()]
        for match_id, created_at in ids:
            if match_id in live:
                continue
            data = self._recorded(hub, match_id)
            if data is not None:
                out.append((created_at, data))
        out.sort(key=lambda e: e[0], reverse=True)
        return out[:limit]

    def json(self, hub: MatchHub, limit: int) -> bytes:
        """The body of ``GET /api/matches?limit=``: a JSON array of ``MatchInfo``."""
        return b"[" + b",".join(data for _, data in self.entries(hub, limit)) + b"]"


def listing_of(
    state: object, info_of_row: Callable[[MatchHub, sqlite3.Row], MatchInfo]
) -> MatchListing:
    """The app's one ``MatchListing`` (``app.state.listing``), made on first use."""
    listing: MatchListing | None = getattr(state, "listing", None)
    if listing is None:
        listing = MatchListing(info_of_row)
        setattr(state, "listing", listing)  # noqa: B010 (starlette's State)
    return listing
