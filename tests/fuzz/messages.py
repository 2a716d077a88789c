"""Client messages for the fuzzers: drawn from the protocol's JSON Schema, then mutated.

``valid_message()`` draws any message that ``docs/schema/client_message.json``
allows, with hypothesis's own strategies (a converter for the subset of JSON
Schema that pydantic writes: objects, ``$ref``, ``oneOf``/``anyOf``, ``const``,
``enum``, bounded numbers and strings). ``probe()`` turns one into the bytes a
hostile client sends: the message as it is, or mutated (a wrong type, a huge or
non-finite number, a long or odd string, a key added or dropped, deep nesting,
bytes that are not JSON or not UTF-8), in a text or a binary frame, whole or in
fragments.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from hypothesis import strategies as st

SCHEMA = Path(__file__).resolve().parents[2] / "docs" / "schema" / "client_message.json"

JSON_SCALARS = (
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**64)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=20)
)
JSON_VALUES = st.recursive(
    JSON_SCALARS,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)


@cache
def client_schema() -> dict[str, Any]:
    schema: dict[str, Any] = json.loads(SCHEMA.read_text())
    return schema


def _resolve(node: dict[str, Any], root: dict[str, Any]) -> dict[str, Any]:
    while "$ref" in node:
        ref = node["$ref"]
        assert ref.startswith("#/$defs/"), ref
        node = root["$defs"][ref.removeprefix("#/$defs/")]
    return node


def from_schema(node: dict[str, Any], root: dict[str, Any]) -> st.SearchStrategy[Any]:
    """The values ``node`` allows (the subset of JSON Schema that pydantic generates)."""
    node = _resolve(node, root)
    if "const" in node:
        return st.just(node["const"])
    if "enum" in node:
        return st.sampled_from(node["enum"])
    for key in ("oneOf", "anyOf"):
        if key in node:
            return st.one_of([from_schema(n, root) for n in node[key]])
    kind = node.get("type")
    if isinstance(kind, list):
        return st.one_of([from_schema({**node, "type": k}, root) for k in kind])
    if kind == "object":
        return _object(node, root)
    if kind == "string":
        return st.text(min_size=node.get("minLength", 0), max_size=node.get("maxLength", 40))
    if kind == "integer":
        return st.integers(node.get("minimum"), node.get("maximum"))
    if kind == "number":
        lo, hi = node.get("minimum"), node.get("maximum")
        return st.floats(lo, hi, allow_nan=False, allow_infinity=False) | st.integers(
            None if lo is None else int(lo), None if hi is None else int(hi)
        )
    if kind == "boolean":
        return st.booleans()
    if kind == "null":
        return st.none()
    assert kind is None, node
    return JSON_VALUES


def _object(node: dict[str, Any], root: dict[str, Any]) -> st.SearchStrategy[dict[str, Any]]:
    props = {name: from_schema(sub, root) for name, sub in node.get("properties", {}).items()}
    required = set(node.get("required", ()))
    extras = st.dictionaries(st.text(max_size=8), JSON_VALUES, max_size=5)
    open_ = node.get("additionalProperties") is True

    @st.composite
    def build(draw: st.DrawFn) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for name, sub in props.items():
            if name in required or draw(st.booleans()):
                out[name] = draw(sub)
        if open_:
            out.update({k: v for k, v in draw(extras).items() if k not in props})
        return out

    return build()


@cache
def valid_message() -> st.SearchStrategy[dict[str, Any]]:
    root = client_schema()
    return from_schema(root, root)


# --- mutation -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Raw:
    """JSON text put into a message as it is (NaN, 1e400, a thousand brackets)."""

    text: str


def dump(value: Any, ascii_only: bool = True) -> str:
    if isinstance(value, Raw):
        return value.text
    if isinstance(value, dict):
        items = (
            f"{json.dumps(k, ensure_ascii=ascii_only)}:{dump(v, ascii_only)}"
            for k, v in value.items()
        )
        return "{" + ",".join(items) + "}"
    if isinstance(value, list):
        return "[" + ",".join(dump(v, ascii_only) for v in value) + "]"
    return json.dumps(value, ensure_ascii=ascii_only)


NUMBERS = (
    "1e400",
    "-1e400",
    "NaN",
    "Infinity",
    "-Infinity",
    "1" + "0" * 400,
    "-0",
    "1e-400",
    "9007199254740993",
    "18446744073709551616",
    "-9223372036854775809",
    "0.5",
    "-1",
    "1.0e1",
    "01",
    "1.",
    ".5",
    "+1",
    "0x10",
)
ODD_TEXT = (
    '"\\ud800"',  # a lone surrogate, escaped: JSON's grammar, not Unicode
    '"\\udfff\\ud800"',
    '"\\u0000"',
    '"\ufeffstriker"',
    '"\u202eroletcepser"',
    '"\uffff\ufffe"',
    '"\U0001f600\u0301\u200d"',
    '"a\x01b"',  # a raw control character: not JSON
    '"\\x41"',  # an escape JSON does not have
    '"unterminated',
)
OTHER_TYPES: tuple[Any, ...] = (None, True, False, 0, -1, 1.5, "", "x", [], {}, [1, "a"], {"a": 1})


def _paths(value: Any, at: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [at]
    if isinstance(value, dict):
        for k, v in value.items():
            out += _paths(v, (*at, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            out += _paths(v, (*at, i))
    return out


def _replace(value: Any, path: tuple[Any, ...], new: Any) -> Any:
    if not path:
        return new
    head, rest = path[0], path[1:]
    if isinstance(value, dict):
        return {**value, head: _replace(value[head], rest, new)}
    out = list(value)
    out[head] = _replace(out[head], rest, new)
    return out


@st.composite
def mutated(draw: st.DrawFn, message: dict[str, Any]) -> str:
    """``message`` as JSON text with one mutation (the result may still be valid)."""
    paths = _paths(message)
    at = draw(st.sampled_from(paths))
    how = draw(
        st.sampled_from(
            ["type", "number", "string", "odd", "key", "drop", "kind", "nest", "whole", "text"]
        )
    )
    value: Any = message
    if how == "type":
        value = _replace(message, at, draw(st.sampled_from(OTHER_TYPES) | JSON_VALUES))
    elif how == "number":
        value = _replace(message, at, Raw(draw(st.sampled_from(NUMBERS))))
    elif how == "string":
        n = draw(st.sampled_from([101, 201, 3000, 70_000]))
        value = _replace(message, at, draw(st.sampled_from(["a", "é", "\U0001f600", ","])) * n)
    elif how == "odd":
        value = _replace(message, at, Raw(draw(st.sampled_from(ODD_TEXT))))
    elif how == "key":
        where = at if at and isinstance(_get(message, at), dict) else ()
        key = draw(
            st.sampled_from(["extra", "type", "", "__proto__", "data"]) | st.text(max_size=5)
        )
        value = _replace(message, where, {**_get(message, where), key: draw(JSON_VALUES)})
    elif how == "drop" and isinstance(message, dict) and message:
        key = draw(st.sampled_from(sorted(message)))
        value = {k: v for k, v in message.items() if k != key}
    elif how == "kind":
        value = {**message, "type": draw(st.sampled_from(OTHER_TYPES) | st.text(max_size=12))}
    elif how == "nest":
        depth = draw(st.sampled_from([40, 200, 2_000, 10_000]))
        opener, closer = draw(st.sampled_from([("[", "]"), ('{"a":', "}")]))
        inner = dump(_get(message, at))
        value = _replace(message, at, Raw(opener * depth + inner + closer * depth))
    elif how == "whole":
        value = draw(st.sampled_from(OTHER_TYPES) | JSON_VALUES)
    text = dump(value, ascii_only=draw(st.booleans()))
    if how == "text":
        text = draw(_broken(text))
    return text


def _get(value: Any, path: tuple[Any, ...]) -> Any:
    for p in path:
        value = value[p]
    return value


@st.composite
def _broken(draw: st.DrawFn, text: str) -> str:
    """``text`` cut, padded or spliced (still a str; the bytes' own faults come in ``probe``)."""
    cut = draw(st.integers(0, len(text)))
    return draw(
        st.sampled_from(
            [
                text[:cut],
                text + text,
                text[:cut] + "}" + text[cut:],
                " " * 3000 + text,
                text + "\n" * 70_000,
                "\ufeff" + text,
                text.replace('"', "'"),
                text[:cut] + "\x00" + text[cut:],
            ]
        )
    )


BAD_BYTES = (b"\xff", b"\xc0\x80", b"\xed\xa0\x80", b"\xf4\x90\x80\x80", b"\x80", b"\xe2\x82")


@dataclass(frozen=True)
class Probe:
    """What one fuzzed client message is on the wire."""

    payload: bytes
    binary: bool  # a binary frame (UTF-8 JSON is accepted there too), else a text frame
    pieces: int  # frames the message is sent in (1: unfragmented)

    def describe(self) -> str:
        kind = "binary" if self.binary else "text"
        head = self.payload[:300]
        return f"{kind} frame in {self.pieces} piece(s), {len(self.payload)} bytes: {head!r}"


@st.composite
def probe(draw: st.DrawFn, valid_share: float = 0.3) -> Probe:
    """One message as a client sends it: valid from the schema, or mutated; then framed."""
    message = draw(valid_message())
    if draw(st.floats(0, 1)) < valid_share:
        text = dump(message, ascii_only=draw(st.booleans()))
    else:
        text = draw(mutated(message))
    payload = text.encode("utf-8", "surrogatepass")
    if draw(st.integers(0, 19)) == 7:  # bytes that are not UTF-8
        cut = draw(st.integers(0, len(payload)))
        payload = payload[:cut] + draw(st.sampled_from(BAD_BYTES)) + payload[cut:]
    binary = draw(st.integers(0, 4)) == 0
    pieces = draw(st.sampled_from([1, 1, 1, 2, 3, 7]))
    return Probe(payload, binary, pieces)
