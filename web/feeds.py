"""One spectator connection per match, shared by every browser that watches it in the viewer.

A ``Feed`` runs a ``web.spectator.Spectator`` on the viewer's event loop and
hands each server message to its subscriptions, so ten browsers on one match
are one spectator of the server (they count once against its per-match and
per-address caps), not ten. A browser that subscribes to a feed already running
is first given what a new connection would have given it: the connection's
state, a ``welcome`` whose snapshot is the match as it stands now (trial,
results, the newest state) and the annotations kept so far.

What a feed keeps is bounded: the newest state, the results of the match, and
``Notes``, the newest value of each annotation key per role, at most
``MAX_NOTE_KEYS`` keys and ``MAX_NOTE_BYTES`` of JSON a role (the least
recently written go first). Feeds and their subscriptions are changed only on
the viewer's loop; ``web.viewer.Viewer.subscribe`` is the way in from other
threads.
"""

from __future__ import annotations

import asyncio
import json
import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from web.spectator import Spectator

Message = dict[str, Any]
log = logging.getLogger("arena.view")

ROLES = ("striker", "keeper")
MAX_NOTE_KEYS = 64  # a BIS annotation has 12
MAX_NOTE_BYTES = 64 * 1024  # of JSON, a role
# keys an agent sends about the trial in play: forgotten when the next one starts
TRIAL_KEYS = ("region", "region_mean", "sequence", "tactic")


class Notes:
    """The newest value of each annotation key, per role, within the bounds above.

    An agent may send a key once and leave it out later (the BIS striker names
    its target regions only in its first annotation of a set), so keys are kept
    across annotations; but not every key ever sent: past the bounds the least
    recently written key is dropped, and a value above ``MAX_NOTE_BYTES`` alone is
    not kept.
    """

    def __init__(self) -> None:
        self._data: dict[str, dict[str, Any]] = {}
        self._sizes: dict[str, dict[str, int]] = {}
        self._bytes: dict[str, int] = {}

    def update(self, role: object, data: object) -> bool:
        """Merges ``data`` into ``role``'s keys; False (nothing kept) for anything else."""
        if role not in ROLES or not isinstance(data, Mapping):
            return False
        r = str(role)
        keys = self._data.setdefault(r, {})
        sizes = self._sizes.setdefault(r, {})
        total = self._bytes.get(r, 0)
        for k, v in data.items():
            key = str(k)
            size = len(key) + _json_size(v)
            total -= sizes.pop(key, 0)
            keys.pop(key, None)
            if size > MAX_NOTE_BYTES:
                continue
            keys[key], sizes[key] = v, size  # now the most recently written
            total += size
        while keys and (len(keys) > MAX_NOTE_KEYS or total > MAX_NOTE_BYTES):
            oldest = next(iter(keys))
            del keys[oldest]
            total -= sizes.pop(oldest)
        self._bytes[r] = total
        return True

    def get(self, role: str) -> dict[str, Any] | None:
        return self._data.get(role) or None

    def roles(self) -> list[str]:
        return [r for r in ROLES if self._data.get(r)]

    def new_trial(self) -> None:
        """Forgets the keys about the trial in play (``TRIAL_KEYS``); the rest stay."""
        for role, data in self._data.items():
            sizes = self._sizes[role]
            for k in TRIAL_KEYS:
                if k in data:
                    del data[k]
                    self._bytes[role] -= sizes.pop(k)

    def clear(self) -> None:
        self._data.clear()
        self._sizes.clear()
        self._bytes.clear()

    def __len__(self) -> int:
        return sum(len(d) for d in self._data.values())

    @property
    def bytes(self) -> int:
        return sum(self._bytes.values())


def _json_size(value: object) -> int:
    if isinstance(value, bool | int | float) or value is None:
        return 8
    try:
        return len(json.dumps(value, separators=(",", ":")))
    except (TypeError, ValueError):
        return MAX_NOTE_BYTES + 1  # not JSON: never kept


