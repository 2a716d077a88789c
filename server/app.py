"""The FastAPI app: REST under /api, websockets under /ws, the browser client at /.

``create_app(settings)`` builds an app whose lifespan opens the records,
starts the match hub (and the exhibition, if asked) and on shutdown ends every
match, closes the connections (1001) and finishes the queued writes.
"""

from __future__ import annotations

import gc
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI, WebSocket
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

from agents import registry
from server import api
from server.connections import Connection
from server.hub import MatchHub
from server.protocol import PROTOCOL_VERSION, CloseCode
from server.records import Records
from server.settings import ServerSettings

log = logging.getLogger("arena.server")

FALLBACK_PAGE = """<!doctype html><meta charset="utf-8"><title>Shaping Arena</title>
<h1>Shaping Arena server</h1>
<p>The browser client (web/static) is not installed in this checkout.
See <a href="/docs">the API documentation</a>, <a href="/api/matches">the matches</a>
and <a href="/api/exhibition">the exhibition match</a>.</p>
"""


def create_app(settings: ServerSettings | None = None) -> FastAPI:
    settings = settings or ServerSettings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        records = Records(settings.db_path)
        records.open()
        hub = MatchHub(settings, records)
        app.state.hub = hub
        registry.names()  # import the optional agents now, not in the first match's tick
        # A full collection walks every object alive; after start-up that is some
        # 100 000 objects of imported modules and schemas (about 30 ms, a stall of
        # the tick loop each time the oldest generation is collected). Frozen, the
        # collector walks only what the matches allocate.
        gc.collect()
        gc.freeze()
        if settings.exhibition:
            hub.start_exhibition()
        try:
            yield
        finally:
            await hub.shutdown()
            for m in list(hub.matches.values()):
                for c in m.clients():
                    c.close(CloseCode.GOING_AWAY, "server shutting down")
            records.close()

    app = FastAPI(
        title="Shaping Arena",
        version=f"protocol {PROTOCOL_VERSION}",
        description="Authoritative penalty-shootout match server. "
        "The websocket protocol is described in docs/protocol.md.",
        lifespan=lifespan,
    )
    app.include_router(api.router)

    @app.websocket("/ws/matches/{match_id}")
    async def match_socket(ws: WebSocket, match_id: str) -> None:
        await Connection(ws, app.state.hub).serve(match_id)

    static = settings.static_dir
    if static is not None and (static / "index.html").is_file():
        app.mount("/", StaticFiles(directory=static, html=True), name="static")
    else:

        @app.get("/", include_in_schema=False)
        def index() -> HTMLResponse:
            return HTMLResponse(FALLBACK_PAGE)

    return app
