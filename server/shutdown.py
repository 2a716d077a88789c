"""A graceful stop: every client gets ``match_end`` and close 1001 before uvicorn closes.

uvicorn's own shutdown closes each websocket with 1012 (service restart) and
only then runs the app's lifespan shutdown, when no client can be told
anything. ``ArenaServer`` first ends the matches through the hub
(``MatchHub.shutdown``: ``match_end`` with reason ``server stopped``, then
1001 "going away", as docs/protocol.md says), waits up to ``drain_s`` for
those messages to leave, and then lets uvicorn do the rest.
"""

from __future__ import annotations

import contextlib
import logging
import socket
from collections.abc import Iterator

import uvicorn

log = logging.getLogger("arena.shutdown")


class ArenaServer(uvicorn.Server):
    drain_s = 2.0

    @contextlib.contextmanager
    def capture_signals(self) -> Iterator[None]:
        """uvicorn's, without raising the signal again once the stop is done.

        uvicorn re-raises a captured SIGINT after a graceful stop so that an outer
        handler sees it; under ``asyncio.Runner`` that is a KeyboardInterrupt in
        the loop, which cancels the lifespan task and logs a traceback after a
        clean stop. ``arena serve`` has handled the stop: it exits 0.
        """
        with super().capture_signals():
            try:
                yield
            finally:
                captured = getattr(self, "_captured_signals", None)
                if isinstance(captured, list):
                    captured.clear()

    async def shutdown(self, sockets: list[socket.socket] | None = None) -> None:
        hub = getattr(getattr(self.config.app, "state", None), "hub", None)
        if hub is not None:
            for server in self.servers:
                server.close()  # no new connections while the matches end
            try:
                await hub.shutdown(self.drain_s)
            except Exception:
                log.exception("ending the matches failed; closing the connections anyway")
        await super().shutdown(sockets)
