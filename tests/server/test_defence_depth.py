"""The nesting bound before decoding (``server.admission.json_depth`` and ``too_deep``).

The scan runs on the event loop for every message, so it is made of C passes:
a translate to brackets and quotes, adjacent quotes dropped, a search for
``MAX_JSON_DEPTH + 1`` opening brackets in a row, a long message's head first.
Each shortcut must give the plain answer: the depth a character-by-character
reading gives (``tests.fuzz.oracle.depth``), brackets in strings not counted.
"""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from server import admission
from server.admission import HEAD_CHARS, MAX_JSON_DEPTH, json_depth, parse, too_deep
from tests.fuzz.oracle import depth as reference_depth


@pytest.mark.parametrize(
    ("text", "depth"),
    [
        ("", 0),
        ("1", 0),
        ("[]", 1),
        ('{"a": [1, {"b": []}]}', 4),
        ("[[]][[[]]]", 3),  # not JSON: still bounded by what a decoder would enter
        ("[[[", 3),  # unclosed brackets count
        ("]]]", 0),
        ('["[[[[", "{{{{"]', 1),  # brackets in strings do not count
        ('["\\"[[[", "]"]', 1),  # an escaped quote does not end the string
        ('["\\\\", [[]]]', 3),  # an escaped backslash does not escape the quote after it
        ('["a""b", [[]]]', 3),  # adjacent quotes dropped: still outside a string after them
        ('"[" [ "]" [', 2),  # quotes that stay (brackets in strings): counted
        ('"[[[[', 0),  # an unclosed string: inside it to the end
        ('{"a":"é[", "b": [[]]}', 3),  # UTF-8 beyond ASCII
    ],
)
def test_json_depth_by_hand(text: str, depth: int) -> None:
    assert json_depth(text) == depth == reference_depth(text)
    assert json_depth(text.encode()) == depth


_JSON = st.recursive(
    st.none() | st.integers() | st.text(alphabet='[]{}"\\a,: é', max_size=6),
    lambda inner: (
        st.lists(inner, max_size=3)
        | st.dictionaries(st.text(alphabet='[]{}"\\k', max_size=4), inner, max_size=3)
    ),
    max_leaves=40,
)


@settings(max_examples=300, deadline=None)
@given(_JSON)
def test_json_depth_equals_a_character_by_character_reading(value: object) -> None:
    text = json.dumps(value, ensure_ascii=False)
    assert json_depth(text) == reference_depth(text)


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet='[[{{]]}}"\\a', max_size=80))
def test_json_depth_of_any_text_equals_a_character_by_character_reading(text: str) -> None:
    # the reference does not drop a backslash outside a string; the scan does: JSON has none
    if "\\" not in text:
        assert json_depth(text) == reference_depth(text)
    assert json_depth(text) == json_depth(text.encode())


@pytest.mark.parametrize("pad", [0, 10, HEAD_CHARS - 40, HEAD_CHARS + 10, 20_000])
@pytest.mark.parametrize("strings", [False, True])
def test_too_deep_at_the_bound_wherever_the_nesting_is(pad: int, strings: bool) -> None:
    """32 deep is taken and 33 refused, in a short message or a long one, the nesting at its
    head or past it, with or without brackets in strings (the slow path): the same answer."""
    filler = '"[",' if strings else "0,"
    before = "[" + filler * (pad // len(filler))
    for depth, refused in ((MAX_JSON_DEPTH, False), (MAX_JSON_DEPTH + 1, True)):
        # the outer list is one level: depth - 1 more inside it
        text = before + "[" * (depth - 1) + "]" * (depth - 1) + "]"
        assert json_depth(text) == depth
        assert too_deep(text) is refused, (pad, strings, depth)
        assert too_deep(text.encode()) is refused
        # a run of openers inside a string is no nesting
        quoted = before + '"' + "[" * 40 + '"' + "]"
        assert too_deep(quoted) is False


def test_the_head_alone_refuses_a_flood() -> None:
    """The floods of the abuse benchmark nest from their first byte: refused from the head."""
    flood = '{"a":' * 10_000 + "1" + "}" * 10_000
    assert too_deep(flood)
    assert json_depth(flood[:HEAD_CHARS]) > MAX_JSON_DEPTH  # what the head check reads
    got = parse(flood)
    assert getattr(got, "code", None) == admission.ErrorCode.INVALID
    assert "nested more than 32" in getattr(got, "message", "")
    # deep only past the head: the whole is read, and still refused
    late = '{"type":"annotation","tick":1,"data":{"a":"' + "x" * 3000 + '","b":'
    late += "[" * 40 + "]" * 40 + "}}"
    assert json_depth(late[:HEAD_CHARS]) == 2 and too_deep(late)
    assert getattr(parse(late), "code", None) == admission.ErrorCode.INVALID