@dataclass(eq=False)
class Subscription:
    """One browser's interest in a match; ``on_message(message, self)`` gets its messages."""

    match_id: str
    on_message: Callable[[Message, Subscription], None]
    feed: Feed | None = None
    cancelled: bool = False

    @property
    def rtt_s(self) -> float | None:
        return self.feed.spectator.rtt_s if self.feed is not None else None


@dataclass(eq=False)
class Feed:
    """The one spectator connection to ``match_id`` and what a late subscriber needs."""

    base_url: str
    match_id: str
    subscriptions: list[Subscription] = field(default_factory=list)
    stop: asyncio.Event = field(default_factory=asyncio.Event)
    done: bool = False
    notes: Notes = field(default_factory=Notes)
    _connection: Message | None = None
    _welcome: Message | None = None
    _state: Message | None = None
    _trial: int | None = None
    _results: list[Any] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.spectator = Spectator(self.base_url, self.match_id, self._on_message)

    async def run(self) -> None:
        try:
            await self.spectator.run(self.stop)
        finally:
            self.done = True

    def subscribe(self, sub: Subscription) -> None:
        """Adds ``sub`` and gives it the match as it stands (on the viewer's loop)."""
        sub.feed = self
        self.subscriptions.append(sub)
        late: list[Message] = []
        if self._connection is not None:
            late.append(self._connection)
        if self._welcome is not None:
            late.append(self._snapshot_welcome())
        for role in self.notes.roles():
            late.append({"type": "annotation", "role": role, "data": self.notes.get(role)})
        for m in late:
            self._deliver(sub, m)

    def unsubscribe(self, sub: Subscription) -> None:
        if sub in self.subscriptions:
            self.subscriptions.remove(sub)

    def _snapshot_welcome(self) -> Message:
        assert self._welcome is not None
        welcome = dict(self._welcome)
        snap = dict(welcome.get("snapshot") or {})
        snap["results"] = list(self._results)
        if self._trial is not None:
            snap["trial"] = self._trial
        if self._state is not None:
            for k in ("trial", "tick", "t", "time_left_s"):
                if k in self._state:
                    snap[k] = self._state[k]
            snap["state"] = self._state.get("state")
        elif self._trial is not None:
            snap["state"] = None  # a trial started, and no frame of it yet
        welcome["snapshot"] = snap
        return welcome

    def _on_message(self, m: Message) -> None:
        kind = m.get("type")
        if kind == "connection":
            self._connection = m
        elif kind == "welcome":
            self._welcome, self._state, self._trial = m, None, None
            snap = m.get("snapshot") or {}
            results = snap.get("results") if isinstance(snap, Mapping) else None
            self._results = list(results) if isinstance(results, list) else []
        elif kind == "state":
            self._state = m
        elif kind == "annotation":
            self.notes.update(m.get("role"), m.get("data"))
        elif kind == "event":
            self._on_event(m)
        for sub in list(self.subscriptions):
            self._deliver(sub, m)

    def _on_event(self, m: Message) -> None:
        ev, detail = m.get("kind"), m.get("detail") or {}
        if not isinstance(detail, Mapping):
            return
        if ev == "trial_start":
            index = detail.get("index", m.get("trial"))
            self._trial = int(index) if isinstance(index, int) else self._trial
            self._state = None
            self.notes.new_trial()
        elif ev == "trial_recorded" and isinstance(detail.get("result"), Mapping):
            result = detail["result"]
            if all(
                not isinstance(r, Mapping) or r.get("index") != result.get("index")
                for r in self._results
            ):
                self._results.append(result)
        elif ev == "set_end" and isinstance(detail.get("results"), list):
            self._results = list(detail["results"])

    def _deliver(self, sub: Subscription, m: Message) -> None:
        if sub.cancelled:
            return
        try:
            sub.on_message(m, sub)
        except Exception:  # one browser's failure is not every browser's
            log.exception("viewer session failed on a %s message", m.get("type"))
