"""A websocket client made of a plain socket: for the clients a library will not be.

One that never reads (a small receive buffer, so the server's writes back up),
one that floods pings, one that sends half a request. Frames are built by hand
(RFC 6455 section 5.2), masked as a client's must be.
"""

from __future__ import annotations

import base64
import os
import socket
import struct

OP_TEXT, OP_BINARY, OP_CLOSE, OP_PING = 0x1, 0x2, 0x8, 0x9


def frame(opcode: int, payload: bytes) -> bytes:
    n = len(payload)
    head = bytes([0x80 | opcode])
    if n < 126:
        head += bytes([0x80 | n])
    elif n < 1 << 16:
        head += bytes([0x80 | 126]) + struct.pack("!H", n)
    else:
        head += bytes([0x80 | 127]) + struct.pack("!Q", n)
    mask = os.urandom(4)
    body = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
    return head + mask + body


class Refused(Exception):
    """The server answered the websocket handshake with something other than 101."""


def tcp(port: int, rcvbuf: int | None = None, source: str | None = None) -> socket.socket:
    """A TCP connection to the server on 127.0.0.1; from ``source`` (say 127.0.0.2) if given."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    if source is not None:
        s.bind((source, 0))
    if rcvbuf is not None:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    s.settimeout(10)
    s.connect(("127.0.0.1", port))
    return s


def open_ws(
    port: int, path: str, rcvbuf: int | None = None, source: str | None = None
) -> socket.socket:
    """A websocket after its handshake (the 101 read, nothing more)."""
    s = tcp(port, rcvbuf, source)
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
        assert chunk, "closed during the handshake"
        head += chunk
    if not head.startswith(b"HTTP/1.1 101"):
        s.close()
        raise Refused(head.split(b"\r\n", 1)[0].decode(errors="replace"))
    return s


def closed_by_peer(s: socket.socket, timeout: float) -> bool:
    """Reads (and drops) until the peer closes or resets; False if still open at ``timeout``."""
    s.settimeout(timeout)
    try:
        while s.recv(65536):
            pass
    except (ConnectionResetError, BrokenPipeError):
        return True
    except TimeoutError:
        return False
    return True
