"""A spectator connection to one match (docs/protocol.md, section 3), with reconnection.

``Spectator(base_url, match_id, on_message).run(stop)`` joins as a spectator and
hands every server message (a dict) to ``on_message`` in arrival order, plus
``{"type": "connection", "state": ..., "detail": ...}`` pseudo-messages that
say what the connection is doing (``connecting``, ``connected``,
``reconnecting``, ``ended``, ``failed``). The connection is an
``agents.session_client.SessionClient``: a dropped one is joined again after a
growing back-off; the match's end (``match_end`` or close 1000) and an unknown
match (close 4004) end ``run``, as does any other final close of the protocol.
The spectator is a shell: ``agents.client_core.ClientCore`` says what each message
means (a pong, the match's end), ``agents.match_url`` reads the server's URL.
"""

from __future__ import annotations

import asyncio
import json
import math
from collections.abc import Callable, Iterable
from typing import Any

from agents.client_core import ClientCore, ClientEvent, MatchOver, PongSeen
from agents.match_url import parse_match_url
from agents.session_client import Backoff, Link, SessionClient, SessionLost, SessionRefused
from arena_core.protocol import FINAL_CLOSES, CloseCode

Message = dict[str, Any]

CLIENT_NAME = "arena-view/1"
BACKOFF = Backoff(first_s=0.25, factor=2.0, max_s=4.0)
PING_EVERY_S = 2.0


def ws_url(base_url: str, match_id: str) -> str:
    """``http://host:port`` (or ``ws://...``, or under a path) to the match's websocket URL."""
    return parse_match_url(base_url, base=True).ws_url(match_id)


class Spectator:
    def __init__(self, base_url: str, match_id: str, on_message: Callable[[Message], None]) -> None:
        self.url = ws_url(base_url, match_id)
        self.match_id = match_id
        self.on_message = on_message
        self.received = 0
        self.core = ClientCore("spectator")
        self.session: SessionClient | None = None

    @property
    def rtt_s(self) -> float | None:
        return self.session.rtt_s if self.session is not None else None

    def _status(self, state: str, detail: str = "") -> None:
        self.on_message({"type": "connection", "state": state, "detail": detail})

    async def run(self, stop: asyncio.Event) -> None:
        session = SessionClient(
            self.url,
            "spectator",
            client=CLIENT_NAME,
            stop=stop,
            backoff=BACKOFF,
            first_join_for_s=math.inf,
            ping_every_s=PING_EVERY_S,
            max_size=2**20,
            open_timeout_s=5.0,
            on_status=self._status,
            core=self.core,
        )
        self.session = session
        final: list[str] = []

        async def body(link: Link) -> bool:
            reason = await self._session(link, stop)
            final.append(reason)
            return True

        try:
            done = await session.play(body)
        except SessionRefused as e:
            if e.error is not None:
                self._deliver(e.error.model_dump(mode="json"))
            ended = e.code == CloseCode.MATCH_NOT_FOUND
            self._status("ended" if ended else "failed", FINAL_CLOSES.get(e.code or 0, str(e)))
            return
        except SessionLost as e:
            self._status("failed", str(e))
            return
        if done:
            self._status("ended", final[-1] if final else self._end_words())
            return
        self._status("ended", "stopped" if stop.is_set() else FINAL_CLOSES[CloseCode.NORMAL])

    def _deliver(self, msg: Message) -> None:
        self.received += 1
        self.on_message(msg)

    async def _session(self, link: Link, stop: asyncio.Event) -> str:
        """One joined connection; returns why the match is over (ConnectionClosed: dropped)."""
        for early in (*link.early, link.welcome_text):  # the core has read them (the join)
            msg = _dict_of(early)
            if msg is not None:
                self._deliver(msg)
        reason = self._meaning(link.events)
        while reason is None:
            text = await link.recv(stop=stop)
            if text is None:
                return "stopped"
            reason = self._take(text)
        return reason

    def _take(self, text: str | bytes) -> str | None:
        """Hand one message on; the match's end reason if it was ``match_end``."""
        msg = _dict_of(text)
        if msg is None:
            return None  # not ours to repair; the next frame will do
        reason = self._meaning(self.core.receive_value(msg))
        self._deliver(msg)
        return reason

    def _meaning(self, events: Iterable[ClientEvent]) -> str | None:
        """Pongs to the session's round trip; the end reason if the match is over."""
        for event in events:
            if isinstance(event, PongSeen) and self.session is not None:
                self.session.saw_pong(event.pong.client_time)
            elif isinstance(event, MatchOver):
                return self._end_words()
        return None

    def _end_words(self) -> str:
        return self.core.end_reason or "the match ended"


def _dict_of(text: str | bytes) -> Message | None:
    try:
        msg = json.loads(text)
    except ValueError:
        return None
    return msg if isinstance(msg, dict) else None
