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
"""

from __future__ import annotations

import hmac
from collections.abc import Callable
from functools import partial
from typing import NamedTuple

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
    encode,
)
from arena_core.rollout import agent_seed, trial_seed
from arena_core.trial import PenaltyTrial
from arena_core.types import (
    Action,
    Role,
    TrialConfig,
    TrialResult,
    plain_annotation,
    sanitize_action,
)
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
    RecordEvent,
    RecordStart,
    RecordTrial,
    Send,
    SetTimer,
    TickDue,
    grace_timer,
)
from server.records import TrialRow
from server.seats import Seat
from server.settings import ServerSettings

ROLES = (Role.STRIKER, Role.KEEPER)


class Refusal(NamedTuple):
    """Why a join was refused: the error to send and the close code that follows."""

    code: ErrorCode
    message: str
    close: int


class MatchRules:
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

    def effects(self) -> list[Effect]:
        """The effects queued since the last call, oldest first; the runner does them in order."""
        out, self._out = self._out, []
        return out

    # --- state --------------------------------------------------------------------------

    @property
    def ended(self) -> bool:
        return self.status is MatchStatus.ENDED

    @property
    def waiting_for_seats(self) -> bool:
        return not all(s.connected for s in self.seats.values() if s.is_open)

    @property
    def current_tick(self) -> int:
        """The tick of the trial being played (or the last one), 0 before any."""
        return self.trial.tick if self.trial is not None else 0

    def _live_tick(self) -> int | None:
        trial = self.trial
        return trial.tick if trial is not None and not trial.done else None

    def clients(self) -> list[Peer]:
        players = [s.client for s in self.seats.values() if s.client is not None]
        return players + list(self.spectators)

    # --- joining and leaving ------------------------------------------------------------

    def join_seat(
        self, role: Role, token: str | None, peer: Peer, name: str, with_state: bool
    ) -> Refusal | bool:
        """Give the seat to ``peer`` if ``token`` is its token (taking it over from an older
        connection): whether it resumed, or why not.

        The welcome is queued before the seat's peer is attached, so it is always the
        first message the client gets; its own ``seat_joined`` / ``seat_resumed`` follows.
        """
        seat = self.seats[role]
        if seat.kind is SeatKind.AGENT:
            return Refusal(ErrorCode.BAD_TOKEN, f"the {role.value} is played by the server", 4001)
        if (
            token is None
            or seat.token is None
            or not hmac.compare_digest(token.encode(), seat.token.encode())
        ):
            return Refusal(ErrorCode.BAD_TOKEN, "missing or wrong seat token", CloseCode.BAD_TOKEN)
        seat.claimed = True
        old = seat.client
        out = self._out
        if old is not None and old is not peer:
            out.append(Send((old,), _REPLACED))
            out.append(Close(old, CloseCode.REPLACED, "replaced"))
            seat.client = None
        resumed = seat.ever_joined
        if seat.in_grace:
            out.append(CancelTimer(grace_timer(role)))
            seat.in_grace = False
        seat.client_name = name
        seat.with_state = with_state
        seat.ever_joined = True
        out.append(Send((peer,), match_views.welcome_text(self, role, resumed, with_state)))
        seat.client = peer
        kind = "seat_resumed" if resumed else "seat_joined"
        self._seat_event(kind, {"role": role.value, "client": name})
        return resumed

    def holds_seat(self, role: Role, peer: Peer) -> bool:
        return self.seats[role].client is peer

    def spectators_full(self) -> str | None:
        """Why one more spectator cannot watch this match, or None if one can."""
        n = len(self.spectators)
        return (
            f"this match has {n} spectators (limit)"
            if n >= self.settings.max_connections_per_match
            else None
        )

    def add_spectator(self, peer: Peer) -> None:
        self.spectators.add(peer)
        self._out.append(Send((peer,), match_views.welcome_text(self, None, False, False)))

    def remove_spectator(self, peer: Peer) -> None:
        self.spectators.discard(peer)

    def leave_seat(self, role: Role, peer: Peer, now: float) -> None:
        """The connection dropped: neutral at once, the seat kept for the grace period."""
        seat = self.seats[role]
        if seat.client is not peer:
            return  # replaced already
        seat.drop()
        self._wake()
        if self.ended:
            return
        self._seat_event("seat_dropped", {"role": role.value, "client": seat.client_name})
        seat.in_grace = True
        self._out.append(SetTimer(grace_timer(role), now + self.settings.grace_s))

    def release_seat(self, role: Role, peer: Peer, reason: str) -> None:
        """The player left on purpose (``leave``, or a normal close): free the seat at once."""
        seat = self.seats[role]
        if seat.client is not peer:
            return  # replaced already
        seat.drop()
        self._wake()
        if self.ended:
            return
        seat.free()
        self._seat_event(
            "seat_freed", {"role": role.value, "client": seat.client_name, "reason": reason}
        )

    def timer_fired(self, key: str, now: float) -> None:
        if key == DEADLINE:
            if self._waiting_inputs:
                self._waiting_inputs = False
                self._out.append(TickDue())
            return
        for role, seat in self.seats.items():
            if key == grace_timer(role) and seat.in_grace:
                seat.in_grace = False
                if seat.client is None and not self.ended:
                    seat.free()
                    detail: dict[str, object] = {"role": role.value, "client": seat.client_name}
                    self._seat_event("seat_freed", detail | {"reason": "grace_expired"})

    def _seat_event(self, kind: str, detail: dict[str, object]) -> None:
        tick = self._live_tick() or 0
        t = tick * self.config.control_dt
        self._broadcast(encoding.event(kind, self.trial_index, tick, t, detail))
        self._out.append(RecordEvent(self.trial_index, tick, kind, detail))

    # --- inputs -------------------------------------------------------------------------

    def take_input(self, role: Role, msg: Input, now: float) -> ErrorMsg | None:
        err = self.seats[role].take_input(msg, now, self._live_tick(), self.lockstep, self._limits)
        if err is None:
            self._wake()
        return err

    def take_annotation(self, role: Role, msg: ClientAnnotation, now: float) -> ErrorMsg | None:
        return self.seats[role].take_annotation(msg, now, self._live_tick(), self._limits)

    # --- the set ------------------------------------------------------------------------

    def begin(self) -> list[Callable[[], None]]:
        """Every open seat has joined: the match runs. Returns the agents' resets, which
        the runner calls off the event loop (a BIS reset is 5-20 ms of numpy)."""
        self.status = MatchStatus.RUNNING
        self._out.append(RecordStart())
        seed = self.spec.seed
        return [
            partial(s.agent.reset, self.geometry, s.role, agent_seed(seed, s.role))
            for s in self.seats.values()
            if s.agent is not None
        ]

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
        seed = trial_seed(self.spec.seed, index)
        trial = PenaltyTrial(self.config, seed, index, self.geometry)
        self.trial = trial
        for seat in self.seats.values():
            seat.new_trial()
            if seat.agent is not None:
                seat.agent.start_trial(index)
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
        if trial is None or self.stopping or not self._awaited(trial.tick):
            self._waiting_inputs = False
            self._out.append(CancelTimer(DEADLINE))
            self._out.append(TickDue())

    def tick(self, trial: PenaltyTrial, now: float) -> None:
        """Play one tick of ``trial`` at ``now``; then ``trial_over`` once ``trial.done``."""
        self._tick(trial, now)

    def _tick(self, trial: PenaltyTrial, now: float) -> None:
        if trial.done:
            return
        tick = trial.tick
        actions: dict[Role, Action] = {}
        notes = trial.trace.annotations
        for role in ROLES:
            seat = self.seats[role]
            if seat.agent is not None:
                # The one boundary of an agent's output (numpy values become floats).
                actions[role] = sanitize_action(seat.agent.act(trial.observation(role)))
                note = seat.agent.annotation()
                if note is not None:
                    seat.notes.append((tick, plain_annotation(note)))
            else:
                actions[role] = seat.action_for_tick(tick, now, self.lockstep, self.settings.hold_s)
        for role in ROLES:  # striker first, as in-process, so traces compare equal
            seat = self.seats[role]
            for note_tick, data in seat.notes:
                notes.append((note_tick, role.value, data))
                self._to_watchers(
                    encoding.annotation(self.trial_index, note_tick, role.value, data)
                )
            seat.notes.clear()
        for role in ROLES:
            seat = self.seats[role]
            if seat.agent is not None:
                seat.applied = actions[role]
        events = trial.step(actions[Role.STRIKER], actions[Role.KEEPER])
        for e in events:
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
        row = TrialRow(self.id, result, trial.trace, misses, humans, self.keep_traces)
        self._out.append(RecordTrial(row, result, misses))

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

    def _broadcast(self, text: str) -> None:
        self._out.append(Send(tuple(self.clients()), text))

    def _to_watchers(self, text: str) -> None:
        peers = list(self.spectators)
        peers += [s.client for s in self.seats.values() if s.client is not None and s.with_state]
        self._out.append(Send(tuple(peers), text))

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


_REPLACED = encode(ErrorMsg(code=ErrorCode.REPLACED, message="this seat joined from elsewhere"))
