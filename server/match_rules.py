"""The rules of one match: a state machine with no I/O (modelled on websockets' protocol.py).

``MatchRules`` is the one class of a match's rules. Its state is explicit: a
``MatchPhase``, plus two flags an operator or an event may raise in any phase of
play, ``paused`` and ``stopping`` (an end was asked). It takes events, each with
the ``now`` of the caller's clock: a join, a leave, an input, a tick that fell
due, a timer that fired. It answers with effects, plain data
(``server.match_effects``) that ``effects()`` hands over: messages to send to
whom, timers to set or cancel, records to write. It never sleeps, awaits, reads a
clock or opens a socket, and its clock and token source are given to it
(``clock``, ``new_token``: the runner gives ``time.monotonic`` and
``server.matches.new_token``), so a test drives it directly with the ``now``
values and tokens it chooses. Who holds the seats and who watches is its
``roster`` (``server.roster.Roster``).

The order of a match is the phase table (``STEPS``); a step out of it raises
``IllegalStep``:

    WAITING --begin--> BETWEEN_TRIALS --next_trial--> TRIAL_DUE --start_trial--> IN_TRIAL
    IN_TRIAL --tick* ... trial_over--> BETWEEN_TRIALS --next_trial (set over)--> SET_OVER
    (any phase but FINISHED/ENDED, once an end was asked) --finish--> FINISHED
    FINISHED --set_end, match_end--> ENDED

A match ends one way, ``end(reason)``: the set complete (``next_trial`` says it),
a human seat abandoned, an operator's end, the server's stop, a crash (the runner
ends it with ``error_reason``). The first reason given is kept.

A human seat left empty in the running match for the grace period ends it
("abandoned: <role> seat empty past the <grace> s grace"): the trial in play is
not recorded. A trial is marked ``seat_held`` only if every human seat had its
player for all of it. A player may ``concede`` the trial in play before the kick
(outcome ``conceded``). An operator may ``pause`` the running match (no tick is
played and no trial starts) and ``resume`` it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from enum import Enum
from functools import partial

from agents.base import Agent
from arena_core.geometry import DEFAULT_GEOMETRY, FieldGeometry
from arena_core.protocol import (
    ClientAnnotation,
    Clock,
    CloseCode,
    ErrorCode,
    ErrorMsg,
    Input,
    MatchCreate,
    MatchStatus,
    SeatKind,
)
from arena_core.rollout import agent_seed, trial_seed
from arena_core.tick import play_tick
from arena_core.trial import PenaltyTrial
from arena_core.types import Role, TrialConfig, TrialResult
from server import encoding, match_views
from server.admission import Bucket, DecayingCount
from server.match_effects import (
    DEADLINE,
    SERVER_STOPPED,
    SET_COMPLETE,
    CancelTimer,
    Close,
    Effect,
    Frame,
    Peer,
    RecordEvent,
    RecordStart,
    RecordTrial,
    Send,
    SetTimer,
    StopMatch,
    TickDue,
    abandoned_reason,
)
from server.record_types import TrialRow
from server.roster import Refusal, Roster
from server.seats import Seat
from server.settings import ServerSettings
from server.study_resume import SeenTrial, replay

ROLES = (Role.STRIKER, Role.KEEPER)


class MatchPhase(Enum):
    WAITING = "waiting"  # the open seats are being taken: begin next
    BETWEEN_TRIALS = "between trials"  # running: next_trial next
    TRIAL_DUE = "trial due"  # next_trial named the trial: start_trial next
    IN_TRIAL = "in trial"  # tick until the trial is done, then trial_over
    SET_OVER = "set over"  # no trial follows: finish next
    FINISHED = "finished"  # finish done: set_end (if the set is complete), match_end
    ENDED = "ended"  # match_end sent, every connection closed


P = MatchPhase
_PLAY = frozenset({P.BETWEEN_TRIALS, P.TRIAL_DUE, P.IN_TRIAL})
# The phases each step of the order may be taken in; every other step (joins, inputs,
# timers, the operator's commands) may come in any phase and answers for itself.
STEPS: dict[str, frozenset[MatchPhase]] = {
    "begin": frozenset({P.WAITING}),
    "next_trial": frozenset({P.BETWEEN_TRIALS}),  # and, once stopping, TRIAL_DUE / IN_TRIAL
    "start_trial": frozenset({P.TRIAL_DUE}),
    "needs_inputs": frozenset({P.IN_TRIAL}),
    "tick": frozenset({P.IN_TRIAL}),
    "trial_over": frozenset({P.IN_TRIAL}),  # once the trial is done
    "finish": frozenset(set(P) - {P.FINISHED, P.ENDED}),  # once stopping
    "set_end": frozenset({P.FINISHED}),
    "match_end": frozenset({P.FINISHED}),
}


class IllegalStep(RuntimeError):
    """A step of the match's order taken out of its phase (a bug of the caller)."""

    def __init__(self, step: str, phase: MatchPhase, why: str = "") -> None:
        allowed = ", ".join(sorted(p.value for p in STEPS.get(step, ())))
        text = f"{step} is not a step of a match in phase {phase.value!r}"
        super().__init__(text + (f": {why}" if why else f" (only in: {allowed})"))
        self.step = step
        self.phase = phase


