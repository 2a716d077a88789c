"""The sans-I/O client core on hand-written server texts: no socket, no server, no clock.

Each server message goes in as the text a server would send; what comes out is the
core's events and its state (the trial in play, the input numbering, the results).
"""

from __future__ import annotations

import json
import math
from typing import Any

import pytest

from agents.client_core import (
    CLIENT_EVENTS,
    EVENT_OF_KIND,
    EVENT_OF_TYPE,
    Act,
    AnnotationSeen,
    ClientCore,
    Happened,
    Joined,
    MatchOver,
    PongSeen,
    Recorded,
    SeatChanged,
    ServerError,
    SetOver,
    StateSeen,
    TrialOutcome,
    TrialStarted,
    Unreadable,
)
from arena_core.protocol import ErrorCode, Input, Join, parse_client_message
from arena_core.types import Action, Observation, Pose, Role, Vec2

POSE = {"x": 1.0, "y": -0.5, "theta": 0.25}


def result(index: int, outcome: str = "goal") -> dict[str, Any]:
    return {
        "index": index,
        "seed": 7 + index,
        "outcome": outcome,
        "duration_s": 3.5,
        "kick_time_s": 2.0,
        "final_d_star_m": 0.3,
    }


def welcome(
    *,
    role: str = "striker",
    trial: int = 0,
    in_trial: bool = False,
    last_seq: int | None = None,
    results: list[dict[str, Any]] | None = None,
    clock: str = "lockstep",
) -> str:
    seat = {"kind": "human", "agent": None, "claimed": True, "connected": True}
    match = {
        "id": "m_1",
        "label": "",
        "status": "running",
        "clock": clock,
        "trials": 3,
        "seed": 5,
        "time_limit_s": 60.0,
        "control_dt": 0.02,
        "sensing": {"opponent_delay_s": 0.2, "full_visibility": False},
        "seats": {"striker": seat, "keeper": seat},
        "trial": trial,
        "results": results or [],
        "lockstep_deadline_s": 1.0,
        "intermission_s": 0.0,
        "hold_s": 1.0,
        "grace_s": 10.0,
        "created_at": 1.0e9,
    }
    snapshot = {
        "status": "running",
        "trial": trial,
        "in_trial": in_trial,
        "tick": 12 if in_trial else 0,
        "t": 0.24 if in_trial else 0.0,
        "time_left_s": 59.76,
        "results": results or [],
        "last_seq": last_seq,
    }
    return json.dumps(
        {
            "type": "welcome",
            "protocol_version": 1,
            "role": role,
            "resumed": False,
            "match": match,
            "geometry": {"field_length": 9.0},
            "trial_config": {},
            "clock": clock,
            "control_dt": 0.02,
            "seeds": {"set_seed": 5, "agent_seed": 11, "agent_seeds": {"striker": 11}},
            "snapshot": snapshot,
        }
    )


def observation(trial: int, tick: int) -> str:
    obs = {
        "own": POSE,
        "opponent": {"x": 4.0, "y": 0.0, "theta": math.pi},
        "ball": {"x": 1.2, "y": -0.5},
        "ball_velocity": {"x": 0.0, "y": 0.0},
        "kicked": False,
        "opponent_dived": False,
        "opponent_delay_s": 0.2,
    }
    frame = {"type": "observation", "trial": trial, "tick": tick, "t": tick * 0.02}
    return json.dumps(frame | {"time_left_s": 50.0, "obs": obs, "ack_seq": None})


def event(kind: str, trial: int = 0, **detail: Any) -> str:
    return json.dumps(
        {"type": "event", "kind": kind, "trial": trial, "tick": 3, "t": 0.06, "detail": detail}
    )


def joined(core: ClientCore, **kw: Any) -> ClientCore:
    core.receive(welcome(**kw))
    return core


# --- welcome ---------------------------------------------------------------------------


