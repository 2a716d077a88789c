"""A client's bad bytes get their documented answer, a counter and a log line, never a traceback.

The three defects of issue 23, item 1, against a real server on loopback:
nested JSON made msgspec raise ``RecursionError`` (close 1011 and a traceback a
message); text that is not UTF-8 got its 1007 but uvicorn logged a traceback for
every frame; a fragmented message over the limit got 1009 only when the app had
not yet closed the connection (else a reset: 1006).
"""

from __future__ import annotations

import asyncio
import logging
import os
import socket
import struct
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from tests.server import rawclient
from tests.server.conftest import LiveServer, recv_until, send, ws_connect

LOGGERS = ("", "uvicorn", "uvicorn.error", "arena")


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        if not any(r is record for r in self.records):  # seen on its way up already
            self.records.append(record)

    def tracebacks(self) -> list[str]:
        return [r.getMessage() for r in self.records if r.exc_info or r.stack_info]

    def lines(self, text: str) -> list[str]:
        return [r.getMessage() for r in self.records if text in r.getMessage()]


@pytest.fixture
def server_log() -> Iterator[_Records]:
    """Every record of the server's loggers (uvicorn's do not reach the root logger)."""
    h = _Records()
    loggers = [logging.getLogger(n) for n in LOGGERS]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.addHandler(h)
    logging.getLogger("arena").setLevel(logging.INFO)
    yield h
    for lg, level in zip(loggers, levels, strict=True):
        lg.removeHandler(h)
        lg.setLevel(level)


def _stats(live: LiveServer) -> dict[str, float]:
    out: dict[str, float] = httpx.get(f"{live.http}/api/stats", timeout=10).json()
    return out


def _player_match(live: LiveServer) -> dict[str, Any]:
    return live.create(
        trials=1,
        time_limit_s=30.0,
        striker={"kind": "human"},
        keeper={"kind": "agent", "agent": "hag"},
    )


def _end(live: LiveServer, m: dict[str, Any]) -> None:
    httpx.post(f"{live.http}/api/matches/{m['id']}/end", timeout=10)


NESTED = [
    '{"a":' * 10_000 + "1" + "}" * 10_000,  # 50 KB of nested objects (msgspec's RecursionError)
    "[" * 2000 + "]" * 2000,  # small: the small messages' decoder
    '{"type": "annotation", "tick": 0, "data": ' + '{"a": [' * 2000 + "1" + "]}" * 2000 + "}",
    '{"type": "input", "seq": 1, "tick": 0, "action": {}, "x": ' + "[" * 600 + "]" * 600 + "}",
]


def test_nested_json_gets_invalid_and_the_connection_goes_on(
    live: LiveServer, server_log: _Records
) -> None:
    m = _player_match(live)
    before = _stats(live).get("fault_invalid", 0.0)

    async def go() -> None:
        async with ws_connect(live.ws(m["id"])) as ws:
            await send(ws, type="join", role="striker", token=m["seats"]["striker"]["token"])
            await recv_until(ws, lambda x: x["type"] == "welcome")
            for i, text in enumerate(NESTED):
                await ws.send(text)
                err, _ = await recv_until(ws, lambda x: x["type"] == "error")
                assert err["code"] == "invalid" and "nested more than 32" in err["message"], err
                await send(ws, type="ping", id=i)  # the connection goes on
                await recv_until(ws, lambda x, i=i: x["type"] == "pong" and x["id"] == i)
            # a message nested within the limit is taken: an annotation 30 deep
            deep_ok = '{"type": "annotation", "tick": 0, "data": ' + '{"a":' * 30 + "1"
            await ws.send(deep_ok + "}" * 31)
            await send(ws, type="ping", id=99)
            _, seen = await recv_until(ws, lambda x: x["type"] == "pong" and x["id"] == 99)
            assert not [x for x in seen if x["type"] == "error"], seen

    asyncio.run(asyncio.wait_for(go(), 30))
    _end(live, m)
    assert _stats(live)["fault_invalid"] - before == len(NESTED)
    assert server_log.tracebacks() == []


