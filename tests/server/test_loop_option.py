"""`--loop` of arena serve / arena agent, and the listening socket's TCP_NODELAY."""

from __future__ import annotations

import asyncio
import socket
import subprocess
import sys

import uvloop

from arena_cli.commands.serve import listen_socket, loop_factory


def test_auto_is_uvloop_and_asyncio_is_asyncio() -> None:
    loop = loop_factory("auto")()
    try:
        assert isinstance(loop, uvloop.Loop)
    finally:
        loop.close()
    assert loop_factory("uvloop") is uvloop.new_event_loop
    assert loop_factory("asyncio") is asyncio.new_event_loop


def test_an_unknown_loop_is_a_usage_error() -> None:
    for command in ("serve", "agent"):
        done = subprocess.run(
            [sys.executable, "-m", "arena_cli.main", command, "--loop", "trio"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert done.returncode == 2
        assert "--loop" in done.stderr and "trio" in done.stderr


def test_accepted_connections_have_tcp_nodelay() -> None:
    # Without it a frame written right after another waits for the peer's
    # delayed ACK (40 ms on Linux): lockstep ran at 18x instead of 45x.
    server = listen_socket("127.0.0.1", 0)
    server.listen()
    client = socket.create_connection(server.getsockname()[:2], timeout=5)
    accepted, _ = server.accept()
    try:
        assert accepted.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY) != 0
        assert accepted.proto == socket.IPPROTO_TCP  # what asyncio checks before setting it
    finally:
        for s in (accepted, client, server):
            s.close()


def test_asyncio_sets_tcp_nodelay_on_connections_of_our_socket() -> None:
    async def go() -> int:
        sock = listen_socket("127.0.0.1", 0)
        seen: list[int] = []

        async def handle(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            s = writer.get_extra_info("socket")
            seen.append(s.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY))
            writer.close()

        srv = await asyncio.start_server(handle, sock=sock)
        _, w = await asyncio.open_connection(*sock.getsockname()[:2])
        for _ in range(100):
            if seen:
                break
            await asyncio.sleep(0.01)
        w.close()
        srv.close()
        await srv.wait_closed()
        return seen[0]

    assert asyncio.run(go()) != 0
