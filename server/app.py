"""The FastAPI app: REST under /api, websockets under /ws, the browser client at /.

``create_app(settings)`` builds an app whose lifespan opens the records,
starts the match hub (and the exhibition, if asked) and on shutdown ends every
match, closes the connections (1001) and finishes the queued writes.
"""

from __future__ import annotations

import asyncio
import gc
import logging
import signal
import sys
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request, WebSocket
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.middleware.trustedhost import TrustedHostMiddleware

from agents import registry
from arena_core.geometry import DEFAULT_GEOMETRY
from arena_core.protocol import PROTOCOL_VERSION, CloseCode
from arena_core.types import Role
from server import access, api, api_document, lobby_feed, operator_api, study_api, study_export_api
from server.admission import BodyLimit
from server.connections import Connection, Watchers
from server.heap_trace import HeapTrace, trim_every
from server.hub import MatchHub
from server.records import Records
from server.settings import ServerSettings
from server.tick_stats import ClientFaults

log = logging.getLogger("arena.server")

FALLBACK_PAGE = """<!doctype html><meta charset="utf-8"><title>Shaping Arena</title>
<h1>Shaping Arena server</h1>
<p>The browser client (web/static) is not installed in this checkout.
See <a href="/docs">the API documentation</a>, <a href="/api/matches">the matches</a>
and <a href="/api/exhibition">the exhibition match</a>.</p>
"""


# Full collections of the cyclic garbage collector stop every match at once: with
# 32 realtime matches some 150 000 objects are alive (the traces of the trials in
# play hold tuple subclasses, which the collector never untracks), so each one took
# 70-150 ms and came every few seconds. Finished trials are freed by reference
# counting (arena_core/trial.py keeps no cycle, and breaks pymunk's in its field when
# it dies: arena_core/field.py, release_field), so full collections are made rare:
# one per 1000 collections of the middle generation (a few minutes of play) instead
# of 10. The objects of the imported modules are frozen out of every collection.
FULL_COLLECTION_EVERY = 1000
# The record writer thread packs traces in Python, and the metronome thread needs
# the GIL to hand over each wake-up: a thread that waits for the GIL forces a
# switch only after this interval, 5 ms by default. At 1 ms, late ticks still
# clustered after trial ends (the writer at work); at 0.2 ms the realtime p99
# went from 1.8 to 1.5 ms (benchmarks/bench_server_realtime.py, docs/server.md).
SWITCH_INTERVAL_S = 0.0002


WARM_WAIT_S = 5.0
"""How long startup waits for BIS's compiled passes (numba) to load; seconds."""


def warm_agents() -> None:
    """Prepare the BIS striker before the first match. Its first ``reset`` in a process
    starts loading Algorithm 1's compiled passes in a thread (numba, scipy's
    cython_special, the cached machine code: 1-2 s; a first compile in a checkout
    7-12 s), during which it decides with the numpy passes (the same decisions, slower)
    and the loading thread shares the GIL with the tick loop. So startup waits for the
    load, at most ``WARM_WAIT_S``, before ``tune_runtime`` freezes what it loaded out of
    the garbage collector's full collections; a longer compile finishes in the
    background."""
    if "bis" not in registry.names():
        return
    try:
        registry.make_agent("bis", Role.STRIKER, None).reset(DEFAULT_GEOMETRY, Role.STRIKER, 0)
        from agents.bis.sampling import kernel

        kernel(wait=WARM_WAIT_S)
    except Exception as e:  # a broken install plays on; its first BIS match says why
        log.warning("could not prepare the BIS striker: %s", e)


def tune_runtime() -> None:
    """Garbage collector and GIL settings for the tick loop (process-wide)."""
    gen0, gen1, _ = gc.get_threshold()
    gc.set_threshold(gen0, gen1, FULL_COLLECTION_EVERY)
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    gc.collect()
    gc.freeze()


async def invalid_request(request: Request, exc: Exception) -> JSONResponse:
    """422 naming each bad field, without echoing the input (NaN is not JSON: that was a 500)."""
    assert isinstance(exc, RequestValidationError)
    detail = [
        {"loc": list(e.get("loc", ())), "msg": str(e.get("msg", "")), "type": e["type"]}
        for e in exc.errors()
    ]
    return JSONResponse({"detail": detail}, status_code=422)


def create_app(settings: ServerSettings | None = None) -> FastAPI:
    settings = settings or ServerSettings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        heap = HeapTrace.from_env()  # ARENA_TRACEMALLOC=FILE: the operator's memory probe
        if heap is not None:
            asyncio.get_running_loop().add_signal_handler(signal.SIGUSR1, heap.report)
        records = Records(settings.db_path)
        records.open()
        hub = MatchHub(settings, records)
        hub.start()
        app.state.hub = hub
        app.state.watchers = Watchers(app.state.faults)
        registry.names()  # import the optional agents now, not in the first match's tick
        warm_agents()
        tune_runtime()
        if settings.exhibition:
            hub.start_exhibition()
        trimmer = None  # glibc's free memory given back (server/heap_trace.py)
        if settings.malloc_trim_every_s > 0:
            trimmer = asyncio.create_task(trim_every(settings.malloc_trim_every_s))
        try:
            yield
        finally:
            if trimmer is not None:
                trimmer.cancel()
            if (feed := getattr(app.state, "lobby_feed", None)) is not None:
                await feed.stop()
            await hub.shutdown()
            for m in list(hub.matches.values()):
                for c in m.rules.roster.clients():
                    c.close(CloseCode.GOING_AWAY, "server shutting down")
            records.close()
            if heap is not None:
                heap.report("shutdown")
                heap.stop()

    app = FastAPI(
        title="Shaping Arena",
        version=f"protocol {PROTOCOL_VERSION}",
        description="Authoritative penalty-shootout match server. "
        "The websocket protocol is described in docs/protocol.md.",
        lifespan=lifespan,
    )
    app.state.settings = settings  # read by server/access.py and server/transport.py
    app.state.login_guard = access.LoginGuard()
    app.state.faults = ClientFaults()  # counted by server/transport.py and connections.py
    # outermost first: Host (DNS rebinding), then Origin, then the body's size, then the
    # 405s with the document's Allow (server/api_document.py, which also adds these
    # layers' answers to the OpenAPI document)
    api_document.install(app)
    app.add_middleware(BodyLimit)
    app.add_middleware(access.OriginCheck, allowed=settings.allowed_origins)
    app.add_middleware(TrustedHostMiddleware, allowed_hosts=list(settings.allowed_hosts))
    # outermost of all: requests per address (server/access.py), before any other work
    app.add_middleware(access.RequestRate, settings=settings, faults=app.state.faults)
    app.add_exception_handler(RequestValidationError, invalid_request)
    app.include_router(access.router)
    app.include_router(api.router)
    app.include_router(lobby_feed.router)  # /ws/lobby
    app.include_router(study_export_api.router)
    app.include_router(study_api.router)
    app.include_router(operator_api.router)

    @app.websocket("/ws/matches/{match_id}")
    async def match_socket(ws: WebSocket, match_id: str) -> None:
        await Connection(ws, app.state.hub, app.state.watchers).serve(match_id)

    static = settings.static_dir
    if static is not None and (static / "index.html").is_file():
        app.mount("/", StaticFiles(directory=static, html=True), name="static")
    else:

        @app.get("/", include_in_schema=False)
        def index() -> HTMLResponse:
            return HTMLResponse(FALLBACK_PAGE)

    return app
