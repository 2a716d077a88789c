"""Limits at the transport: uvicorn's HTTP and websocket protocols with four rules added.

uvicorn has no timeout for a request's headers, writes to a peer that does not
read without limit (a websocket's pongs) and closes a failed websocket (a
frame above ``ws_max_size``, text that is not UTF-8) by dropping the TCP
connection with unread data, which the peer sees as a reset, not the close
frame. So, per connection:

- headers: a request's headers (the websocket handshake included) must arrive
  within ``header_timeout_s`` of the connection or of the previous response;
  otherwise the connection is dropped (slowloris);
- writes: once the transport's buffer is over its high-water mark (the peer
  stopped reading), the peer has ``write_timeout_s`` to read it down, or the
  connection is aborted, which frees its slot (the match sees a drop);
- pongs: a ping is answered only while less than ``max_write_buffer_bytes``
  wait in the buffer; past that the connection is aborted, not buffered for;
- control frames: a client sending more than ``control_frames_per_s`` pings
  and pongs a second (burst twice that) is aborted: parsing a flood of them
  took the event loop from every match (they cost nothing to send);
- per address: at most ``max_tcp_per_address`` open connections (0: no limit);
  more are closed at once;
- a request's body must arrive within ``body_timeout_s`` of its headers, or the
  request is answered 408 and the connection closed (a body sent a byte a second);
- new websockets per address (``admission.ReconnectGuard``): a budget a second,
  and a back-off after a connection of the address was cut for abuse (the
  control-frame budget, the pong cap, 1007, 1009, 4008); a websocket refused by
  either is answered 429 with ``Retry-After`` before the app sees it, once its wait
  is over (at most ``REFUSAL_DELAY_MAX_S``): a client that reconnects as soon as it
  is refused is paced to one handshake a second a connection, where it was refused
  tens of times a second (each refusal an accept, a parse, a send and a close);
- the kernel's send buffer of a connection is ``socket_send_buffer_bytes``, not
  autotuned to megabytes, so a stalled reader backs the writes up within
  seconds (at a spectator's 20 KB/s) and the write timeout can start;
- a failed websocket sends its close frame (1009, 1007), reads and discards
  what the peer still sends, and closes once the peer does (or after 5 s): the
  app's return no longer closes it at once, which with the peer's data still
  unread was a reset that lost the close frame (a fragmented message over the
  limit got 1006 now and then instead of 1009);
- text that is not UTF-8 is answered 1007 here, with a line in the log at most
  once a minute per client (``tick_stats.ClientFaults``), where uvicorn logged a
  full traceback for every such frame.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import socket
from collections import Counter
from dataclasses import dataclass
from typing import Any, ClassVar, cast

from uvicorn.protocols.http.h11_impl import H11Protocol
from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol

from arena_core.protocol import CloseCode
from server.admission import Bucket, ReconnectGuard
from server.settings import ServerSettings
from server.tick_stats import ClientFaults

FAILED_CLOSE_WAIT_S = 5.0
# a refused websocket handshake is answered 429 after its wait, at most this long (as a
# REST request over its rate: server/access.py)
REFUSAL_DELAY_MAX_S = 1.0
PARSE_PIECE_BYTES = 8192
# closes the app sends that count as abuse for the reconnect back-off
ABUSE_CLOSES = frozenset({int(CloseCode.TOO_MANY_ERRORS)})
_SLOW_BODY = b'{"detail":"the request body came too slowly"}'
# the reason counted (``/api/stats`` ``fault_<reason>``) when a websocket fails with a close code
FAULT_OF_CLOSE = {1002: "protocol_error", 1007: "invalid_utf8", 1009: "message_too_big"}
REQUEST_TIMEOUT = (
    b"HTTP/1.1 408 Request Timeout\r\ncontent-type: application/json\r\n"
    b"content-length: %d\r\nconnection: close\r\n\r\n%s" % (len(_SLOW_BODY), _SLOW_BODY)
)


class AddressBook:
    """Open TCP connections per peer address, across both protocols."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.open: Counter[str] = Counter()

    def admit(self, host: str) -> bool:
        if self.limit > 0 and self.open[host] >= self.limit:
            return False
        self.open[host] += 1
        return True

    def release(self, host: str) -> None:
        self.open[host] -= 1
        if self.open[host] <= 0:
            del self.open[host]


