"""A real uvicorn serving an app on a free loopback port, in a thread: for the API tests."""

from __future__ import annotations

import re
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import httpx
import uvicorn

from arena_cli.commands.serve import listen_socket, uvicorn_config
from server.shutdown import ArenaServer

REPO = Path(__file__).resolve().parents[1]


def serve_in_thread(
    app: Any, timeout_s: float = 15.0
) -> tuple[int, uvicorn.Server, threading.Thread]:
    """Start ``app`` and return once it accepts connections: (port, server, thread).

    Stop it with ``server.should_exit = True`` then ``thread.join()``.
    """
    sock = listen_socket("127.0.0.1", 0)  # as arena serve makes it (TCP_NODELAY)
    port = sock.getsockname()[1]
    server = ArenaServer(uvicorn_config(app))  # as arena serve: match_end + 1001 on a stop
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + timeout_s
    while not server.started:
        assert thread.is_alive() and time.monotonic() < deadline, "server did not start"
        time.sleep(0.02)
    return port, server, thread


def start_serve_process(
    db: Path,
    log: Path,
    timeout_s: float = 60.0,
    args: Sequence[str] = ("--no-exhibition", "--log-level", "warning"),
) -> tuple[subprocess.Popen[bytes], str]:
    """Run ``arena serve --port 0 --db DB [args]`` as a process of its own, as a user runs it.

    Returns the process and its base URL once ``/api/health`` answers. The
    caller ends it (``terminate``, or ``SIGKILL`` for the crash test).
    """
    with log.open("w") as out:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "arena_cli.main",
                "serve",
                "--port",
                "0",
                "--db",
                str(db),
                *args,
            ],
            cwd=REPO,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    deadline = time.monotonic() + timeout_s
    url = None
    while url is None or not _answers(url):
        assert proc.poll() is None, f"arena serve exited: {log.read_text()}"
        assert time.monotonic() < deadline, f"arena serve did not start: {log.read_text()}"
        # "Shaping Arena server on http://127.0.0.1:PORT/ ..." once the port is bound
        found = re.search(r"(http://127\.0\.0\.1:\d+)/", log.read_text())
        url = found.group(1) if found else None
        time.sleep(0.05)
    return proc, url


def _answers(url: str) -> bool:
    try:
        return httpx.get(f"{url}/api/health", timeout=2).status_code == 200
    except httpx.HTTPError:
        return False
