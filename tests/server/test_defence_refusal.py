"""A refused websocket handshake is answered 429 once its wait is over (issue 23).

An address in its back-off (cut for abuse) or over its budget of new websockets is
answered 429 with ``Retry-After`` by the transport, before the app. The answer is
held for the wait, at most ``transport.REFUSAL_DELAY_MAX_S``: a client that comes
straight back after each 429 (the abuse benchmark's attackers, 50 ms later) made
tens of refused handshakes a second, each an accept, a parse, a send and a close
on the loop that ticks the matches; held, it makes one a second. Real server on
loopback, attackers from 127.0.0.2 (127.0.0.1 is exempt).
"""

from __future__ import annotations

import contextlib
import socket
import struct
from collections.abc import Iterator
from dataclasses import replace
from functools import partial
from pathlib import Path

import httpx
import pytest

from server.transport import REFUSAL_DELAY_MAX_S
from tests.server import rawclient
from tests.server.conftest import TEST_SETTINGS, LiveServer, start_server
from tests.server.test_reconnect_limits import ATTACKER, handshake, retry_after
from tests.waiting import wait_for

BACKOFF_S = 4.0
SETTINGS = replace(
    TEST_SETTINGS,
    abuse_backoff_s=BACKOFF_S,
    abuse_backoff_max_s=BACKOFF_S,
    websockets_per_s=100.0,  # the back-off, not the budget, is what these tests see
    websocket_burst=100.0,
)


@pytest.fixture
def server(tmp_path: Path) -> Iterator[LiveServer]:
    s = start_server(tmp_path / "arena.sqlite3", SETTINGS)
    yield s
    s.stop()


def cut_for_a_ping_flood(port: int, path: str) -> None:
    s, head = handshake(port, path)
    assert head.startswith(b"HTTP/1.1 101"), head
    s.sendall(rawclient.frame(rawclient.OP_PING, b"p") * 100)  # past the 20 a burst
    assert rawclient.closed_by_peer(s, timeout=5.0)
    s.close()


def stats(server: LiveServer) -> dict[str, float]:
    out: dict[str, float] = httpx.get(f"{server.http}/api/stats", timeout=30).json()
    return out


def refused_at_least(server: LiveServer, n: int) -> bool:
    return stats(server).get("fault_websocket_refused", 0) >= n


def test_a_client_that_comes_straight_back_is_refused_about_once_a_second(
    server: LiveServer,
) -> None:
    m = server.create(trials=1, striker={"kind": "agent", "agent": "feint"})
    path = f"/ws/matches/{m['id']}"
    cut_for_a_ping_flood(server.port, path)
    refusals = []
    while True:  # reconnect as soon as each answer is in, as a flooding client does
        s, head = handshake(server.port, path)
        s.close()
        if head.startswith(b"HTTP/1.1 101"):
            break
        refusals.append(retry_after(head))
        assert len(refusals) < 100, "refused without end"
    # each refusal held for its wait (at most 1 s) of the 4 s back-off: 4 of them, one
    # more if a handshake lands on a second's edge (a machine under load makes fewer);
    # answered at once, the same client was refused hundreds of times
    assert 1 <= len(refusals) <= BACKOFF_S / REFUSAL_DELAY_MAX_S + 1, refusals
    assert refusals[0] == BACKOFF_S  # Retry-After: the wait when it was refused
    assert refusals == sorted(refusals, reverse=True)
    assert stats(server)["fault_websocket_refused"] == len(refusals)
    httpx.post(f"{server.http}/api/matches/{m['id']}/end")


def test_a_held_refusal_drops_what_the_client_sends_and_answers_only_429(
    server: LiveServer,
) -> None:
    m = server.create(trials=1, striker={"kind": "agent", "agent": "feint"})
    path = f"/ws/matches/{m['id']}"
    cut_for_a_ping_flood(server.port, path)
    s = rawclient.tcp(server.port, source=ATTACKER)
    key = "dGhlIHNhbXBsZSBub25jZQ=="
    s.sendall(
        (
            f"GET {path} HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
        # frames and a second request sent before the answer: dropped unread
        + rawclient.frame(rawclient.OP_TEXT, b'{"type": "join", "role": "spectator"}') * 20
        + b"GET /api/health HTTP/1.1\r\nHost: x\r\n\r\n"
    )
    got = b""
    s.settimeout(10)
    while chunk := s.recv(65536):  # to the server's close
        got += chunk
    s.close()
    head, _, body = got.partition(b"\r\n\r\n")
    assert retry_after(head) == BACKOFF_S
    assert b"too many new connections" in body
    assert b"HTTP/1.1" not in body  # one answer: the health request was not read
    # its plain HTTP is still answered, on a new connection
    with httpx.Client(transport=httpx.HTTPTransport(local_address=ATTACKER)) as c:
        assert c.get(f"{server.http}/api/health").status_code == 200
    httpx.post(f"{server.http}/api/matches/{m['id']}/end")


def test_a_client_that_leaves_before_its_429_frees_its_connection(tmp_path: Path) -> None:
    s = start_server(tmp_path / "arena.sqlite3", replace(SETTINGS, max_tcp_per_address=3))
    try:
        m = s.create(trials=1, striker={"kind": "agent", "agent": "feint"})
        path = f"/ws/matches/{m['id']}"
        cut_for_a_ping_flood(s.port, path)
        for round_ in range(3):  # three rounds of the address's three connections, each left
            held = []
            for _ in range(3):
                c = rawclient.tcp(s.port, source=ATTACKER)
                c.sendall(
                    f"GET {path} HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\n"
                    "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                    "Sec-WebSocket-Version: 13\r\n\r\n".encode()
                )
                held.append(c)
            wait_for(partial(refused_at_least, s, 3 * (round_ + 1)), 10.0, "the 429s held")
            for c in held:  # gone before the answer
                linger = struct.pack("ii", 1, 0)  # closed with a reset
                c.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, linger)
                c.close()

        # every slot is given back (once the loop has seen the resets): the address
        # gets its plain HTTP answered; a slot kept by a held refusal would refuse it
        def answered() -> bool:
            transport = httpx.HTTPTransport(local_address=ATTACKER)
            with httpx.Client(transport=transport, timeout=10) as c:
                try:
                    return c.get(f"{s.http}/api/health").status_code == 200
                except httpx.TransportError:
                    return False

        wait_for(answered, 10.0, "the address's connections given back")
        assert stats(s)["fault_websocket_refused"] == 9
        httpx.post(f"{s.http}/api/matches/{m['id']}/end")
    finally:
        s.stop()


def test_a_server_that_stops_answers_its_held_429s(tmp_path: Path) -> None:
    """uvicorn's shutdown closes each HTTP connection through h11, which cannot close one
    that is owed a response: a held refusal is answered at once instead, and the server
    stops cleanly."""
    s = start_server(tmp_path / "arena.sqlite3", SETTINGS)
    m = s.create(trials=1, striker={"kind": "agent", "agent": "feint"})
    path = f"/ws/matches/{m['id']}"
    cut_for_a_ping_flood(s.port, path)
    c = rawclient.tcp(s.port, source=ATTACKER)
    c.sendall(
        f"GET {path} HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
        "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n".encode()
    )
    wait_for(partial(refused_at_least, s, 1), 10.0, "the 429 held")
    s.stop()
    assert not s.thread.is_alive()
    got = b""
    c.settimeout(10)
    with contextlib.suppress(ConnectionResetError):
        while chunk := c.recv(65536):
            got += chunk
    c.close()
    assert retry_after(got.partition(b"\r\n\r\n")[0]) == BACKOFF_S
