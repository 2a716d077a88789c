"""The match rules driven directly, with no socket, loop or clock: each event has the ``now``
the test chooses, and the test reads the effects the rules ask for (server/match_rules.py)."""

from __future__ import annotations

import itertools
import json
from typing import Any

from agents import registry
from arena_core.protocol import (
    ActionMsg,
    Clock,
    CloseCode,
    ErrorCode,
    Input,
    MatchCreate,
    MatchStatus,
    SeatKind,
    SeatSpec,
)
from arena_core.rollout import iter_set
from arena_core.trace import COLUMNS, Trace
from arena_core.types import Role
from server.match_config import trial_config_for
from server.match_effects import (
    DEADLINE,
    SET_COMPLETE,
    CancelTimer,
    Close,
    Effect,
    Frame,
    RecordEvent,
    RecordStart,
    RecordTrial,
    Send,
    SetTimer,
    StopMatch,
    TickDue,
    empty_timer,
    grace_timer,
)
from server.match_rules import MatchRules
from server.roster import Refusal
from server.seats import Seat
from server.settings import ServerSettings

S, K = Role.STRIKER, Role.KEEPER
HUMAN = SeatSpec(kind=SeatKind.HUMAN)


class Client:
    """A peer as the runner would deliver to it: the messages it was sent, how it closed."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.got: list[dict[str, Any]] = []
        self.frames: list[tuple[str, dict[str, Any]]] = []
        self.closed: int | None = None

    def event(self, text: str) -> None:
        self.got.append(json.loads(text))

    def frame(self, text: str, kind: str) -> None:
        self.frames.append((kind, json.loads(text)))

    def close(self, code: int, reason: str = "") -> None:
        self.closed = code

    async def wait_closed(self, timeout: float = 5.0) -> None:
        return None

    def kinds(self) -> list[str]:
        """Each event's type, and for ``event`` messages its kind (``event:seat_joined``)."""
        return [m["type"] + (":" + m["kind"] if m["type"] == "event" else "") for m in self.got]


def deliver(effects: list[Effect]) -> list[Effect]:
    """Do the sending part of the effects, as the runner does; return the rest, in order."""
    rest: list[Effect] = []
    for e in effects:
        if isinstance(e, Send):
            for p in e.peers:
                p.event(e.text)
        elif isinstance(e, Frame):
            e.peer.frame(e.text, e.kind)
        elif isinstance(e, Close):
            e.peer.close(e.code, e.reason)
        else:
            rest.append(e)
    return rest


def seat(role: Role, spec: SeatSpec, token: str) -> Seat:
    if spec.kind is SeatKind.AGENT:
        assert spec.agent is not None
        return Seat(role, spec.kind, spec.agent, agent=registry.make_agent(spec.agent, role))
    return Seat(role, spec.kind, spec.agent, token=token)


def rules(
    striker: SeatSpec = HUMAN,
    keeper: SeatSpec = HUMAN,
    settings: ServerSettings | None = None,
    **spec: Any,
) -> MatchRules:
    body = MatchCreate(striker=striker, keeper=keeper, **spec)
    seats = {S: seat(S, striker, "tok-s"), K: seat(K, keeper, "tok-k")}
    s = settings or ServerSettings(static_dir=None, grace_s=10.0)
    tokens = (f"tok-{i}" for i in itertools.count())
    return MatchRules(
        "m_test",
        body,
        seats,
        s,
        trial_config_for(body),
        created_at=1000.0,
        clock=lambda: 0.0,
        new_token=lambda: next(tokens),
    )


def inp(seq: int, tick: int, dx: float = 0.0) -> Input:
    return Input(type="input", seq=seq, tick=tick, action=ActionMsg(dx=dx))