def _peer(transport: asyncio.BaseTransport) -> str:
    peer = transport.get_extra_info("peername")
    return str(peer[0]) if isinstance(peer, tuple) and peer else "?"


class _WriteWatch:
    """Aborts ``transport`` when a paused write is not drained within ``timeout``."""

    def __init__(self, loop: asyncio.AbstractEventLoop, timeout: float) -> None:
        self.loop = loop
        self.timeout = timeout
        self.timer: asyncio.TimerHandle | None = None

    def paused(self, transport: asyncio.Transport) -> None:
        if self.timer is None:
            self.timer = self.loop.call_later(self.timeout, transport.abort)

    def resumed(self) -> None:
        if self.timer is not None:
            self.timer.cancel()
            self.timer = None


class _ClientWarnings:
    """uvicorn's HTTP protocol logger, but its warnings (a request that is not HTTP, an
    unknown upgrade: a client's doing, one line each) counted and rate-limited as faults."""

    def __init__(self, real: logging.Logger, report: Any) -> None:
        self._real = real
        self._report = report

    def warning(self, msg: str, *args: Any, **kwargs: Any) -> None:
        self._report(str(msg)[:100])

    def __getattr__(self, name: str) -> Any:
        return getattr(self._real, name)


def _too_many(wait_s: float) -> bytes:
    """The 429 to a websocket handshake, written as is (the connection closes after it)."""
    retry = max(1, math.ceil(wait_s))
    body = json.dumps(
        {"detail": f"too many new connections from this address: retry after {retry} s"}
    ).encode()
    return (
        b"HTTP/1.1 429 Too Many Requests\r\ncontent-type: application/json\r\n"
        b"content-length: %d\r\nretry-after: %d\r\nconnection: close\r\n\r\n%s"
        % (len(body), retry, body)
    )


@dataclass(frozen=True)
class Limits:
    """What every connection of one server shares: its settings, where the clients' faults
    are counted, the open connections per address and the new-websocket budget."""

    settings: ServerSettings
    faults: ClientFaults
    book: AddressBook
    guard: ReconnectGuard

    @classmethod
    def of(cls, settings: ServerSettings, faults: ClientFaults | None = None) -> Limits:
        guard = ReconnectGuard(
            settings.websockets_per_s,
            settings.websocket_burst,
            settings.abuse_backoff_s,
            settings.abuse_backoff_max_s,
            settings.reconnect_exempt,
        )
        book = AddressBook(settings.max_tcp_per_address)
        return cls(settings, faults if faults is not None else ClientFaults(), book, guard)