class MatchRules:
    def __init__(
        self,
        match_id: str,
        spec: MatchCreate,
        seats: dict[Role, Seat],
        settings: ServerSettings,
        config: TrialConfig,
        created_at: float,
        *,
        clock: Callable[[], float],
        new_token: Callable[[], str],
        keep_traces: bool = True,
        geometry: FieldGeometry = DEFAULT_GEOMETRY,
    ) -> None:
        self.id = match_id
        self.spec = spec
        self.settings = settings
        self.config = config
        self.geometry = geometry
        self.keep_traces = keep_traces
        self.clock = clock  # seconds, the clock of every ``now`` (time.monotonic on the server)
        self.new_token = new_token
        self.lockstep = spec.clock is Clock.LOCKSTEP
        default_pause = 0.0 if self.lockstep else 2.0
        self.intermission_s = (
            spec.intermission_s if spec.intermission_s is not None else default_pause
        )
        self._out: list[Effect] = []
        self.roster = Roster(seats, settings, self._out)
        self.seats = seats
        self.spectators = self.roster.spectators
        self.phase = MatchPhase.WAITING
        self.created_at = created_at
        self.ended_at: float | None = None
        self.end_reason: str | None = None  # set once, by end(): the match is stopping
        self.paused = False
        self.trial_index = 0
        self.trial: PenaltyTrial | None = None
        self.results: list[TrialResult] = []
        self._next_trial = 0
        self._waiting_inputs = False  # lockstep: a DEADLINE timer runs, TickDue to come
        self._limits = (settings.max_inputs_per_tick, config.control_dt)
        self.seat_lost = False  # a human seat was empty at some moment of the current trial
        # A set continued from an earlier match (a study block resumed, server/study_resume.py):
        # trial i here is the set's trial first_trial + i (its seed too), and each seat's
        # agent is given its earlier trials, as it saw them, after its reset.
        self.first_trial = 0
        self.history: dict[Role, Sequence[SeenTrial]] = {}

    def effects(self) -> list[Effect]:
        """The effects queued since the last call, oldest first; the runner does them in order."""
        out = self._out[:]
        self._out.clear()  # the roster queues onto the same list
        return out

    # --- state --------------------------------------------------------------------------

    @property
    def status(self) -> MatchStatus:
        if self.phase is P.WAITING:
            return MatchStatus.WAITING
        if self.phase in (P.FINISHED, P.ENDED):
            return MatchStatus.ENDED
        return MatchStatus.RUNNING

    @property
    def ended(self) -> bool:
        return self.phase in (P.FINISHED, P.ENDED)

    @property
    def stopping(self) -> bool:
        """An end was asked (``end``): no further trial starts."""
        return self.end_reason is not None

    @property
    def waiting_for_seats(self) -> bool:
        return not all(s.connected for s in self.seats.values() if s.is_open)

    @property
    def current_tick(self) -> int:
        """The tick of the trial being played (or the last one), 0 before any."""
        return self.trial.tick if self.trial is not None else 0

    def _step(self, step: str, why: str = "") -> None:
        """Raise ``IllegalStep`` unless ``step`` may be taken in the current phase."""
        if self.phase not in STEPS[step] or why:
            raise IllegalStep(step, self.phase, why)

    def _live_tick(self) -> int | None:
        trial = self.trial
        return trial.tick if trial is not None and not trial.done else None

    # --- the set ------------------------------------------------------------------------

    def begin(self) -> list[Callable[[], None]]:
        """Every open seat has joined: the match runs. Returns the agents' resets, which
        the runner calls off the event loop (a BIS reset is 5-20 ms of numpy)."""
        self._step("begin")
        self.phase = P.BETWEEN_TRIALS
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
        """The index of the trial to play next; None when the set is over (the last trial
        played: the match ends, ``SET_COMPLETE``) or ending (then also from a trial given up)."""
        if not (self.stopping and self.phase in (P.TRIAL_DUE, P.IN_TRIAL)):
            self._step("next_trial")
        if not self.stopping and self._next_trial >= self.spec.trials:
            self.end(SET_COMPLETE)
        if self.stopping:
            self.phase = P.SET_OVER
            return None
        i = self._next_trial
        self._next_trial = i + 1
        self.trial_index = i
        self.phase = P.TRIAL_DUE
        return i

    def start_trial(self, index: int) -> PenaltyTrial:
        self._step("start_trial")
        if index != self.trial_index:
            self._step("start_trial", f"trial {index} asked, trial {self.trial_index} is due")
        self.phase = P.IN_TRIAL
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

    def timer_fired(self, key: str, now: float) -> None:
        if key.startswith("empty:"):
            role = self.roster.empty_over(key, self.paused)
            if role is not None and not self.ended and not self.stopping:
                self.end(abandoned_reason(role, self.settings.grace_s))
        elif key != DEADLINE:
            for seat in self.roster.grace_over(key, self.ended):
                detail: dict[str, object] = {"role": seat.role.value, "client": seat.client_name}
                self._seat_event("seat_freed", detail | {"reason": "grace_expired"})
        elif self._waiting_inputs:
            self._waiting_inputs = False
            self._out.append(TickDue())

    def needs_inputs(self, now: float) -> bool:
        """Lockstep: whether the current tick waits for inputs; if so a ``TickDue`` follows
        (when the last input arrives, a seat drops, the match ends or the deadline passes)."""
        if self.phase is not P.IN_TRIAL:  # STEPS["needs_inputs"], without a hash a tick
            self._step("needs_inputs")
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
        if self.phase is not P.IN_TRIAL:  # STEPS["tick"], without a hash a tick
            self._step("tick")
        if trial is not self.trial:
            self._step("tick", "not the trial in play")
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
            text = encoding.annotation(self.trial_index, note_tick, role, data)
            self._out.append(Send(tuple(self.roster.watchers()), text))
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
        self._step("trial_over")
        if trial is not self.trial or not trial.done:
            self._step("trial_over", "the trial in play is not done")
        self.phase = P.BETWEEN_TRIALS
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

    def trial_recorded(self, result: TrialResult, misses: dict[str, int]) -> None:
        """The record writer committed the trial: say so to every client."""
        detail = {"result": result.to_json(), "misses": misses}
        self._broadcast(encoding.event("trial_recorded", result.index, 0, 0.0, detail))

    # --- ending: one way ----------------------------------------------------------------

    def end(self, reason: str) -> None:
        """The one way a match ends, whatever the ``reason`` (the set complete, a seat
        abandoned, an operator's end, the server's stop, a crash): no further trial starts
        and an unfinished trial is not recorded. The first reason is kept; a match that
        finished already is left as it is."""
        if self.ended:
            return
        if self.end_reason is None:
            self.end_reason = reason
        self.paused = False
        self.roster.cancel_empty()
        self._out.append(StopMatch())
        self._wake()

    def finish(self, ended_at: float) -> str:
        """The match has stopped: no more ticks. The end reason; ``set_end`` and
        ``match_end`` next."""
        if not self.stopping:
            self._step("finish", "no end was asked (end, or the set's last next_trial)")
        self._step("finish")
        self.phase = P.FINISHED
        self.ended_at = ended_at
        self.trial = None
        return self.end_reason or "ended"

    def set_end(self) -> None:
        """``set_end`` to every client if the set is complete (else nothing)."""
        self._step("set_end")
        if self.end_reason != SET_COMPLETE:
            return
        goals = sum(r.outcome.value == "goal" for r in self.results)
        detail = {"results": [r.to_json() for r in self.results], "goals": goals}
        self._broadcast(encoding.event("set_end", self.trial_index, 0, 0.0, detail))

    def match_end(self, next_match: str | None) -> None:
        """``match_end`` to every client, the grace timers cancelled, every connection closed."""
        self._step("match_end")
        self.phase = P.ENDED
        reason = self.end_reason or "ended"
        detail: dict[str, object] = {"reason": reason, "next_match": next_match}
        self._broadcast(encoding.event("match_end", self.trial_index, 0, 0.0, detail))
        self._out.extend(self.roster.close_all())
        # A server that stops says so with 1001 (going away), after match_end.
        stopped = reason == SERVER_STOPPED
        code = CloseCode.GOING_AWAY if stopped else CloseCode.NORMAL
        why = "server shutting down" if stopped else "match over"
        self._out.extend(Close(c, code, why) for c in self.roster.clients())

    def mirror(
        self, status: MatchStatus, trial_index: int, paused: bool, trial: PenaltyTrial | None
    ) -> None:
        """The state of rules played elsewhere (the lockstep worker's, server/lockstep_worker.py),
        as its view says: these rules only mirror it for the server's readers and take no step
        of the order themselves."""
        if not self.ended:
            if status is MatchStatus.WAITING:
                self.phase = P.WAITING
            elif self.phase not in _PLAY:
                self.phase = P.BETWEEN_TRIALS
        self.trial_index = trial_index
        self.paused = paused and not self.stopping
        self.trial = trial

    # --- the players' and the operator's commands ------------------------------------------

    def join_seat(
        self,
        role: Role,
        token: str | None,
        peer: Peer,
        name: str,
        with_state: bool,
        observations: bool = True,
    ) -> Refusal | bool:
        """Give the seat to ``peer`` if ``token`` is its token (taking it over from an older
        connection): whether it resumed, or why not.

        The welcome is queued before the seat's peer is attached, so it is always the
        first message the client gets; its own ``seat_joined`` / ``seat_resumed`` follows.
        """
        resumed = self.roster.admit(role, token, peer, name, with_state, observations)
        if isinstance(resumed, Refusal):
            return resumed
        self._out.append(Send((peer,), match_views.welcome_text(self, role, resumed, with_state)))
        self.seats[role].client = peer
        kind = "seat_resumed" if resumed else "seat_joined"
        self._seat_event(kind, {"role": role.value, "client": name})
        return resumed

    def claim_seat(self, role: Role) -> str | tuple[int, str]:
        """A new token (from ``new_token``) for a free open seat, or (HTTP status, why not)."""
        return self.roster.claim(role, self.new_token)

    def seat_budget(self, role: Role) -> tuple[Bucket, DecayingCount]:
        """The seat holder's byte budget and error count (``Seat.budget``), made now."""
        return self.seats[role].budget(self.settings, self.clock())

    def add_spectator(self, peer: Peer) -> None:
        self.spectators.add(peer)
        self._out.append(Send((peer,), match_views.welcome_text(self, None, False, False)))

    def remove_spectator(self, peer: Peer) -> None:
        self.spectators.discard(peer)

    def _drop(self, role: Role, peer: Peer) -> Seat | None:
        """``peer`` no longer plays ``role``: its seat if the match goes on, else None."""
        if (seat := self.roster.drop(role, peer)) is None:
            return None  # replaced already
        if seat.kind is SeatKind.HUMAN and self._live_tick() is not None:
            self.seat_lost = True  # this trial is not the participant's: not data
        self._wake()
        return None if self.ended else seat

    def _emptied(self, role: Role, now: float | None) -> None:
        """A human seat of the running match has no client: the match is abandoned if it
        stays empty for the grace period (a rejoin, or a new claim's join, cancels it)."""
        if (
            now is not None
            and self.seats[role].kind is SeatKind.HUMAN
            and self.phase in _PLAY
            and not self.stopping
        ):
            self.roster.left_empty(role, now)

    def leave_seat(self, role: Role, peer: Peer, now: float) -> None:
        """The connection dropped: neutral at once, the seat kept for the grace period."""
        if (seat := self._drop(role, peer)) is None:
            return
        self._seat_event("seat_dropped", {"role": role.value, "client": seat.client_name})
        self.roster.hold(role, now)
        self._emptied(role, now)

    def release_seat(self, role: Role, peer: Peer, reason: str, now: float | None = None) -> None:
        """The player left on purpose (``leave``, or a normal close): free the seat at once.
        A human seat of a running match must be taken again within the grace period
        (``now`` given), or the match ends as abandoned."""
        if (seat := self._drop(role, peer)) is None:
            return
        seat.free()
        self._seat_event(
            "seat_freed", {"role": role.value, "client": seat.client_name, "reason": reason}
        )
        self._emptied(role, now)

    def take_input(self, role: Role, msg: Input, now: float) -> ErrorMsg | None:
        err = self.seats[role].take_input(msg, now, self._live_tick(), self.lockstep, self._limits)
        if err is None:
            self._wake()
        return err

    def take_annotation(self, role: Role, msg: ClientAnnotation, now: float) -> ErrorMsg | None:
        return self.seats[role].take_annotation(msg, now, self._live_tick(), self._limits)

    def concede(self, role: Role, now: float) -> ErrorMsg | None:
        """``role`` gives the trial in play up: outcome ``conceded`` (a match_events row
        ``concede``); refused with no trial in play, while paused, or after the kick."""
        trial = self.trial
        if self.phase is not P.IN_TRIAL or trial is None or trial.done or self.stopping:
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
        self.roster.restart_empty(now)  # a seat left empty meanwhile: its grace starts now
        return None

    # --- sending ------------------------------------------------------------------------

    def _seat_event(self, kind: str, detail: dict[str, object]) -> None:
        tick = self._live_tick() or 0
        t = tick * self.config.control_dt
        self._broadcast(encoding.event(kind, self.trial_index, tick, t, detail))
        self._out.append(RecordEvent(self.trial_index, tick, kind, detail))

    def _broadcast(self, text: str) -> None:
        self._out.append(Send(tuple(self.roster.clients()), text))

    def _send_frames(self, trial: PenaltyTrial) -> None:
        left = match_views.time_left(self, trial)
        state_text: str | None = None
        out = self._out
        for role in ROLES:
            seat = self.seats[role]
            c = seat.client
            if c is None:
                continue
            if seat.observations:  # a page that opted out is not sensed for nor sent one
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