def test_the_first_welcome_is_joined_and_sets_the_numbering_and_results() -> None:
    core = ClientCore(Role.STRIKER)
    (ev,) = core.receive(welcome(last_seq=41, results=[result(0), result(1, "saved")]))
    assert isinstance(ev, Joined) and ev.first and ev.welcome.match.id == "m_1"
    assert core.seq == 41 and core.next_seq() == 42  # continues above the server's last_seq
    assert [r["index"] for r in core.results] == [0, 1]
    assert (core.finished, core.recorded, core.in_trial) == (1, 1, False)
    assert core.clock is not None and core.clock.value == "lockstep"


def test_a_welcome_in_the_middle_of_a_trial_starts_it_once() -> None:
    core = ClientCore(Role.KEEPER)
    events = core.receive(welcome(role="keeper", trial=2, in_trial=True))
    assert [type(e) for e in events] == [Joined, TrialStarted]
    start = events[1]
    assert isinstance(start, TrialStarted)
    assert (start.trial, start.joined_mid_trial, start.time_limit_s) == (2, True, 60.0)
    assert (core.trial, core.in_trial) == (2, True)
    # A rejoin in the same trial: joined again, nothing started again.
    (again,) = core.receive(welcome(role="keeper", trial=2, in_trial=True))
    assert isinstance(again, Joined) and not again.first
    # The trial ended and the next began while the connection was down: that one starts.
    later = core.receive(welcome(role="keeper", trial=3, in_trial=True))
    assert [type(e) for e in later] == [Joined, TrialStarted] and core.trial == 3
    # Between trials: none in play.
    core.receive(welcome(role="keeper", trial=4, in_trial=False))
    assert not core.in_trial


def test_a_rejoin_never_lowers_the_numbering() -> None:
    core = joined(ClientCore(Role.STRIKER), last_seq=None)
    for _ in range(5):
        core.next_seq()
    core.receive(welcome(last_seq=3))  # the server took 3 of the 5 sent
    assert core.next_seq() == 6


# --- a trial ---------------------------------------------------------------------------


def test_observations_are_acts_in_play_only_in_the_trial_started() -> None:
    core = joined(ClientCore(Role.STRIKER))
    (before,) = core.receive(observation(0, 1))
    assert isinstance(before, Act) and not before.in_play  # no trial started yet
    (start,) = core.receive(event("trial_start", 0, index=0, time_limit_s=30.0))
    assert isinstance(start, TrialStarted)
    assert (start.trial, start.time_limit_s, start.joined_mid_trial) == (0, 30.0, False)
    (act,) = core.receive(observation(0, 7))
    assert isinstance(act, Act) and act.in_play
    assert (act.trial, act.tick, act.time_left_s) == (0, 7, 50.0)
    assert act.obs == Observation(
        7,
        0.14,
        Pose(1.0, -0.5, 0.25),
        Pose(4.0, 0.0, math.pi),
        Vec2(1.2, -0.5),
        Vec2(0.0, 0.0),
        False,
        False,
        0.2,
    )
    (other,) = core.receive(observation(1, 8))  # another trial's frame
    assert isinstance(other, Act) and not other.in_play


def test_an_outcome_ends_the_trial_in_play_once() -> None:
    core = joined(ClientCore(Role.STRIKER))
    core.receive(event("trial_start", 0, index=0))
    (out,) = core.receive(event("outcome", 0, outcome="missed", reason="wide"))
    assert isinstance(out, TrialOutcome)
    assert (out.trial, out.outcome, out.reason, out.played) == (0, "missed", "wide", True)
    assert not core.in_trial and core.finished == 0
    (late,) = core.receive(event("outcome", 0, outcome="missed"))
    assert isinstance(late, TrialOutcome) and not late.played  # no agent end_trial twice
    (act,) = core.receive(observation(0, 9))
    assert isinstance(act, Act) and not act.in_play