class GuardedWebSocket(WebSocketsSansIOProtocol):
    """uvicorn's sans-I/O websocket protocol with the write timeout, the pong cap, the
    control-frame budget, the 1007 for text that is not UTF-8, the failed close that
    waits for the peer and the reconnect back-off (the module's docstring).

    Use the subclass ``protocols`` binds to a server's ``Limits``.
    """

    limits: ClassVar[Limits]

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        """uvicorn's, plus this connection's write watch and control-frame bucket."""
        super().__init__(*args, **kwargs)
        self._watch = _WriteWatch(self.loop, self.limits.settings.write_timeout_s)
        self._failing = False
        self._host = "?"
        rate = self.limits.settings.control_frames_per_s
        self._control = Bucket(rate, 2 * rate, self.loop.time())

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        """uvicorn's; the connection is counted against its address from here."""
        super().connection_made(transport)
        self._host = _peer(transport)
        self.limits.book.open[self._host] += 1  # admitted as HTTP already (GuardedHTTP)

    def connection_lost(self, exc: Exception | None) -> None:
        """uvicorn's; the write watch stops and the address's count goes down."""
        self._watch.resumed()
        self.limits.book.release(self._host)
        super().connection_lost(exc)

    def pause_writing(self) -> None:
        """uvicorn's; the peer stopped reading, so the write timeout starts."""
        super().pause_writing()
        self._watch.paused(self.transport)

    def resume_writing(self) -> None:
        """uvicorn's; the peer read the buffer down in time."""
        super().resume_writing()
        self._watch.resumed()

    def _abort_for_abuse(self, reason: str) -> None:
        if not self.transport.is_closing():
            self.limits.guard.offended(self._host, self.loop.time())
            self.limits.faults.report(self._host, reason, "connection cut")
        self.transport.abort()

    def _control_frame(self) -> bool:
        """Within the control-frame budget; else the connection is aborted."""
        if self._control.take(1.0, self.loop.time()):
            return True
        self._abort_for_abuse("control_frame_flood")
        return False

    def handle_ping(self) -> None:
        """uvicorn's pong, within the control-frame budget and only while the peer reads."""
        if not self._control_frame():
            self.conn.data_to_send()
            return
        if self.transport.get_write_buffer_size() > self.limits.settings.max_write_buffer_bytes:
            self.conn.data_to_send()  # the pong is not kept either
            self._abort_for_abuse("pongs_unread")
            return
        super().handle_ping()

    def handle_pong(self, event: Any) -> None:
        """uvicorn's, within the control-frame budget (a pong costs nothing to send)."""
        if self._control_frame():
            super().handle_pong(event)

    def handle_events(self) -> None:
        """uvicorn's, but frames parsed after an abort are dropped, not given to the app."""
        if not self.transport.is_closing():
            super().handle_events()

    def send_receive_event_to_app(self) -> None:
        """uvicorn's, but text that is not UTF-8 is a fault of the client's, not a traceback."""
        if self.curr_msg_data_type != "text" or self.close_sent:
            super().send_receive_event_to_app()
            return
        data = self.frames[0] if len(self.frames) == 1 else b"".join(self.frames)
        self.frames = []
        try:
            text = data.decode()
        except UnicodeDecodeError as e:
            self.conn.send_close(1007, f"invalid UTF-8 at byte {e.start}")
            self.handle_parser_exception()
            return
        self.queue.put_nowait({"type": "websocket.receive", "text": text})
        if not self.read_paused:
            self.read_paused = True
            self.transport.pause_reading()

    async def send(self, message: Any) -> None:
        """uvicorn's; the app's close for abuse (4008) starts the address's back-off."""
        if message["type"] == "websocket.close" and message.get("code") in ABUSE_CLOSES:
            self.limits.guard.offended(self._host, self.loop.time())
        await super().send(message)

    def data_received(self, data: bytes) -> None:
        """uvicorn's, parsed in pieces: a flood of small frames is cut (the control-frame
        budget) after one piece, not after the whole read (hundreds of frames); on a
        failed connection what the peer still sends is read and discarded."""
        if self._failing:
            self.conn.receive_data(data)  # discarded until the peer closes
            self.conn.data_to_send()
            return
        for i in range(0, len(data), PARSE_PIECE_BYTES):
            if self.transport.is_closing():
                return
            if self._failing:  # the piece before failed the connection (1009, 1007)
                self.data_received(data[i:])
                return
            super().data_received(data[i : i + PARSE_PIECE_BYTES])

    def handle_parser_exception(self) -> None:
        """uvicorn's drops the connection with the peer's data unread (a reset that lost
        the close frame); here the close frame is written, then the connection is read
        (and discarded) until the peer closes or ``FAILED_CLOSE_WAIT_S`` passes, so the
        peer gets the frame (1009, 1007) and no reset. The fault is counted."""
        if self._failing:
            return
        self._failing = True
        self.limits.guard.offended(self._host, self.loop.time())
        close = self.conn.close_sent
        code = close.code if close is not None else 1002
        reason = close.reason if close is not None else ""
        self.limits.faults.report(
            self._host, FAULT_OF_CLOSE.get(code, f"close_{code}"), reason[:100]
        )
        self.queue.put_nowait({"type": "websocket.disconnect", "code": code, "reason": reason})
        self.transport.write(b"".join(self.conn.data_to_send()))
        self.close_sent = True
        if self.read_paused:
            self.read_paused = False
            self.transport.resume_reading()
        if self.transport.can_write_eof():
            self.transport.write_eof()
        # uvicorn closes the transport when the app returns, unless a close timer runs
        if self.close_timer is not None:
            self.close_timer.cancel()
        self.close_timer = self.loop.call_later(FAILED_CLOSE_WAIT_S, self.transport.abort)


