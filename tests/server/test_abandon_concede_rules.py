"""Abandonment, seat_held, conceding and pausing, on the match rules alone: each event
with the ``now`` the test chooses, the effects read back (server/match_rules.py,
server/roster.py). No socket, loop or clock."""

from __future__ import annotations

from arena_core.protocol import ErrorCode, MatchStatus, SeatKind, SeatSpec
from arena_core.types import Outcome
from server.match_effects import (
    CancelTimer,
    RecordEvent,
    RecordTrial,
    SetTimer,
    StopMatch,
    empty_timer,
    grace_timer,
)
from server.match_rules import MatchRules
from server.settings import ServerSettings
from tests.server.test_match_rules import Client, K, S, deliver, inp, rules

HAG = SeatSpec(kind=SeatKind.AGENT, agent="hag")
BOT = SeatSpec(kind=SeatKind.REMOTE_AGENT, agent="bot")


def running(keeper: SeatSpec = HAG, grace_s: float = 3.0) -> tuple[MatchRules, Client]:
    """A human striker against ``keeper``, joined and in trial 0 (a realtime match)."""
    m = rules(keeper=keeper, settings=ServerSettings(static_dir=None, grace_s=grace_s))
    a = Client("a")
    m.join_seat(S, "tok-s", a, "alice", False)
    if keeper.kind is not SeatKind.AGENT:
        m.join_seat(K, "tok-k", Client("b"), "bob", False)
    for reset in m.begin():
        reset()
    assert m.next_trial() == 0
    m.start_trial(0)
    deliver(m.effects())
    return m, a


def play_out(m: MatchRules, now: float) -> RecordTrial:
    """Tick the current trial to its end (a still striker: its timeout); its record."""
    trial = m.trial
    assert trial is not None
    while not trial.done:
        m.tick(trial, now)
    m.trial_over(trial)
    return next(e for e in deliver(m.effects()) if isinstance(e, RecordTrial))


def test_a_human_seat_empty_past_the_grace_ends_the_match_as_abandoned() -> None:
    m, a = running()
    m.leave_seat(S, a, now=20.0)
    rest = deliver(m.effects())
    assert SetTimer(grace_timer(S), 23.0) in rest and SetTimer(empty_timer(S), 23.0) in rest
    m.timer_fired(grace_timer(S), now=23.0)  # the seat is freed first...
    m.timer_fired(empty_timer(S), now=23.0)  # ...then the match ends
    rest = deliver(m.effects())
    assert StopMatch() in rest and m.stopping
    assert m.end_reason == "abandoned: striker seat empty past the 3 s grace"
    assert m.next_trial() is None  # no further trial; the one in play is not recorded
    assert m.finish(ended_at=1.0) == "abandoned: striker seat empty past the 3 s grace"
    w = Client("w")
    m.spectators.add(w)
    m.match_end(None)
    deliver(m.effects())
    assert w.got[-1]["detail"]["reason"].startswith("abandoned: striker seat")


def test_coming_back_within_the_grace_cancels_the_abandonment() -> None:
    m, a = running()
    m.leave_seat(S, a, now=20.0)
    m.effects()
    assert m.join_seat(S, "tok-s", Client("a2"), "alice", False) is True
    rest = deliver(m.effects())
    assert CancelTimer(empty_timer(S)) in rest
    m.timer_fired(empty_timer(S), now=23.0)  # one the runner could not cancel in time
    assert m.effects() == [] and not m.stopping and m.end_reason is None


def test_a_seat_left_on_purpose_must_be_taken_again_within_the_grace() -> None:
    m, a = running()
    m.release_seat(S, a, "left", now=5.0)
    rest = deliver(m.effects())
    assert SetTimer(empty_timer(S), 8.0) in rest and m.seats[S].token is None
    token = m.claim_seat(S)
    assert isinstance(token, str)
    m.join_seat(S, token, Client("new"), "carol", False)  # a new claim in time: goes on
    assert CancelTimer(empty_timer(S)) in deliver(m.effects())
    m.timer_fired(empty_timer(S), now=8.0)
    assert not m.stopping
    m2, a2 = running()
    m2.release_seat(S, a2, "closed", now=5.0)
    m2.timer_fired(empty_timer(S), now=8.0)
    assert m2.end_reason == "abandoned: striker seat empty past the 3 s grace"