def test_a_join_needs_the_seats_token_and_gets_its_welcome_first() -> None:
    m = rules()
    a = Client("a")
    assert m.join_seat(S, "wrong", a, "a", False) == Refusal(
        ErrorCode.BAD_TOKEN, "missing or wrong seat token", CloseCode.BAD_TOKEN
    )
    assert m.join_seat(S, None, a, "a", False) == Refusal(
        ErrorCode.BAD_TOKEN, "missing or wrong seat token", CloseCode.BAD_TOKEN
    )
    assert m.effects() == []  # a refusal sends nothing itself: the connection closes
    assert m.join_seat(S, "tok-s", a, "alice", False) is False  # not a resumption
    rest = deliver(m.effects())
    assert a.kinds() == ["welcome", "event:seat_joined"]
    assert a.got[0]["role"] == "striker" and a.got[0]["resumed"] is False
    assert rest == [RecordEvent(0, 0, "seat_joined", {"role": "striker", "client": "alice"})]
    assert m.waiting_for_seats  # the keeper has not joined
    assert m.join_seat(K, "tok-k", Client("b"), "bob", False) is False
    assert not m.waiting_for_seats
    assert m.seats[S].info().claimed and m.seats[S].info().connected


def test_an_agent_seat_cannot_be_joined() -> None:
    m = rules(keeper=SeatSpec(kind=SeatKind.AGENT, agent="hag"))
    got = m.join_seat(K, "tok-k", Client("x"), "x", False)
    assert got == Refusal(ErrorCode.BAD_TOKEN, "the keeper is played by the server", 4001)


def test_a_second_connection_takes_the_seat_over_and_the_first_is_closed() -> None:
    m = rules()
    old, new = Client("old"), Client("new")
    m.join_seat(S, "tok-s", old, "p", False)
    deliver(m.effects())
    assert m.join_seat(S, "tok-s", new, "p", True) is True  # resumed: it had joined before
    deliver(m.effects())
    assert old.got[-1]["type"] == "error" and old.got[-1]["code"] == "replaced"
    assert old.closed == CloseCode.REPLACED
    assert new.kinds() == ["welcome", "event:seat_resumed"]
    assert m.roster.holds_seat(S, new) and not m.roster.holds_seat(S, old)
    m.leave_seat(S, old, 5.0)  # the old connection's drop arrives late: nothing happens
    assert m.effects() == [] and m.roster.holds_seat(S, new)


def test_a_dropped_seat_is_kept_for_the_grace_period_then_freed() -> None:
    m = rules(settings=ServerSettings(static_dir=None, grace_s=3.0))
    a, watcher = Client("a"), Client("w")
    m.join_seat(S, "tok-s", a, "alice", False)
    m.add_spectator(watcher)
    deliver(m.effects())
    m.leave_seat(S, a, now=20.0)
    rest = deliver(m.effects())
    assert watcher.kinds()[-1] == "event:seat_dropped"
    assert SetTimer(grace_timer(S), 23.0) in rest
    assert m.seats[S].token == "tok-s"  # still held
    m.timer_fired(grace_timer(S), now=23.0)
    rest = deliver(m.effects())
    assert watcher.got[-1]["detail"] == {
        "role": "striker",
        "client": "alice",
        "reason": "grace_expired",
    }
    assert m.seats[S].token is None and not m.seats[S].info().claimed
    assert isinstance(m.join_seat(S, "tok-s", Client("late"), "x", False), Refusal)


def test_rejoining_within_grace_cancels_its_timer_and_resumes() -> None:
    m = rules(settings=ServerSettings(static_dir=None, grace_s=3.0))
    a, b = Client("a"), Client("b")
    m.join_seat(S, "tok-s", a, "alice", False)
    m.leave_seat(S, a, now=20.0)
    m.effects()
    assert m.join_seat(S, "tok-s", b, "alice", False) is True
    rest = deliver(m.effects())
    assert rest[0] == CancelTimer(grace_timer(S))
    assert b.kinds() == ["welcome", "event:seat_resumed"]
    m.timer_fired(grace_timer(S), now=23.0)  # a timer the runner could not cancel in time
    assert m.effects() == [] and m.seats[S].token == "tok-s"


def test_leaving_on_purpose_frees_the_seat_at_once() -> None:
    m = rules()
    a, b = Client("a"), Client("b")
    m.join_seat(S, "tok-s", a, "alice", False)
    m.join_seat(K, "tok-k", b, "bob", False)
    deliver(m.effects())
    a.got.clear()
    b.got.clear()
    m.release_seat(S, a, "left")
    rest = deliver(m.effects())
    assert not any(isinstance(e, SetTimer) for e in rest)  # no grace: freed, not dropped
    # the one left in the match hears the seat freed (not dropped); the leaver nothing more
    assert b.kinds() == ["event:seat_freed"]
    assert b.got[0]["detail"] == {"role": "striker", "client": "alice", "reason": "left"}
    assert a.got == []
    assert m.seats[S].token is None


