"""A websocket client on a plain socket that sends any frame: fragments, bad UTF-8, binary.

The fuzz tests need what a library will not send (a text frame that is not
UTF-8, a message in many continuation frames) and to see exactly what the server
answers: every message and the close code of its close frame (RFC 6455 section
5.5.1), or that the connection was cut without one (1006, as a client sees it).
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import struct
from dataclasses import dataclass, field
from typing import Any

from tests.server.rawclient import open_ws

OP_CONT, OP_TEXT, OP_BINARY, OP_CLOSE, OP_PING, OP_PONG = 0x0, 0x1, 0x2, 0x8, 0x9, 0xA
NO_CLOSE_FRAME = 1006  # what a client reports when the TCP connection ends without one


def frame(opcode: int, payload: bytes, fin: bool = True) -> bytes:
    """One masked client frame (RFC 6455 section 5.2)."""
    n = len(payload)
    head = bytes([(0x80 if fin else 0) | opcode])
    if n < 126:
        head += bytes([0x80 | n])
    elif n < 1 << 16:
        head += bytes([0x80 | 126]) + struct.pack("!H", n)
    else:
        head += bytes([0x80 | 127]) + struct.pack("!Q", n)
    mask = os.urandom(4)
    whole = (mask * (n // 4 + 1))[:n]
    body = (int.from_bytes(payload, "big") ^ int.from_bytes(whole, "big")).to_bytes(n, "big")
    return head + mask + body


def fragments(opcode: int, payload: bytes, pieces: int) -> bytes:
    """``payload`` as one message in ``pieces`` frames: the first ``opcode``, then continuations."""
    pieces = max(1, min(pieces, len(payload) or 1))
    step = -(-len(payload) // pieces) if payload else 0
    parts = [payload[i : i + step] for i in range(0, len(payload), step)] if step else [b""]
    out = b""
    for i, part in enumerate(parts):
        out += frame(opcode if i == 0 else OP_CONT, part, fin=i == len(parts) - 1)
    return out


@dataclass
class Answer:
    """What the server sent: its messages (decoded JSON) and how it closed, if it did."""

    messages: list[Any] = field(default_factory=list)
    close: int | None = None  # the close frame's code, NO_CLOSE_FRAME for a cut, None: open
    close_reason: str = ""
    undecodable: list[bytes] = field(default_factory=list)  # frames that were not JSON


class WireClient:
    """One websocket to ``path`` on 127.0.0.1:``port``, read and written frame by frame."""

    def __init__(self, port: int, path: str, timeout: float = 10.0) -> None:
        self.sock = open_ws(port, path)
        # a probe and the ping after it go at once (Nagle would hold the ping for an ACK)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.settimeout(timeout)
        self.buf = b""
        self.closed: int | None = None
        self.close_reason = ""
        self._partial: list[bytes] = []

    def send_raw(self, data: bytes) -> bool:
        """Writes ``data``; False if the server has closed the connection already."""
        try:
            self.sock.sendall(data)
        except OSError:
            return False
        return True

    def send_json(self, obj: Any) -> bool:
        return self.send_raw(frame(OP_TEXT, json.dumps(obj).encode()))

    def _read(self, n: int) -> bytes:
        while len(self.buf) < n:
            try:
                chunk = self.sock.recv(65536)
            except (ConnectionResetError, BrokenPipeError):
                chunk = b""
            if not chunk:
                raise EOFError
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def _frame(self) -> tuple[bool, int, bytes]:
        b0, b1 = self._read(2)
        n = b1 & 0x7F
        if n == 126:
            (n,) = struct.unpack("!H", self._read(2))
        elif n == 127:
            (n,) = struct.unpack("!Q", self._read(8))
        assert not b1 & 0x80, "a server's frames are never masked"
        return bool(b0 & 0x80), b0 & 0x0F, self._read(n)

    def recv(self) -> Any:
        """The next data message (decoded JSON, or the raw bytes if not JSON); None once closed.

        Answers the server's pings; a close frame sets ``closed`` (and is echoed).
        """
        while self.closed is None:
            try:
                fin, op, payload = self._frame()
            except EOFError:
                self.closed = NO_CLOSE_FRAME
                break
            if op == OP_PING:
                self.send_raw(frame(OP_PONG, payload))
                continue
            if op == OP_PONG:
                continue
            if op == OP_CLOSE:
                self.closed = struct.unpack("!H", payload[:2])[0] if len(payload) >= 2 else 1005
                self.close_reason = payload[2:].decode("utf-8", "replace")
                self.send_raw(frame(OP_CLOSE, payload[:2]))
                break
            self._partial.append(payload)
            if not fin:
                continue
            data, self._partial = b"".join(self._partial), []
            try:
                return json.loads(data)
            except ValueError:
                return data
        return None

    def recv_until(self, pred: Any) -> list[Any]:
        """Messages up to and including the first for which ``pred`` holds (or the close)."""
        out: list[Any] = []
        while True:
            m = self.recv()
            if m is None:
                return out
            out.append(m)
            if pred(m):
                return out

    def drain(self, timeout: float) -> Answer:
        """Everything the server sends within ``timeout`` (or until it closes)."""
        answer = Answer()
        self.sock.settimeout(timeout)
        try:
            while (m := self.recv()) is not None:
                _add(answer, m)
        except TimeoutError:
            pass
        answer.close, answer.close_reason = self.closed, self.close_reason
        return answer

    def close(self) -> None:
        if self.closed is None:
            self.send_raw(frame(OP_CLOSE, struct.pack("!H", 1000)))
        with contextlib.suppress(OSError):
            self.sock.shutdown(socket.SHUT_RDWR)
        self.sock.close()


def _add(answer: Answer, m: Any) -> None:
    if isinstance(m, bytes):
        answer.undecodable.append(m[:200])
    else:
        answer.messages.append(m)
