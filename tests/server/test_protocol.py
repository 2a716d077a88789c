"""The message parser: a valid message or a protocol error, never an exception."""

from __future__ import annotations

import json

from hypothesis import given, settings
from hypothesis import strategies as st

from arena_core.protocol import (
    MAX_MESSAGE_BYTES,
    SERVER_ADAPTER,
    ClientAnnotation,
    ErrorCode,
    ErrorMsg,
    EventMsg,
    Input,
    Join,
    Ping,
    encode,
    parse_client_message,
)

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=20,
)
message_like = st.fixed_dictionaries(
    {"type": st.sampled_from(["join", "input", "annotation", "ping", "nope"])},
    optional={
        "seq": json_values,
        "tick": json_values,
        "role": st.sampled_from(["striker", "keeper", "spectator", "x"]) | json_values,
        "token": json_values,
        "id": json_values,
        "data": json_values,
        "action": st.fixed_dictionaries(
            {},
            optional={
                "dx": st.floats() | json_values,
                "dy": st.floats(),
                "dtheta": st.floats(),
                "kick": json_values,
                "dive": st.integers(-3, 3) | json_values,
            },
        ),
    },
)
VALID = (Join, Input, ClientAnnotation, Ping)


def _check(result: object) -> None:
    assert isinstance(result, (*VALID, ErrorMsg))
    if isinstance(result, ErrorMsg):
        assert result.code in ErrorCode
    if isinstance(result, Input):
        a = result.action
        assert all(-1.0 <= v <= 1.0 for v in (a.dx, a.dy, a.dtheta)) and a.dive in (-1, 0, 1)


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=300))
def test_any_bytes(data: bytes) -> None:
    _check(parse_client_message(data))


@settings(max_examples=400, deadline=None)
@given(st.text(max_size=300))
def test_any_text(text: str) -> None:
    _check(parse_client_message(text))


@settings(max_examples=600, deadline=None)
@given(message_like)
def test_message_shaped_objects(obj: dict[str, object]) -> None:
    _check(parse_client_message(json.dumps(obj)))


def test_codes_worked_by_hand() -> None:
    def code(text: str) -> str:
        r = parse_client_message(text)
        assert isinstance(r, ErrorMsg)
        return r.code.value

    assert code("") == "bad_json"
    assert code("nul") == "bad_json"
    assert code('"join"') == "invalid"
    assert code('{"type": "join"}') == "invalid"  # no role
    assert code('{"type": "join", "role": "referee"}') == "invalid"
    assert code('{"type": "ping", "id": true}') == "invalid"  # strict: a bool is no number
    assert code('{"type": "input", "seq": 1, "tick": 0, "action": {"kick": 1}}') == "invalid"
    assert code('{"type": "input", "seq": 1, "tick": 0, "action": {"dive": true}}') == "invalid"
    assert code('{"type": "input", "seq": 1, "tick": 0, "action": {"dive": 2}}') == "out_of_range"
    assert code('{"type": "input", "seq": 1, "tick": -1, "action": {}}') == "out_of_range"
    assert code('{"type": "annotation", "tick": 0, "data": [1]}') == "invalid"
    padded = json.dumps({"type": "ping", "id": 1, "client_time": 0.0}) + " " * MAX_MESSAGE_BYTES
    assert code(padded) == "too_large"
    ok = parse_client_message('{"type": "input", "seq": 3, "tick": 9, "action": {"dx": 1}}')
    assert isinstance(ok, Input) and ok.action.dx == 1.0 and ok.action.kick is False


def test_server_messages_round_trip() -> None:
    e = EventMsg(kind="outcome", trial=2, tick=281, t=5.62, detail={"outcome": "goal"})
    back = SERVER_ADAPTER.validate_json(encode(e))
    assert back == e
    # floats survive the wire bit for bit (the lockstep equality relies on it)
    x = 0.1 + 0.2
    msg = EventMsg(kind="kick", trial=0, tick=1, t=x, detail={"contact_t": x / 3})
    again = SERVER_ADAPTER.validate_json(encode(msg))
    assert isinstance(again, EventMsg) and again.t == x and again.detail["contact_t"] == x / 3
