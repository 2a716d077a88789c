"""New websockets per address, against a real server on loopback (issue 12).

A client that is cut for abuse (a ping flood, too many errors) must not come
straight back: its address is refused (429, ``Retry-After``) for a back-off
that doubles at each offence; and any address has a budget of new websockets a
second. The attackers here connect from 127.0.0.2, another address of the
loopback: they stand for another machine on the LAN. 127.0.0.1, the server's
own machine, is exempt by default (``reconnect_exempt``), and is unaffected.
"""

from __future__ import annotations

import asyncio
import base64
import os
import socket
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import httpx
import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus

from server.admission import ReconnectGuard
from tests.server import rawclient
from tests.server.conftest import (
    TEST_SETTINGS,
    LiveServer,
    recv_until,
    send,
    start_server,
    ws_connect,
)
from tests.waiting import wait_for

ATTACKER = "127.0.0.2"
BACKOFF = replace(
    TEST_SETTINGS,
    abuse_backoff_s=1.0,
    abuse_backoff_max_s=4.0,
    websockets_per_s=100.0,  # the back-off, not the budget, is what these tests see
    websocket_burst=100.0,
    errors_decay_per_s=0.0,
    grace_s=5.0,  # a seat cut for its errors outlives its held 429 (up to 1 s), then rejoins
)


@pytest.fixture
def server(tmp_path: Path) -> Iterator[LiveServer]:
    s = start_server(tmp_path / "arena.sqlite3", BACKOFF)
    yield s
    s.stop()


def handshake(port: int, path: str, source: str = ATTACKER) -> tuple[socket.socket, bytes]:
    """A websocket handshake from ``source``: the socket and the response's head."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.settimeout(10)
    s.bind((source, 0))
    s.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall(
        (
            f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    head = b""
    while b"\r\n\r\n" not in head:
        chunk = s.recv(1)
        if not chunk:
            break
        head += chunk
    return s, head


def retry_after(head: bytes) -> int:
    assert head.startswith(b"HTTP/1.1 429"), head
    for line in head.split(b"\r\n"):
        if line.lower().startswith(b"retry-after:"):
            return int(line.split(b":")[1])
    raise AssertionError(f"no Retry-After in {head!r}")


def flood_until_cut(port: int, path: str) -> None:
    s, head = handshake(port, path)
    assert head.startswith(b"HTTP/1.1 101"), head
    s.sendall(rawclient.frame(rawclient.OP_PING, b"p") * 100)  # past the 20 a burst
    assert rawclient.closed_by_peer(s, timeout=5.0)
    s.close()


def admitted_after(port: int, path: str, timeout_s: float) -> None:
    """Wait until a websocket from the attacker is admitted again (polled)."""

    def admitted() -> bool:
        s, head = handshake(port, path)
        s.close()
        return head.startswith(b"HTTP/1.1 101")

    wait_for(admitted, timeout_s, "the attacker admitted again")


def test_an_address_cut_for_a_ping_flood_is_refused_for_a_growing_back_off(
    server: LiveServer,
) -> None:
    m = server.create(trials=1, striker={"kind": "agent", "agent": "feint"})
    path = f"/ws/matches/{m['id']}"
    flood_until_cut(server.port, path)
    s, head = handshake(server.port, path)  # straight back: refused before the app
    s.close()
    assert retry_after(head) == 1
    # another address (the server's own machine) and plain HTTP are not refused
    s, head = handshake(server.port, path, source="127.0.0.1")
    s.close()
    assert head.startswith(b"HTTP/1.1 101"), head
    with httpx.Client(transport=httpx.HTTPTransport(local_address=ATTACKER)) as c:
        assert c.get(f"{server.http}/api/health").status_code == 200
    admitted_after(server.port, path, timeout_s=5.0)  # once its second (Retry-After) is over
    # a second offence soon after: twice as long
    flood_until_cut(server.port, path)
    s, head = handshake(server.port, path)
    s.close()
    assert retry_after(head) == 2
    admitted_after(server.port, path, timeout_s=8.0)
    httpx.post(f"{server.http}/api/matches/{m['id']}/end")


def test_a_client_closed_for_its_errors_is_backed_off(server: LiveServer) -> None:
    hag = {"kind": "agent", "agent": "hag"}
    m = server.create(trials=1, time_limit_s=30.0, striker={"kind": "human"}, keeper=hag)
    token = m["seats"]["striker"]["token"]

    async def go() -> None:
        async with ws_connect(server.ws(m["id"]), local_addr=(ATTACKER, 0)) as ws:
            await send(ws, type="join", role="striker", token=token)
            await recv_until(ws, lambda x: x["type"] == "welcome")
            try:
                for _ in range(200):
                    await ws.send("{")
                    await asyncio.sleep(0)
            except ConnectionClosed:
                pass
            await asyncio.wait_for(ws.wait_closed(), 5)
            assert ws.close_code == 4008
        with pytest.raises(InvalidStatus) as refused:
            async with ws_connect(server.ws(m["id"]), local_addr=(ATTACKER, 0)):
                pass
        assert refused.value.response.status_code == 429
        assert refused.value.response.headers["Retry-After"] == "1"
        # the same seat from the server's own machine is admitted at once
        async with ws_connect(server.ws(m["id"])) as ws:
            await send(ws, type="join", role="striker", token=token)
            welcome, _ = await recv_until(ws, lambda x: x["type"] in ("welcome", "error"))
            assert welcome["type"] == "welcome"

    asyncio.run(asyncio.wait_for(go(), 60))
    httpx.post(f"{server.http}/api/matches/{m['id']}/end")


def test_new_websockets_of_an_address_are_budgeted(tmp_path: Path) -> None:
    settings = replace(TEST_SETTINGS, websockets_per_s=2.0, websocket_burst=4.0)
    s = start_server(tmp_path / "arena.sqlite3", settings)
    try:
        m = s.create(trials=1, striker={"kind": "agent", "agent": "feint"})
        path = f"/ws/matches/{m['id']}"
        heads = []
        for _ in range(6):
            sock, head = handshake(s.port, path)
            sock.close()
            heads.append(head.split(b"\r\n")[0])
        assert heads[:4] == [b"HTTP/1.1 101 Switching Protocols"] * 4, heads
        assert heads[4].startswith(b"HTTP/1.1 429"), heads  # the burst is spent
        for _ in range(8):  # the exempt address: never counted
            sock, head = handshake(s.port, path, source="127.0.0.1")
            sock.close()
            assert head.startswith(b"HTTP/1.1 101"), head
        admitted_after(s.port, path, timeout_s=5.0)  # 2 a second come back
        httpx.post(f"{s.http}/api/matches/{m['id']}/end")
    finally:
        s.stop()


def test_the_guard_remembers_a_bounded_number_of_addresses() -> None:
    guard = ReconnectGuard(1.0, 1.0, backoff_s=1.0, backoff_max_s=4.0, max_addresses=3)
    for i in range(10):
        guard.offended(f"10.0.0.{i}", now=100.0)
    assert len(guard.addresses) == 3
    assert guard.admit("10.0.0.9", now=100.5) == 0.5  # the newest offender: still refused
    assert guard.admit("10.0.0.0", now=100.5) == 0.0  # forgotten: a fresh budget
    # the back-off doubles while offences keep coming, and starts over after a clean spell
    guard.offended("10.0.0.9", now=101.0)
    assert guard.admit("10.0.0.9", now=101.0) == 2.0
    guard.offended("10.0.0.9", now=120.0)
    assert guard.admit("10.0.0.9", now=120.0) == 1.0
