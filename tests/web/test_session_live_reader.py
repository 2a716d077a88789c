"""A viewer session's reading of a live feed (web.live_reader), on hand-written messages.

No browser and no server: the messages are those a feed hands a session, the server's
as decoded JSON plus the spectator's ``connection`` pseudo-messages, and the feed's own
welcome for a late subscriber.
"""

from __future__ import annotations

import json
from typing import Any

from agents.client_core import Joined, MatchOver, StateSeen, TrialStarted, Unreadable
from tests.agents.test_client_core import POSE, event, result, welcome
from web.feeds import Feed
from web.live_reader import LiveReader
from web.status_panel import Status


def msg(text: str) -> dict[str, Any]:
    value: dict[str, Any] = json.loads(text)
    return value


def state(trial: int, tick: int) -> dict[str, Any]:
    world = {
        "striker": POSE,
        "keeper": POSE,
        "ball": {"x": 0.5, "y": 0.0},
        "ball_velocity": {"x": 0.0, "y": 0.0},
        "kicked": False,
        "keeper_dive": 0,
        "d_star": 0.4,
    }
    frame = {"type": "state", "trial": trial, "tick": tick, "t": tick * 0.02}
    return frame | {"time_left_s": 9.0, "state": world, "actions": {}, "ack_seq": {}}


def test_the_connection_and_the_welcome_fill_the_status() -> None:
    st = Status(match_id="m_1", label="exhibition")
    reader = LiveReader(st)
    assert reader.take({"type": "connection", "state": "connected", "detail": "x"}) == []
    assert (st.connection, st.detail) == ("connected", "x")
    events = reader.take(msg(welcome(role="spectator", trial=1, results=[result(0)])))
    assert [type(e) for e in events] == [Joined]
    assert (st.trials, st.trial, st.label) == (3, 1, "exhibition")  # an empty label kept
    assert [r["index"] for r in st.results] == [0]


def test_a_trial_its_outcome_record_and_the_end() -> None:
    st = Status()
    reader = LiveReader(st)
    reader.take(msg(welcome(role="spectator")))
    (start,) = reader.take(msg(event("trial_start", 0, index=0)))
    assert isinstance(start, TrialStarted) and start.trial == 0
    (frame,) = reader.take(state(0, 4))
    assert isinstance(frame, StateSeen) and frame.frame.state.d_star == 0.4
    reader.take(msg(event("outcome", 0, outcome="missed", reason="ball out of play")))
    assert st.last_outcome == "trial 1: missed: wide"
    reader.take(msg(event("trial_recorded", 0, result=result(0, "missed"))))
    reader.take(msg(event("trial_recorded", 0, result=result(0, "missed"))))  # twice: once
    assert [r["outcome"] for r in st.results] == ["missed"]
    reader.take(msg(event("set_end", 0, results=[result(0, "missed"), result(1)])))
    assert [r["index"] for r in st.results] == [0, 1]
    reader.take({"type": "connection", "state": "connected"})
    assert not reader.asks_why_it_ended
    (end,) = reader.take(msg(event("match_end", 1, reason="set complete", next_match="m_9")))
    assert end == MatchOver("set complete", "m_9") and st.end_reason == "set complete"
    reader.take({"type": "connection", "state": "ended", "detail": "the match is over"})
    assert not reader.asks_why_it_ended  # match_end said why


def test_an_end_without_match_end_asks_why_and_a_reasonless_end_is_ended() -> None:
    st = Status()
    reader = LiveReader(st)
    reader.take({"type": "connection", "state": "ended", "detail": ""})
    assert reader.asks_why_it_ended
    reader.take(msg(event("match_end", 0)))
    assert st.end_reason == "ended" and not reader.asks_why_it_ended


def test_errors_and_unreadable_messages_are_said_in_the_detail() -> None:
    st = Status()
    reader = LiveReader(st)
    reader.take({"type": "error", "code": "too_many_connections", "message": "4 max"})
    assert st.detail == "server error too_many_connections: 4 max"
    bad = state(0, 1)
    del bad["state"]["ball"]
    (ev,) = reader.take(bad)
    assert isinstance(ev, Unreadable) and st.detail.startswith("unreadable message: ")
    assert "ball" in st.detail


def test_a_feeds_welcome_for_a_late_subscriber_reads_as_the_match_stands() -> None:
    feed = Feed("http://127.0.0.1:9", "m_1")  # nothing connects: only its bookkeeping is used
    for m in (
        msg(welcome(role="spectator")),
        msg(event("trial_start", 0, index=0)),
        state(0, 1),
        msg(event("outcome", 0, outcome="goal")),
        msg(event("trial_recorded", 0, result=result(0))),
        msg(event("trial_start", 1, index=1)),
        state(1, 7),
    ):
        feed._on_message(m)
    st = Status()
    events = LiveReader(st).take(feed._snapshot_welcome())
    assert [type(e) for e in events] == [Joined]  # the feed's welcome fits the protocol
    assert (st.trial, [r["index"] for r in st.results]) == (1, [0])
    joined = events[0]
    assert isinstance(joined, Joined) and joined.welcome.snapshot.tick == 7