def lockstep_pair(deadline: float = 0.5) -> tuple[MatchRules, Client, Client]:
    m = rules(clock=Clock.LOCKSTEP, lockstep_deadline_s=deadline, trials=1)
    a, b = Client("a"), Client("b")
    m.join_seat(S, "tok-s", a, "a", False)
    m.join_seat(K, "tok-k", b, "b", False)
    assert m.begin() == []  # no agents to reset
    assert m.next_trial() == 0
    m.start_trial(0)
    deliver(m.effects())
    return m, a, b


def test_lockstep_waits_for_both_inputs_then_the_tick_is_due() -> None:
    m, a, _ = lockstep_pair()
    assert a.frames[-1][0] == "observation" and a.frames[-1][1]["tick"] == 0
    assert m.needs_inputs(now=100.0)
    assert m.effects() == [SetTimer(DEADLINE, 100.5)]
    assert m.take_input(S, inp(1, 0, dx=0.5), 100.1) is None
    assert m.effects() == []  # the keeper's input is still awaited
    assert m.take_input(K, inp(1, 0), 100.2) is None
    assert m.effects() == [CancelTimer(DEADLINE), TickDue()]
    trial = m.trial
    assert trial is not None
    m.tick(trial, 100.2)
    deliver(m.effects())
    assert trial.tick == 1 and trial.trace.rows[0][COLUMNS.index("striker_action_dx")] == 0.5
    assert m.seats[S].misses == 0 and a.frames[-1][1]["tick"] == 1


def test_a_lockstep_deadline_plays_the_tick_with_the_last_input_and_counts_misses() -> None:
    m, a, _ = lockstep_pair(deadline=0.25)
    assert m.take_input(S, inp(1, 0), 10.0) is None
    m.needs_inputs(now=10.0)  # the striker answered: only the keeper is awaited
    assert m.effects() == [SetTimer(DEADLINE, 10.25)]
    m.timer_fired(DEADLINE, now=10.25)
    assert m.effects() == [TickDue()]
    m.timer_fired(DEADLINE, now=10.3)  # a second firing is ignored
    assert m.effects() == []
    trial = m.trial
    assert trial is not None
    m.tick(trial, 10.25)
    deliver(m.effects())
    missed = [g for g in a.got if g.get("kind") == "input_missed"]
    assert [g["detail"] for g in missed] == [{"role": "keeper", "misses": 1}]
    assert m.seats[K].total_misses == 1 and m.seats[S].total_misses == 0


def test_a_drop_or_an_end_releases_a_lockstep_wait() -> None:
    m, _, b = lockstep_pair()
    m.needs_inputs(now=1.0)
    m.effects()
    m.leave_seat(K, b, now=1.1)
    effects = m.effects()
    assert TickDue() not in effects  # the striker is still awaited
    m.end("ended by admin")
    # the keeper's abandonment timer goes, the runner stops, the lockstep wait ends
    assert m.effects() == [
        CancelTimer(empty_timer(K)),
        StopMatch(),
        CancelTimer(DEADLINE),
        TickDue(),
    ]
    assert m.next_trial() is None and m.end_reason == "ended by admin"


def test_inputs_beyond_the_rate_limit_are_refused() -> None:
    m = rules(settings=ServerSettings(static_dir=None, max_inputs_per_tick=2))
    m.join_seat(S, "tok-s", Client("a"), "a", False)
    m.join_seat(K, "tok-k", Client("b"), "b", False)
    m.begin()
    m.next_trial()
    m.start_trial(0)  # inputs for the trial's current tick: never stale (server/seats.py)
    m.effects()
    assert m.take_input(S, inp(1, 0), 5.0) is None
    assert m.take_input(S, inp(2, 0), 5.001) is None
    err = m.take_input(S, inp(3, 0), 5.002)
    assert err is not None and err.code is ErrorCode.RATE_LIMITED
    # one control period later the window is new
    assert m.take_input(S, inp(4, 0), 5.0 + m.config.control_dt + 0.001) is None