def test_invalid_utf8_is_1007_with_one_log_line_and_no_traceback(
    live: LiveServer, server_log: _Records
) -> None:
    m = _player_match(live)
    before = _stats(live).get("fault_invalid_utf8", 0.0)
    tries = 5
    for _ in range(tries):
        s = rawclient.open_ws(live.port, f"/ws/matches/{m['id']}")
        s.sendall(rawclient.frame(rawclient.OP_TEXT, b'{"type": "join", "role": "spectator"}'))
        s.sendall(rawclient.frame(rawclient.OP_TEXT, b'{"type": "ping", "id": 1, "x": "\xff"}'))
        assert _close_code(s) == 1007
        s.close()
    _end(live, m)
    assert _stats(live)["fault_invalid_utf8"] - before == tries
    assert server_log.tracebacks() == []
    lines = server_log.lines("invalid_utf8")
    assert len(lines) == 1 and "127.0.0.1" in lines[0], lines  # one a client and interval


def _fragment(first: bool, fin: bool, payload: bytes) -> bytes:
    """A masked text (first) or continuation frame of a fragmented message."""
    head = bytes([(0x80 if fin else 0) | (rawclient.OP_TEXT if first else 0)])
    head += bytes([0x80 | 126]) + struct.pack("!H", len(payload))
    mask = os.urandom(4)
    return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))


def _close_code(s: socket.socket, timeout: float = 5.0) -> int | None:
    """The code of the server's close frame, read to the end of the connection; None if none."""
    s.settimeout(timeout)
    got = b""
    try:
        while chunk := s.recv(65536):
            got += chunk
    except (ConnectionResetError, TimeoutError):
        pass
    at = 0
    while at + 2 <= len(got):  # the server's frames, unmasked (RFC 6455 5.2)
        opcode, n, at = got[at] & 0x0F, got[at + 1] & 0x7F, at + 2
        if n == 126:
            n, at = struct.unpack("!H", got[at : at + 2])[0], at + 2
        elif n == 127:
            n, at = struct.unpack("!Q", got[at : at + 8])[0], at + 8
        if opcode == rawclient.OP_CLOSE and n >= 2 and at + 2 <= len(got):
            code: int = struct.unpack("!H", got[at : at + 2])[0]
            return code
        at += n
    return None


def test_a_fragmented_message_over_the_limit_gets_1009_every_time(
    live: LiveServer, server_log: _Records
) -> None:
    """1.2 MiB in 20 fragments from a spectator that reads its frames only once it is done.

    The close frame waits behind unread state frames; the old server closed the socket
    as soon as the app returned, with the client's fragments still arriving, and a close
    with unread data is a reset, which drops what was not yet sent: the close frame.
    """
    m = live.create(
        trials=1000,
        intermission_s=0.0,
        striker={"kind": "agent", "agent": "feint"},
        keeper={"kind": "agent", "agent": "hag"},
    )
    piece = b"x" * 62_000  # 20 fragments: 1.24 MB, over the transport's 1 MiB
    codes = []
    for _ in range(4):
        s = rawclient.open_ws(live.port, f"/ws/matches/{m['id']}", rcvbuf=2048)
        s.sendall(rawclient.frame(rawclient.OP_TEXT, b'{"type": "join", "role": "spectator"}'))
        time.sleep(0.3)  # the state frames fill the small receive buffer
        try:
            for i in range(20):
                s.sendall(_fragment(i == 0, i == 19, piece))
        except (BrokenPipeError, ConnectionResetError):
            pass  # the old server reset the connection here
        codes.append(_close_code(s))
        s.close()
    _end(live, m)
    assert codes == [1009] * 4
    assert server_log.tracebacks() == []


def test_requests_that_are_not_http_are_counted_with_one_log_line(
    live: LiveServer, server_log: _Records
) -> None:
    before = _stats(live).get("fault_invalid_http", 0.0)
    for _ in range(5):
        s = rawclient.tcp(live.port)
        s.sendall(b"NOT HTTP AT ALL\r\n\r\n")
        s.settimeout(5)
        assert s.recv(65536).startswith(b"HTTP/1.1 400")
        s.close()
    assert _stats(live)["fault_invalid_http"] - before == 5
    assert len(server_log.lines("Invalid HTTP request")) == 1  # was one a request
    assert server_log.tracebacks() == []
