"""What a client's input may cost: cheap refusals before validation, and budgets over time.

- ``parse``: a websocket message nested deeper than ``MAX_JSON_DEPTH`` is refused
  (``invalid``) before any decoder sees it: msgspec and pydantic decode by recursion,
  and a 50 KB frame of ``{"a":{"a":...}}`` raised ``RecursionError`` in msgspec. The
  check (``too_deep``) is C passes over the bytes: a short message's brackets counted,
  a long one's first ``HEAD_CHARS`` looked at first, ``MAX_JSON_DEPTH + 1`` opening
  brackets in a row outside strings found by a search, and only then one cumulative
  sum (numpy). The 60 KB floods are refused in tens of microseconds (they cost 1-2 ms
  before, at load 15: benchmarks/bench_admission.py); a frame made to pass every
  shortcut costs the whole scan. Then the message is decoded by msgspec (in C);
  only a message of the expected shape goes on to pydantic's full validation.
  Validation errors are what cost (about 15 ms to refuse 48 KiB of unknown keys),
  so every message but an annotation is held to ``SMALL_MESSAGE_BYTES`` (a large
  one is read for its ``type`` alone, skipping the rest unbuilt), and an
  annotation to its three fields and ``MAX_ANNOTATION_ITEMS`` keys and items.
  NaN and Infinity are not JSON: in an annotation they are refused
  (``out_of_range``), so they never reach a record.
- ``Bucket``: a token bucket, for a connection's messages and bytes a second.
- ``DecayingCount``: errors that are forgiven at a steady rate, so a client that
  had a bad moment (a network stall, then a burst of late inputs) is not closed.
- ``BodyLimit``: REST request bodies above a size are refused (413).
- ``ReconnectGuard``: new websockets per address, a budget a second, and a
  back-off for an address whose connection was cut for abuse (a flood of pings,
  too many errors), so a client that is cut cannot come straight back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import msgspec
import numpy as np
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from arena_core.protocol import (
    MAX_MESSAGE_BYTES,
    ClientAnnotation,
    ClientMsg,
    ErrorCode,
    ErrorMsg,
    parse_client_message,
)

SMALL_MESSAGE_BYTES = 2048  # join, input, ping, leave: a few hundred bytes at most
# keys and list items in an annotation (commas and colons of its text, a cheap upper
# bound); validating 5000 keys took pydantic about 3 ms, a BIS annotation has about 60
MAX_ANNOTATION_ITEMS = 1024
MAX_BODY_BYTES = 256 * 1024  # REST bodies (a study schedule included)
# arrays and objects inside one another in a message: join, input and ping have 3 at most,
# a BIS annotation 4; Python's decoders recurse, and their limit is about 1000
MAX_JSON_DEPTH = 32

_decode = msgspec.json.Decoder()


class _Head(msgspec.Struct):
    """Only ``type``: msgspec skips every other field without building it."""

    type: object = None


class _AnnotationHead(msgspec.Struct, forbid_unknown_fields=True):
    type: str
    tick: msgspec.Raw
    data: msgspec.Raw


_head = msgspec.json.Decoder(_Head)
_annotation_head = msgspec.json.Decoder(_AnnotationHead)


# Structure bytes as the scan reads them: an opening bracket 0x01 (+1 as int8), a closing
# one 0xFF (-1), a quote itself; every other byte is deleted by the same translate.
_STRUCTURE = b'[]{}"'
_NOT_STRUCTURE = bytes(b for b in range(256) if b not in _STRUCTURE)
_LEVELS = bytes.maketrans(b"[{]}", b"\x01\x01\xff\xff")
_QUOTE = 34
# more opening brackets than the bound in a row, outside strings: too deep, found in C
_RUN = b"\x01" * (MAX_JSON_DEPTH + 1)
# a long message's first characters are looked at on their own first: the floods nest
# from the first byte, and are refused without the rest being read
HEAD_CHARS = 1024


def _levels(data: str | bytes) -> bytes:
    """The brackets and quotes that matter, as ``_LEVELS`` bytes (all in C).

    Escaped backslashes and quotes are dropped (they are inside strings), every byte
    but brackets and quotes deleted, and then adjacent quotes too: a string with no
    bracket in it, the usual case, leaves none, and dropping two neighbouring quotes
    keeps whether each other byte is inside a string or not.
    """
    raw = data.encode("utf-8", "surrogatepass") if isinstance(data, str) else data
    if b"\\" in raw:
        raw = raw.replace(b"\\\\", b"").replace(b'\\"', b"")
    kept = raw.translate(_LEVELS, _NOT_STRUCTURE)
    return kept.replace(b'""', b"") if b'"' in kept else kept


def _depth(kept: bytes) -> int:
    if not kept:
        return 0
    levels = np.frombuffer(kept, np.int8)
    if b'"' in kept:  # a bracket in a string: after an odd number of quotes, inside one
        quote = levels == _QUOTE
        inside = np.cumsum(quote, dtype=np.uint8) & 1
        levels = np.where(quote | inside.view(bool), 0, levels).astype(np.int8)
    return max(0, int(np.cumsum(levels, dtype=np.int32).max()))


def json_depth(data: str | bytes) -> int:
    """How deep arrays and objects nest in JSON text, brackets in strings not counted.

    A scan of the bytes, never a decode: text that is not JSON gets a depth too (an
    unclosed bracket counts), so this bounds what a decoder would recurse into.
    """
    return _depth(_levels(data))


def _over(kept: bytes) -> bool:
    if b'"' not in kept and _RUN in kept:
        return True
    return _depth(kept) > MAX_JSON_DEPTH


def too_deep(data: str | bytes) -> bool:
    """Nested more than ``MAX_JSON_DEPTH``.

    A short message: a bracket count first, the scan only past it. A long one: its
    first ``HEAD_CHARS`` first (a prefix nests no deeper than the whole), then the
    whole. ``MAX_JSON_DEPTH + 1`` opening brackets in a row with no string about is
    too deep, found in C (the floods: ``{"a":{"a":...``); else one cumulative sum
    (numpy) says.
    """
    if len(data) <= HEAD_CHARS:
        return _opening_brackets(data) > MAX_JSON_DEPTH and _over(_levels(data))
    head = _levels(data[:HEAD_CHARS])
    if b'"' not in head and _RUN in head:
        return True
    if _opening_brackets(data) <= MAX_JSON_DEPTH:  # no deeper than its brackets: a count
        return False
    return _over(_levels(data))


def _opening_brackets(data: str | bytes) -> int:
    if isinstance(data, str):
        return data.count("[") + data.count("{")
    return data.count(b"[") + data.count(b"{")


def _size(data: str | bytes) -> int:
    return len(data.encode("utf-8", "surrogatepass")) if isinstance(data, str) else len(data)


def parse(data: str | bytes, size: int | None = None) -> ClientMsg | ErrorMsg:
    """``protocol.parse_client_message`` behind the cheap checks; never raises."""
    size = _size(data) if size is None else size
    if size > MAX_MESSAGE_BYTES:
        return ErrorMsg(
            code=ErrorCode.TOO_LARGE, message=f"message of {size} bytes > {MAX_MESSAGE_BYTES}"
        )
    if too_deep(data):
        return ErrorMsg(
            code=ErrorCode.INVALID, message=f"JSON nested more than {MAX_JSON_DEPTH} deep"
        )
    if size <= SMALL_MESSAGE_BYTES:
        return _parse_small(data)
    return _parse_large(data, size)


def _parse_large(data: str | bytes, size: int) -> ClientMsg | ErrorMsg:
    """Only an annotation may be large. Its three fields are read first (one pass that
    skips ``data`` unbuilt), which for an annotation of the right shape is the whole
    pre-check; anything else is read again for its ``type`` alone, to say what it is."""
    try:
        if _annotation_head.decode(data).type == "annotation":
            return _annotation(data)
    except msgspec.DecodeError:  # ValidationError included: not an annotation's shape
        pass
    try:
        kind = _head.decode(data).type
    except msgspec.DecodeError:
        return ErrorMsg(code=ErrorCode.BAD_JSON, message="not valid JSON (NaN is not JSON)")
    if kind != "annotation":
        return ErrorMsg(
            code=ErrorCode.TOO_LARGE,
            message=f"message of {size} bytes > {SMALL_MESSAGE_BYTES} (only an annotation may be)",
            ref=kind if isinstance(kind, str) and len(kind) < 20 else None,
        )
    refused = _too_many_items(data)
    if refused is not None:
        return refused
    try:
        _annotation_head.decode(data)
    except msgspec.ValidationError as e:
        return ErrorMsg(code=ErrorCode.INVALID, message=str(e)[:300], ref="annotation")
    except msgspec.DecodeError:
        return ErrorMsg(code=ErrorCode.BAD_JSON, message="not valid JSON (NaN is not JSON)")
    return parse_client_message(data)


def _too_many_items(data: str | bytes) -> ErrorMsg | None:
    if isinstance(data, str):
        items = data.count(",") + data.count(":")
    else:
        items = data.count(b",") + data.count(b":")
    if items > MAX_ANNOTATION_ITEMS:
        return ErrorMsg(
            code=ErrorCode.TOO_LARGE,
            message=f"an annotation of more than {MAX_ANNOTATION_ITEMS} keys and items",
            ref="annotation",
        )
    return None


def _annotation(data: str | bytes) -> ClientMsg | ErrorMsg:
    """A large annotation whose three fields were read: its items counted, then pydantic."""
    refused = _too_many_items(data)
    return refused if refused is not None else parse_client_message(data)


def _parse_small(data: str | bytes) -> ClientMsg | ErrorMsg:
    try:
        _decode.decode(data)
    except msgspec.DecodeError:
        msg = parse_client_message(data)  # small: pydantic says what is wrong, cheaply
        if isinstance(msg, ClientAnnotation):  # it parsed, so NaN or Infinity in its data
            return ErrorMsg(
                code=ErrorCode.OUT_OF_RANGE,
                message="annotation data: NaN and Infinity are not allowed",
                ref="annotation",
            )
        return msg
    return parse_client_message(data)


class Bucket:
    """A token bucket: ``rate`` a second, at most ``burst`` saved up."""

    def __init__(self, rate: float, burst: float, now: float) -> None:
        self.rate = rate
        self.burst = burst
        self.level = burst
        self.at = now

    def peek(self, now: float) -> float:
        """The level at ``now``, taking nothing."""
        return min(self.burst, self.level + (now - self.at) * self.rate)

    def take(self, amount: float, now: float) -> bool:
        self.level = self.peek(now)
        self.at = now
        if self.level < amount:
            return False
        self.level -= amount
        return True


class DecayingCount:
    """A whole count that falls by one every ``1 / decay_per_s`` seconds (never below 0)."""

    def __init__(self, decay_per_s: float, now: float) -> None:
        self.decay = decay_per_s
        self.value = 0
        self.at = now

    def add(self, now: float) -> int:
        if self.value == 0:
            self.at = now
        else:
            forgiven = int((now - self.at) * self.decay)
            if forgiven:
                self.value = max(0, self.value - forgiven)
                self.at += forgiven / self.decay
        self.value += 1
        return self.value


@dataclass(slots=True)
class _Address:
    handshakes: Bucket
    until: float = 0.0  # refused until then (a back-off)
    backoff_s: float = 0.0
    offended_at: float = -math.inf


class ReconnectGuard:
    """Who may open a websocket now: a budget per address and a back-off after abuse.

    ``admit(host, now)`` is 0 for a new websocket that may go ahead, else the
    seconds to wait (the 429's ``Retry-After``). ``offended(host, now)`` is called
    when a connection of ``host`` is cut for abuse: its next websockets are refused
    for ``backoff_s``, doubled at each offence up to ``backoff_max_s``; an address
    without an offence for twice that starts again from ``backoff_s``. Addresses in
    ``exempt`` are never limited; at most ``max_addresses`` are remembered (the
    oldest forgotten first).
    """

    def __init__(
        self,
        rate: float,
        burst: float,
        backoff_s: float,
        backoff_max_s: float,
        exempt: tuple[str, ...] = (),
        max_addresses: int = 4096,
    ) -> None:
        self.rate, self.burst = rate, burst
        self.backoff_s, self.backoff_max_s = backoff_s, backoff_max_s
        self.exempt = frozenset(exempt)
        self.max_addresses = max_addresses
        self.addresses: dict[str, _Address] = {}

    def _entry(self, host: str, now: float) -> _Address:
        e = self.addresses.get(host)
        if e is None:
            if len(self.addresses) >= self.max_addresses:
                self._forget(now)
            e = self.addresses[host] = _Address(Bucket(self.rate, self.burst, now))
        return e

    def _forget(self, now: float) -> None:
        """Drops the addresses with nothing held against them; else the oldest one."""
        forgive = 2 * self.backoff_max_s
        for host, e in list(self.addresses.items()):
            if e.handshakes.peek(now) >= self.burst and now - e.offended_at > forgive:
                del self.addresses[host]
        if len(self.addresses) >= self.max_addresses:
            del self.addresses[next(iter(self.addresses))]

    def admit(self, host: str, now: float) -> float:
        if host in self.exempt or self.rate <= 0:
            return 0.0
        e = self._entry(host, now)
        if e.until > now:
            return e.until - now
        if e.handshakes.take(1.0, now):
            return 0.0
        return (1.0 - e.handshakes.level) / self.rate

    def charge(self, host: str, tokens: float, now: float) -> None:
        """Take ``tokens`` more from ``host``'s budget, into debt down to ``-burst`` (a
        request that turned out to cost more than one: server/access.py)."""
        if host in self.exempt or self.rate <= 0 or tokens <= 0:
            return
        b = self._entry(host, now).handshakes
        b.level = max(-self.burst, b.peek(now) - tokens)
        b.at = now

    def offended(self, host: str, now: float) -> None:
        if host in self.exempt or self.backoff_s <= 0:
            return
        e = self._entry(host, now)
        if now - e.offended_at > 2 * self.backoff_max_s:
            e.backoff_s = self.backoff_s
        else:
            e.backoff_s = min(self.backoff_max_s, max(self.backoff_s, 2 * e.backoff_s))
        e.offended_at = now
        e.until = max(e.until, now + e.backoff_s)


class BodyLimit:
    """Refuses (413) an HTTP request whose body is above ``limit`` bytes, declared or sent."""

    def __init__(self, app: ASGIApp, limit: int = MAX_BODY_BYTES) -> None:
        self.app = app
        self.limit = limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        for name, value in scope["headers"]:
            if name == b"content-length" and (not value.isdigit() or int(value) > self.limit):
                await _too_large(self.limit, send)
                return
        seen = 0

        async def limited() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.limit:
                    raise _BodyTooLarge()
            return message

        try:
            await self.app(scope, limited, send)
        except _BodyTooLarge:
            await _too_large(self.limit, send)


class _BodyTooLarge(Exception):
    pass


async def _too_large(limit: int, send: Send) -> None:
    body = b'{"detail":"request body above %d bytes"}' % limit
    await send(
        {
            "type": "http.response.start",
            "status": 413,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})
