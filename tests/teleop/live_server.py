"""A real match server for the teleop tests: uvicorn on a free loopback port, in a
thread of its own (its own event loop), with a SQLite file in a temporary folder."""

from __future__ import annotations

import asyncio
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest
import uvicorn

GRACE_S = 1.0  # short, so the seat-release test need not wait the default 10 s


@dataclass(frozen=True, slots=True)
class LiveServer:
    url: str
    ws_url: str
    db_path: Path


@pytest.fixture(scope="module")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    from server.app import create_app
    from server.settings import ServerSettings

    db = tmp_path_factory.mktemp("teleop") / "arena.sqlite3"
    app = create_app(ServerSettings(db_path=db, static_dir=None, grace_s=GRACE_S))
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="on"))
    thread = threading.Thread(target=lambda: asyncio.run(server.serve(sockets=[sock])))
    thread.start()
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 10
    while not server.started:
        assert thread.is_alive() and time.monotonic() < deadline, "the server did not start"
        time.sleep(0.02)
    assert httpx.get(f"{url}/api/health", timeout=5).json()["status"] == "ok"
    try:
        yield LiveServer(url, f"ws://127.0.0.1:{port}", db)
    finally:
        server.should_exit = True
        thread.join(10)
        sock.close()
