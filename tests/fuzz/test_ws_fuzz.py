"""The websocket protocol fuzzed against ``arena serve``: every answer documented, no traceback.

Messages are drawn from docs/schema/client_message.json and mutated
(tests/fuzz/messages.py): wrong types, huge and non-finite numbers, long and odd
strings, keys added and dropped, deep nesting, bytes that are not JSON or not
UTF-8, in text or binary frames, whole or in fragments. Each is judged by
tests/fuzz/oracle.py (Python's json and the JSON Schema, not the server's parser)
as the first message of a connection, a spectator's and a player's. The server
runs with its per-connection budgets widened (serve_process.WIDE_LIMITS), so each
message is answered for what it is; its log must hold no traceback.
"""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import pytest
from hypothesis import HealthCheck, given, settings

from tests.fuzz import oracle
from tests.fuzz.messages import Probe, probe
from tests.fuzz.serve_process import ServeProcess
from tests.fuzz.sessions import UNDOCUMENTED, Player, Spectator, first
from tests.fuzz.wire import OP_TEXT, WireClient, fragments, frame

FUZZ = settings(
    derandomize=True,  # the same messages on every run
    database=None,
    deadline=None,
    suppress_health_check=list(HealthCheck),
)


@pytest.fixture(scope="module")
def waiting(server: ServeProcess) -> str:
    """A match waiting for its human striker: no frames, so a spectator hears only answers."""
    r = httpx.post(f"{server.url}/api/matches", json={"striker": {"kind": "human"}}, timeout=10)
    assert r.status_code == 201, r.text
    match_id: str = r.json()["id"]
    return match_id


@pytest.fixture(autouse=True)
def clean_log(server: ServeProcess) -> Iterator[None]:
    start = server.log_size()
    yield
    assert server.failures_since(start) == []
    assert httpx.get(f"{server.url}/api/health", timeout=10).status_code == 200


def test_first_messages(server: ServeProcess, waiting: str) -> None:
    @settings(FUZZ, max_examples=100)
    @given(probe())
    def run(p: Probe) -> None:
        first(server.port, waiting, p)

    run()


def test_a_spectators_messages(server: ServeProcess, waiting: str) -> None:
    spectator = Spectator(server.port, waiting)

    @settings(FUZZ, max_examples=300)
    @given(probe())
    def run(p: Probe) -> None:
        spectator.send(p)

    try:
        run()
    finally:
        spectator.close()


def test_a_players_messages(server: ServeProcess) -> None:
    player = Player(server.url, server.port)

    @settings(FUZZ, max_examples=150)
    @given(probe(valid_share=0.5))
    def run(p: Probe) -> None:
        player.send(p)

    try:
        run()
    finally:
        player.close()


# --- the defects the issue found, each as documented ------------------------------------------

NESTED_OBJECTS = b'{"type":"annotation","tick":0,"data":' + b'{"a":' * 10_000 + b"1" + b"}" * 10_001
NESTED_ARRAYS = b'{"type":"annotation","tick":0,"data":{"a":' + b"[" * 5_000 + b"]" * 5_000 + b"}}"


@pytest.mark.parametrize("payload", [NESTED_OBJECTS, NESTED_ARRAYS], ids=["objects", "arrays"])
def test_deep_nesting_is_refused_cleanly(
    server: ServeProcess, waiting: str, payload: bytes
) -> None:
    """50 KB of nesting: an ``invalid`` or ``too_large`` error, the connection kept (was 1011)."""
    spectator = Spectator(server.port, waiting)
    try:
        for _ in range(20):
            spectator.send(Probe(payload, binary=False, pieces=1))
        assert spectator.connections == 1
    finally:
        spectator.close()


def test_text_that_is_not_utf8_is_closed_1007_without_a_traceback(
    server: ServeProcess, waiting: str
) -> None:
    for payload in (b'{"type":"ping","id":1,"x":"\xff"}', b"\xc0\x80", b'"\xed\xa0\x80"'):
        for pieces in (1, 3):
            spectator = Spectator(server.port, waiting)
            try:
                spectator.send(Probe(payload, binary=False, pieces=pieces))
            finally:
                spectator.close()


def test_a_message_over_the_transport_limit_gets_1009_every_time(
    server: ServeProcess, waiting: str
) -> None:
    """1.2 MiB in 20 fragments, five times: a close frame 1009 each time (was 1006 from the 3rd)."""
    big = b'{"type":"annotation","tick":0,"data":{"x":"' + b"a" * (1200 * 1024) + b'"}}'
    for _ in range(5):
        c = WireClient(server.port, f"/ws/matches/{waiting}", timeout=10)
        c.send_json({"type": "join", "role": "spectator"})
        assert c.recv()["type"] == "welcome"
        c.send_raw(fragments(OP_TEXT, big, 20))
        answer = c.drain(10.0)
        c.close()
        assert answer.close == 1009, answer


def test_the_tables_the_fuzzers_read() -> None:
    """The oracle's documented codes are docs/protocol.md's; a known gap is still a gap."""
    errors = oracle.documented_errors()
    assert {"bad_json", "invalid", "too_large", "rate_limited", "too_many_errors"} <= errors
    assert {1000, 1007, 1009, 1011, 4000, 4001, 4008, 4029} <= oracle.documented_closes()
    for code in UNDOCUMENTED:
        assert code not in errors, f"{code} is documented now: remove it from UNDOCUMENTED"
    assert frame(OP_TEXT, b"x")[0] == 0x81
