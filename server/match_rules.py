"""The rules of one match: a state machine with no I/O (modelled on websockets' protocol.py).

``MatchRules`` holds the seats and their tokens, the spectators, the trial
sequence, the lockstep wait and the grace periods. It takes events, each with
the ``now`` of the caller's clock (``time.monotonic()`` on the server): a join,
a leave, an input, a tick that fell due, a timer that fired. It answers with
effects, plain data (``server.match_effects``) that ``effects()`` hands over:
messages to send to whom, timers to set or cancel, records to write. It never
sleeps, awaits, reads a clock or opens a socket, so a test drives it directly
with the ``now`` values it chooses.

The runner (``server.matches.Match``) owns the order in time: it waits for the
seats (``waiting_for_seats``), resets the agents off the loop, then for each
``next_trial`` sleeps the intermission, calls ``start_trial`` and, tick by tick,
``needs_inputs`` (lockstep: wait for ``TickDue``) and ``tick``; at the end,
``finish``, ``set_end`` and ``match_end``.

A human seat left empty in the running match for the grace period ends it
("abandoned: <role> seat empty past the <grace> s grace", ``seat_rules``): the
trial in play is not recorded. A trial is marked ``seat_held`` only if every
human seat had its player for all of it. A player may ``concede`` the trial in
play before the kick (outcome ``conceded``). An operator may ``pause`` the
running match (no tick is played and no trial starts) and ``resume`` it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial

from agents.base import Agent
from arena_core.geometry import DEFAULT_GEOMETRY, FieldGeometry
from arena_core.protocol import (
    Clock,
    CloseCode,
    ErrorCode,
    ErrorMsg,
    MatchCreate,
    MatchStatus,
    SeatKind,
)
from arena_core.rollout import agent_seed, trial_seed
from arena_core.tick import play_tick
from arena_core.trial import PenaltyTrial
from arena_core.types import Role, TrialConfig, TrialResult
from server import encoding, match_views
from server.match_effects import (
    DEADLINE,
    SERVER_STOPPED,
    SET_COMPLETE,
    CancelTimer,
    Close,
    Effect,
    Frame,
    Peer,
    RecordStart,
    RecordTrial,
    SetTimer,
    StopMatch,
    TickDue,
    empty_timer,
    grace_timer,
)
from server.record_types import TrialRow
from server.seat_rules import SeatRules
from server.seats import Seat
from server.settings import ServerSettings
from server.study_resume import SeenTrial, replay

ROLES = (Role.STRIKER, Role.KEEPER)


class MatchRules(SeatRules):
    def __init__(
        self,
        match_id: str,
        spec: MatchCreate,
        seats: dict[Role, Seat],
        settings: ServerSettings,
        config: TrialConfig,
        created_at: float,
        keep_traces: bool = True,
        geometry: FieldGeometry = DEFAULT_GEOMETRY,
    ) -> None:
        self.id = match_id
        self.spec = spec
        self.seats = seats
        self.settings = settings
        self.config = config
        self.geometry = geometry
        self.keep_traces = keep_traces
        self.lockstep = spec.clock is Clock.LOCKSTEP
        default_pause = 0.0 if self.lockstep else 2.0
        self.intermission_s = (
            spec.intermission_s if spec.intermission_s is not None else default_pause
        )
        self.spectators: set[Peer] = set()
        self.status = MatchStatus.WAITING
        self.created_at = created_at
        self.ended_at: float | None = None
        self.end_reason: str | None = None
        self.stopping = False  # end() was asked: no further tick or trial
        self.trial_index = 0
        self.trial: PenaltyTrial | None = None
        self.results: list[TrialResult] = []
        self._next_trial = 0
        self._waiting_inputs = False  # lockstep: a DEADLINE timer runs, TickDue to come
        self._limits = (settings.max_inputs_per_tick, config.control_dt)
        self._out: list[Effect] = []
        self._empty: set[Role] = set()
        self.seat_lost = False
        self.paused = False
        # A set continued from an earlier match (a study block resumed, server/study_resume.py):
        # trial i here is the set's trial first_trial + i (its seed too), and each seat's
        # agent is given its earlier trials, as it saw them, after its reset.
        self.first_trial = 0
        self.history: dict[Role, Sequence[SeenTrial]] = {}

    def effects(self) -> list[Effect]:
        """The effects queued since the last call, oldest first; the runner does them in order."""
        out, self._out = self._out, []
        return out

    # --- state --------------------------------------------------------------------------

    @property
    def waiting_for_seats(self) -> bool:
        return not all(s.connected for s in self.seats.values() if s.is_open)

    @property
    def current_tick(self) -> int:
        """The tick of the trial being played (or the last one), 0 before any."""
        return self.trial.tick if self.trial is not None else 0

    # --- the set ------------------------------------------------------------------------

    def begin(self) -> list[Callable[[], None]]:
        """Every open seat has joined: the match runs. Returns the agents' resets, which
        the runner calls off the event loop (a BIS reset is 5-20 ms of numpy)."""
        self.status = MatchStatus.RUNNING
        self._out.append(RecordStart())
        seed = self.spec.seed
        return [
            partial(self._reset_agent, s.agent, s.role, agent_seed(seed, s.role))
            for s in self.seats.values()
            if s.agent is not None
        ]

    def _reset_agent(self, agent: Agent, role: Role, seed: int) -> None:
        agent.reset(self.geometry, role, seed)
        replay(agent, self.history.get(role, ()))

    def next_trial(self) -> int | None:
        """The index of the trial to play next; None when the set is over (or ending)."""
        if self.stopping:
            return None
        i = self._next_trial
        if i >= self.spec.trials:
            self.end_reason = SET_COMPLETE
            return None
        self._next_trial = i + 1
        self.trial_index = i
        return i

    def start_trial(self, index: int) -> PenaltyTrial:
        seed = trial_seed(self.spec.seed, self.first_trial + index)
        trial = PenaltyTrial(self.config, seed, index, self.geometry)
        self.trial = trial
        self.seat_lost = any(
            s.kind is SeatKind.HUMAN and not s.connected for s in self.seats.values()
        )
        for seat in self.seats.values():
            seat.new_trial()
            if seat.agent is not None:
                seat.agent.start_trial(self.first_trial + index)
        detail = {
            "index": index,
            "trial_seed": seed,
            "set_seed": self.spec.seed,
            "agent_seeds": match_views.agent_seeds(self.spec.seed),
            "time_limit_s": self.config.time_limit_s,
        }
        self._broadcast(encoding.event("trial_start", index, 0, 0.0, detail))
        self._send_frames(trial)
        return trial

    def _welcome_text(self, role: Role | None, resumed: bool, with_state: bool) -> str:
        return match_views.welcome_text(self, role, resumed, with_state)

    def timer_fired(self, key: str, now: float) -> None:
        if key.startswith("empty:"):
            self._empty_over(key)
        elif key != DEADLINE:
            self._grace_over(key)
        elif self._waiting_inputs:
            self._waiting_inputs = False
            self._out.append(TickDue())

    def needs_inputs(self, now: float) -> bool:
        """Lockstep: whether the current tick waits for inputs; if so a ``TickDue`` follows
        (when the last input arrives, a seat drops, the match ends or the deadline passes)."""
        trial = self.trial
        if trial is None or not self._awaited(trial.tick):
            return False
        self._waiting_inputs = True
        self._out.append(SetTimer(DEADLINE, now + self.spec.lockstep_deadline_s))
        return True

    def _awaited(self, tick: int) -> list[Seat]:
        return [
            s for s in self.seats.values() if s.is_open and s.connected and not s.answered(tick)
        ]

    def _wake(self) -> None:
        if not self._waiting_inputs:
            return
        trial = self.trial
        if trial is None or self.stopping or trial.done or not self._awaited(trial.tick):
            self._waiting_inputs = False
            self._out.append(CancelTimer(DEADLINE))
            self._out.append(TickDue())

    def tick(self, trial: PenaltyTrial, now: float) -> None:
        """Play one tick of ``trial`` at ``now``; then ``trial_over`` once ``trial.done``."""
        self._tick(trial, now)

    def _tick(self, trial: PenaltyTrial, now: float) -> None:
        if trial.done or self.paused:  # a tick that fell due as the operator paused: not played
            return
        tick = trial.tick
        s, k = self.seats[Role.STRIKER], self.seats[Role.KEEPER]
        # The order of a tick is the core's (arena_core/tick.py), as in-process: a seat's
        # agent acts there; an open seat's input for the tick is what its clock allows.
        hold = self.settings.hold_s
        lock = self.lockstep
        sa = s.agent if s.agent is not None else s.action_for_tick(tick, now, lock, hold)
        ka = k.agent if k.agent is not None else k.action_for_tick(tick, now, lock, hold)
        played = play_tick(trial, sa, ka, (s.notes, k.notes))
        s.notes.clear()
        k.notes.clear()
        for note_tick, role, data in played.annotations:
            self._to_watchers(encoding.annotation(self.trial_index, note_tick, role, data))
        if s.agent is not None:
            s.applied = played.striker_action
        if k.agent is not None:
            k.applied = played.keeper_action
        for e in played.events:
            self._broadcast(encoding.core_event(self.trial_index, e))
        if self.lockstep:
            for role in ROLES:
                seat = self.seats[role]
                if seat.is_open and seat.connected and not seat.answered(tick):
                    self._broadcast(
                        encoding.event(
                            "input_missed",
                            self.trial_index,
                            tick,
                            tick * self.config.control_dt,
                            {"role": role.value, "misses": seat.misses},
                        )
                    )
        if not trial.done:
            self._send_frames(trial)

    def trial_over(self, trial: PenaltyTrial) -> None:
        result = trial.result()
        self.results.append(result)
        outcome = result.outcome
        for seat in self.seats.values():
            if seat.agent is not None:
                seat.agent.end_trial(outcome)
        misses = {r.value: self.seats[r].misses for r in ROLES}
        humans = tuple(r.value for r in ROLES if self.seats[r].kind is SeatKind.HUMAN)
        held = not self.seat_lost
        row = TrialRow(self.id, result, trial.trace, misses, humans, self.keep_traces, held)
        self._out.append(RecordTrial(row, result, misses))

    # --- the players' and the operator's commands ------------------------------------------

    def concede(self, role: Role, now: float) -> ErrorMsg | None:
        """``role`` gives the trial in play up: outcome ``conceded`` (a match_events row
        ``concede``); refused with no trial in play, while paused, or after the kick."""
        trial = self.trial
        if trial is None or trial.done or self.stopping:
            return _not_now("no trial is in play")
        if self.paused:
            return _not_now("the match is paused")
        if trial.referee.kick_command_t is not None:
            return _not_now("the ball is in play: the trial ends by itself")
        self._seat_event("concede", {"role": role.value})
        for e in trial.concede(role):
            self._broadcast(encoding.core_event(self.trial_index, e))
        self._wake()
        return None

    def pause(self, now: float, note: str = "") -> str | None:
        """Pause the running match (no tick, no trial start): None, or why not."""
        if self.status is not MatchStatus.RUNNING or self.stopping:
            return "only a running match can be paused"
        if self.paused:
            return "the match is paused already"
        self.paused = True
        self._seat_event("match_paused", {"by": "operator", "note": note})
        return None

    def resume(self, now: float) -> str | None:
        if not self.paused:
            return "the match is not paused"
        self.paused = False
        self._seat_event("match_resumed", {"by": "operator"})
        for role in self._empty:  # a seat left empty meanwhile: its grace starts now
            self._out.append(SetTimer(empty_timer(role), now + self.settings.grace_s))
        return None

    def trial_recorded(self, result: TrialResult, misses: dict[str, int]) -> None:
        """The record writer committed the trial: say so to every client."""
        detail = {"result": result.to_json(), "misses": misses}
        self._broadcast(encoding.event("trial_recorded", result.index, 0, 0.0, detail))

    # --- ending -------------------------------------------------------------------------

    def end(self, reason: str) -> None:
        """Stop the match at once (an unfinished trial is not recorded)."""
        if self.end_reason is None:
            self.end_reason = reason
        self.stopping = True
        self.paused = False
        for role in self._empty:
            self._out.append(CancelTimer(empty_timer(role)))
        self._empty.clear()
        self._out.append(StopMatch())
        self._wake()

    def finish(self, ended_at: float) -> str:
        """The set is over: no more ticks. The end reason; ``set_end`` and ``match_end`` next."""
        self.status = MatchStatus.ENDED
        self.ended_at = ended_at
        self.trial = None
        return self.end_reason or "ended"

    def set_end(self) -> None:
        if self.end_reason != SET_COMPLETE:
            return
        goals = sum(r.outcome.value == "goal" for r in self.results)
        detail = {"results": [r.to_json() for r in self.results], "goals": goals}
        self._broadcast(encoding.event("set_end", self.trial_index, 0, 0.0, detail))

    def match_end(self, next_match: str | None) -> None:
        """``match_end`` to every client, the grace timers cancelled, every connection closed."""
        reason = self.end_reason or "ended"
        detail: dict[str, object] = {"reason": reason, "next_match": next_match}
        self._broadcast(encoding.event("match_end", self.trial_index, 0, 0.0, detail))
        for role, seat in self.seats.items():
            if seat.in_grace:
                seat.in_grace = False
                self._out.append(CancelTimer(grace_timer(role)))
        # A server that stops says so with 1001 (going away), after match_end.
        stopped = reason == SERVER_STOPPED
        code = CloseCode.GOING_AWAY if stopped else CloseCode.NORMAL
        why = "server shutting down" if stopped else "match over"
        self._out.extend(Close(c, code, why) for c in self.clients())

    # --- sending ------------------------------------------------------------------------

    def _send_frames(self, trial: PenaltyTrial) -> None:
        left = match_views.time_left(self, trial)
        state_text: str | None = None
        out = self._out
        for role in ROLES:
            seat = self.seats[role]
            c = seat.client
            if c is None:
                continue
            obs = trial.observation(role)
            out.append(
                Frame(
                    c,
                    encoding.observation_frame(self.trial_index, obs, left, seat.ack_seq),
                    "observation",
                )
            )
            if seat.with_state:
                state_text = state_text or self._state_text(trial, left)
                out.append(Frame(c, state_text, "state"))
        if self.spectators:
            state_text = state_text or self._state_text(trial, left)
            out.extend(Frame(c, state_text, "state") for c in self.spectators)

    def _state_text(self, trial: PenaltyTrial, left: float) -> str:
        s, k = self.seats[Role.STRIKER], self.seats[Role.KEEPER]
        return encoding.state_frame(
            self.trial_index, trial.state(), left, (s.applied, k.applied), (s.ack_seq, k.ack_seq)
        )


def _not_now(message: str) -> ErrorMsg:
    return ErrorMsg(code=ErrorCode.NOT_NOW, message=message, ref="concede")