def test_only_human_seats_of_a_running_match_are_abandoned() -> None:
    m, _ = running(keeper=BOT)
    b = m.seats[K].client
    assert b is not None
    m.leave_seat(K, b, now=1.0)
    rest = deliver(m.effects())
    assert SetTimer(grace_timer(K), 4.0) in rest
    assert not any(isinstance(e, SetTimer) and e.key == empty_timer(K) for e in rest)
    waiting = rules(keeper=HAG)  # before the match runs: the seat is only freed after a drop
    a = Client("a")
    waiting.join_seat(S, "tok-s", a, "a", False)
    waiting.leave_seat(S, a, now=1.0)
    assert waiting.status is MatchStatus.WAITING
    assert not any(isinstance(e, SetTimer) and e.key == empty_timer(S) for e in waiting.effects())


def test_seat_held_is_false_for_a_trial_with_a_drop_even_if_the_player_came_back() -> None:
    m, a = running()
    first = play_out(m, 0.0)
    assert first.row.seat_held is True and first.result.outcome is Outcome.TIMEOUT
    assert m.next_trial() == 1
    m.start_trial(1)
    m.leave_seat(S, a, now=70.0)
    a2 = Client("a2")
    m.join_seat(S, "tok-s", a2, "alice", False)
    deliver(m.effects())
    assert play_out(m, 71.0).row.seat_held is False
    m.leave_seat(S, a2, now=140.0)  # a drop in the intermission, back before the next trial
    m.join_seat(S, "tok-s", Client("a3"), "alice", False)
    assert m.next_trial() == 2
    m.start_trial(2)
    assert play_out(m, 141.0).row.seat_held is True


def test_a_concede_ends_the_trial_as_conceded_with_an_event_row() -> None:
    m, a = running()
    trial = m.trial
    assert trial is not None
    m.take_input(S, inp(1, 0, dx=0.5), 0.0)
    m.tick(trial, 0.02)
    deliver(m.effects())
    assert m.concede(S, 0.03) is None
    rest = deliver(m.effects())
    assert trial.done and trial.outcome is Outcome.CONCEDED
    assert RecordEvent(0, 1, "concede", {"role": "striker"}) in rest
    outcome = [g for g in a.got if g.get("kind") == "outcome"]
    assert outcome[-1]["detail"] == {
        "outcome": "conceded",
        "reason": "the striker conceded",
        "role": "striker",
    }
    m.tick(trial, 0.04)  # the runner's next tick: nothing more happens
    m.trial_over(trial)
    rec = next(e for e in deliver(m.effects()) if isinstance(e, RecordTrial))
    assert rec.result.outcome is Outcome.CONCEDED and rec.row.trace.ticks == 1
    assert rec.result.duration_s == trial.config.control_dt
    err = m.concede(S, 0.05)  # the trial is over: nothing to give up
    assert err is not None and err.code is ErrorCode.NOT_NOW


def test_a_concede_is_refused_once_the_kick_is_commanded() -> None:
    m, _ = running()
    trial = m.trial
    assert trial is not None
    trial.referee.kick_command_t = 0.5  # as the kick command sets it (arena_core/trial.py)
    err = m.concede(S, 1.0)
    assert err is not None and err.code is ErrorCode.NOT_NOW and "ball is in play" in err.message
    assert not trial.done


def test_pause_and_resume_are_events_and_refuse_what_does_not_apply() -> None:
    m, a = running()
    assert m.resume(1.0) == "the match is not paused"
    assert m.pause(1.0, "participant asked") is None
    assert m.pause(1.1) == "the match is paused already"
    trial = m.trial
    assert trial is not None
    m.tick(trial, 1.15)  # a tick that fell due as the pause came: not played
    assert trial.tick == 0
    err = m.concede(S, 1.2)
    assert err is not None and err.message == "the match is paused"
    assert m.resume(2.0) is None
    rest = deliver(m.effects())
    kinds = [e.kind for e in rest if isinstance(e, RecordEvent)]
    assert kinds == ["match_paused", "match_resumed"]
    assert [g["kind"] for g in a.got if g.get("kind", "").startswith("match_")] == kinds
    assert rules().pause(1.0) == "only a running match can be paused"


def test_a_seat_left_during_a_pause_gets_its_grace_again_on_resume() -> None:
    m, a = running()
    assert m.pause(10.0) is None
    m.leave_seat(S, a, now=11.0)
    m.effects()
    m.timer_fired(empty_timer(S), now=14.0)  # the operator holds the match: not abandoned
    assert not m.stopping
    assert m.resume(30.0) is None
    assert SetTimer(empty_timer(S), 33.0) in deliver(m.effects())
    m.timer_fired(empty_timer(S), now=33.0)
    assert m.end_reason == "abandoned: striker seat empty past the 3 s grace"
