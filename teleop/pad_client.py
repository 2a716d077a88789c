"""The network loop of ``arena teleop``: a pad drives one seat of a match.

Per ``observation`` frame the pad is polled once, mapped (``teleop.mapping``)
and answered with an ``input`` for that tick, so inputs go at the match's
control rate in either clock (in realtime also when frames are late), and a pad
that is unplugged sends the neutral input from the next tick on. Between trials
(no frames) the pad is still polled at the control rate for the mark buttons,
which set the last recorded trial's ``successful`` annotation over REST. A
dropped connection is joined again with the seat token within the server's
grace period (``agents.session_client``); Ctrl-C (``stop``) closes the websocket
normally. The client is a shell: ``agents.client_core.ClientCore`` reads the server's
messages and writes the inputs, ``agents.match_url`` reads the URL, ``teleop.claim``
gets the seat.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from dataclasses import dataclass

import httpx
from websockets.asyncio.client import ClientConnection

from agents.client_core import (
    Act,
    ClientCore,
    ClientEvent,
    Happened,
    Joined,
    MatchOver,
    PongSeen,
    Recorded,
    SeatChanged,
    ServerError,
    TrialOutcome,
    TrialStarted,
    Unreadable,
)
from agents.match_url import MatchAddress, parse_match_url
from agents.session_client import Backoff, Link, SessionClient, SessionLost, SessionRefused
from arena_core.protocol import (
    PROTOCOL_VERSION,
    AnnotationPatch,
    Clock,
    TrialRecord,
    Welcome,
    admin_headers,
)
from arena_core.types import Role
from teleop.claim import TeleopError, detail, take_seat
from teleop.config import DEFAULT_CONFIG, TeleopConfig
from teleop.mapping import Command, PadMapper
from teleop.pad import Pad
from teleop.status import StatusLine

__all__ = ["ClientOptions", "MatchAddress", "TeleopClient", "TeleopError", "parse_match_url"]

CLIENT_NAME = "arena-teleop/1"


@dataclass(frozen=True, slots=True)
class ClientOptions:
    role: Role
    url: str
    token: str | None = None
    config: TeleopConfig = DEFAULT_CONFIG
    trials: int = 5  # used only when the client creates the match
    opponent: str | None = None  # likewise: the agent seat's agent
    linger_s: float = 30.0  # after the match ends, time left to mark the last trial
    ping_interval_s: float = 1.0


class TeleopClient:
    """Plays one seat with ``pad`` until the match ends, ``stop`` is set or the
    seat is lost. ``run`` returns the exit status (0 ended or left, 1 error)."""

    def __init__(
        self,
        options: ClientOptions,
        pad: Pad,
        status: StatusLine | None = None,
        stop: asyncio.Event | None = None,
    ) -> None:
        self.options = options
        self.role = options.role
        self.pad = pad
        self.mapper = PadMapper(options.role, options.config)
        self.status = status or StatusLine()
        self.stop = stop or asyncio.Event()
        self.address = parse_match_url(options.url)
        self.match_id: str | None = self.address.match_id
        self.token: str | None = options.token
        self.core = ClientCore(options.role)
        self.session: SessionClient | None = None
        self.latest_tick: int | None = None  # tick of the newest observation (being) answered
        self.joins = 0  # welcomes received: 1 + the number of reconnections
        self.marks: list[tuple[int, bool]] = []  # (trial index, successful) stored by the server
        self._http: httpx.AsyncClient | None = None
        self._pad_connected: bool | None = None
        self._pending_mark: bool | None = None
        self._tasks: set[asyncio.Task[None]] = set()
        self._attempt = 0  # reconnection attempts since the last drop

    @property
    def match_over(self) -> bool:
        return self.core.over

    # --- seat ----------------------------------------------------------------------------

    async def _seat(self, http: httpx.AsyncClient) -> None:
        """Get a match and a token: the given ones, a claimed seat, or a new match."""
        o = self.options
        taken = await take_seat(http, self.role, self.match_id, self.token, o.trials, o.opponent)
        self.match_id, self.token = taken.match_id, taken.token
        if taken.created is not None:
            self.status.say(f"created match {taken.created.id} ({taken.created.trials} trials)")

    # --- the connection ------------------------------------------------------------------

    async def run(self) -> int:
        self.status.update(role=self.role.value, pad=self.pad.name)
        try:
            async with httpx.AsyncClient(
                base_url=self.address.http_base, timeout=10.0, headers=admin_headers()
            ) as http:
                self._http = http
                try:
                    await self._seat(http)
                    await self._connect_loop()
                    if self.match_over and not self.stop.is_set():
                        await self._linger()
                finally:
                    await self._drain_marks()
        except TeleopError as e:
            self.status.update(connection="closed")
            self.status.say(f"arena teleop: {e}")
            return 1
        except httpx.HTTPError as e:
            self.status.update(connection="closed")
            self.status.say(f"arena teleop: cannot reach {self.address.http_base}: {e}")
            return 1
        finally:
            self.status.close()
        self.status.say("left the match" if not self.match_over else "match over")
        return 0

    async def _connect_loop(self) -> None:
        assert self.match_id is not None
        session = SessionClient(
            self.address.ws_url(self.match_id),
            self.role,
            self.token,
            CLIENT_NAME,
            stop=self.stop,
            backoff=Backoff(first_s=0.2, max_s=1.0),  # within the seat's grace period
            first_join_for_s=0.0,  # a server that cannot be reached is said at once
            ping_every_s=self.options.ping_interval_s,
            keepalive=(2.0, 4.0),
            open_timeout_s=5.0,
            close_timeout_s=2.0,
            on_status=self._on_status,
            core=self.core,
        )
        self.session = session
        try:
            await session.play(self._session)  # a drop: joined again (not after the end)
        except (SessionRefused, SessionLost) as e:
            raise TeleopError(str(e)) from None

    def _on_status(self, state: str, detail: str) -> None:
        if state != "reconnecting" or self.joins == 0:
            return
        if self._attempt == 0:
            self.status.say("connection lost: reconnecting with the seat token")
        self._attempt += 1
        self.status.update(connection=f"reconnecting ({self._attempt})", rtt_ms=None)

    def _welcome(self, welcome: Welcome) -> None:
        if welcome.protocol_version != PROTOCOL_VERSION:
            self.status.say(f"server speaks protocol {welcome.protocol_version}, this client 1")
        if self._attempt:
            self.status.say("reconnected: the seat is resumed")
        self._attempt = 0
        self.joins += 1
        snap = welcome.snapshot
        self.status.update(
            connection="connected",
            role=self.role.value,
            trials=welcome.match.trials,
            trial=snap.trial + 1,
            time_left_s=snap.time_left_s if snap.in_trial else None,
        )

    @property
    def seq(self) -> int:
        """The newest input seq sent (continued above the server's ``last_seq``)."""
        return self.session.seq if self.session is not None else 0

    def drop_connection(self) -> None:
        """Cut the connection without a closing handshake, as a network fault does."""
        if self.session is not None:
            self.session.drop()

    # --- one connected session -----------------------------------------------------------

    async def _session(self, link: Link) -> bool:
        """One joined connection, until the match ends or the player leaves (True)."""
        ws, welcome = link.ws, link.welcome
        for event in link.events:
            if self._handle(event):
                return True
        dt = welcome.control_dt
        realtime = welcome.clock is Clock.REALTIME
        snap = welcome.snapshot
        if snap.in_trial and snap.observation is not None:
            await self._answer(ws, snap.tick)
        next_poll = time.monotonic() + dt
        while not self.stop.is_set():
            text = await link.recv(max(0.0, next_poll - time.monotonic()))
            for event in () if text is None else self.core.receive(text):
                if isinstance(event, Act):
                    self.status.update(trial=event.trial + 1, time_left_s=event.time_left_s)
                    await self._answer(ws, event.tick)
                    next_poll = time.monotonic() + 1.5 * dt  # frames drive the polls
                elif self._handle(event):
                    return True
            if time.monotonic() >= next_poll:
                if realtime and self.core.in_trial and self.latest_tick is not None:
                    # Frames are late (a slow network): send anyway, so an unplugged
                    # pad is neutral within a tick even then. Realtime takes the newest.
                    await self._answer(ws, self.latest_tick)
                else:
                    self._poll()  # between trials: marks, a pad unplugged, quit
                next_poll = time.monotonic() + dt
        assert self.session is not None
        await self.session.close("player left")
        return True

    async def _answer(self, ws: ClientConnection, tick: int) -> None:
        assert self.session is not None
        self.latest_tick = tick
        cmd = self._poll()
        await ws.send(self.core.input_text(tick, cmd.action))
        if cmd.concede and self.core.in_trial:  # the server refuses it after the kick, says so
            await ws.send(self.core.concede_text())
            self.status.say("you gave this trial up")

    def _handle(self, event: ClientEvent) -> bool:
        """What the core read, for the status line and the marks; True when the match is over."""
        if isinstance(event, Joined):
            self._welcome(event.welcome)
        elif isinstance(event, PongSeen):
            if event.pong.client_time is not None and self.session is not None:
                self.session.saw_pong(event.pong.client_time)
                rtt = self.session.rtt_s
                self.status.update(rtt_ms=None if rtt is None else rtt * 1000.0)
        elif isinstance(event, ServerError):
            self.status.say(f"server error {event.error.code.value}: {event.error.message}")
        elif isinstance(event, Unreadable):
            self.status.say(f"unreadable server message: {event.reason}")
        elif isinstance(event, TrialStarted):
            if not event.joined_mid_trial:  # the welcome's snapshot was shown already
                self.status.update(trial=event.trial + 1, time_left_s=event.time_limit_s)
        elif isinstance(event, Happened) and event.event.kind == "kick_rejected":
            self.status.say(f"kick rejected: {event.event.detail.get('reason', '')}")
        elif isinstance(event, TrialOutcome):
            self.status.update(last_outcome=event.outcome, last_mark=None)
        elif isinstance(event, Recorded):
            if self._pending_mark is not None:
                mark, self._pending_mark = self._pending_mark, None
                self._mark(mark)
        elif (
            isinstance(event, SeatChanged) and event.role != self.role and event.change != "joined"
        ):
            self.status.say(f"the {event.role} {event.change}")
        elif isinstance(event, MatchOver):
            self.status.update(connection="match over", time_left_s=None)
            return True
        return False

    # --- the pad -------------------------------------------------------------------------

    def _poll(self) -> Command:
        cmd = self.mapper.map(self.pad.poll())
        if cmd.connected != self._pad_connected:
            if cmd.connected:
                if self._pad_connected is False:
                    self.status.say(f"pad connected again: {self.pad.name}")
                self.status.update(pad=self.pad.name)
            else:
                self.status.say("pad disconnected: sending neutral inputs until it is back")
                self.status.update(pad="disconnected")
            self._pad_connected = cmd.connected
        if cmd.mark is not None:
            self._mark(cmd.mark)
        if cmd.quit:
            self.stop.set()
        return cmd

    # --- marks (demonstration annotations) -----------------------------------------------

    def _mark(self, successful: bool) -> None:
        finished, recorded = self.core.finished, self.core.recorded
        if finished is not None and finished != recorded:
            self._pending_mark = successful  # the server has not committed that trial yet
            return
        if recorded is None:
            self.status.say("no finished trial to mark yet")
            return
        task = asyncio.get_running_loop().create_task(self._patch(recorded, successful))
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _patch(self, index: int, successful: bool) -> None:
        assert self._http is not None
        body = AnnotationPatch(successful=successful, role=self.role.value)
        path = f"/api/matches/{self.match_id}/trials/{index}/annotation"
        try:
            # the seat's token: on a server with an admin token (--lan) a seat's holder
            # may annotate its own role's trials with it
            auth = {"Authorization": f"Bearer {self.token}"} if self.token else {}
            r = await self._http.patch(path, json=body.model_dump(), headers=auth)
        except httpx.HTTPError as e:
            self.status.say(f"could not mark trial {index + 1}: {e}")
            return
        if r.status_code != 200:
            self.status.say(f"could not mark trial {index + 1}: HTTP {r.status_code}: {detail(r)}")
            return
        stored = TrialRecord.model_validate(r.json()).successful.get(self.role.value)
        self.marks.append((index, bool(stored)))
        self.status.update(last_mark=stored)
        self.status.say(f"trial {index + 1} marked {'successful' if stored else 'not successful'}")

    async def _drain_marks(self) -> None:
        if self._tasks:
            await asyncio.wait(set(self._tasks), timeout=5.0)

    async def _linger(self) -> None:
        """After the match: a little time to mark the last trial, then leave."""
        if self.core.recorded is None or self.options.linger_s <= 0:
            return
        self.status.say("match over: Y/X marks the last trial; Ctrl-C leaves")
        marks_before = len(self.marks)
        deadline = time.monotonic() + self.options.linger_s
        while time.monotonic() < deadline and not self.stop.is_set():
            self._poll()
            if self._tasks:
                await self._drain_marks()
            if len(self.marks) > marks_before:
                return
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self.stop.wait(), 0.02)
