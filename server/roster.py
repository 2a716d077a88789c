"""Who holds each seat of a match and who watches it: the part of ``MatchRules``
(server/match_rules.py) that knows the connections, held by it (composition).

``Roster`` keeps the two ``Seat``s (server/seats.py), the spectators, the human
seats left empty in the running match and the seats' grace timers. Pure like the
rules: no clock (each step that sets a timer is given its ``now``), no token
source (a claim is given its new token), no I/O; the effects it asks for go onto
the rules' queue, in the order the rules take them. What depends on the match as
a whole (the phase, the seat events, the lockstep wait, the end) stays in
``MatchRules``, which calls these steps and acts on what they return.
"""

from __future__ import annotations

import hmac
from collections.abc import Callable
from typing import NamedTuple

from arena_core.protocol import CloseCode, ErrorCode, ErrorMsg, SeatKind, encode
from arena_core.types import Role
from server.match_effects import (
    CancelTimer,
    Close,
    Effect,
    Peer,
    Send,
    SetTimer,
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


class Roster:
    def __init__(self, seats: dict[Role, Seat], settings: ServerSettings, out: list[Effect]):
        self.seats = seats
        self.settings = settings
        self.spectators: set[Peer] = set()
        # human seats left empty in the running match, whose empty_timer runs (abandoned
        # when it fires)
        self.empty: set[Role] = set()
        self._out = out  # the rules' effect queue (MatchRules.effects drains it)

    # --- who is there ----------------------------------------------------------------------

    def clients(self) -> list[Peer]:
        players = [s.client for s in self.seats.values() if s.client is not None]
        return players + list(self.spectators)

    def watchers(self) -> list[Peer]:
        """The spectators, and the players who asked for the state too."""
        peers = list(self.spectators)
        return peers + [
            s.client for s in self.seats.values() if s.client is not None and s.with_state
        ]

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

    # --- joining and leaving -------------------------------------------------------------

    def admit(
        self,
        role: Role,
        token: str | None,
        peer: Peer,
        name: str,
        with_state: bool,
        observations: bool = True,
    ) -> Refusal | bool:
        """Let ``peer`` take ``role`` if ``token`` is its token (an older connection of the
        seat is told it was replaced and closed; the seat's timers are cancelled): whether
        it resumes the seat, or why not. The caller attaches ``peer`` after its welcome."""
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
        if role in self.empty:
            self.empty.discard(role)
            out.append(CancelTimer(empty_timer(role)))
        seat.client_name = name
        seat.with_state = with_state
        seat.observations = observations
        seat.ever_joined = True
        return resumed

    def claim(self, role: Role, new_token: Callable[[], str]) -> str | tuple[int, str]:
        """A free open seat's new token (from ``new_token``), or (HTTP status, why not).
        Always a new token: the creator's (in the create answer) is never handed on."""
        seat = self.seats[role]
        if not seat.is_open:
            return 400, f"the {role.value} seat is played by the server"
        if seat.claimed or seat.connected:
            return 409, f"the {role.value} seat is taken"
        return seat.claim(new_token())

    def drop(self, role: Role, peer: Peer) -> Seat | None:
        """``peer`` no longer plays ``role`` (neutral from now on): its seat, or None if
        ``peer`` had been replaced already."""
        seat = self.seats[role]
        if seat.client is not peer:
            return None
        seat.drop()
        return seat

    def hold(self, role: Role, now: float) -> None:
        """A dropped seat is kept for its player for the grace period from ``now``."""
        self.seats[role].in_grace = True
        self._out.append(SetTimer(grace_timer(role), now + self.settings.grace_s))

    def left_empty(self, role: Role, now: float) -> None:
        """A human seat of the running match has no client from ``now``: its empty timer
        (unless it runs already)."""
        if role in self.empty:
            return
        self.empty.add(role)
        self._out.append(SetTimer(empty_timer(role), now + self.settings.grace_s))

    def restart_empty(self, now: float) -> None:
        """After a pause: each seat still empty gets its whole grace again from ``now``."""
        for role in self.empty:
            self._out.append(SetTimer(empty_timer(role), now + self.settings.grace_s))

    def cancel_empty(self) -> None:
        for role in self.empty:
            self._out.append(CancelTimer(empty_timer(role)))
        self.empty.clear()

    def empty_over(self, key: str, paused: bool) -> Role | None:
        """The empty timer ``key`` fired: the role whose seat is still empty (the match is
        abandoned), or None (taken again, or held by an operator's pause: the grace starts
        again on resume)."""
        for role, seat in self.seats.items():
            if key == empty_timer(role) and role in self.empty:
                if paused:
                    return None
                self.empty.discard(role)
                if seat.client is None:
                    return role
        return None

    def grace_over(self, key: str, ended: bool) -> list[Seat]:
        """The grace timer ``key`` fired: the seats it frees (their players did not come
        back; none once the match is over)."""
        freed = []
        for role, seat in self.seats.items():
            if key == grace_timer(role) and seat.in_grace:
                seat.in_grace = False
                if seat.client is None and not ended:
                    seat.free()
                    freed.append(seat)
        return freed

    def close_all(self) -> list[CancelTimer]:
        """The match is over: the grace timers that still run, cancelled."""
        cancelled = []
        for role, seat in self.seats.items():
            if seat.in_grace:
                seat.in_grace = False
                cancelled.append(CancelTimer(grace_timer(role)))
        return cancelled


_REPLACED = encode(ErrorMsg(code=ErrorCode.REPLACED, message="this seat joined from elsewhere"))
