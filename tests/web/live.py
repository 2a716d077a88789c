"""A real match server on a free loopback port, a TCP proxy that can cut connections,
and the headless Chromium the browser tests drive (Debian's, never a downloaded one)."""

from __future__ import annotations

import asyncio
import contextlib
import os
import tempfile
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import httpx
import uvicorn

from server.app import create_app
from server.settings import ServerSettings
from tests.loopback import serve_in_thread
from web import STATIC_DIR

# Where the browser tests save their screenshots: a scratch folder, so that a
# test run leaves the checkout clean; `make screenshots` points it at
# docs/screenshots (the README's pictures) with ARENA_SCREENSHOTS. Only the
# README's pictures go there; the rest (every size the layout tests try) stay
# in the scratch folder.
SCRATCH = Path(tempfile.gettempdir()) / "arena-screenshots"
SCREENSHOTS = Path(os.environ.get("ARENA_SCREENSHOTS") or SCRATCH)
README_PICTURES = frozenset(
    {"lobby.png", "play.png", "play-phone.png", "end-screen.png", "viewer.png"}
)
for _folder in {SCRATCH, SCREENSHOTS}:
    _folder.mkdir(parents=True, exist_ok=True)


def screenshot(page: Any, name: str) -> Path:
    """Save ``page`` as ``name``: in SCREENSHOTS if it is a README picture, else in SCRATCH."""
    path = (SCREENSHOTS if name in README_PICTURES else SCRATCH) / name
    page.screenshot(path=str(path))
    return path


@dataclass
class LiveServer:
    port: int
    server: uvicorn.Server
    thread: threading.Thread

    @property
    def http(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def get(self, path: str) -> Any:
        r = httpx.get(self.http + path, timeout=10)
        assert r.status_code == 200, f"GET {path}: {r.status_code} {r.text[:200]}"
        return r.json()

    def create(self, **body: Any) -> dict[str, Any]:
        r = httpx.post(f"{self.http}/api/matches", json=body, timeout=10)
        assert r.status_code == 201, r.text
        out: dict[str, Any] = r.json()
        return out

    def end(self, match_id: str) -> None:
        httpx.post(f"{self.http}/api/matches/{match_id}/end", timeout=10)

    def wait_trials(self, match_id: str, n: int, timeout_s: float = 30.0) -> list[dict[str, Any]]:
        """The match's recorded trials, once there are ``n``."""
        deadline = time.monotonic() + timeout_s
        while True:
            trials: list[dict[str, Any]] = self.get(f"/api/matches/{match_id}/trials")
            if len(trials) >= n:
                return trials
            assert time.monotonic() < deadline, f"{match_id}: {len(trials)} of {n} trials recorded"
            time.sleep(0.2)

    def trace(self, match_id: str, index: int) -> dict[str, Any]:
        data: dict[str, Any] = self.get(f"/api/matches/{match_id}/trials/{index}/trace")["trace"]
        return data

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=15)


def start_server(db: Path, **overrides: Any) -> LiveServer:
    settings = replace(
        ServerSettings(),
        db_path=db,
        static_dir=STATIC_DIR,
        exhibition=False,
        grace_s=10.0,
        **overrides,
    )
    app = create_app(settings)
    port, server, thread = serve_in_thread(app)
    return LiveServer(port, server, thread)


class CuttingProxy:
    """Forwards a loopback port to the server; ``cut()`` drops every open connection.

    The browser talks to the proxy as if it were the server (same Host and
    Origin), so a cut is what the page sees when the server's socket drops.
    """

    def __init__(self, target_port: int) -> None:
        self.target_port = target_port
        self.loop = asyncio.new_event_loop()
        self.writers: set[asyncio.StreamWriter] = set()
        self.cuts = 0
        ready = threading.Event()
        self.port = 0

        async def start() -> None:
            self.server = await asyncio.start_server(self._client, "127.0.0.1", 0)
            self.port = self.server.sockets[0].getsockname()[1]
            ready.set()

        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()
        asyncio.run_coroutine_threadsafe(start(), self.loop)
        assert ready.wait(5), "proxy did not start"

    @property
    def http(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    async def _client(self, r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
        try:
            ur, uw = await asyncio.open_connection("127.0.0.1", self.target_port)
        except OSError:
            w.close()
            return
        self.writers |= {w, uw}

        async def pipe(src: asyncio.StreamReader, dst: asyncio.StreamWriter) -> None:
            with contextlib.suppress(OSError, asyncio.CancelledError):
                while data := await src.read(65536):
                    dst.write(data)
                    await dst.drain()
            dst.close()

        await asyncio.gather(pipe(r, uw), pipe(ur, w))
        self.writers -= {w, uw}

    def cut(self) -> None:
        def close_all() -> None:
            for w in list(self.writers):
                if w.transport is not None:
                    w.transport.abort()
            self.cuts += 1

        self.loop.call_soon_threadsafe(close_all)

    def close(self) -> None:
        async def stop() -> None:
            self.server.close()
            for w in list(self.writers):
                w.close()

        asyncio.run_coroutine_threadsafe(stop(), self.loop).result(5)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)
        self.loop.close()
