"""One websocket connection: checks, the join, then each client message routed to its match.

The handler only reads: everything it sends goes through the connection's
``Outbox``. Every failure a client can cause ends in an ``error`` message
(and, where the connection cannot go on, a close code from
``protocol.CloseCode``); none reaches the match loop.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections import Counter

from starlette.websockets import WebSocket

from arena_core.protocol import (
    ClientAnnotation,
    CloseCode,
    Concede,
    ErrorCode,
    ErrorMsg,
    Input,
    Join,
    Leave,
    Ping,
    Pong,
    encode,
)
from arena_core.types import Role
from server import admission
from server.access import origin_allowed
from server.admission import Bucket, DecayingCount
from server.hub import MatchHub
from server.matches import Match
from server.outbox import ConnState, Outbox
from server.roster import Refusal
from server.settings import ServerSettings
from server.tick_stats import ClientFaults

log = logging.getLogger("arena.ws")


class Watchers:
    """Spectators (not seats' players) per address and in all: the connection limits.

    Also each address's budgets (messages, bytes), kept across its connections (a
    client that is closed and connects again does not come back with a full
    budget) and scaled by its number of spectators (each has the budget of one).
    """

    MAX_BUDGETS = 4096  # addresses remembered; past that, all start afresh

    def __init__(self, faults: ClientFaults | None = None) -> None:
        self.faults = faults if faults is not None else ClientFaults()
        self.by_address: Counter[str] = Counter()
        self.total = 0
        self.budgets: dict[str, tuple[Bucket, Bucket]] = {}

    def take(self, address: str, size: int, s: ServerSettings) -> str | None:
        """Charge one message of ``size`` bytes to ``address``; what ran out, if anything."""
        got = self.budgets.get(address)
        if got is None:
            if len(self.budgets) >= self.MAX_BUDGETS:
                self.budgets.clear()
            now = time.monotonic()
            got = (
                Bucket(s.watcher_messages_per_s, s.watcher_message_burst, now),
                Bucket(s.watcher_bytes_per_s, s.watcher_byte_burst, now),
            )
            self.budgets[address] = got
        n = max(1, self.by_address[address])
        messages, data = got
        messages.rate, messages.burst = n * s.watcher_messages_per_s, n * s.watcher_message_burst
        data.rate, data.burst = n * s.watcher_bytes_per_s, n * s.watcher_byte_burst
        now = time.monotonic()
        if not messages.take(1.0, now):
            return "messages"
        if not data.take(size, now):
            return "bytes"
        return None

    def add(self, address: str) -> None:
        self.by_address[address] += 1
        self.total += 1

    def remove(self, address: str) -> None:
        self.total -= 1
        self.by_address[address] -= 1
        if self.by_address[address] <= 0:
            del self.by_address[address]


class Connection:
    def __init__(self, ws: WebSocket, hub: MatchHub, watchers: Watchers) -> None:
        self.ws = ws
        self.hub = hub
        self.settings = s = hub.settings
        self.watchers = watchers
        self.address = ws.client.host if ws.client is not None else "?"
        self.watching = False  # counted in ``watchers``
        self.out = Outbox(ws, s.outbox_limit)  # a peer that does not read: server/transport.py
        now = time.monotonic()
        self.errors = DecayingCount(s.errors_decay_per_s, now)  # a seat's: seats.py
        self.seat_bytes: Bucket | None = None  # a seat holder's byte budget, from its seat
        self.match: Match | None = None
        self.role: Role | None = None  # the seat this connection joined, if it did
        self._pings = Bucket(s.max_pings_per_s, s.max_pings_per_s, now)  # pings a second
        self.left: str | None = None  # why a player gave its seat up on purpose, if it did

    def error(self, err: ErrorMsg, close: int | None = None) -> None:
        self.out.event(encode(err))
        errors = self.errors.add(time.monotonic())
        faults = self.watchers.faults
        faults.report(self.address, err.code.value, err.message[:100], logging.INFO)
        if close is not None:
            self.out.close(close, err.code.value)
        elif errors >= self.settings.max_errors:
            faults.report(self.address, "too_many_errors", "closed 4008")
            self.out.event(
                encode(ErrorMsg(code=ErrorCode.TOO_MANY_ERRORS, message="too many errors"))
            )
            self.out.close(CloseCode.TOO_MANY_ERRORS, "too many errors")

    def fail(self, code: ErrorCode, message: str, close: int) -> None:
        self.error(ErrorMsg(code=code, message=message), close)

    async def receive(self) -> str | bytes | None:
        msg = await self.ws.receive()
        if msg["type"] == "websocket.disconnect":
            # a normal close (1000) is the player leaving; anything else is a drop
            if msg.get("code") == CloseCode.NORMAL and self.left is None:
                self.left = "closed"
            return None
        data: str | bytes | None = msg.get("text")
        if data is None:
            data = msg.get("bytes") or b""
        return data

    async def serve(self, match_id: str) -> None:
        await self.ws.accept()
        self.out.start()
        stats = self.hub.stats
        stats.connections += 1
        try:
            await self._serve(match_id)
        except Exception:
            log.exception("connection to %s failed", match_id)
            self.out.close(CloseCode.INTERNAL, "server error")
        finally:
            stats.connections -= 1
            if self.watching:
                self.watchers.remove(self.address)
            self._leave()
            self.out.close(CloseCode.NORMAL)
            await self.out.wait_closed(2.0)
            self.out.cancel()

    async def _serve(self, match_id: str) -> None:
        if not origin_allowed(self.ws.headers, self.settings.allowed_origins):
            return self.fail(ErrorCode.BAD_ORIGIN, "origin not allowed", CloseCode.BAD_ORIGIN)
        match = self.hub.get(match_id)
        if match is None or match.rules.ended:
            return self.fail(
                ErrorCode.MATCH_NOT_FOUND,
                f"no running match {match_id!r}",
                CloseCode.MATCH_NOT_FOUND,
            )
        try:
            first = await asyncio.wait_for(self.receive(), self.settings.join_timeout_s)
        except TimeoutError:
            return self.fail(ErrorCode.JOIN_REQUIRED, "no join in time", CloseCode.JOIN_REQUIRED)
        if first is None:
            return None
        msg = admission.parse(first)
        if isinstance(msg, ErrorMsg):
            return self.error(msg, CloseCode.JOIN_REQUIRED)
        if not isinstance(msg, Join):
            return self.fail(
                ErrorCode.JOIN_REQUIRED, "the first message must be a join", CloseCode.JOIN_REQUIRED
            )
        if not self._join(match, msg):
            return None
        while self.out.open:
            data = await self.receive()
            if data is None:
                return None
            if self._within_budget(data):
                self._dispatch(admission.parse(data))
        return None

    def _within_budget(self, data: str | bytes) -> bool:
        """Spectators: their address's messages and bytes; seats: their bytes (unparsed)."""
        size = len(data)  # characters of text: close enough to bytes for a budget
        if self.seat_bytes is None:
            what = self.watchers.take(self.address, size, self.settings)
        else:
            what = None if self.seat_bytes.take(size, time.monotonic()) else "bytes"
        if what is None:
            return True
        self.error(ErrorMsg(code=ErrorCode.RATE_LIMITED, message=f"too many {what} a second"))
        return False

    def _admit_watcher(self, match: Match) -> bool:
        """The connection limits, for spectators only: a seat's player is always admitted."""
        s, w = self.settings, self.watchers
        if w.total >= s.max_connections:
            why = f"the server has {w.total} spectators (limit {s.max_connections})"
        elif (full := match.spectators_full()) is not None:
            why = full
        elif w.by_address[self.address] >= s.max_spectators_per_address:
            why = f"{s.max_spectators_per_address} spectators from your address already"
        else:
            w.add(self.address)
            self.watching = True
            return True
        self.fail(ErrorCode.TOO_MANY_CONNECTIONS, why, CloseCode.TOO_MANY_CONNECTIONS)
        return False

    def _join(self, match: Match, msg: Join) -> bool:
        if msg.role == "spectator":
            if not self._admit_watcher(match):
                return False
            self.out.state = ConnState.JOINED
            self.match = match
            match.watch(self.out)  # its welcome first
            return True
        role = Role(msg.role)
        self.out.observations = msg.observations  # set before the join sends any frame
        got = match.join_seat(
            role, msg.token, self.out, msg.client, msg.with_state, msg.observations
        )
        if isinstance(got, Refusal):
            self.fail(got.code, got.message, got.close)
            return False
        self.out.state = ConnState.JOINED
        self.match, self.role = match, role
        self.seat_bytes, self.errors = match.rules.seat_budget(role)
        return True

    def _dispatch(self, msg: object) -> None:
        match = self.match
        assert match is not None
        if isinstance(msg, ErrorMsg):
            return self.error(msg)
        if isinstance(msg, Ping):
            return self._pong(match, msg)
        if isinstance(msg, Join):
            return self.error(ErrorMsg(code=ErrorCode.ALREADY_JOINED, message="joined already"))
        if isinstance(msg, Leave):
            return self._leave_now(match)
        role = self.role
        if role is None or not match.rules.roster.holds_seat(role, self.out):
            kind = msg.type if isinstance(msg, Input | ClientAnnotation | Concede) else "input"
            return self.error(
                ErrorMsg(code=ErrorCode.WRONG_ROLE, message="spectators only watch", ref=kind)
            )
        now = time.monotonic()  # the match loop's clock (matches.py)
        err: ErrorMsg | None = None
        if isinstance(msg, Input):
            err = match.take_input(role, msg, now)
        elif isinstance(msg, ClientAnnotation):
            err = match.take_annotation(role, msg, now)
        elif isinstance(msg, Concede):
            err = match.concede(role, now)
        if err is not None:
            self.error(err)
        return None

    def _pong(self, match: Match, msg: Ping) -> None:
        if not self._pings.take(1.0, time.monotonic()):
            return self.error(
                ErrorMsg(code=ErrorCode.RATE_LIMITED, message="too many pings", ref="ping")
            )
        pong = Pong(
            id=msg.id,
            client_time=msg.client_time,
            server_time=time.time(),
            tick=match.rules.current_tick,
        )
        self.out.event(encode(pong))
        return None

    def _leave_now(self, match: Match) -> None:
        """``leave``: free the seat (a spectator just goes), then close normally."""
        self.left = "left"
        if self.role is not None:
            match.release_seat(self.role, self.out, "left")
        else:
            match.unwatch(self.out)
        self.out.close(CloseCode.NORMAL, "left")

    def _leave(self) -> None:
        match = self.match
        if match is None:
            return
        if self.role is None:
            match.unwatch(self.out)
        elif self.left is not None:
            match.release_seat(self.role, self.out, self.left)
        else:
            match.leave_seat(self.role, self.out)
