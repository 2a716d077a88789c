"""A real uvicorn serving an app on a free loopback port, in a thread: for the API tests."""

from __future__ import annotations

import socket
import threading
import time
from typing import Any

import uvicorn

from server.commands.serve import uvicorn_config


def serve_in_thread(
    app: Any, timeout_s: float = 15.0
) -> tuple[int, uvicorn.Server, threading.Thread]:
    """Start ``app`` and return once it accepts connections: (port, server, thread).

    Stop it with ``server.should_exit = True`` then ``thread.join()``.
    """
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn_config(app))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + timeout_s
    while not server.started:
        assert thread.is_alive() and time.monotonic() < deadline, "server did not start"
        time.sleep(0.02)
    return port, server, thread
