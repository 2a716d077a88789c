"""What docs/protocol.md says the server answers to a client's bytes, decided without the server.

``verdict(payload)`` reads the bytes with Python's ``json`` and the published JSON
Schema (``docs/schema/client_message.json``), not with the server's parser: a
``valid`` message must be taken (or refused only for what it means: a spectator's
input is ``wrong_role``, a second join ``already_joined``), an ``invalid`` one must
get a parse-level error (``bad_json``, ``unknown_type``, ``invalid``, ``out_of_range``
or ``too_large``), and text that is not UTF-8 the close code 1007. The documented
error codes and close codes are read from docs/protocol.md itself.
"""

from __future__ import annotations

import json
import math
import re
from functools import cache
from pathlib import Path
from typing import Any

from jsonschema import Draft202012Validator, ValidationError, validators

from tests.fuzz.messages import client_schema

DOCS = Path(__file__).resolve().parents[2] / "docs"
MAX_MESSAGE_BYTES = 64 * 1024  # docs/protocol.md section 3
SMALL_MESSAGE_BYTES = 2 * 1024  # "any message but an annotation above 2 KiB"
# admission.MAX_JSON_DEPTH is 32; nesting within a few levels of it may go either way
# (how the top level counts), far past it must be refused
DEPTH_REFUSED = 36
DEPTH_TAKEN = 30
MAX_ANNOTATION_ITEMS = 1024  # docs/server.md, "Security and limits"

PARSE_ERRORS = frozenset({"bad_json", "unknown_type", "invalid", "out_of_range", "too_large"})
VALID, INVALID, TOO_LARGE, NOT_UTF8, EITHER = "valid", "invalid", "too_large", "not_utf8", "either"


@cache
def documented_errors() -> frozenset[str]:
    """The ``code`` column of docs/protocol.md's table of errors (section 3.4)."""
    text = (DOCS / "protocol.md").read_text()
    section = text[text.index("### 3.4") : text.index("### 3.5")]
    return frozenset(re.findall(r"^\| `([a-z_]+)` \|", section, re.M))


@cache
def documented_closes() -> frozenset[int]:
    """Every close code docs/protocol.md's section 3.4 names."""
    text = (DOCS / "protocol.md").read_text()
    section = text[text.index("### 3.4") : text.index("### 3.5")]
    return frozenset(int(c) for c in re.findall(r"\b(1\d{3}|4\d{3})\b", section))


# An integer is written as one: JSON Schema counts 10.0 (and 1e-400, which is 0.0) as an
# integer, the server does not (pydantic's strict mode), and docs/protocol.md does not say.
# make fuzz found it (a spectator's `"tick": 1.0e1` got `invalid`); the protocol's reading
# is taken here, and the gap is the docs'.
_STRICT_INTEGERS = Draft202012Validator.TYPE_CHECKER.redefine(
    "integer", lambda _checker, v: isinstance(v, int) and not isinstance(v, bool)
)


_TYPE = Draft202012Validator.VALIDATORS["type"]


def _type(validator: Any, types: Any, instance: Any, schema: Any) -> Any:
    """JSON Schema's ``type``, and a ``number`` the server can read as a double: an integer
    written with 400 digits is a number for JSON Schema, and for the server (a float
    field) infinite, `out_of_range` (make fuzz found it: 13 pings' `client_time` in
    100 000 messages, 2026-12-23). An ``integer`` field keeps it (and its bounds apply:
    redefining the ``number`` type instead turned ``maximum`` off for it)."""
    yield from _TYPE(validator, types, instance, schema)
    kinds = [types] if isinstance(types, str) else list(types)
    if "number" in kinds and "integer" not in kinds and type(instance) is int:
        try:
            float(instance)
        except OverflowError:
            yield ValidationError(f"{str(instance)[:20]}... is beyond a double")


_Validator = validators.extend(
    Draft202012Validator, validators={"type": _type}, type_checker=_STRICT_INTEGERS
)


