"""A large websocket message's pre-check (``server.admission.parse``, issue 23).

Only an annotation may be larger than ``SMALL_MESSAGE_BYTES``. Its three fields are
read first (one msgspec pass that skips ``data`` unbuilt), and for an annotation of
the right shape that is the whole pre-check before pydantic; anything else is read
again for its ``type``, to say what it is. A long message with no more opening
brackets than ``MAX_JSON_DEPTH`` is not scanned for its depth (a count says). Each
answer here is what the server answered before these shortcuts (by hand).
"""

from __future__ import annotations

import json

import pytest

from arena_core.protocol import ClientAnnotation, ErrorCode, ErrorMsg
from server.admission import (
    MAX_ANNOTATION_ITEMS,
    MAX_JSON_DEPTH,
    SMALL_MESSAGE_BYTES,
    json_depth,
    parse,
    too_deep,
)

PAD = "a" * 30_000  # well over SMALL_MESSAGE_BYTES


def note(**fields: object) -> str:
    return json.dumps({"type": "annotation", "tick": 3, "data": {"x": PAD}, **fields})


@pytest.mark.parametrize(
    ("text", "code", "ref", "words"),
    [
        (note(), None, None, ""),
        (note(extra=1), ErrorCode.INVALID, "annotation", "unknown field"),
        (note(tick="3"), ErrorCode.INVALID, "annotation", "valid integer"),
        (note().replace('"tick": 3', '"tick": NaN'), ErrorCode.BAD_JSON, None, "NaN"),
        (note()[:-1], ErrorCode.BAD_JSON, None, "not valid JSON"),
        (
            json.dumps({"type": "input", "seq": 1, "tick": 0, "x": PAD}),
            ErrorCode.TOO_LARGE,
            "input",
            "only an annotation may be",
        ),
        (
            json.dumps({"type": "input", "tick": 0, "data": PAD}),
            ErrorCode.TOO_LARGE,
            "input",
            "only an annotation may be",
        ),  # fmt: skip: an annotation's fields, another type
        (
            json.dumps({"type": "annotation", "tick": 0, "data": list(range(2000))}),
            ErrorCode.TOO_LARGE,
            "annotation",
            f"more than {MAX_ANNOTATION_ITEMS} keys",
        ),
        (
            json.dumps({"type": "annotation", "tick": 0, "data": list(range(2000)), "x": 1}),
            ErrorCode.TOO_LARGE,
            "annotation",
            f"more than {MAX_ANNOTATION_ITEMS} keys",
        ),
    ],
)
def test_a_large_message_gets_the_answer_it_always_got(
    text: str, code: ErrorCode | None, ref: str | None, words: str
) -> None:
    assert len(text.encode()) > SMALL_MESSAGE_BYTES
    for data in (text, text.encode()):
        got = parse(data)
        if code is None:
            assert isinstance(got, ClientAnnotation), got
            assert got.tick == 3 and got.data == {"x": PAD}
        else:
            assert isinstance(got, ErrorMsg), got
            assert (got.code, got.ref) == (code, ref), got
            assert words in got.message, got


@pytest.mark.parametrize("depth", [1, MAX_JSON_DEPTH - 1, MAX_JSON_DEPTH])
def test_a_long_message_with_few_brackets_is_not_too_deep(depth: int) -> None:
    """At most MAX_JSON_DEPTH opening brackets, wherever they are: never too deep."""
    text = '{"x": "' + PAD + '", "y": ' + "[" * (depth - 1) + "]" * (depth - 1) + "}"
    assert json_depth(text) == depth
    assert too_deep(text) is False and too_deep(text.encode()) is False
    # one bracket more, nested: past the count, the scan says (33 deep: refused)
    deeper = '{"x": "' + PAD + '", "y": ' + "[" * depth + "]" * depth + "}"
    assert too_deep(deeper) is (depth + 1 > MAX_JSON_DEPTH)
    # brackets past the bound in a string, and few nested: the scan, then not too deep
    quoted = '{"x": "' + "[" * 100 + PAD + '", "y": [[]]}'
    assert json_depth(quoted) == 3 and too_deep(quoted) is False
