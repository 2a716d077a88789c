"""The fuzzers' judge can fail: answers the docs do not allow are caught (no server needed)."""

from __future__ import annotations

import json

import pytest
from hypothesis import HealthCheck, given, settings
from jsonschema import Draft202012Validator

from arena_core.protocol import ErrorCode, ErrorMsg, Pong
from tests.fuzz import oracle
from tests.fuzz.messages import Probe, probe
from tests.fuzz.sessions import Misfit, Seen, _server_schema, _server_validators, check, kind_of


def _probe(payload: bytes, binary: bool = False) -> Probe:
    return Probe(payload, binary=binary, pieces=1)


PING = _probe(b'{"type":"ping","id":1}')
NAN = _probe(b'{"type":"ping","id":1,"client_time":NaN}')


def _error(code: str) -> Seen:
    return Seen(messages=[{"type": "error", "code": code, "message": "", "ref": None}])


@pytest.mark.parametrize(
    ("payload", "kind"),
    [
        (b'{"type":"ping","id":1}', oracle.VALID),
        (b'{"type":"ping","id":1,"client_time":NaN}', oracle.INVALID),  # NaN is not JSON
        (b'{"type":"ping","id":1e400}', oracle.INVALID),
        (b'{"type":"ping","id":1.0e1}', oracle.INVALID),  # an integer is written as one
        (b'{"type":"ping","id":1e-400}', oracle.INVALID),
        (b'{"type":"ping","id":2,"client_time":2}', oracle.VALID),  # a number may be
        (b'{"type":"ping","id":1,"x":2}', oracle.INVALID),  # an extra key
        (b'{"type":"join","role":"\\ud800"}', oracle.INVALID),  # a lone surrogate
        (b'{"type":"annotation","tick":0,"data":' + b"[" * 40 + b"]" * 40 + b"}", oracle.INVALID),
        (b'{"type":"annotation","tick":0,"data":{"a":[[1]]}}', oracle.VALID),
        (b" " * 3000 + b'{"type":"leave"}', oracle.TOO_LARGE),
        (b'{"type":"ping","id":1,"x":"\xff"}', oracle.NOT_UTF8),
        (b"x" * (65 * 1024), oracle.TOO_LARGE),
        # a number beyond a double, written as an integer: infinite for the server
        (b'{"type":"ping","id":1,"client_time":1' + b"0" * 400 + b"}", oracle.INVALID),
        (b'{"type":"ping","id":1,"client_time":1' + b"0" * 300 + b"}", oracle.VALID),
        (b'{"type":"annotation","tick":0,"data":{"a":1' + b"0" * 400 + b"}}", oracle.VALID),
        # ... and in an integer field, its bounds apply (seq is at most 2**53)
        (b'{"type":"input","seq":1' + b"0" * 400 + b',"tick":0,"action":{}}', oracle.INVALID),
        (b'{"type":"input","seq":1,"tick":1' + b"0" * 400 + b',"action":{}}', oracle.VALID),
    ],
)
def test_verdicts(payload: bytes, kind: str) -> None:
    assert oracle.verdict(payload) == kind


def test_documented_answers_pass() -> None:
    check(PING, kind_of(PING), Seen(messages=[{"type": "pong"}]), "t")
    check(PING, kind_of(PING), _error("wrong_role"), "t")
    check(NAN, kind_of(NAN), _error("out_of_range"), "t")
    check(NAN, kind_of(NAN), _error("rate_limited"), "t")
    bad = _probe(b"\xff", binary=False)
    check(bad, kind_of(bad), Seen(close=1007), "t")
    check(_probe(b"\xff", binary=True), oracle.INVALID, _error("bad_json"), "t")


@pytest.mark.parametrize(
    ("probe", "seen"),
    [
        (PING, _error("bad_json")),  # a valid message refused as unparsable
        (NAN, Seen()),  # an invalid one taken silently
        (NAN, _error("wrong_role")),  # ... or answered as if valid
        (PING, _error("no_such_code")),  # an undocumented code
        (PING, Seen(close=1011)),  # a server error
        (PING, Seen(close=1006)),  # a cut
        (PING, Seen(close=4999)),  # an undocumented close
        (_probe(b"\xff"), Seen(close=4000)),  # not UTF-8 in a text frame: 1007 only
        (PING, Seen(close=1007)),
        (PING, Seen(messages=_error("wrong_role").messages + _error("bad_seq").messages)),
    ],
)
def test_undocumented_answers_are_caught(probe: Probe, seen: Seen) -> None:
    with pytest.raises(Misfit):
        check(probe, kind_of(probe), seen, "t")


@settings(
    max_examples=300, deadline=None, database=None, derandomize=True,
    suppress_health_check=list(HealthCheck),
)  # fmt: skip
@given(probe())
def test_the_validator_of_each_type_answers_as_the_whole_client_schema(p: Probe) -> None:
    """``type_validators`` (the fuzz runs' speed) against the schema's own ``oneOf``."""
    try:
        obj = json.loads(p.payload)
    except (ValueError, RecursionError):  # not JSON, or nested past Python's decoder
        return
    assert oracle.schema_valid(obj, oracle._validators()) == oracle._validator().is_valid(obj)


@pytest.mark.parametrize(
    "message",
    [
        Pong(id=1, client_time=None, server_time=1.5, tick=3).model_dump(mode="json"),
        {**Pong(id=1, client_time=None, server_time=1.5, tick=3).model_dump(mode="json"), "x": 1},
        {
            **Pong(id=1, client_time=None, server_time=1.5, tick=3).model_dump(mode="json"),
            "id": "1",
        },
        ErrorMsg(code=ErrorCode.INVALID, message="m").model_dump(mode="json"),
        {**ErrorMsg(code=ErrorCode.INVALID, message="m").model_dump(mode="json"), "code": "nope"},
        {**ErrorMsg(code=ErrorCode.INVALID, message="m").model_dump(mode="json"), "type": "pong"},
        {"type": "no_such_type"},
        {"type": 5},
        ["pong"],
    ],
)
def test_the_validator_of_each_type_answers_as_the_whole_server_schema(message: object) -> None:
    whole = Draft202012Validator(_server_schema()).is_valid(message)
    assert oracle.schema_valid(message, _server_validators()) == whole
    assert whole == (message in VALID_SERVER_MESSAGES)


VALID_SERVER_MESSAGES = [
    Pong(id=1, client_time=None, server_time=1.5, tick=3).model_dump(mode="json"),
    ErrorMsg(code=ErrorCode.INVALID, message="m").model_dump(mode="json"),
]