def type_validators(root: dict[str, Any], cls: Any = Draft202012Validator) -> dict[str, Any]:
    """A validator for each ``type`` of a schema that is a ``oneOf`` with a ``type``
    discriminator (docs/schema/client_message.json, server_message.json).

    The same answer as the whole schema's for an object of that ``type`` (each branch has
    its own ``const``, so only one can hold), without trying every branch: the whole
    schema's ``oneOf`` cost milliseconds a message, most of a fuzzing run's time.
    """
    defs = root["$defs"]
    mapping = root["discriminator"]["mapping"]
    assert {b["$ref"] for b in root["oneOf"]} == set(mapping.values()), "a branch not mapped"
    return {
        kind: cls({"$defs": defs, **defs[ref.removeprefix("#/$defs/")]})
        for kind, ref in mapping.items()
    }


def schema_valid(obj: Any, validators: dict[str, Any]) -> bool:
    """``obj`` against the validators of ``type_validators``: an object of a known type."""
    kind = obj.get("type") if isinstance(obj, dict) else None
    v = validators.get(kind) if isinstance(kind, str) else None
    return v is not None and bool(v.is_valid(obj))


@cache
def _validator() -> Any:
    """The whole client schema (``_validators`` answers as it does, faster)."""
    return _Validator(client_schema())


@cache
def _validators() -> dict[str, Any]:
    return type_validators(client_schema(), _Validator)


def depth(text: str) -> int:
    """How deep arrays and objects nest (brackets in strings not counted)."""
    deepest = level = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            level += 1
            deepest = max(deepest, level)
        elif ch in "]}":
            level -= 1
    return deepest


def _refuse(name: str) -> Any:
    raise ValueError(f"{name} is not JSON")


def _unicode_and_finite(value: Any) -> bool:
    """No lone surrogate in any string (not UTF-8) and no infinite number (1e400)."""
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, str):
            if any(0xD800 <= ord(c) <= 0xDFFF for c in v):
                return False
        elif isinstance(v, float):
            if not math.isfinite(v):
                return False
        elif isinstance(v, dict):
            stack.extend(v.keys())
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)
    return True


def verdict(payload: bytes) -> str:
    """``valid``, ``invalid``, ``too_large``, ``not_utf8`` or ``either`` (the server's choice)."""
    try:  # first: the transport checks a text frame's UTF-8 before the app sees its size
        text = payload.decode("utf-8")
    except UnicodeDecodeError:
        return NOT_UTF8
    if len(payload) > MAX_MESSAGE_BYTES:
        return TOO_LARGE
    # no deeper than its opening brackets: counted first (the scan is Python, and slow)
    d = depth(text) if text.count("[") + text.count("{") > DEPTH_TAKEN else 0
    if d > DEPTH_REFUSED:
        return INVALID
    try:
        obj = json.loads(text, parse_constant=_refuse)
    except (ValueError, RecursionError):
        return INVALID
    if not _unicode_and_finite(obj) or not schema_valid(obj, _validators()):
        return INVALID
    if d > DEPTH_TAKEN:
        return EITHER
    if obj["type"] != "annotation":
        return TOO_LARGE if len(payload) > SMALL_MESSAGE_BYTES else VALID
    if (
        len(payload) > SMALL_MESSAGE_BYTES
        and text.count(",") + text.count(":") > MAX_ANNOTATION_ITEMS
    ):
        return TOO_LARGE
    return VALID


def parse_level(code: str | None) -> bool:
    return code in PARSE_ERRORS


def answer_fits(kind: str, code: str | None) -> bool:
    """Whether an ``error`` with ``code`` (None: none) answers a message of ``kind`` as documented.

    ``rate_limited`` (a budget ran out: the message is dropped unread) may answer anything.
    """
    if code == "rate_limited":
        return True
    if kind == VALID:
        return not parse_level(code)
    if kind == TOO_LARGE:
        return code == "too_large"
    if kind in (INVALID, NOT_UTF8):  # NOT_UTF8 here: in a binary frame, where it is bad_json
        return parse_level(code)
    return code is None or code in documented_errors()
