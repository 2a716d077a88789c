"""The seats and clients of a match: joins by token, take-overs, drops and their grace
periods, spectators, inputs; the part of ``MatchRules`` (server/match_rules.py) that
connections drive. Pure like it: events in with a ``now``, effects out in ``_out``.
"""

from __future__ import annotations

import hmac
from typing import NamedTuple

from arena_core.protocol import (
    ClientAnnotation,
    CloseCode,
    ErrorCode,
    ErrorMsg,
    Input,
    MatchStatus,
    SeatKind,
    encode,
)
from arena_core.trial import PenaltyTrial
from arena_core.types import Role, TrialConfig
from server import encoding
from server.match_effects import (
    CancelTimer,
    Close,
    Effect,
    Peer,
    RecordEvent,
    Send,
    SetTimer,
    abandoned_reason,
    empty_timer,
    grace_timer,
)
from server.seats import Seat
from server.settings import ServerSettings


class Refusal(NamedTuple):
    """Why a join was refused: the error to send and the close code that follows."""

    code: ErrorCode
    message: str
    close: int


class SeatRules:
    """Set up by ``MatchRules.__init__``, which also gives ``_wake`` (its lockstep check after a
    seat change) and ``_welcome_text``."""

    seats: dict[Role, Seat]
    settings: ServerSettings
    config: TrialConfig
    spectators: set[Peer]
    status: MatchStatus
    trial: PenaltyTrial | None
    trial_index: int
    lockstep: bool
    stopping: bool
    _limits: tuple[int, float]
    _out: list[Effect]
    # human seats left empty in the running match, whose empty_timer runs (abandoned when it fires)
    _empty: set[Role]
    seat_lost: bool  # a human seat was empty at some moment of the current trial
    paused: bool  # an operator holds the match (MatchRules.pause)

    def _wake(self) -> None:
        raise NotImplementedError

    def end(self, reason: str) -> None:
        raise NotImplementedError

    def _welcome_text(self, role: Role | None, resumed: bool, with_state: bool) -> str:
        raise NotImplementedError

    @property
    def ended(self) -> bool:
        return self.status is MatchStatus.ENDED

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
        if role in self._empty:
            self._empty.discard(role)
            out.append(CancelTimer(empty_timer(role)))
        seat.client_name = name
        seat.with_state = with_state
        seat.ever_joined = True
        out.append(Send((peer,), self._welcome_text(role, resumed, with_state)))
        seat.client = peer
        kind = "seat_resumed" if resumed else "seat_joined"
        self._seat_event(kind, {"role": role.value, "client": name})
        return resumed

    def claim_seat(self, role: Role) -> str | tuple[int, str]:
        """A new token for a free open seat, or (HTTP status, why not). Always a new token:
        the creator's (in the create answer) is never handed on."""
        seat = self.seats[role]
        if not seat.is_open:
            return 400, f"the {role.value} seat is played by the server"
        if seat.claimed or seat.connected:
            return 409, f"the {role.value} seat is taken"
        return seat.claim()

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
        self._out.append(Send((peer,), self._welcome_text(None, False, False)))

    def remove_spectator(self, peer: Peer) -> None:
        self.spectators.discard(peer)

    def _drop(self, role: Role, peer: Peer) -> Seat | None:
        """``peer`` no longer plays ``role``: its seat if the match goes on, else None."""
        seat = self.seats[role]
        if seat.client is not peer:
            return None  # replaced already
        seat.drop()
        if seat.kind is SeatKind.HUMAN and self._live_tick() is not None:
            self.seat_lost = True  # this trial is not the participant's: not data
        self._wake()
        return None if self.ended else seat

    def _emptied(self, role: Role, now: float | None) -> None:
        """A human seat of the running match has no client: the match is abandoned if it
        stays empty for the grace period (a rejoin, or a new claim's join, cancels it)."""
        seat = self.seats[role]
        if (
            now is None
            or seat.kind is not SeatKind.HUMAN
            or self.status is not MatchStatus.RUNNING
            or self.stopping
            or role in self._empty
        ):
            return
        self._empty.add(role)
        self._out.append(SetTimer(empty_timer(role), now + self.settings.grace_s))

    def leave_seat(self, role: Role, peer: Peer, now: float) -> None:
        """The connection dropped: neutral at once, the seat kept for the grace period."""
        if (seat := self._drop(role, peer)) is None:
            return
        self._seat_event("seat_dropped", {"role": role.value, "client": seat.client_name})
        seat.in_grace = True
        self._out.append(SetTimer(grace_timer(role), now + self.settings.grace_s))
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

    def _empty_over(self, key: str) -> None:
        """The empty timer ``key`` fired: end the match as abandoned unless its seat was
        taken again."""
        for role, seat in self.seats.items():
            if key == empty_timer(role) and role in self._empty:
                if self.paused:
                    return  # held by the operator: the grace starts again on resume
                self._empty.discard(role)
                if seat.client is None and not self.ended and not self.stopping:
                    self.end(abandoned_reason(role, self.settings.grace_s))

    def _grace_over(self, key: str) -> None:
        """The grace timer ``key`` fired: free its seat unless its player came back."""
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

    # --- sending -----------------------------------------------------------------------

    def _broadcast(self, text: str) -> None:
        self._out.append(Send(tuple(self.clients()), text))

    def _to_watchers(self, text: str) -> None:
        peers = list(self.spectators)
        peers += [s.client for s in self.seats.values() if s.client is not None and s.with_state]
        self._out.append(Send(tuple(peers), text))


_REPLACED = encode(ErrorMsg(code=ErrorCode.REPLACED, message="this seat joined from elsewhere"))
