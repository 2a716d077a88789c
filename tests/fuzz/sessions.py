"""Fuzzing sessions on one ``arena serve``: a probe sent, the server's whole answer judged.

Three places a message can arrive, each with what the docs promise there:

- ``first``: the first message of a new websocket (a join, or the close 4000 for
  anything else; ``bad_token`` for a player's join without the seat's token);
- ``Spectator``: after a spectator's join, where every message is answered with
  exactly one message (an ``error`` or a ``pong``) or a close, so each answer is
  the probe's own;
- ``Player``: a seat's player in a lockstep match, whose inputs and annotations
  are taken silently: each probe is followed by a ping and the answer is what
  comes before its pong (frames and events checked against the server's schema).

``check`` raises ``Misfit`` for an answer docs/protocol.md does not allow: an
undocumented error code or close code, a parse-level refusal of a valid message,
a valid answer to an invalid one, no answer at all, 1011, or a cut connection.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import httpx
from jsonschema import Draft202012Validator

from tests.fuzz import oracle
from tests.fuzz.messages import SCHEMA, Probe
from tests.fuzz.wire import OP_BINARY, OP_PING, OP_TEXT, WireClient, fragments, frame

SERVER_SCHEMA = SCHEMA.with_name("server_message.json")
# Codes the server sends that docs/protocol.md does not have yet, each with its defect: a
# test fails once the docs have it (remove it here then) as for any other undocumented code.
UNDOCUMENTED: dict[str, str] = {}  # not_now was one, until 87f620b documented it
SYNC_ID_BASE = 2**53 - 1_000_000  # the players' sync pings (a fuzzed ping rarely draws one)


class Misfit(AssertionError):
    """An answer docs/protocol.md does not allow."""


@cache
def _server_schema() -> dict[str, Any]:
    schema: dict[str, Any] = json.loads(SERVER_SCHEMA.read_text())
    return schema


@cache
def _server_validators() -> dict[str, Any]:
    return oracle.type_validators(_server_schema())


def documented_error(code: str) -> bool:
    return code in oracle.documented_errors() or code in UNDOCUMENTED


def wire_bytes(p: Probe) -> bytes:
    """The probe's frames: whole, or in fragments with a ping between the first two."""
    op = OP_BINARY if p.binary else OP_TEXT
    if p.pieces == 1:
        return frame(op, p.payload)
    parts = fragments(op, p.payload, p.pieces)
    if p.pieces >= 3:  # a control frame may come between fragments (RFC 6455 5.4)
        first = len(frame(op, p.payload[: -(-len(p.payload) // p.pieces)], fin=False))
        parts = parts[:first] + frame(OP_PING, b"fuzz") + parts[first:]
    return parts


def kind_of(p: Probe) -> str:
    """The oracle's verdict for the probe as framed (bytes that are not UTF-8: see below)."""
    v = oracle.verdict(p.payload)
    if v == oracle.NOT_UTF8 and p.binary:
        return oracle.INVALID  # a binary frame's bytes are decoded by the app: bad_json
    return v


@dataclass
class Seen:
    """What came back for one probe."""

    messages: list[dict[str, Any]] = field(default_factory=list)
    close: int | None = None


def _valid_server_message(m: Any, p: Probe) -> dict[str, Any]:
    if not isinstance(m, dict):
        raise Misfit(f"not a JSON object from the server: {m!r:.300} for {p.describe()}")
    if oracle.schema_valid(m, _server_validators()):
        return m
    errors = sorted(Draft202012Validator(_server_schema()).iter_errors(m), key=str)
    why = errors[0].message if errors else "no branch of the schema holds"
    raise Misfit(f"server message against its schema: {why:.300}: {m!r:.300}")


def check(p: Probe, kind: str, seen: Seen, where: str) -> None:
    """Raises ``Misfit`` unless ``seen`` is a documented answer to ``p`` of ``kind``."""
    errors = [m for m in seen.messages if m.get("type") == "error"]
    for m in errors:
        if not documented_error(m["code"]):
            raise Misfit(f"{where}: undocumented error {m} for {p.describe()}")
    if seen.close is not None and seen.close not in oracle.documented_closes():
        raise Misfit(f"{where}: undocumented close {seen.close} for {p.describe()}")
    if seen.close in (1006, 1011):
        raise Misfit(f"{where}: close {seen.close} (a server error or a cut) for {p.describe()}")
    if kind == oracle.NOT_UTF8:  # a text frame that is not UTF-8
        if seen.close != 1007:
            raise Misfit(f"{where}: not UTF-8 got {seen} instead of 1007 for {p.describe()}")
        return
    if seen.close == 1007:
        raise Misfit(f"{where}: 1007 for UTF-8 text: {p.describe()}")
    codes = [m["code"] for m in errors if m["code"] != "too_many_errors"]
    if len(codes) > 1:
        raise Misfit(f"{where}: {len(codes)} errors for one message: {codes}, {p.describe()}")
    code = codes[0] if codes else None
    if not oracle.answer_fits(kind, code):
        raise Misfit(f"{where}: {code or 'no error'} answers a {kind} message: {p.describe()}")


# --- the three places ----------------------------------------------------------------------


def first(port: int, match_id: str, p: Probe, kind: str | None = None) -> None:
    """``p`` as the first message of a new websocket to ``match_id`` (a waiting match);
    ``kind``: ``kind_of(p)`` if the caller has it already."""
    c = WireClient(port, f"/ws/matches/{match_id}", timeout=10)
    try:
        c.send_raw(wire_bytes(p))
        seen = Seen()
        while (m := c.recv()) is not None:
            seen.messages.append(_valid_server_message(m, p))
            if m.get("type") == "welcome":
                break
        seen.close = c.closed
    finally:
        c.close()
    kind = kind_of(p) if kind is None else kind
    check(p, kind, seen, "first message")
    types = [m["type"] for m in seen.messages]
    if kind in (oracle.VALID, oracle.EITHER) and types == ["welcome"]:
        obj = json.loads(p.payload)
        assert obj["type"] == "join" and obj["role"] == "spectator", (types, p.describe())
        return
    if kind == oracle.NOT_UTF8:
        return
    # anything but a spectator's join: refused, and closed (4000, or 4001 for a player's
    # join without the seat's token)
    assert seen.close in (4000, 4001), (seen, p.describe())
    codes = {m["code"] for m in seen.messages if m["type"] == "error"}
    if kind == oracle.VALID:
        assert codes <= {"join_required", "bad_token"}, (codes, p.describe())


class Spectator:
    """A joined spectator of ``match_id``; reconnects when the server closes it."""

    def __init__(self, port: int, match_id: str) -> None:
        self.port, self.match_id = port, match_id
        self.client: WireClient | None = None
        self.connections = 0

    def _open(self) -> WireClient:
        if self.client is None or self.client.closed is not None:
            if self.client is not None:
                self.client.close()
            c = WireClient(self.port, f"/ws/matches/{self.match_id}", timeout=10)
            c.send_json({"type": "join", "role": "spectator"})
            welcome = c.recv()
            assert isinstance(welcome, dict) and welcome["type"] == "welcome", welcome
            self.client = c
            self.connections += 1
        return self.client

    def send(self, p: Probe, kind: str | None = None) -> None:
        c = self._open()
        c.send_raw(wire_bytes(p))
        seen = Seen()
        m = c.recv()  # exactly one answer, or the close
        if m is not None:
            seen.messages.append(_valid_server_message(m, p))
        seen.close = c.closed
        kind = kind_of(p) if kind is None else kind
        check(p, kind, seen, "spectator")
        if seen.close is None and not seen.messages:
            raise Misfit(f"spectator: no answer to {p.describe()}")
        if any(m["type"] == "pong" for m in seen.messages) and kind not in (
            oracle.VALID,
            oracle.EITHER,
        ):
            raise Misfit(f"spectator: a pong for a {kind} message: {p.describe()}")
        if seen.close == 1000:
            obj = json.loads(p.payload)
            assert obj["type"] == "leave", p.describe()

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None


class Player:
    """The striker of a lockstep match of its own; a new match when the seat is gone."""

    def __init__(self, url: str, port: int) -> None:
        self.url, self.port = url, port
        self._http: httpx.Client | None = None
        self.client: WireClient | None = None
        self.match_id: str | None = None
        self.token: str | None = None
        self.sync = SYNC_ID_BASE
        self.matches = 0

    @property
    def http(self) -> httpx.Client:
        """One HTTP client for the seat's claims and matches, until ``close`` (``httpx.post``
        builds a client, an SSL context included, per call: 0.3 s each at load 25, a sixth
        of a fuzz run)."""
        if self._http is None:
            self._http = httpx.Client(base_url=self.url, timeout=10)
        return self._http

    def _open(self) -> WireClient:
        """The seat's connection: resumed with its token after a drop (1007), taken back
        with a new token after a leave, or a new match's."""
        if self.client is not None and self.client.closed is None:
            return self.client
        if self.client is not None:
            self.client.close()
            self.client = None
        c = self._join(self.token) if self.token is not None else None
        if c is None and (token := self._claim()) is not None:
            c = self._join(token)
        if c is None:
            self._end_match()
            c = self._join(self._new_match())
        assert c is not None, "a new match's seat refused its token"
        self.client = c
        return c

    def _join(self, token: str) -> WireClient | None:
        c = WireClient(self.port, f"/ws/matches/{self.match_id}", timeout=10)
        c.send_json({"type": "join", "role": "striker", "token": token})
        welcome = c.recv()
        if isinstance(welcome, dict) and welcome["type"] == "welcome":
            self.token = token
            return c
        c.close()
        return None

    def _claim(self) -> str | None:
        if self.match_id is None:
            return None
        r = self.http.post(f"/api/matches/{self.match_id}/seats/striker")
        if r.status_code != 200:
            return None
        token: str = r.json()["token"]
        return token

    def _new_match(self) -> str:
        m = self.http.post(
            "/api/matches",
            json={
                "clock": "lockstep",
                "trials": 1000,
                "striker": {"kind": "human"},
                "keeper": {"kind": "agent", "agent": "hag"},
                "intermission_s": 0.0,
            },
            timeout=10,
        )
        assert m.status_code == 201, m.text
        info = m.json()
        self.match_id = info["id"]
        self.matches += 1
        token: str = info["seats"]["striker"]["token"]
        return token

    def _end_match(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None
        if self.match_id is not None:
            self.http.post(f"/api/matches/{self.match_id}/end")
            self.match_id = self.token = None

    def send(self, p: Probe, kind: str | None = None) -> None:
        c = self._open()
        self.sync += 1
        c.send_raw(wire_bytes(p))
        c.send_raw(frame(OP_TEXT, json.dumps({"type": "ping", "id": self.sync}).encode()))
        seen = Seen()
        while (m := c.recv()) is not None:
            m = _valid_server_message(m, p)
            if m["type"] == "pong" and m["id"] == self.sync:
                break
            if m["type"] in ("error", "pong"):
                seen.messages.append(m)
        seen.close = c.closed
        kind = kind_of(p) if kind is None else kind
        check(p, kind, seen, "player")
        if seen.close is not None and seen.close != 1007:
            obj = json.loads(p.payload)  # only a leave (1000) ends a seat's connection here
            assert seen.close == 1000 and obj["type"] == "leave", (seen, p.describe())

    def close(self) -> None:
        self._end_match()
        if self._http is not None:
            self._http.close()
            self._http = None
