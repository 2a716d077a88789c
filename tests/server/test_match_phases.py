"""The match's state machine (server/match_rules.py): its phases, the steps that raise out of
order, its one way to end, and its injected clock and token source. No socket, loop or clock."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from arena_core.protocol import Clock, CloseCode, MatchStatus, SeatKind, SeatSpec
from arena_core.trial import PenaltyTrial
from server.match_effects import (
    SERVER_STOPPED,
    SET_COMPLETE,
    CancelTimer,
    Effect,
    RecordTrial,
    StopMatch,
    empty_timer,
    error_reason,
)
from server.match_rules import STEPS, IllegalStep, MatchPhase, MatchRules
from server.settings import ServerSettings
from tests.server.test_match_rules import Client, K, S, deliver, rules

P = MatchPhase
HAG = SeatSpec(kind=SeatKind.AGENT, agent="hag")
FEINT = SeatSpec(kind=SeatKind.AGENT, agent="feint")


def agents(trials: int = 1) -> MatchRules:
    """A lockstep set of two in-process agents (nothing to wait for), short trials."""
    return rules(FEINT, HAG, clock=Clock.LOCKSTEP, trials=trials, seed=3, time_limit_s=2.0)


def play(m: MatchRules, trial: PenaltyTrial) -> None:
    while not trial.done:
        m.tick(trial, 0.0)


def in_phase(phase: MatchPhase) -> tuple[MatchRules, PenaltyTrial | None]:
    """Rules of a one-trial set of agents brought to ``phase`` by the legal steps."""
    m = agents()
    trial = None
    if phase is P.WAITING:
        return m, trial
    m.begin()
    if phase is P.BETWEEN_TRIALS:
        return m, trial
    assert m.next_trial() == 0
    if phase is P.TRIAL_DUE:
        return m, trial
    trial = m.start_trial(0)
    if phase is P.IN_TRIAL:
        return m, trial
    play(m, trial)
    m.trial_over(trial)
    assert m.next_trial() is None
    if phase is P.SET_OVER:
        return m, trial
    m.finish(ended_at=1.0)
    if phase is P.FINISHED:
        return m, trial
    m.set_end()
    m.match_end(None)
    return m, trial


def test_the_legal_order_walks_the_phases_in_turn() -> None:
    m = agents(trials=2)
    seen = [m.phase]
    m.begin()
    seen.append(m.phase)
    for i in (0, 1):
        assert m.next_trial() == i
        seen.append(m.phase)
        trial = m.start_trial(i)
        seen.append(m.phase)
        play(m, trial)
        m.trial_over(trial)
        seen.append(m.phase)
    assert m.next_trial() is None
    seen.append(m.phase)
    assert m.finish(ended_at=5.0) == SET_COMPLETE
    seen.append(m.phase)
    m.set_end()
    m.match_end(None)
    seen.append(m.phase)
    trial_phases = [P.TRIAL_DUE, P.IN_TRIAL, P.BETWEEN_TRIALS]
    over = [P.SET_OVER, P.FINISHED, P.ENDED]
    assert seen == [P.WAITING, P.BETWEEN_TRIALS, *trial_phases, *trial_phases, *over]
    assert m.status is MatchStatus.ENDED


def test_the_phases_read_as_the_wire_status() -> None:
    expected = {
        P.WAITING: MatchStatus.WAITING,
        P.BETWEEN_TRIALS: MatchStatus.RUNNING,
        P.TRIAL_DUE: MatchStatus.RUNNING,
        P.IN_TRIAL: MatchStatus.RUNNING,
        P.SET_OVER: MatchStatus.RUNNING,
        P.FINISHED: MatchStatus.ENDED,
        P.ENDED: MatchStatus.ENDED,
    }
    for phase, status in expected.items():
        m, _ = in_phase(phase)
        assert (m.phase, m.status, m.ended) == (phase, status, status is MatchStatus.ENDED)


def other_trial() -> PenaltyTrial:
    """A trial that is not the rules' own."""
    return PenaltyTrial(agents().config, 1, 0)


STEP_CALLS: dict[str, Callable[[MatchRules, PenaltyTrial | None], object]] = {
    "begin": lambda m, t: m.begin(),
    "next_trial": lambda m, t: m.next_trial(),
    "start_trial": lambda m, t: m.start_trial(0),
    "needs_inputs": lambda m, t: m.needs_inputs(0.0),
    "tick": lambda m, t: m.tick(t or other_trial(), 0.0),
    "trial_over": lambda m, t: m.trial_over(t or other_trial()),
    "finish": lambda m, t: m.finish(1.0),
    "set_end": lambda m, t: m.set_end(),
    "match_end": lambda m, t: m.match_end(None),
}

