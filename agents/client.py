"""Connect any ``agents.base.Agent`` to a match over the websocket, in either clock.

``await play_remote(agent, url, role, token)`` joins the seat and drives the
agent's lifecycle from the server's messages, exactly as the in-process runner
does: ``reset`` with the seat's ``agent_seed`` on the first welcome,
``start_trial`` on each ``trial_start``, ``act`` on each observation (its
``annotation`` sent before the input of the same tick), ``end_trial`` on each
``outcome``. It returns when the match ends. The connection is an
``agents.session_client.SessionClient``: a dropped one is joined again with the
same token; the agent keeps its state and the input numbering continues from
the server's ``last_seq``.

Actions are clamped as the core clamps them in-process, and the command of the
other role (a keeper's kick, a striker's dive: ignored in-process) is left
out, so the same agent gives the same trials here and in ``iter_set``.
In realtime the agent acts on the newest observation only, so a slow agent
skips ticks instead of falling behind.
"""

from __future__ import annotations

import asyncio
import gc
import json
import math
import sys
from dataclasses import dataclass, field
from typing import Any, NamedTuple
from urllib.parse import urlsplit, urlunsplit

import httpx
import msgspec
import websockets
from websockets.asyncio.client import ClientConnection

from agents.base import Agent
from agents.session_client import SessionClient, SessionLost, SessionRefused
from arena_core.geometry import FieldGeometry
from arena_core.protocol import (
    ADMIN_TOKEN_ENV,
    SERVER_ADAPTER,
    ErrorMsg,
    EventMsg,
    ObservationMsg,
    Welcome,
    admin_headers,
)
from arena_core.types import (
    Action,
    Observation,
    Outcome,
    Pose,
    Role,
    Vec2,
    plain_annotation,
    sanitize_action,
)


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
    """Accept a ws:// URL of the match, or its http(s)://.../api/matches/ID address."""
    parts = urlsplit(url)
    scheme = {"http": "ws", "https": "wss"}.get(parts.scheme, parts.scheme)
    path = parts.path.replace("/api/matches/", "/ws/matches/", 1)
    return urlunsplit((scheme, parts.netloc, path, parts.query, ""))


def claim_seat(url: str, role: Role) -> str:
    """Claim an open seat over REST (``POST /api/matches/{id}/seats/{role}``); its token."""
    parts = urlsplit(ws_url(url))
    scheme = "https" if parts.scheme == "wss" else "http"
    match_id = parts.path.rstrip("/").rsplit("/", 1)[-1]
    api = f"{scheme}://{parts.netloc}/api/matches/{match_id}/seats/{role.value}"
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


def observation_from(tick: int, t: float, o: ObservationMsg) -> Observation:
    return Observation(
        tick,
        t,
        Pose(o.own.x, o.own.y, o.own.theta),
        Pose(o.opponent.x, o.opponent.y, o.opponent.theta),
        Vec2(o.ball.x, o.ball.y),
        Vec2(o.ball_velocity.x, o.ball_velocity.y),
        o.kicked,
        o.opponent_dived,
        o.opponent_delay_s,
    )


class ObsFrame(NamedTuple):
    """An observation frame, decoded without pydantic (it arrives every tick)."""

    trial: int
    tick: int
    obs: Observation


def _pose(d: dict[str, Any]) -> Pose:
    return Pose(float(d["x"]), float(d["y"]), float(d["theta"]))


def _vec(d: dict[str, Any]) -> Vec2:
    return Vec2(float(d["x"]), float(d["y"]))


_DECODER = msgspec.json.Decoder()  # JSON to plain Python values, several times json's speed
_ENCODER = msgspec.json.Encoder()


def decode_server_message(text: str | bytes) -> object:
    """A server message: observation frames by hand (hot path), the rest through pydantic.

    An observation frame that lacks a field or has one of the wrong type goes
    through the protocol's model too, which raises its usual validation error,
    and so does text that is not JSON.
    """
    try:
        d = _DECODER.decode(text)
    except msgspec.DecodeError:
        return SERVER_ADAPTER.validate_json(text)  # raises the model's json_invalid error
    if isinstance(d, dict) and d.get("type") == "observation":
        try:
            o = d["obs"]
            tick = int(d["tick"])
            obs = Observation(
                tick,
                float(d["t"]),
                _pose(o["own"]),
                _pose(o["opponent"]),
                _vec(o["ball"]),
                _vec(o["ball_velocity"]),
                bool(o["kicked"]),
                bool(o["opponent_dived"]),
                float(o["opponent_delay_s"]),
            )
            return ObsFrame(int(d["trial"]), tick, obs)
        except (KeyError, TypeError, ValueError):
            pass
    return SERVER_ADAPTER.validate_python(d)