def test_the_spectator_limit_and_a_spectators_frames() -> None:
    m = rules(settings=ServerSettings(static_dir=None, max_connections_per_match=2))
    w1, w2 = Client("1"), Client("2")
    assert m.roster.spectators_full() is None
    m.add_spectator(w1)
    m.add_spectator(w2)
    deliver(m.effects())
    assert m.roster.spectators_full() == "this match has 2 spectators (limit)"
    assert w2.got[0]["type"] == "welcome" and w2.got[0]["match"]["spectators"] == 2
    m.remove_spectator(w1)
    assert m.roster.spectators_full() is None
    a = Client("a")
    m.join_seat(S, "tok-s", a, "a", False)
    m.join_seat(K, "tok-k", Client("b"), "b", False)
    m.begin()
    m.next_trial()
    m.start_trial(0)
    deliver(m.effects())
    assert [k for k, _ in w2.frames] == ["state"] and w1.frames == []
    assert [k for k, _ in a.frames] == ["observation"]  # not with_state


def test_a_set_of_agents_plays_the_in_process_trials_and_ends() -> None:
    striker, keeper = (
        SeatSpec(kind=SeatKind.AGENT, agent="feint"),
        SeatSpec(kind=SeatKind.AGENT, agent="hag"),
    )
    m = rules(striker, keeper, clock=Clock.LOCKSTEP, trials=2, seed=7, time_limit_s=20.0)
    watcher = Client("w")
    m.add_spectator(watcher)
    assert not m.waiting_for_seats
    for reset in m.begin():
        reset()
    assert m.effects()[-1] == RecordStart()
    rows: list[RecordTrial] = []
    now = 0.0
    while (i := m.next_trial()) is not None:
        trial = m.start_trial(i)
        while not trial.done:
            assert not m.needs_inputs(now)  # nothing to wait for
            m.tick(trial, now)
            now += 0.02
        m.trial_over(trial)
        rows += [e for e in deliver(m.effects()) if isinstance(e, RecordTrial)]
    assert m.end_reason == SET_COMPLETE
    expected = iter_set(
        registry.make_agent("feint", S), registry.make_agent("hag", K), 2, 7, m.config
    )
    for row, played in zip(rows, expected, strict=True):
        assert row.result == played.result
        assert isinstance(row.row.trace, Trace)  # packed only in the lockstep worker
        assert row.row.trace.flat == played.trace.flat
    m.trial_recorded(rows[0].result, rows[0].misses)
    assert m.finish(ended_at=2000.0) == SET_COMPLETE and m.status is MatchStatus.ENDED
    m.set_end()
    m.match_end("m_next")
    deliver(m.effects())
    kinds = watcher.kinds()
    assert kinds[-3:] == ["event:trial_recorded", "event:set_end", "event:match_end"]
    assert watcher.got[-1]["detail"] == {"reason": SET_COMPLETE, "next_match": "m_next"}
    assert watcher.closed == CloseCode.NORMAL
    assert kinds.count("event:trial_start") == 2


def test_a_claim_mints_a_new_token_for_a_free_open_seat_only() -> None:
    m = rules(keeper=SeatSpec(kind=SeatKind.AGENT, agent="hag"))
    assert m.claim_seat(K) == (400, "the keeper seat is played by the server")
    a = Client("a")
    m.join_seat(S, "tok-s", a, "a", False)
    assert m.claim_seat(S) == (409, "the striker seat is taken")
    m.release_seat(S, a, "left")
    token = m.claim_seat(S)
    assert token == "tok-0"  # the injected token source's first
    assert m.claim_seat(S) == (409, "the striker seat is taken")  # claimed, not yet joined
    assert m.join_seat(S, token, Client("b"), "b", False) is False


def test_a_seat_that_opted_out_of_observations_gets_state_frames_only() -> None:
    # A page joins with observations: false (and with_state): the rules make it no
    # observation frame at all (not one to be dropped later), the other seat keeps its own.
    m = rules(clock="lockstep")
    page, bot = Client("page"), Client("bot")
    m.join_seat(S, "tok-s", page, "page", True, False)
    m.join_seat(K, "tok-k", bot, "bot", False)
    m.begin()
    m.next_trial()
    m.start_trial(0)
    effects = m.effects()
    kinds = [(e.peer, e.kind) for e in effects if isinstance(e, Frame)]
    assert kinds == [(page, "state"), (bot, "observation")]  # the roles' order: striker first
    deliver(effects)
    assert [k for k, _ in page.frames] == ["state"] and page.frames[0][1]["tick"] == 0
