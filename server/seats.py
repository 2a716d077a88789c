"""A match's two seats: who holds them, and which input each tick applies.

A seat is played by the server (``agent``: an in-process agent) or open
(``human``, ``remote_agent``: a client holding the seat token). For an open
seat, ``take_input`` checks an input message and keeps the newest; the match
loop calls ``action_for_tick`` once per tick, which applies the clock's rule:

- realtime: the newest input, held for ``hold_s`` after it arrived, then
  neutral; neutral at once while the client is disconnected;
- lockstep: the input sent for this very tick, or else the last applied input
  (a miss, counted).

Inputs past ``max_inputs_per_tick`` between two ticks are ``rate_limited``, except
stale ones (answering another tick than the trial's current one, an earlier trial's
included, or sent between trials; in lockstep a later tick is ``bad_tick``): a client whose
connection stalled sends the inputs it queued in one burst when it comes back, and
those are dropped, never counted as errors, up to ``STALE_BURST`` at once and one a
tick on average; past that they are ``rate_limited`` again, so a flood of old ticks
is still a flood (and its errors close it, 4008).

In both clocks ``dx``/``dy``/``dtheta`` come from the newest input, while a
kick or dive press seen in any input since the previous tick is kept, so a tap
shorter than a tick is not lost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import msgspec

from agents.base import Agent
from arena_core.protocol import (
    ClientAnnotation,
    ErrorCode,
    ErrorMsg,
    Input,
    SeatInfo,
    SeatKind,
    TemplatesRef,
)
from arena_core.types import NEUTRAL, Action, Role
from server.admission import Bucket, DecayingCount
from server.match_effects import Peer
from server.settings import ServerSettings

STALE_BURST = 100  # stale inputs dropped at once: 2 s of a 50 Hz client's queued inputs


def _error(code: ErrorCode, message: str, ref: str) -> ErrorMsg:
    return ErrorMsg(code=code, message=message, ref=ref)


@dataclass(eq=False, slots=True)
class Seat:
    role: Role
    kind: SeatKind
    agent_name: str | None
    agent: Agent | None = None  # the in-process agent of an ``agent`` seat
    templates: TemplatesRef | None = None  # the shaping templates that agent plays from
    token: str | None = None
    claimed: bool = False
    client: Peer | None = None  # the connection holding the seat (server/outbox.py)
    client_name: str = ""
    with_state: bool = False
    observations: bool = True  # False: the join opted out of observation frames (a page)
    ever_joined: bool = False
    in_grace: bool = False  # dropped: its grace timer runs (server/match_rules.py)
    last_seq: int | None = None
    ack_seq: int | None = None  # newest seq applied in a step
    applied: Action = NEUTRAL
    misses: int = 0  # lockstep misses in the current trial
    total_misses: int = 0
    _latest: Action = NEUTRAL
    _latest_seq: int | None = None
    _latest_at: float = -math.inf
    _latest_tick: int = -1
    _kick: bool = False
    _dive: int = 0
    _inputs: int = 0
    _notes: int = 0
    _window_start: float = -math.inf
    notes: list[tuple[int, dict[str, object]]] = field(default_factory=list)
    # a trial's annotations from the client, at most (ServerSettings sets them)
    max_notes_per_trial: int = 20_000
    max_note_bytes_per_trial: int = 1024 * 1024
    _trial_notes: int = 0
    _trial_note_bytes: int = 0
    # every token this seat ever had: its holders may annotate the match's trials of
    # this role (server/access.py), also once the seat was freed (the match ended)
    issued_tokens: list[str] = field(default_factory=list)
    # the holder's byte budget and error count, kept across its connections, so
    # that one closed for its errors (4008) does not come back with a clean slate
    _budget: tuple[Bucket, DecayingCount] | None = None
    stale_inputs: int = 0  # late inputs of a burst, dropped (never errors)
    _stale: Bucket | None = None  # how many may be dropped so: one a tick, 100 at once

    def __post_init__(self) -> None:
        if self.token is not None:
            self.issued_tokens.append(self.token)

    @property
    def is_open(self) -> bool:
        return self.kind is not SeatKind.AGENT

    @property
    def connected(self) -> bool:
        return self.client is not None

    def info(self, with_token: bool = False) -> SeatInfo:
        return SeatInfo(
            kind=self.kind,
            agent=self.agent_name,
            claimed=self.claimed or not self.is_open,
            connected=self.connected or not self.is_open,
            token=self.token if with_token else None,
            templates=self.templates,
        )

    def budget(self, s: ServerSettings, now: float) -> tuple[Bucket, DecayingCount]:
        """The holder's byte budget and error count, made at ``now`` on the first call."""
        if self._budget is None:
            self._budget = (
                Bucket(s.seat_bytes_per_s, s.seat_byte_burst, now),
                DecayingCount(s.errors_decay_per_s, now),
            )
        return self._budget

    def claim(self, token: str) -> str:
        """The seat is claimed with ``token`` (new, from the rules' token source)."""
        self.token = token
        self.issued_tokens.append(self.token)
        self.claimed = True
        return self.token

    def free(self) -> None:
        self.token = None
        self.claimed = False
        self.ever_joined = False

    # --- inputs -------------------------------------------------------------------------

    def _rate_window(self, now: float, period: float) -> None:
        if now - self._window_start >= period:
            self._window_start = now
            self._inputs = self._notes = 0

    def take_input(
        self,
        msg: Input,
        now: float,
        trial_tick: int | None,
        lockstep: bool,
        limits: tuple[int, float],
    ) -> ErrorMsg | None:
        """Keep ``msg`` as this seat's newest input, or say why not (None: taken or late)."""
        max_per_tick, period = limits
        a = msg.action
        if msg.role is not None and msg.role != self.role.value:
            return _error(ErrorCode.WRONG_ROLE, f"this seat is the {self.role.value}", "input")
        if self.role is Role.KEEPER and a.kick:
            return _error(ErrorCode.WRONG_ROLE, "the keeper cannot kick", "input")
        if self.role is Role.STRIKER and a.dive != 0:
            return _error(ErrorCode.WRONG_ROLE, "the striker cannot dive", "input")
        if self.last_seq is not None and msg.seq <= self.last_seq:
            return _error(ErrorCode.BAD_SEQ, f"seq {msg.seq} <= last seq {self.last_seq}", "input")
        self._rate_window(now, period)
        if self._inputs >= max_per_tick:
            if self._stale_input(msg, now, trial_tick, lockstep, period):
                return None
            return _error(
                ErrorCode.RATE_LIMITED, f"more than {max_per_tick} inputs a tick", "input"
            )
        if lockstep and trial_tick is not None and msg.tick > trial_tick:
            return _error(ErrorCode.BAD_TICK, f"tick {msg.tick} > current {trial_tick}", "input")
        self._inputs += 1
        self.last_seq = msg.seq
        if lockstep and (trial_tick is None or msg.tick < trial_tick):
            return None  # late: the tick it answers has been played
        self._latest = Action(a.dx, a.dy, a.dtheta, a.kick, a.dive)
        self._latest_seq = msg.seq
        self._latest_at = now
        self._latest_tick = msg.tick
        self._kick = self._kick or a.kick
        self._dive = a.dive or self._dive
        return None

    def _stale_input(
        self, msg: Input, now: float, trial_tick: int | None, lockstep: bool, period: float
    ) -> bool:
        """Drops ``msg``, past the cap of a tick, if it is stale (within the stale budget)."""
        if trial_tick is not None and (
            msg.tick == trial_tick or (lockstep and msg.tick > trial_tick)
        ):
            return False  # it answers the current tick: too many inputs, not late ones
        if self._stale is None:
            self._stale = Bucket(1.0 / period, STALE_BURST, now)
        if not self._stale.take(1.0, now):
            return False
        self.last_seq = msg.seq
        self.stale_inputs += 1
        return True

    def take_annotation(
        self, msg: ClientAnnotation, now: float, trial_tick: int | None, limits: tuple[int, float]
    ) -> ErrorMsg | None:
        max_per_tick, period = limits
        self._rate_window(now, period)
        if self._notes >= max_per_tick:
            return _error(ErrorCode.RATE_LIMITED, "too many annotations a tick", "annotation")
        if trial_tick is not None and msg.tick > trial_tick:
            return _error(
                ErrorCode.BAD_TICK, f"tick {msg.tick} > current {trial_tick}", "annotation"
            )
        self._notes += 1
        if trial_tick is not None:
            size = len(msgspec.json.encode(msg.data))
            if (
                self._trial_notes >= self.max_notes_per_trial
                or self._trial_note_bytes + size > self.max_note_bytes_per_trial
            ):
                return _error(
                    ErrorCode.TOO_LARGE,
                    f"a trial holds at most {self.max_notes_per_trial} annotations and "
                    f"{self.max_note_bytes_per_trial} bytes of them per seat",
                    "annotation",
                )
            self._trial_notes += 1
            self._trial_note_bytes += size
            self.notes.append((msg.tick, msg.data))
        return None

    def answered(self, tick: int) -> bool:
        return self._latest_tick == tick

    def new_trial(self) -> None:
        self._latest = self.applied = NEUTRAL
        self._latest_at = -math.inf
        self._latest_tick = -1
        self._kick, self._dive = False, 0
        self.misses = 0
        self.notes.clear()
        self._trial_notes = self._trial_note_bytes = 0

    def action_for_tick(self, tick: int, now: float, lockstep: bool, hold_s: float) -> Action:
        """The input applied at ``tick`` (open seats); resets the per-tick counters."""
        if self.client is None:
            a = NEUTRAL
        elif lockstep:
            if self._latest_tick == tick:
                a = self._latest._replace(kick=self._kick, dive=self._dive)
            else:
                a = self.applied
                self.misses += 1
                self.total_misses += 1
        elif now - self._latest_at <= hold_s:
            a = self._latest._replace(kick=self._kick, dive=self._dive)
        else:
            a = NEUTRAL
        self._kick, self._dive = False, 0
        self._inputs = self._notes = 0
        self._window_start = now
        if a is not NEUTRAL and self._latest_seq is not None:
            self.ack_seq = self._latest_seq
        self.applied = a
        return a

    def drop(self) -> None:
        """The client went away: neutral from now on."""
        self.client = None
        self._latest = NEUTRAL
        self._latest_at = -math.inf
        self._kick, self._dive = False, 0
