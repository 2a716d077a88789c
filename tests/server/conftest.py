"""A real uvicorn server on a free loopback port, and websocket helpers for the tests."""

from __future__ import annotations

import asyncio
import json
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import httpx
import pytest
import uvicorn
from websockets.asyncio.client import ClientConnection, connect

from server.app import create_app
from server.hub import MatchHub
from server.settings import ServerSettings
from tests.loopback import serve_in_thread

TEST_SETTINGS = ServerSettings(
    static_dir=None,
    grace_s=0.6,
    max_connections_per_match=8,
    exhibition=False,
    ended_match_linger_s=30.0,
)


@dataclass
class LiveServer:
    port: int
    server: uvicorn.Server
    thread: threading.Thread
    db: Path
    app: Any

    @property
    def http(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def ws(self, match_id: str) -> str:
        return f"ws://127.0.0.1:{self.port}/ws/matches/{match_id}"

    @property
    def hub(self) -> MatchHub:
        hub: MatchHub = self.app.state.hub
        return hub

    def create(self, **body: Any) -> dict[str, Any]:
        r = httpx.post(f"{self.http}/api/matches", json=body, timeout=10)
        assert r.status_code == 201, r.text
        out: dict[str, Any] = r.json()
        return out

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=15)


def start_server(db: Path, settings: ServerSettings = TEST_SETTINGS) -> LiveServer:
    app = create_app(replace(settings, db_path=db))
    port, server, thread = serve_in_thread(app)
    return LiveServer(port, server, thread, db, app)


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    s = start_server(tmp_path_factory.mktemp("arena") / "arena.sqlite3")
    yield s
    s.stop()


def send(ws: ClientConnection, **msg: Any) -> Any:
    return ws.send(json.dumps(msg))


async def recv_json(ws: ClientConnection, timeout: float = 5.0) -> dict[str, Any]:
    out: dict[str, Any] = json.loads(await asyncio.wait_for(ws.recv(), timeout))
    return out


async def recv_until(
    ws: ClientConnection, pred: Any, timeout: float = 10.0
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The first message for which ``pred`` holds, and every message before it."""
    seen: list[dict[str, Any]] = []
    end = time.monotonic() + timeout
    while True:
        m = await recv_json(ws, max(0.01, end - time.monotonic()))
        if pred(m):
            return m, seen
        seen.append(m)


def ws_connect(url: str, **kw: Any) -> Any:
    # An unbounded client queue: a test that leaves messages unread still closes at once.
    kw.setdefault("max_queue", None)
    return connect(url, compression=None, open_timeout=5, close_timeout=1, **kw)


async def drop(ws: ClientConnection) -> None:
    """Cut the TCP connection without a closing handshake: a network drop (close code 1006)."""
    ws.transport.abort()
    await asyncio.wait_for(ws.wait_closed(), 5)


async def assert_still_ticking(live: LiveServer, match_id: str, frames: int = 5) -> None:
    """A spectator of ``match_id`` sees ``frames`` state frames with rising ticks in time."""
    async with ws_connect(live.ws(match_id)) as ws:
        await send(ws, type="join", role="spectator")
        welcome = await recv_json(ws)
        assert welcome["type"] == "welcome"
        ticks: list[tuple[int, int]] = []  # (trial, tick): a trial may end meanwhile
        while len(ticks) < frames:
            m = await recv_json(ws, 3.0)  # a bound on a hang (50 Hz: a frame every 20 ms)
            if m["type"] == "state":
                ticks.append((m["trial"], m["tick"]))
    # the match goes on: each frame a new tick (how late the ticks are, benchmarks measure)
    assert ticks == sorted(ticks) and len(set(ticks)) == len(ticks)