# Hand-listed: each step of the order that is illegal in each phase (not stopping).
ILLEGAL: dict[MatchPhase, tuple[str, ...]] = {
    P.WAITING: (
        "next_trial",
        "start_trial",
        "needs_inputs",
        "tick",
        "trial_over",
        "finish",
        "set_end",
        "match_end",
    ),
    P.BETWEEN_TRIALS: (
        "begin",
        "start_trial",
        "needs_inputs",
        "tick",
        "trial_over",
        "finish",
        "set_end",
        "match_end",
    ),
    P.TRIAL_DUE: (
        "begin",
        "next_trial",
        "needs_inputs",
        "tick",
        "trial_over",
        "finish",
        "set_end",
        "match_end",
    ),
    P.IN_TRIAL: ("begin", "next_trial", "start_trial", "finish", "set_end", "match_end"),
    P.SET_OVER: (
        "begin",
        "next_trial",
        "start_trial",
        "needs_inputs",
        "tick",
        "trial_over",
        "set_end",
        "match_end",
    ),
    P.FINISHED: (
        "begin",
        "next_trial",
        "start_trial",
        "needs_inputs",
        "tick",
        "trial_over",
        "finish",
    ),
    P.ENDED: (
        "begin",
        "next_trial",
        "start_trial",
        "needs_inputs",
        "tick",
        "trial_over",
        "finish",
        "set_end",
        "match_end",
    ),
}


@pytest.mark.parametrize(("phase", "step"), [(p, s) for p, steps in ILLEGAL.items() for s in steps])
def test_every_illegal_step_raises_naming_the_step_and_the_phase(
    phase: MatchPhase, step: str
) -> None:
    m, trial = in_phase(phase)
    with pytest.raises(IllegalStep) as e:
        STEP_CALLS[step](m, trial)
    assert (e.value.step, e.value.phase) == (step, phase)
    assert str(e.value).startswith(f"{step} is not a step of a match in phase '{phase.value}'")
    assert m.phase is phase  # nothing moved


def test_the_hand_list_and_the_table_agree() -> None:
    """The table allows exactly the steps the hand list does not call illegal, but for
    ``finish``: in the table for every phase before it, it also needs an end asked."""
    for phase, illegal in ILLEGAL.items():
        allowed = {s for s, phases in STEPS.items() if phase in phases} - {"finish"}
        assert allowed == set(STEPS) - set(illegal) - {"finish"}, phase


def test_a_step_in_its_phase_but_out_of_turn_raises_too() -> None:
    m, _ = in_phase(P.TRIAL_DUE)
    with pytest.raises(IllegalStep, match="trial 1 asked, trial 0 is due"):
        m.start_trial(1)
    m, trial = in_phase(P.IN_TRIAL)
    with pytest.raises(IllegalStep, match="the trial in play is not done"):
        m.trial_over(trial)  # type: ignore[arg-type]
    with pytest.raises(IllegalStep, match="not the trial in play"):
        m.tick(other_trial(), 0.0)
    m, _ = in_phase(P.BETWEEN_TRIALS)
    with pytest.raises(IllegalStep, match="no end was asked"):
        m.finish(1.0)


# --- the one way to end ------------------------------------------------------------------


def ended_by(reason: str) -> tuple[MatchRules, Client, list[Effect]]:
    """A running human-vs-agent match in trial 0, with a spectator, ended by ``reason``."""
    m = rules(keeper=HAG, settings=ServerSettings(static_dir=None, grace_s=3.0))
    a, w = Client("a"), Client("w")
    m.join_seat(S, "tok-s", a, "alice", False)
    m.add_spectator(w)
    m.begin()
    m.next_trial()
    m.start_trial(0)
    deliver(m.effects())
    m.end(reason)
    return m, w, deliver(m.effects())


@pytest.mark.parametrize(
    ("reason", "close"),
    [
        ("ended by operator", CloseCode.NORMAL),
        (SERVER_STOPPED, CloseCode.GOING_AWAY),
        (error_reason(TypeError("boom")), CloseCode.NORMAL),
        ("abandoned: striker seat empty past the 3 s grace", CloseCode.NORMAL),
    ],
)
def test_each_reason_ends_the_match_the_same_way(reason: str, close: int) -> None:
    m, w, rest = ended_by(reason)
    assert rest == [StopMatch()] and m.stopping and m.end_reason == reason
    assert m.phase is P.IN_TRIAL  # the trial in play is given up, not recorded
    assert m.next_trial() is None and m.phase is P.SET_OVER
    assert m.finish(ended_at=2.0) == reason
    m.set_end()  # the set is not complete: no set_end
    m.match_end(None)
    rest = deliver(m.effects())
    assert not any(isinstance(e, RecordTrial) for e in rest)
    assert [g["kind"] for g in w.got if g["type"] == "event"][-1] == "match_end"
    assert w.got[-1]["detail"] == {"reason": reason, "next_match": None}
    assert w.closed == close