class GuardedHTTP(H11Protocol):
    """uvicorn's h11 protocol with the connections per address, the header and body
    timeouts, the write timeout, the small send buffer, the 429 to a websocket over the
    address's budget and the client's warnings counted as faults (the module's docstring).

    Use the subclass ``protocols`` binds to a server's ``Limits``.
    """

    limits: ClassVar[Limits]

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        """uvicorn's, plus the timers, and its logger's warnings counted as faults."""
        super().__init__(*args, **kwargs)
        self._watch = _WriteWatch(self.loop, self.limits.settings.write_timeout_s)
        self._headers_timer: asyncio.TimerHandle | None = None
        self._body_timer: asyncio.TimerHandle | None = None
        self._timed_cycle: object = None
        self._host: str | None = None
        self._discarding = False  # a 408 sent or a 429 held: what the peer still sends is dropped
        self._refusal: asyncio.TimerHandle | None = None  # a held 429 (a websocket refused)
        self._refusal_answer = b""
        self.logger = _ClientWarnings(  # type: ignore[assignment]
            self.logger,
            lambda msg: self.limits.faults.report(self._host or "?", "invalid_http", msg),
        )

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        """uvicorn's, for an address under its connection limit (else aborted at once),
        with the small send buffer and the headers' timer started."""
        host = _peer(transport)
        if not self.limits.book.admit(host):
            transport.abort()
            return
        self._host = host
        sock = transport.get_extra_info("socket")
        if self.limits.settings.socket_send_buffer_bytes > 0 and sock is not None:
            with contextlib.suppress(OSError):
                sock.setsockopt(
                    socket.SOL_SOCKET,
                    socket.SO_SNDBUF,
                    self.limits.settings.socket_send_buffer_bytes,
                )
        super().connection_made(transport)
        self._arm_headers_timer()

    def connection_lost(self, exc: Exception | None) -> None:
        """uvicorn's; the timers stop and the address's count goes down."""
        if self._refusal is not None:  # the peer left before its 429
            self._refusal.cancel()
            self._refusal = None
        if self._host is None:
            return  # refused in connection_made
        self._disarm()
        self._watch.resumed()
        self.limits.book.release(self._host)
        self._host = None
        super().connection_lost(exc)

    def _arm_headers_timer(self) -> None:
        self._disarm()
        self._timed_cycle = self.cycle
        self._headers_timer = self.loop.call_later(
            self.limits.settings.header_timeout_s, self.transport.abort
        )

    def _disarm(self) -> None:
        if self._headers_timer is not None:
            self._headers_timer.cancel()
            self._headers_timer = None
        self._disarm_body()

    def _disarm_body(self) -> None:
        if self._body_timer is not None:
            self._body_timer.cancel()
            self._body_timer = None

    def data_received(self, data: bytes) -> None:
        """uvicorn's; the headers' timer stops when a request's headers are in, and the
        body's timer runs while its body comes; dropped after a 408."""
        if self._discarding:
            return
        super().data_received(data)
        if self._headers_timer is not None and self.cycle is not self._timed_cycle:
            self._disarm()  # a new request's headers are in
            if self.cycle is not None and self.cycle.more_body:
                self._body_timer = self.loop.call_later(
                    self.limits.settings.body_timeout_s, self._body_timed_out
                )
        elif self._body_timer is not None and (self.cycle is None or not self.cycle.more_body):
            self._disarm_body()  # the body is in

    def _body_timed_out(self) -> None:
        """408 for a body that trickles; the app's read ends as a disconnect."""
        self._body_timer = None
        cycle = self.cycle
        if cycle is None or not cycle.more_body or self.transport.is_closing():
            return
        if not cycle.response_started:
            self.transport.write(REQUEST_TIMEOUT)
        cycle.disconnected = True
        cycle.message_event.set()
        self._discarding = True
        if self.transport.can_write_eof():
            self.transport.write_eof()
        self.loop.call_later(FAILED_CLOSE_WAIT_S, self.transport.abort)

    def on_response_complete(self) -> None:
        """uvicorn's; the next request's headers are timed from here (keep-alive)."""
        done = self.cycle
        super().on_response_complete()
        # no timer while a pipelined request (started by the call above) runs
        if not self.transport.is_closing() and self.cycle is done:
            self._arm_headers_timer()

    def handle_websocket_upgrade(self, event: Any) -> None:
        """uvicorn's, but a websocket over its address's budget or in its back-off is
        answered 429 here, before the websocket protocol and the app run."""
        self._disarm()
        wait = self.limits.guard.admit(self._host or "?", self.loop.time())
        if wait > 0:  # answered here: the websocket protocol and the app never run
            self.limits.faults.report(self._host or "?", "websocket_refused", "429", logging.INFO)
            # held for the wait (at most REFUSAL_DELAY_MAX_S), then answered: a client
            # that comes straight back after each 429 makes one a second, not dozens
            self._discarding = True  # what the peer sends meanwhile is dropped unread
            self._refusal_answer = _too_many(wait)
            self._refusal = self.loop.call_later(
                min(wait, REFUSAL_DELAY_MAX_S), self._refuse, self._refusal_answer
            )
            return
        if self._host is not None:
            self.limits.book.release(self._host)  # the websocket protocol counts it from now on
            self._host = None
        super().handle_websocket_upgrade(event)

    def _refuse(self, answer: bytes) -> None:
        """The held 429: one write (each is a send(2), most of what a refusal costs on
        loopback), then the connection is closed."""
        if self._refusal is not None:
            self._refusal.cancel()
            self._refusal = None
        if not self.transport.is_closing():
            self.transport.write(answer)
            self.transport.close()

    def shutdown(self) -> None:
        """uvicorn's, but a held 429 is answered now: uvicorn closes a connection through
        h11, which raises for one that is owed a response (and the server's shutdown
        stopped there)."""
        if self._refusal is not None:
            self._refuse(self._refusal_answer)
            return
        super().shutdown()

    def pause_writing(self) -> None:
        """uvicorn's; the peer stopped reading, so the write timeout starts."""
        super().pause_writing()
        self._watch.paused(self.transport)

    def resume_writing(self) -> None:
        """uvicorn's; the peer read the buffer down in time."""
        super().resume_writing()
        self._watch.resumed()


def protocols(
    settings: ServerSettings, faults: ClientFaults | None = None
) -> tuple[type[GuardedHTTP], type[GuardedWebSocket]]:
    """The HTTP and websocket protocol classes to give ``uvicorn.Config(http=, ws=)``.

    uvicorn makes a protocol object per connection from the class alone, so the
    limits the connections share are bound to a subclass of each (one pair a server).
    ``faults``: where the clients' faults are counted and logged (the app's
    ``state.faults``, read by ``/api/stats``); a fresh one if not given.
    """
    limits = Limits.of(settings, faults)
    http = type("GuardedHTTP", (GuardedHTTP,), {"limits": limits})
    ws = type("GuardedWebSocket", (GuardedWebSocket,), {"limits": limits})
    return cast(type[GuardedHTTP], http), cast(type[GuardedWebSocket], ws)