def test_recorded_trials_and_the_set_end_keep_the_results() -> None:
    core = joined(ClientCore("spectator"), results=[result(0)])
    (rec,) = core.receive(event("trial_recorded", 1, result=result(1, "saved")))
    assert isinstance(rec, Recorded) and rec.trial == 1 and rec.result["outcome"] == "saved"
    core.receive(event("trial_recorded", 1, result=result(1, "saved")))  # sent twice
    assert [r["index"] for r in core.results] == [0, 1] and core.recorded == 1
    (end,) = core.receive(event("set_end", 2, results=[result(0), result(1), result(2)]))
    assert isinstance(end, SetOver) and [r["index"] for r in end.results] == [0, 1, 2]
    assert core.results == end.results


def test_seat_events_say_which_seat_and_what_changed() -> None:
    core = joined(ClientCore(Role.STRIKER))
    changes = []
    for kind in ("seat_joined", "seat_dropped", "seat_resumed", "seat_freed"):
        (ev,) = core.receive(event(kind, 0, role="keeper"))
        assert isinstance(ev, SeatChanged) and ev.role == "keeper"
        changes.append(ev.change)
    assert changes == ["joined", "dropped", "resumed", "freed"]


def test_the_match_end_is_match_over_with_its_reason_and_next_match() -> None:
    core = joined(ClientCore(Role.STRIKER))
    core.receive(event("trial_start", 0, index=0))
    (end,) = core.receive(event("match_end", 0, reason="set complete", next_match="m_2"))
    assert end == MatchOver("set complete", "m_2")
    assert core.over and not core.in_trial and core.end_reason == "set complete"
    (none,) = ClientCore().receive(event("match_end", 0, reason="stopped", next_match=""))
    assert none == MatchOver("stopped", None)  # an empty next match is no next match


def test_other_events_and_messages_are_passed_on() -> None:
    core = joined(ClientCore(Role.STRIKER))
    (kick,) = core.receive(event("kick_rejected", 0, reason="ball out of reach"))
    assert isinstance(kick, Happened) and kick.event.kind == "kick_rejected"
    pong = {"type": "pong", "id": 4, "client_time": 12.5, "server_time": 1e9, "tick": 3}
    (p,) = core.receive(json.dumps(pong))
    assert isinstance(p, PongSeen) and p.pong.client_time == 12.5
    note = {"type": "annotation", "trial": 0, "tick": 3, "role": "striker", "data": {"a": 1}}
    (a,) = core.receive(json.dumps(note))
    assert isinstance(a, AnnotationSeen) and a.frame.data == {"a": 1}
    err = {"type": "error", "code": "bad_tick", "message": "tick 9 is not now", "ref": "input"}
    (e,) = core.receive(json.dumps(err))
    assert isinstance(e, ServerError) and e.error.code is ErrorCode.BAD_TICK
    assert core.errors == [e.error]


def test_a_state_frame_is_state_seen() -> None:
    state = {
        "striker": POSE,
        "keeper": POSE,
        "ball": {"x": 0.0, "y": 0.0},
        "ball_velocity": {"x": 0.0, "y": 0.0},
        "kicked": False,
        "keeper_dive": 0,
        "d_star": None,
    }
    frame = {"type": "state", "trial": 0, "tick": 5, "t": 0.1, "time_left_s": 59.9}
    text = json.dumps(frame | {"state": state, "actions": {}, "ack_seq": {}})
    (ev,) = ClientCore().receive(text)
    assert isinstance(ev, StateSeen) and ev.frame.tick == 5 and ev.frame.state.d_star is None


# --- bad and unknown messages ----------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("{not json", "not valid JSON"),
        (b"\xff\xfe", "not valid JSON"),
        ('{"type": "telemetry", "x": 1}', "missing or unknown 'type'"),  # a newer server's
        ('{"x": 1}', "missing or unknown 'type'"),
        ("[1, 2]", "(message)"),
        (event("replay_ready", 0), "kind"),  # an event kind this client does not know
        ('{"type": "pong", "id": "four"}', "pong.id"),
    ],
)
def test_bad_and_unknown_messages_are_unreadable_not_raised(text: str | bytes, reason: str) -> None:
    core = joined(ClientCore(Role.STRIKER))
    core.receive(event("trial_start", 0, index=0))
    (ev,) = core.receive(text)
    assert isinstance(ev, Unreadable) and reason in ev.reason
    assert core.unreadable == 1 and (core.trial, core.in_trial, core.over) == (0, True, False)


