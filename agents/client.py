"""Connect any ``agents.base.Agent`` to a match over the websocket, in either clock.

``await play_remote(agent, url, role, token)`` joins the seat and drives the
agent's lifecycle from the server's messages, exactly as the in-process runner
does: ``reset`` with the seat's ``agent_seed`` on the first welcome,
``start_trial`` on each ``trial_start``, ``act`` on each observation (its
``annotation`` sent before the input of the same tick), ``end_trial`` on each
``outcome``. It returns when the match ends. ``RemoteSeat`` is a shell: the
server's texts are read, and the inputs written, by ``agents.client_core.ClientCore``,
and the connection is an ``agents.session_client.SessionClient``: a dropped one is
joined again with the same token; the agent keeps its state and the input numbering
continues from the server's ``last_seq``.

Actions are clamped as the core clamps them in-process, and the command of the
other role (a keeper's kick, a striker's dive: ignored in-process) is left
out, so the same agent gives the same trials here and in ``iter_set``.
In realtime the agent acts on the newest observation only, so a slow agent
skips ticks instead of falling behind.
"""

from __future__ import annotations

import asyncio
import gc
import math
import sys
from dataclasses import dataclass, field
from typing import Any

import httpx
import websockets
from websockets.asyncio.client import ClientConnection

from agents.base import Agent
from agents.client_core import (
    Act,
    ClientCore,
    ClientEvent,
    Happened,
    Joined,
    MatchOver,
    ObsFrame,
    Recorded,
    SeatChanged,
    ServerError,
    TrialOutcome,
    TrialStarted,
    Unreadable,
    decode_server_message,
    observation_from,
    wire_action,
)
from agents.match_url import parse_match_url
from agents.session_client import Link, SessionClient, SessionLost, SessionRefused
from arena_core.geometry import FieldGeometry
from arena_core.protocol import ADMIN_TOKEN_ENV, admin_headers
from arena_core.types import Outcome, Role, plain_annotation

__all__ = [
    "ClientError",
    "ObsFrame",
    "RemoteResult",
    "RemoteSeat",
    "claim_seat",
    "decode_server_message",
    "observation_from",
    "play_remote",
    "settle_heap",
    "wire_action",
    "ws_url",
]


class ClientError(RuntimeError):
    """The server refused the client for good (bad token, no such match, ...)."""


@dataclass
class RemoteResult:
    results: list[dict[str, Any]] = field(default_factory=list)
    recorded: list[int] = field(default_factory=list)  # trials acknowledged as committed
    errors: list[str] = field(default_factory=list)
    reconnects: int = 0
    end_reason: str | None = None
    next_match: str | None = None


def ws_url(url: str) -> str:
    """The ws:// URL of the match a URL names (``agents.match_url``): its ws:// URL, or its
    http(s)://.../api/matches/ID address; ``ClientError`` with the reason for a bad one."""
    try:
        return parse_match_url(url).ws_url()
    except ValueError as e:
        raise ClientError(str(e)) from None


def claim_seat(url: str, role: Role) -> str:
    """Claim an open seat over REST (``POST /api/matches/{id}/seats/{role}``); its token."""
    address = parse_match_url(ws_url(url))
    api = address.api_url(f"/api/matches/{address.match_id}/seats/{role.value}")
    r = httpx.post(api, headers=admin_headers(), timeout=10.0)
    if r.status_code == 401:
        raise ClientError(
            f"cannot claim the {role.value} seat: the server asks for its admin token "
            f"(set {ADMIN_TOKEN_ENV}, or pass the seat's --token)"
        )
    if r.status_code != 200:
        raise ClientError(f"cannot claim the {role.value} seat: {r.json().get('detail', r.text)}")
    token: str = r.json()["token"]
    return token


