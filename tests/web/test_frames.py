"""Frames from spectator messages and from stored traces."""

from __future__ import annotations

import math
from typing import Any

import pytest

from arena_core.geometry import DEFAULT_GEOMETRY
from arena_core.metrics import d_star
from arena_core.rollout import PlayedTrial
from web.frames import frame_from_state, frame_from_state_message, frames_from_trace

STATE = {
    "striker": {"x": 2.7, "y": 0.0, "theta": 0.1},
    "keeper": [4.38, 0.05, math.pi],
    "ball": {"x": 3.2, "y": 0.0},
    "ball_velocity": {"x": 0.0, "y": 0.0},
    "kicked": False,
    "keeper_dive": -1,
    "d_star": 0.31,
}


def test_state_message_to_frame() -> None:
    f = frame_from_state_message(
        {"type": "state", "trial": 0, "tick": 17, "t": 0.34, "state": STATE}
    )
    assert (f.tick, f.t) == (17, 0.34)
    assert f.striker.theta == 0.1 and f.keeper.y == 0.05 and f.ball.x == 3.2
    assert f.keeper_dive == -1 and f.d_star == 0.31


def test_world_state_dict_to_frame() -> None:
    f = frame_from_state({**STATE, "tick": 3, "t": 0.06, "d_star": None})
    assert f.tick == 3 and f.d_star is None


@pytest.mark.parametrize(
    ("change", "why"),
    [
        ({"striker": {"x": 1.0, "y": 0.0}}, "striker has no 'theta'"),
        ({"ball": {"x": float("nan"), "y": 0.0}}, "ball.x is not finite"),
        ({"keeper": "here"}, "keeper is not a"),
        ({"d_star": "far"}, "d_star is not a number"),
        ({"striker": {"x": True, "y": 0.0, "theta": 0.0}}, "striker.x is not a number"),
    ],
)
def test_malformed_states_are_refused(change: dict[str, Any], why: str) -> None:
    with pytest.raises(ValueError, match=why):
        frame_from_state_message({"tick": 1, "t": 0.02, "state": {**STATE, **change}})


def test_missing_parts_are_refused() -> None:
    with pytest.raises(ValueError, match="'state' object"):
        frame_from_state_message({"tick": 1, "t": 0.0})
    with pytest.raises(ValueError, match="no 'ball'"):
        frame_from_state_message(
            {"tick": 1, "t": 0.0, "state": {k: v for k, v in STATE.items() if k != "ball"}}
        )


def test_trace_frames_match_the_core(trial: PlayedTrial, trace_json: dict[str, Any]) -> None:
    tf = frames_from_trace(trace_json)
    assert len(tf.frames) == len(trial.trace.rows)
    kick = next(e for e in trial.trace.events if e.kind == "kick")
    for f in tf.frames[:: max(1, len(tf.frames) // 25)]:
        # d* of each row is the core's metric of that row's poses.
        expected = d_star(f.striker, f.keeper, DEFAULT_GEOMETRY.keeper_line_x)
        assert (f.d_star is None) == (expected is None)
        if expected is not None:
            assert f.d_star == pytest.approx(expected)
        assert f.kicked == (f.tick >= kick.tick)
    assert tf.duration_s == pytest.approx(trial.trace.rows[-1][1])


def test_dive_flag_follows_the_dive_event(trace_json: dict[str, Any]) -> None:
    data = {
        **trace_json,
        "events": [*trace_json["events"], {"tick": 10, "kind": "dive", "detail": {"side": -1}}],
    }
    tf = frames_from_trace(data)
    assert {f.keeper_dive for f in tf.frames if f.tick < 10} == {0}
    assert {f.keeper_dive for f in tf.frames if f.tick >= 10} == {-1}


def test_seek_and_annotations(trace_json: dict[str, Any]) -> None:
    data = {
        **trace_json,
        "annotations": [
            {"tick": 5, "role": "striker", "data": {"region": 1}},
            {"tick": 9, "role": "keeper", "data": {"k": 1}},
            {"tick": 20, "role": "striker", "data": {"region": 2}},
            {"tick": 30, "role": "striker", "data": "not an object"},
        ],
    }
    tf = frames_from_trace(data)
    assert tf.note_at(4) is None
    assert tf.note_at(12, "striker").data == {"region": 1}  # type: ignore[union-attr]
    assert tf.note_at(12).role == "keeper"  # type: ignore[union-attr]
    assert tf.note_at(99, "striker").data == {"region": 2}  # type: ignore[union-attr]
    dt = tf.frames[1].t - tf.frames[0].t
    assert tf.index_at(-1.0) == 0
    assert tf.index_at(10 * dt + dt / 2) == 10
    assert tf.index_at(1e9) == len(tf.frames) - 1
    ts, ds = tf.d_star_series(10)
    assert len(ts) == len(ds) <= 11 and all(d is not None for d in ds)


def test_bad_traces_are_refused(trace_json: dict[str, Any]) -> None:
    with pytest.raises(ValueError, match="'columns' and 'rows'"):
        frames_from_trace({"rows": []})
    with pytest.raises(ValueError, match="no column 'striker_x'"):
        frames_from_trace({"columns": ["tick", "t"], "rows": []})
    bad = {**trace_json, "rows": [trace_json["rows"][0][:-1]]}
    with pytest.raises(ValueError, match="values for"):
        frames_from_trace(bad)
