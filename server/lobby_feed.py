"""``/ws/lobby``: the lobby's list of matches pushed to it when it changes, instead of polled.

Each open lobby tab polled ``GET /api/matches`` and ``/api/health`` every 2 s
(20 tabs raised every match's tick lateness p99 to 3.8 ms). Now one task, run
while any lobby is connected, builds the newest ``LOBBY_ROWS`` matches once a
``CHECK_EVERY_S`` in a worker thread (server/match_listing.py) and sends them
to every lobby only when they changed: one build for all tabs, none on the
loop. A message: ``{"type": "lobby", "running": N, "matches": [MatchInfo...]}``;
the first comes at once on connecting. A slow reader gets only the newest
(latest-wins, server/outbox.py). Lobby sockets count as spectators against the
connection limits (per address and in all); what a lobby client sends is
ignored, within its address's spectator budget (past it: 4008).
"""

from __future__ import annotations

import asyncio
import contextlib

from fastapi import APIRouter, WebSocket
from starlette.concurrency import run_in_threadpool

from arena_core.protocol import CloseCode, ErrorCode, ErrorMsg, encode
from server.access import origin_allowed
from server.connections import Watchers
from server.hub import MatchHub
from server.match_listing import MatchListing, listing_of
from server.outbox import Outbox
from server.record_models import info_from_row

LOBBY_ROWS = 40  # the lobby shows the newest 40
CHECK_EVERY_S = 1.0

router = APIRouter()


class LobbyFeed:
    def __init__(self, hub: MatchHub, listing: MatchListing) -> None:
        self.hub = hub
        self.listing = listing
        self.subscribers: set[Outbox] = set()
        self.last: str | None = None  # the newest message sent
        self.builds = 0
        self._task: asyncio.Task[None] | None = None

    def _message(self) -> str:
        """Runs in a worker thread."""
        rows = self.listing.json(self.hub, LOBBY_ROWS).decode()
        return f'{{"type":"lobby","running":{self.hub.running},"matches":{rows}}}'

    async def _run(self) -> None:
        while self.subscribers:
            text = await run_in_threadpool(self._message)
            self.builds += 1
            if text != self.last:
                self.last = text
                for out in list(self.subscribers):
                    out.frame(text, "lobby")
            await asyncio.sleep(CHECK_EVERY_S)
        self.last = None  # nobody watches: the next lobby gets a fresh build
        self._task = None

    def subscribe(self, out: Outbox) -> None:
        self.subscribers.add(out)
        if self.last is not None:
            out.frame(self.last, "lobby")
        if self._task is None:
            self._task = asyncio.get_running_loop().create_task(self._run(), name="lobby feed")

    def unsubscribe(self, out: Outbox) -> None:
        self.subscribers.discard(out)

    async def stop(self) -> None:
        self.subscribers.clear()
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task


def feed_of(ws: WebSocket) -> LobbyFeed:
    """The app's one feed (``app.state.lobby_feed``), made on first use."""
    state = ws.app.state
    feed: LobbyFeed | None = getattr(state, "lobby_feed", None)
    if feed is None:
        feed = LobbyFeed(state.hub, listing_of(state, info_from_row))
        state.lobby_feed = feed
    return feed


@router.websocket("/ws/lobby")
async def lobby_socket(ws: WebSocket) -> None:
    settings = ws.app.state.settings
    watchers: Watchers = ws.app.state.watchers
    address = ws.client.host if ws.client is not None else "?"
    await ws.accept()
    out = Outbox(ws, settings.outbox_limit)
    out.start()
    why = None
    if not origin_allowed(ws.headers, settings.allowed_origins):
        why = (ErrorCode.BAD_ORIGIN, "origin not allowed", CloseCode.BAD_ORIGIN)
    elif watchers.total >= settings.max_connections:
        why = (ErrorCode.TOO_MANY_CONNECTIONS, "the server is full", CloseCode.TOO_MANY_CONNECTIONS)
    elif watchers.by_address[address] >= settings.max_spectators_per_address:
        why = (
            ErrorCode.TOO_MANY_CONNECTIONS,
            f"{settings.max_spectators_per_address} spectators from your address already",
            CloseCode.TOO_MANY_CONNECTIONS,
        )
    if why is not None:
        code, message, close = why
        out.event(encode(ErrorMsg(code=code, message=message)))
        out.close(close, code.value)
        await out.wait_closed(2.0)
        return
    feed = feed_of(ws)
    watchers.add(address)
    feed.subscribe(out)
    try:
        while out.open:
            msg = await ws.receive()
            if msg["type"] == "websocket.disconnect":
                break
            size = len(msg.get("text") or msg.get("bytes") or b"")
            if watchers.take(address, size, settings) is not None:
                watchers.faults.report(address, "lobby_messages", "closed 4008")
                out.close(CloseCode.TOO_MANY_ERRORS, "a lobby sends nothing")
                break
    finally:
        feed.unsubscribe(out)
        watchers.remove(address)
        out.close(CloseCode.NORMAL)
        await out.wait_closed(2.0)
        out.cancel()