class RemoteSeat:
    """One agent in one seat; ``run`` plays until the match ends."""

    def __init__(
        self,
        agent: Agent,
        url: str,
        role: Role,
        token: str,
        client: str = "",
        verbose: bool = False,
    ) -> None:
        self.agent = agent
        self.url = ws_url(url)
        self.role = role
        self.token = token
        self.client = client or f"agents.client/{agent.name}"
        self.verbose = verbose
        self.core = ClientCore(role)
        self.session = SessionClient(
            self.url,
            role,
            token,
            self.client,
            first_join_for_s=math.inf,
            rejoin_for_s=math.inf,
            core=self.core,
        )
        self.lockstep = True
        self.result = RemoteResult()

    @property
    def trial(self) -> int:
        return self.core.trial

    @property
    def in_trial(self) -> bool:
        return self.core.in_trial

    async def run(self, retries: int = 10) -> RemoteResult:
        """Play until the match ends; ``retries`` failed joins in a row give up."""
        session = self.session
        session.max_attempts = retries
        try:
            await session.play(self._play)
        except (SessionRefused, SessionLost) as e:
            self.result.reconnects = session.attempts
            raise ClientError(str(e)) from None
        self.result.reconnects = session.attempts
        return self.result  # the match is over (or closed with 1000)

    async def _play(self, link: Link) -> bool:
        # The welcome says which clock the match runs. Lockstep reads each message
        # straight off the connection: every observation is answered, and a reader task
        # would add a task switch to each round trip.
        self.result.reconnects = self.session.attempts
        for event in link.events:
            if self._handle(event):
                return True
        if self.lockstep:
            return await self._play_lockstep(link.ws)
        return await self._play_realtime(link.ws)

    async def _play_lockstep(self, ws: ClientConnection) -> bool:
        core = self.core
        while True:
            for event in core.receive(await ws.recv()):
                if type(event) is Act:
                    if event.in_play:
                        await self._act(ws, event)
                elif self._handle(event):
                    return True

    async def _play_realtime(self, ws: ClientConnection) -> bool:
        """Realtime: of the observations that arrived together, act on the newest only."""
        inbox: asyncio.Queue[str | bytes | None] = asyncio.Queue()
        reader = asyncio.create_task(_read_into(ws, inbox))
        try:
            while True:
                batch = [await inbox.get()]
                while not inbox.empty() and len(batch) < 256:  # whatever else has arrived
                    batch.append(inbox.get_nowait())
                texts = [t for t in batch if t is not None]
                for event in self.core.receive_batch(texts):
                    if type(event) is Act:
                        if event.in_play:
                            await self._act(ws, event)
                    elif self._handle(event):
                        return True
                if len(texts) < len(batch):  # the reader saw the connection close
                    await ws.recv()  # raises ConnectionClosed, with the close code
        finally:
            reader.cancel()

    def _handle(self, event: ClientEvent) -> bool:
        """What the core read, for the agent and the result; True when the match is over."""
        if isinstance(event, Joined):
            w = event.welcome
            self.lockstep = w.clock.value == "lockstep"
            if event.first:
                fields = FieldGeometry.__dataclass_fields__
                geometry = FieldGeometry(**{k: v for k, v in w.geometry.items() if k in fields})
                assert w.seeds.agent_seed is not None
                self.agent.reset(geometry, self.role, w.seeds.agent_seed)
        elif isinstance(event, TrialStarted):
            self.agent.start_trial(event.trial)
        elif isinstance(event, TrialOutcome):
            if event.played:
                self.agent.end_trial(Outcome(event.outcome))
            self._say(f"trial {event.trial} outcome: {dict(event.detail)}")
        elif isinstance(event, Recorded):
            self.result.results.append(dict(event.result))
            self.result.recorded.append(event.trial)
        elif isinstance(event, MatchOver):
            self.result.end_reason = event.reason
            self.result.next_match = event.next_match
            return True
        elif isinstance(event, ServerError):
            e = event.error
            self.result.errors.append(f"{e.code.value}: {e.message}")
            self._say(f"server error {e.code.value}: {e.message}")
        elif isinstance(event, Unreadable):
            self.result.errors.append(f"unreadable: {event.reason}")
            self._say(f"unreadable server message: {event.reason}: {event.text}")
        elif isinstance(event, SeatChanged) and event.change == "freed":
            self._say(f"trial {event.trial} seat_freed: {dict(event.detail)}")
        elif isinstance(event, Happened) and event.event.kind == "input_missed":
            self._say(f"trial {event.event.trial} input_missed: {event.event.detail}")
        return False

    def _say(self, text: str) -> None:
        if self.verbose:
            print(text, file=sys.stderr)

    async def _act(self, ws: ClientConnection, f: Act) -> None:
        action = self.agent.act(f.obs)
        note = self.agent.annotation()
        if note is not None:
            data = plain_annotation(note)  # numpy values become plain JSON, as in-process
            await ws.send(self.core.annotation_text(f.tick, data))
        await ws.send(self.core.input_bytes(f.tick, action), text=True)  # UTF-8, a text frame


def settle_heap() -> None:
    """Freeze what start-up allocated (modules, the agent) out of the garbage collector.

    A client process holds the objects of numpy, scipy and the agent's tables;
    a full collection walking them all is a pause of tens of milliseconds in the
    middle of a lockstep round trip. Frozen, they are never scanned again.
    """
    gc.collect()
    gc.freeze()


async def _read_into(ws: ClientConnection, inbox: asyncio.Queue[str | bytes | None]) -> None:
    try:
        async for text in ws:
            inbox.put_nowait(text)
    except websockets.ConnectionClosed:
        pass  # the close code is on ``ws``
    finally:
        inbox.put_nowait(None)


async def play_remote(
    agent: Agent, url: str, role: Role, token: str | None = None, verbose: bool = False
) -> RemoteResult:
    """Play ``agent`` in the ``role`` seat of the match at ``url`` until the match ends."""
    if token is None:
        token = await asyncio.to_thread(claim_seat, url, role)
    return await RemoteSeat(agent, url, role, token, verbose=verbose).run()
