"""Per-connection outbound queue: events in order, frames latest-wins.

The match loop never awaits a client. It hands each connection an encoded
message and moves on; the connection's own sender task writes to the socket.
A frame replaces an unsent frame of the same kind (``observation`` or
``state``), so a slow reader skips frames, and a player that also watches the
state still gets every observation it has time to read: at most one pending
frame per kind. Events are never dropped and keep their order relative to
frames: an event first pushes the pending frames into the ordered queue. When
the ordered queue passes its bound the client is not reading at all; it is
closed (4011) rather than let it hold memory.

A player whose join said ``observations: false`` (a browser page, which draws and answers
from the state frames) has ``observations`` False here: its observation frames are dropped
before they are queued, so the connection sends one frame a tick, not two.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
from collections import deque

from starlette.websockets import WebSocket, WebSocketState

from arena_core.protocol import CloseCode


class ConnState(enum.Enum):
    OPEN = "open"  # accepted, not yet joined
    JOINED = "joined"
    CLOSING = "closing"
    CLOSED = "closed"


class Outbox:
    def __init__(self, ws: WebSocket, limit: int) -> None:
        self.ws = ws
        self.limit = limit
        self.state = ConnState.OPEN
        self._queue: deque[str] = deque()
        self._frames: dict[str, str] = {}  # kind -> newest unsent frame, in arrival order
        self._wake = asyncio.Event()
        self._close: tuple[int, str] | None = None
        self._task: asyncio.Task[None] | None = None
        self.observations = True  # False: the join opted out of observation frames

    def start(self) -> None:
        self._task = asyncio.get_running_loop().create_task(self._send_loop())

    @property
    def open(self) -> bool:
        return self.state in (ConnState.OPEN, ConnState.JOINED)

    def event(self, text: str) -> None:
        if not self.open:
            return
        if self._frames:
            self._queue.extend(self._frames.values())
            self._frames.clear()
        self._queue.append(text)
        if len(self._queue) > self.limit:
            self._abandon()
            return
        self._wake.set()

    def frame(self, text: str, kind: str) -> None:
        """Latest-wins per ``kind``: replaces the unsent frame of that kind only."""
        if kind == "observation" and not self.observations:
            return
        if self.open:
            frames = self._frames
            frames.pop(kind, None)  # re-inserted last: frames go out in arrival order
            frames[kind] = text
            self._wake.set()

    def close(self, code: int, reason: str = "") -> None:
        """Send what is queued, then close with ``code``; idempotent."""
        if not self.open:
            return
        self.state = ConnState.CLOSING
        self._close = (code, reason[:120])
        self._wake.set()

    def _abandon(self) -> None:
        """The sender is stuck on a peer that does not read: stop it and close from aside."""
        self._queue.clear()
        self._frames.clear()
        self.state = ConnState.CLOSING
        if self._task is not None:
            self._task.cancel()
        asyncio.get_running_loop().create_task(self._close_now(CloseCode.SLOW_CONSUMER))

    async def _close_now(self, code: int) -> None:
        with contextlib.suppress(Exception):
            await asyncio.wait_for(self.ws.close(code, "slow consumer"), 2.0)
        self.state = ConnState.CLOSED

    async def _send_loop(self) -> None:
        ws = self.ws
        try:
            while True:
                await self._wake.wait()
                self._wake.clear()
                while self._queue or self._frames:
                    if self._queue:
                        text = self._queue.popleft()
                    else:
                        kind = next(iter(self._frames))
                        text = self._frames.pop(kind)
                    await ws.send_text(text)
                if self._close is not None:
                    code, reason = self._close
                    if ws.application_state is WebSocketState.CONNECTED:
                        await ws.close(code, reason)
                    break
        except Exception:  # the peer went away; the receive side notices too
            pass
        finally:
            self.state = ConnState.CLOSED
            self._queue.clear()

    async def wait_closed(self, timeout: float = 5.0) -> None:
        if self._task is not None:
            with contextlib.suppress(asyncio.TimeoutError, asyncio.CancelledError):
                await asyncio.wait_for(asyncio.shield(self._task), timeout)

    def cancel(self) -> None:
        if self._task is not None and not self._task.done():
            self._task.cancel()
        self.state = ConnState.CLOSED
