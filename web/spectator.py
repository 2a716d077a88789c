"""A spectator connection to one match (docs/protocol.md, section 3), with reconnection.

``Spectator(base_url, match_id, on_message).run(stop)`` joins as a spectator and
hands every server message (a dict) to ``on_message`` in arrival order, plus
``{"type": "connection", "state": ..., "detail": ...}`` pseudo-messages that
say what the connection is doing (``connecting``, ``connected``,
``reconnecting``, ``ended``, ``failed``). A dropped connection is retried with
exponential backoff; the match's end (``match_end`` or close 1000) and an
unknown match (close 4004) end ``run``.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import time
from collections.abc import Callable
from typing import Any
from urllib.parse import urlsplit, urlunsplit

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidStatus, InvalidURI

Message = dict[str, Any]

CLIENT_NAME = "arena-view/1"
BACKOFF_S = (0.25, 0.5, 1.0, 2.0, 4.0)
PING_EVERY_S = 2.0
FINAL_CLOSE_CODES = {1000: "the match ended", 4004: "no such match (or it has ended)"}


def ws_url(base_url: str, match_id: str) -> str:
    """``http://host:port`` (or ``ws://...``) to the match's websocket URL."""
    parts = urlsplit(base_url)
    if parts.scheme not in ("http", "https", "ws", "wss") or not parts.netloc:
        raise ValueError(f"not a server URL: {base_url!r} (expected http://host:port)")
    scheme = "wss" if parts.scheme in ("https", "wss") else "ws"
    path = parts.path.rstrip("/") + f"/ws/matches/{match_id}"
    return urlunsplit((scheme, parts.netloc, path, "", ""))


class Spectator:
    def __init__(self, base_url: str, match_id: str, on_message: Callable[[Message], None]) -> None:
        self.url = ws_url(base_url, match_id)
        self.match_id = match_id
        self.on_message = on_message
        self.rtt_s: float | None = None
        self.received = 0
        self._ping_id = 0
        self._sent_at: dict[int, float] = {}

    def _status(self, state: str, detail: str = "") -> None:
        self.on_message({"type": "connection", "state": state, "detail": detail})

    async def run(self, stop: asyncio.Event) -> None:
        attempt = 0
        while not stop.is_set():
            self._status("connecting" if attempt == 0 else "reconnecting", self.url)
            try:
                async with connect(self.url, open_timeout=5, max_size=2**20) as ws:
                    attempt = 0
                    final = await self._session(ws, stop)
                if final:
                    self._status("ended", final)
                    return
            except (OSError, TimeoutError, InvalidStatus) as e:
                self._status("reconnecting", f"{type(e).__name__}: {e}")
            except InvalidURI as e:
                self._status("failed", str(e))
                return
            except ConnectionClosed as e:
                reason = FINAL_CLOSE_CODES.get(e.rcvd.code if e.rcvd else 0)
                if reason:
                    self._status("ended", reason)
                    return
                self._status(
                    "reconnecting", f"connection closed ({e.rcvd.code if e.rcvd else '-'})"
                )
            delay = BACKOFF_S[min(attempt, len(BACKOFF_S) - 1)]
            attempt += 1
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), delay)
        self._status("ended", "stopped")

    async def _session(self, ws: ClientConnection, stop: asyncio.Event) -> str | None:
        """One connection; returns why the match is over, or None to reconnect."""
        await ws.send(json.dumps({"type": "join", "role": "spectator", "client": CLIENT_NAME}))
        pinger = asyncio.create_task(self._ping_loop(ws))
        stopper = asyncio.create_task(stop.wait())
        try:
            while True:
                recv = asyncio.create_task(ws.recv())
                done, _ = await asyncio.wait({recv, stopper}, return_when=asyncio.FIRST_COMPLETED)
                if stopper in done:
                    recv.cancel()
                    await ws.close()
                    return "stopped"
                text = recv.result()
                try:
                    msg = json.loads(text)
                except ValueError:
                    continue  # not ours to repair; the next frame will do
                if not isinstance(msg, dict):
                    continue
                self.received += 1
                kind = msg.get("type")
                if kind == "welcome":
                    self._status("connected", "resumed" if msg.get("resumed") else "")
                elif kind == "pong":
                    sent = self._sent_at.pop(int(msg.get("id", -1)), None)
                    if sent is not None:
                        self.rtt_s = time.monotonic() - sent
                elif kind == "error" and msg.get("code") == "match_not_found":
                    self.on_message(msg)
                    return FINAL_CLOSE_CODES[4004]
                self.on_message(msg)
                if kind == "event" and msg.get("kind") == "match_end":
                    return str((msg.get("detail") or {}).get("reason") or "the match ended")
        finally:
            pinger.cancel()
            stopper.cancel()

    async def _ping_loop(self, ws: ClientConnection) -> None:
        """Measures the round trip; only the newest ping counts, so a lost pong costs nothing."""
        try:
            while True:
                self._ping_id += 1
                self._sent_at = {self._ping_id: time.monotonic()}
                await ws.send(json.dumps({"type": "ping", "id": self._ping_id}))
                await asyncio.sleep(PING_EVERY_S)
        except ConnectionClosed:
            return