def test_an_observation_with_a_missing_field_is_unreadable() -> None:
    bad = json.loads(observation(0, 1))
    del bad["obs"]["ball"]
    (ev,) = ClientCore(Role.STRIKER).receive(json.dumps(bad))
    assert isinstance(ev, Unreadable) and "ball" in ev.reason


# --- several at once, and decoded already ----------------------------------------------


def test_a_batch_keeps_one_act_the_newest_and_the_rest_in_order() -> None:
    core = joined(ClientCore(Role.STRIKER), clock="realtime")
    texts = [
        event("trial_start", 0, index=0),
        observation(0, 1),
        observation(0, 2),
        event("kick", 0),
        observation(0, 3),
        event("outcome", 0, outcome="goal"),
    ]
    events = core.receive_batch(texts)
    assert [type(e) for e in events] == [TrialStarted, Happened, Act, TrialOutcome]
    act = events[2]
    assert isinstance(act, Act) and act.tick == 3 and act.in_play


def test_receive_value_reads_decoded_json_as_receive_reads_text() -> None:
    a, b = ClientCore(), ClientCore()
    for text in (welcome(role="spectator"), event("trial_start", 0, index=0), event("kick", 0)):
        assert a.receive(text) == b.receive_value(json.loads(text))
    assert (a.trial, a.in_trial) == (b.trial, b.in_trial) == (0, True)
    (ev,) = b.receive_value([1])
    assert isinstance(ev, Unreadable)


# --- what the client sends -------------------------------------------------------------


def test_the_join_is_a_join_the_server_accepts() -> None:
    text = ClientCore(Role.KEEPER).join_text("tok", "me/1", with_state=True)
    m = parse_client_message(text)
    assert m == Join(type="join", role="keeper", token="tok", client="me/1", with_state=True)
    spectator = parse_client_message(ClientCore().join_text(client="view"))
    assert spectator == Join(type="join", role="spectator", client="view")


def test_inputs_are_numbered_clamped_and_carry_only_the_roles_command() -> None:
    core = ClientCore(Role.STRIKER)
    first = parse_client_message(core.input_text(4, Action(1.5, math.nan, -0.5, kick=True)))
    assert isinstance(first, Input) and (first.seq, first.tick) == (1, 4)
    assert (first.action.dx, first.action.dy, first.action.dtheta) == (1.0, 0.0, -0.5)
    assert first.action.kick is True
    second = json.loads(core.input_text(5, Action(dive=1)))
    assert second["seq"] == 2 and "dive" not in second["action"]  # a striker does not dive
    keeper = json.loads(ClientCore(Role.KEEPER).input_text(0, Action(kick=True, dive=-1)))
    assert keeper["action"] == {"dx": 0.0, "dy": 0.0, "dtheta": 0.0, "dive": -1}
    with pytest.raises(ValueError, match="a spectator sends no inputs"):
        ClientCore().input_text(0, Action())


def test_the_other_texts_are_messages_the_server_accepts() -> None:
    for text, kind in (
        (ClientCore.annotation_text(3, {"tactic": "feint"}), "annotation"),
        (ClientCore.ping_text(2, 10.5), "ping"),
        (ClientCore.concede_text(), "concede"),
        (ClientCore.leave_text(), "leave"),
    ):
        m = parse_client_message(text)
        assert getattr(m, "type", None) == kind, (text, m)


# --- the names -------------------------------------------------------------------------


def test_every_server_message_and_event_kind_has_a_client_event() -> None:
    assert len(set(CLIENT_EVENTS)) == len(CLIENT_EVENTS)
    assert set(EVENT_OF_TYPE.values()) | set(EVENT_OF_KIND.values()) <= set(CLIENT_EVENTS)
    assert "event" not in EVENT_OF_TYPE  # events go by their kind