def test_an_abandoned_seat_takes_the_same_path() -> None:
    m = rules(keeper=HAG, settings=ServerSettings(static_dir=None, grace_s=3.0))
    a = Client("a")
    m.join_seat(S, "tok-s", a, "alice", False)
    m.begin()
    m.next_trial()
    m.start_trial(0)
    m.release_seat(S, a, "left", now=10.0)
    m.effects()
    m.timer_fired(empty_timer(S), now=13.0)
    assert deliver(m.effects()) == [StopMatch()]
    assert m.end_reason == "abandoned: striker seat empty past the 3 s grace"


def test_the_last_trial_ends_the_set_by_the_same_path() -> None:
    m = rules(keeper=HAG, trials=1, time_limit_s=2.0)
    a = Client("a")
    m.join_seat(S, "tok-s", a, "alice", False)
    m.begin()
    m.next_trial()
    trial = m.start_trial(0)
    m.release_seat(S, a, "left", now=1.0)  # an empty seat's timer runs...
    play(m, trial)
    m.trial_over(trial)
    m.effects()
    assert m.next_trial() is None
    # ...and goes with the end, as for any other reason
    assert m.effects() == [CancelTimer(empty_timer(S)), StopMatch()]
    assert m.end_reason == SET_COMPLETE and m.finish(ended_at=3.0) == SET_COMPLETE


def test_the_first_reason_stays_and_an_end_after_the_finish_does_nothing() -> None:
    m, _, _ = ended_by("ended by operator")
    m.end(SERVER_STOPPED)
    assert m.end_reason == "ended by operator"
    m.effects()
    m.next_trial()
    m.finish(ended_at=1.0)
    m.end("too late")
    assert m.effects() == [] and m.end_reason == "ended by operator"


def test_an_end_while_waiting_lets_the_match_finish_at_once() -> None:
    m = rules()
    m.end("ended by operator")
    assert m.phase is P.WAITING and m.finish(ended_at=1.0) == "ended by operator"


# --- the clock and the token source, injected -----------------------------------------


def test_claims_take_their_tokens_from_the_injected_source() -> None:
    m = rules()
    m.seats[S].free()
    m.seats[K].free()
    assert (m.claim_seat(S), m.claim_seat(K)) == ("tok-0", "tok-1")
    again = rules()
    again.seats[S].free()
    assert again.claim_seat(S) == "tok-0"  # the same source, the same tokens
    assert again.claim_seat(S) == (409, "the striker seat is taken")  # no token drawn
    again.seats[K].free()
    assert again.claim_seat(K) == "tok-1"


def test_a_seat_budget_is_made_on_the_injected_clock() -> None:
    times = iter([42.0, 99.0])
    m = rules()
    m.clock = lambda: next(times)
    bucket, errors = m.seat_budget(S)
    assert bucket.at == 42.0 and errors.at == 42.0
    again = m.seat_budget(S)  # at 99.0, by another connection of the seat: the same budget
    assert again[0] is bucket and again[1] is errors and bucket.at == 42.0


def test_a_mirror_takes_the_worker_s_view_and_ends_by_the_same_path() -> None:
    """The lockstep worker's match, as the server mirrors it (server/lockstep_worker.py)."""
    m = agents()
    m.mirror(MatchStatus.RUNNING, 0, False, None)
    assert (m.phase, m.status) == (P.BETWEEN_TRIALS, MatchStatus.RUNNING)
    assert m.pause(now=1.0) is None and m.paused  # the operator's pause, on the mirror
    m.mirror(MatchStatus.RUNNING, 2, True, None)
    assert m.trial_index == 2 and m.paused
    m.end("ended by operator")
    m.mirror(MatchStatus.RUNNING, 2, True, None)  # a view sent before the worker ended
    assert not m.paused and m.stopping
    assert m.finish(ended_at=1.0) == "ended by operator" and m.ended
    m.mirror(MatchStatus.RUNNING, 2, False, None)
    assert m.phase is P.FINISHED  # an ended match stays ended
