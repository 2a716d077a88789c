"""A real match server for the teleop tests: uvicorn on a free loopback port, in a
thread of its own (its own event loop), with a SQLite file in a temporary folder."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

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
    from tests.loopback import serve_in_thread

    db = tmp_path_factory.mktemp("teleop") / "arena.sqlite3"
    app = create_app(ServerSettings(db_path=db, static_dir=None, grace_s=GRACE_S))
    port, server, thread = serve_in_thread(app, timeout_s=10)
    url = f"http://127.0.0.1:{port}"
    assert httpx.get(f"{url}/api/health", timeout=5).json()["status"] == "ok"
    try:
        yield LiveServer(url, f"ws://127.0.0.1:{port}", db)
    finally:
        server.should_exit = True
        thread.join(10)
