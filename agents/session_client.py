"""One client session over a match's websocket: what every Python client shares.

    session = SessionClient(url, Role.STRIKER, token)

    async def body(link: Link) -> bool:  # one Link per accepted join
        for event in link.events:  # what the join read, the welcome's among them
            ...
        while True:
            for event in session.core.receive(await link.ws.recv()):
                ...  # send session.core.input_text(tick, action) for an Act
                # return True when done (the match is over)

    await session.play(body)  # a ConnectionClosed in the body: joined again, same token

The session is the I/O shell of an ``agents.client_core.ClientCore`` (``core``), which
reads the server's texts and writes the client's: each iteration connects, sends the
core's ``join`` (token, client name, ``with_state``) and hands the core what arrives up
to the ``welcome``; the core's input numbering then continues above the server's
``snapshot.last_seq``, so a resumed seat never sends a seq the server has taken.
``play(body)`` is the one loop every client runs (iterating the session by hand is the
same loop, written out). The loop ends when the server closes with 1000 (the match is
over), when ``stop`` is set, or when the body breaks out; it raises ``SessionRefused`` on a close of
``arena_core.protocol.FINAL_CLOSES`` (a wrong token, no such match, another
connection took the seat, ...) and ``SessionLost`` when no join succeeded for the
seat's grace period. Leaving the ``async with`` closes the connection normally.

The anchor is websockets' own ``async for ws in connect(uri)``: a connection per
iteration, a body that ``continue``s on ``ConnectionClosed``, a back-off that grows and
is reset by a success, and a rule saying which failures are final. It differs in three
places, each for a reason: the back-off is reset by a ``welcome`` (a server that takes
the TCP connection and closes 4029 at once is not retried in a loop); the delays start
at 0.2 s, where websockets' are module settings that start at up to 5 s and grow from
3.1 s (a seat is freed after its grace period, 10 s by default); and the close codes of
our protocol, not only the HTTP handshake, decide what is final. A handshake answered
429 waits at least its ``Retry-After`` (the server's reconnect limit, docs/protocol.md).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import random
import time
from collections import deque
from collections.abc import AsyncIterator, Awaitable, Callable, Iterator
from dataclasses import dataclass, field
from types import TracebackType

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidStatus, InvalidURI

from agents.client_core import ClientCore, ClientEvent, Joined, ServerError
from arena_core.protocol import (
    FINAL_CLOSES,
    RECONNECT_BACKOFF,
    CloseCode,
    ErrorMsg,
    Welcome,
)
from arena_core.types import Role

StatusHook = Callable[[str, str], None]  # (state, detail): connecting, reconnecting, connected


class SessionRefused(Exception):
    """The server refused the client for good: a close of ``FINAL_CLOSES`` (not 1000)."""

    def __init__(self, code: int | None, reason: str = "", error: ErrorMsg | None = None):
        self.code, self.reason, self.error = code, reason, error
        if error is not None:
            text = f"the server refused to join: {error.code.value}: {error.message}"
        else:
            text = FINAL_CLOSES.get(code or 0, f"closed by the server: {code} {reason}".strip())
        super().__init__(text)


class SessionLost(Exception):
    """No join succeeded for as long as the session keeps trying (the seat is lost)."""


@dataclass(frozen=True, slots=True)
class Backoff:
    """Delays between attempts: ``first_s``, times ``factor`` up to ``max_s``, each drawn in
    ``[(1 - jitter) d, d]`` so that clients dropped together do not come back together
    (RFC 6455 section 7.2.3). The defaults are the protocol's ``RECONNECT_BACKOFF``, which
    the browser uses too."""

    first_s: float = RECONNECT_BACKOFF["first_s"]
    factor: float = RECONNECT_BACKOFF["factor"]
    max_s: float = RECONNECT_BACKOFF["max_s"]
    jitter: float = RECONNECT_BACKOFF["jitter"]

    def delays(self, rng: random.Random) -> Iterator[float]:
        d = self.first_s
        while True:
            yield d * (1.0 - self.jitter * rng.random())
            d = min(d * self.factor, self.max_s)


@dataclass(slots=True)
class Link:
    """One accepted join: the connection, its welcome, and what came before the welcome."""

    ws: ClientConnection
    welcome: Welcome
    welcome_text: str | bytes
    early: list[str | bytes]  # messages (events) the server sent before the welcome
    rejoined: bool  # not the session's first welcome
    events: list[ClientEvent] = field(default_factory=list)  # the core's, of early + welcome

    async def recv(
        self, timeout: float | None = None, stop: asyncio.Event | None = None
    ) -> str | bytes | None:
        """The next message; None after ``timeout`` or once ``stop`` is set (nothing lost:
        websockets' ``recv`` may be cancelled). Raises ``ConnectionClosed``."""
        if stop is None:
            try:
                return await asyncio.wait_for(self.ws.recv(), timeout)
            except TimeoutError:
                return None
        recv = asyncio.ensure_future(self.ws.recv())
        stopped = asyncio.ensure_future(stop.wait())
        try:
            done, _ = await asyncio.wait(
                {recv, stopped}, timeout=timeout, return_when=asyncio.FIRST_COMPLETED
            )
        finally:
            stopped.cancel()
        if recv in done:
            return recv.result()
        recv.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await recv
        return None


@dataclass
class SessionClient:
    """Joins ``role`` (a seat with its ``token``, or ``"spectator"``) of the match at the
    ws:// ``url``; iterate it for links. ``first_join_for_s``: how long to keep trying the
    very first join (0: one attempt); ``rejoin_for_s``: after a drop (None: the match's
    grace period for a seat, for ever for a spectator). ``ping_every_s`` sends the
    protocol's ``ping`` (``rtt_s`` from the pongs the body hands to ``saw_pong``);
    ``keepalive`` is websockets' own ping interval and timeout."""

    url: str
    role: Role | str
    token: str | None = None
    client: str = ""
    with_state: bool = False
    stop: asyncio.Event | None = None
    backoff: Backoff = field(default_factory=Backoff)
    first_join_for_s: float = 10.0
    rejoin_for_s: float | None = None
    max_attempts: int | None = None  # failed attempts in a row before giving up
    ping_every_s: float | None = None
    keepalive: tuple[float | None, float | None] = (20.0, 20.0)
    open_timeout_s: float = 10.0
    close_timeout_s: float = 10.0
    max_size: int = 2**22
    on_status: StatusHook | None = None
    rng: random.Random = field(default_factory=random.Random)
    core: ClientCore | None = None  # None: a new one for ``role``
    joins: int = 0  # welcomes received
    attempts: int = 0  # connection attempts after the first
    errors: list[ErrorMsg] = field(default_factory=list)
    waits: deque[float] = field(default_factory=lambda: deque(maxlen=64))  # newest back-offs
    rtt_s: float | None = None
    ws: ClientConnection | None = None
    _ping_id: int = 0
    _closed_by_us: bool = False
    _pinger: asyncio.Task[None] | None = None
    _retry_after_s: float = 0.0  # a 429's Retry-After: the next wait is at least this

    def __post_init__(self) -> None:
        if self.core is None:
            self.core = ClientCore(self.role)

    @property
    def the_core(self) -> ClientCore:
        assert self.core is not None
        return self.core

    @property
    def role_name(self) -> str:
        return self.role.value if isinstance(self.role, Role) else self.role

    @property
    def seq(self) -> int:
        """The newest input seq sent (or taken by the server, after a welcome)."""
        return self.the_core.seq

    def next_seq(self) -> int:
        return self.the_core.next_seq()

    def saw_pong(self, client_time: float | None) -> None:
        if client_time is not None:
            self.rtt_s = time.monotonic() - client_time

    def drop(self) -> None:
        """Cut the connection without a closing handshake, as a network fault does."""
        if self.ws is not None:
            self.ws.transport.abort()

    async def close(self, reason: str = "") -> None:
        """Close normally (1000): a player's seat is freed at once; the loop then ends."""
        self._closed_by_us = True
        if self.ws is not None:
            await self.ws.close(CloseCode.NORMAL, reason)

    async def __aenter__(self) -> SessionClient:
        return self

    async def __aexit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._stop_pings()
        if self.ws is not None and not self._closed_by_us:
            with contextlib.suppress(ConnectionClosed, OSError):
                await self.ws.close(CloseCode.NORMAL)

    # --- the loop ----------------------------------------------------------------------

    async def play(self, body: Callable[[Link], Awaitable[bool]]) -> bool:
        """Run ``body`` on each link until it returns True (done): then True. A body that
        raises ``ConnectionClosed`` was dropped: the session joins again, unless the core
        has read the match's end (True). False: the loop ended without the body being
        done (closed with 1000, or ``stop``). Raises ``SessionRefused``, ``SessionLost``."""
        async with self:
            async for link in self:
                try:
                    if await body(link):
                        return True
                except ConnectionClosed:
                    if self.the_core.over:
                        return True
        return False

    async def __aiter__(self) -> AsyncIterator[Link]:
        delays: Iterator[float] | None = None
        since = time.monotonic()  # of the first attempt, then of the last drop
        failed = 0  # attempts in a row without a welcome
        self._status("connecting", self.url)
        while not self._stopping():
            why = await self._attempt()
            if isinstance(why, Link):
                delays, link, failed = None, why, 0
                self._start_pings(link.ws)
                try:
                    yield link
                finally:
                    self._stop_pings()
                code = await self._settle(link.ws)
                if code == CloseCode.NORMAL or self._stopping():
                    return
                if code in FINAL_CLOSES:
                    raise SessionRefused(code, link.ws.close_reason or "")
                since, why = time.monotonic(), f"connection lost (code {code})"
            if self.max_attempts is not None and failed >= self.max_attempts:
                raise SessionLost(f"gave up after {failed} reconnection attempts ({why})")
            failed += 1
            limit = self._limit()
            if time.monotonic() - since >= limit:
                if self.joins == 0:
                    raise SessionLost(f"cannot connect to {self.url}: {why}")
                raise SessionLost(f"no connection for {limit:.0f} s: the seat is lost")
            delays = delays or self.backoff.delays(self.rng)
            delay = max(next(delays), self._retry_after_s)
            self._retry_after_s = 0.0
            self.waits.append(delay)
            self.attempts += 1
            self._status("reconnecting", f"{why}; retrying in {delay:.1f} s")
            await self._wait(delay)

    async def _attempt(self) -> Link | str:
        """A link, or why this attempt failed (raises when no retry can help)."""
        try:
            ws = await connect(
                self.url,
                open_timeout=self.open_timeout_s,
                close_timeout=self.close_timeout_s,
                ping_interval=self.keepalive[0],
                ping_timeout=self.keepalive[1],
                max_size=self.max_size,
                compression=None,
            )
        except InvalidURI as e:
            raise SessionLost(f"cannot connect to {self.url}: {e}") from None
        except InvalidStatus as e:
            status = e.response.status_code
            if status < 500 and status != 429:
                raise SessionLost(f"cannot connect to {self.url}: {e}") from None
            if status == 429:  # too many handshakes from this address: wait as told
                self._retry_after_s = _seconds(e.response.headers.get("Retry-After"))
            return f"{type(e).__name__}: {e}"
        except (OSError, TimeoutError, InvalidHandshake) as e:  # refused, cut, timed out
            return f"{type(e).__name__}: {e}"
        self.ws = ws
        try:
            async with asyncio.timeout(self.open_timeout_s):
                return await self._join(ws)
        except TimeoutError:
            ws.transport.abort()  # not a close: a seat's server keeps it for the grace period
            return f"no welcome within {self.open_timeout_s:g} s"
        except ConnectionClosed:
            code = ws.close_code
            if code in FINAL_CLOSES:
                error = self.errors[-1] if self.errors else None
                raise SessionRefused(code, ws.close_reason or "", error) from None
            return f"connection lost (code {code})"

    async def _join(self, ws: ClientConnection) -> Link:
        core = self.the_core
        join = core.join_text(self.token, self.client, self.with_state)
        with contextlib.suppress(ConnectionClosed):  # refused at once: its error is still read
            await ws.send(join)
        early: list[str | bytes] = []
        events: list[ClientEvent] = []
        error: ErrorMsg | None = None
        while True:
            text = await ws.recv()
            got = core.receive(text)
            joined = next((e for e in got if type(e) is Joined), None)
            if joined is not None:
                events += got
                break
            for e in got:
                if type(e) is ServerError:
                    self.errors.append(e.error)  # the close that follows says if it is final
                    error = e.error
            if error is None:
                early.append(text)
                events += got
        welcome = joined.welcome
        if self.rejoin_for_s is None and welcome.role != "spectator":
            self.rejoin_for_s = welcome.match.grace_s
        self.joins += 1
        link = Link(ws, welcome, text, early, rejoined=self.joins > 1, events=events)
        self._status("connected", "resumed" if welcome.resumed else "")
        return link

    async def _settle(self, ws: ClientConnection) -> int | None:
        """The body is done with ``ws``: its close code (closing it if the body did not)."""
        if ws.close_code is None and not self._closed_by_us and not self._stopping():
            with contextlib.suppress(ConnectionClosed, OSError):
                await ws.close(CloseCode.GOING_AWAY)  # a drop to the server: the seat waits
        with contextlib.suppress(ConnectionClosed, OSError):
            await ws.wait_closed()
        self.ws = None
        return ws.close_code

    def _limit(self) -> float:
        if self.joins == 0:
            return self.first_join_for_s
        return math.inf if self.rejoin_for_s is None else self.rejoin_for_s

    def _stopping(self) -> bool:
        return self._closed_by_us or (self.stop is not None and self.stop.is_set())

    async def _wait(self, delay: float) -> None:
        if self.stop is None:
            await asyncio.sleep(delay)
            return
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self.stop.wait(), delay)

    def _status(self, state: str, detail: str) -> None:
        if self.on_status is not None:
            self.on_status(state, detail)

    # --- pings -------------------------------------------------------------------------

    def _start_pings(self, ws: ClientConnection) -> None:
        if self.ping_every_s is not None:
            loop = asyncio.get_running_loop()
            self._pinger = loop.create_task(self._ping_loop(ws, self.ping_every_s))

    def _stop_pings(self) -> None:
        if self._pinger is not None:
            self._pinger.cancel()
            self._pinger = None

    async def _ping_loop(self, ws: ClientConnection, every_s: float) -> None:
        with contextlib.suppress(ConnectionClosed):
            while True:
                self._ping_id += 1
                await ws.send(ClientCore.ping_text(self._ping_id, time.monotonic()))
                await asyncio.sleep(every_s)


def _seconds(header: str | None) -> float:
    """A ``Retry-After`` of delta-seconds (the form our server sends); 0 for anything else."""
    try:
        return max(0.0, float(header or 0))
    except ValueError:
        return 0.0
