"""A graceful stop: every client gets ``match_end`` and close 1001 before uvicorn closes.

uvicorn's own shutdown closes each websocket with 1012 (service restart) and
only then runs the app's lifespan shutdown, when no client can be told
anything. ``ArenaServer`` first ends the matches through the hub
(``MatchHub.shutdown``: ``match_end`` with reason ``server stopped``, then
1001 "going away", as docs/protocol.md says), waits up to ``drain_s`` for
those messages to leave, and then lets uvicorn do the rest.
"""

from __future__ import annotations

import logging
import socket

import uvicorn

log = logging.getLogger("arena.shutdown")


class ArenaServer(uvicorn.Server):
    drain_s = 2.0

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