def wire_action(a: Action, role: Role) -> dict[str, Any]:
    a = sanitize_action(a)
    out: dict[str, Any] = {"dx": a.dx, "dy": a.dy, "dtheta": a.dtheta}
    if role is Role.STRIKER:
        out["kick"] = a.kick
    else:
        out["dive"] = a.dive
    return out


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
        self.session = SessionClient(
            self.url,
            role,
            token,
            self.client,
            first_join_for_s=math.inf,
            rejoin_for_s=math.inf,
        )
        self.was_reset = False
        self.trial = -1
        self.in_trial = False
        self.lockstep = True
        self.result = RemoteResult()

    async def run(self, retries: int = 10) -> RemoteResult:
        """Play until the match ends; ``retries`` failed joins in a row give up."""
        session = self.session
        session.max_attempts = retries
        try:
            async with session:
                async for link in session:
                    self.result.reconnects = session.attempts
                    self._welcome(link.welcome)
                    try:
                        if await self._play(link.ws):
                            return self.result
                    except websockets.ConnectionClosed:
                        continue  # dropped: the session joins again with the token
        except (SessionRefused, SessionLost) as e:
            self.result.reconnects = session.attempts
            raise ClientError(str(e)) from None
        return self.result  # closed with 1000: the match is over

    async def _play(self, ws: ClientConnection) -> bool:
        # The welcome says which clock the match runs. Lockstep reads each message
        # straight off the connection: every observation is answered, and a reader task
        # would add a task switch to each round trip.
        if self.lockstep:
            return await self._lockstep_session(ws)
        return await self._realtime_session(ws)

    async def _lockstep_session(self, ws: ClientConnection) -> bool:
        while True:
            m = decode_server_message(await ws.recv())
            if isinstance(m, ObsFrame):
                await self._act(ws, m)
            elif await self._handle(m):
                return True

    async def _realtime_session(self, ws: ClientConnection) -> bool:
        """Realtime: of the observations that arrived together, act on the newest only."""
        inbox: asyncio.Queue[str | bytes | None] = asyncio.Queue()
        reader = asyncio.create_task(_read_into(ws, inbox))
        try:
            while True:
                batch = [await inbox.get()]
                while not inbox.empty() and len(batch) < 256:  # whatever else has arrived
                    batch.append(inbox.get_nowait())
                texts = [t for t in batch if t is not None]
                msgs = [decode_server_message(t) for t in texts]
                last_obs = max(
                    (i for i, m in enumerate(msgs) if isinstance(m, ObsFrame)), default=-1
                )
                for i, m in enumerate(msgs):
                    if isinstance(m, ObsFrame):
                        if i == last_obs:
                            await self._act(ws, m)
                    elif await self._handle(m):
                        return True
                if len(texts) < len(batch):  # the reader saw the connection close
                    await ws.recv()  # raises ConnectionClosed, with the close code
        finally:
            reader.cancel()

    async def _handle(self, m: object) -> bool:
        if isinstance(m, Welcome):
            self._welcome(m)
        elif isinstance(m, EventMsg):
            return self._event(m)
        elif isinstance(m, ErrorMsg):
            self.result.errors.append(f"{m.code.value}: {m.message}")
            if self.verbose:
                print(f"server error {m.code.value}: {m.message}", file=sys.stderr)
        return False

    def _welcome(self, w: Welcome) -> None:
        self.lockstep = w.clock.value == "lockstep"
        snap = w.snapshot
        if not self.was_reset:
            fields = FieldGeometry.__dataclass_fields__
            geometry = FieldGeometry(**{k: v for k, v in w.geometry.items() if k in fields})
            assert w.seeds.agent_seed is not None
            self.agent.reset(geometry, self.role, w.seeds.agent_seed)
            self.was_reset = True
            if snap.in_trial:  # joined in the middle of a trial
                self.trial, self.in_trial = snap.trial, True
                self.agent.start_trial(snap.trial)

    def _event(self, e: EventMsg) -> bool:
        d = e.detail
        if e.kind == "trial_start":
            self.trial, self.in_trial = int(d["index"]), True
            self.agent.start_trial(self.trial)
        elif e.kind == "outcome" and self.in_trial:
            self.in_trial = False
            self.agent.end_trial(Outcome(d["outcome"]))
        elif e.kind == "trial_recorded":
            self.result.results.append(d["result"])
            self.result.recorded.append(e.trial)
        elif e.kind == "match_end":
            self.result.end_reason = d.get("reason")
            self.result.next_match = d.get("next_match")
            return True
        if self.verbose and e.kind in ("outcome", "seat_freed", "input_missed"):
            print(f"trial {e.trial} {e.kind}: {d}", file=sys.stderr)
        return False

    async def _act(self, ws: ClientConnection, f: ObsFrame) -> None:
        if not self.in_trial or f.trial != self.trial:
            return
        action = self.agent.act(f.obs)
        note = self.agent.annotation()
        if note is not None:
            data = plain_annotation(note)  # numpy values become plain JSON, as in-process
            await ws.send(json.dumps({"type": "annotation", "tick": f.tick, "data": data}))
        msg = {
            "type": "input",
            "seq": self.session.next_seq(),
            "tick": f.tick,
            "action": wire_action(action, self.role),
        }
        await ws.send(_ENCODER.encode(msg), text=True)  # UTF-8 bytes in a text frame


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
