"""The one boundary of an agent's output: numpy values in, plain Python values out."""

from __future__ import annotations

import json
import math

import msgspec
import numpy as np
import pytest

from arena_core.types import NEUTRAL, Action, plain_annotation, plain_json, sanitize_action


def _types(a: Action) -> tuple[type, ...]:
    return tuple(type(v) for v in a)


def test_numpy_scalars_become_python_floats_bools_and_ints() -> None:
    a = Action(np.float64(0.25), np.float32(-0.5), np.float64(2.0), np.bool_(True), np.int64(-1))
    out = sanitize_action(a)
    assert out == Action(0.25, -0.5, 1.0, True, -1)
    assert _types(out) == (float, float, float, bool, int)
    # the encoder the server uses for frames accepts every part
    assert msgspec.json.decode(msgspec.json.encode(list(out))) == [0.25, -0.5, 1.0, True, -1]


def test_a_plain_valid_action_is_returned_as_it_is() -> None:
    a = Action(0.1, -0.2, 0.3, False, 1)
    assert sanitize_action(a) is a


def test_non_finite_parts_are_neutral_and_out_of_range_clamped() -> None:
    a = Action(np.float64("nan"), math.inf, -7.0, False, np.int64(3))
    assert sanitize_action(a) == Action(0.0, 0.0, -1.0, False, 0)


def test_an_array_or_short_tuple_is_an_action() -> None:
    out = sanitize_action(np.array([0.5, 0.0, -0.25]))  # type: ignore[arg-type]
    assert out == Action(0.5, 0.0, -0.25, False, 0)
    assert _types(out) == (float, float, float, bool, int)
    assert sanitize_action(()) == NEUTRAL  # type: ignore[arg-type]


def test_a_non_action_is_a_clear_type_error() -> None:
    with pytest.raises(TypeError, match="must be an Action"):
        sanitize_action(None)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="at most 5"):
        sanitize_action((0.0,) * 6)  # type: ignore[arg-type]


def test_annotations_become_plain_json() -> None:
    note = {
        "p": np.float64(0.5),
        "cov": np.eye(2) * 0.25,
        "n": np.int64(3),
        "ok": np.bool_(False),
        "nan": float("nan"),
        "nested": [{"x": np.float32(1.5)}, (np.int32(2), "s")],
        7: "key",
    }
    out = plain_annotation(note)  # type: ignore[arg-type]
    assert out == {
        "p": 0.5,
        "cov": [[0.25, 0.0], [0.0, 0.25]],
        "n": 3,
        "ok": False,
        "nan": None,
        "nested": [{"x": 1.5}, [2, "s"]],
        "7": "key",
    }
    text = json.dumps(out, allow_nan=False)  # valid JSON: no NaN, no numpy
    assert json.loads(text) == out
    assert type(out["n"]) is int and type(out["ok"]) is bool


def test_plain_values_pass_through_unchanged() -> None:
    note = {"a": [1, 2.5, "x", None, True], "b": {"c": -0.0}}
    assert plain_json(note) == note
