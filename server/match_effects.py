"""What the match rules (``server.match_rules``) ask their runner to do, as plain data.

The rules never touch a socket, a timer or the database: each event they take
(a join, an input, a tick, a timer that fired) appends effects to a list the
runner (``server.matches.Match``) drains with ``MatchRules.effects()`` and
carries out in order. A test reads the same list.

Effects are named tuples, not dataclasses: a realtime match makes a few of
them every tick for each client, and a tuple is the cheapest record Python
builds.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

from arena_core.types import Role, TrialResult
from server.records import TrialRow

SET_COMPLETE = "set complete"
SERVER_STOPPED = "server stopped"
ERROR_PREFIX = "error: "  # end_reason of a match that crashed: "error: TypeError: ..."
DEADLINE = "deadline"  # the lockstep deadline's timer key


def grace_timer(role: Role) -> str:
    """The timer key of a dropped seat's grace period."""
    return f"grace:{role.value}"


class Peer(Protocol):
    """A client of the match as the runner knows it (``server.outbox.Outbox``).

    The rules only keep peers and name them in effects; they never call them.
    """

    def event(self, text: str) -> None: ...

    def frame(self, text: str, kind: str) -> None: ...

    def close(self, code: int, reason: str = "") -> None: ...

    async def wait_closed(self, timeout: float = 5.0) -> None: ...


class Send(NamedTuple):
    """Queue the event ``text`` to each of ``peers``, in order."""

    peers: tuple[Peer, ...]
    text: str


class Frame(NamedTuple):
    """Queue the frame ``text`` (``kind``: observation or state; newest wins) to ``peer``."""

    peer: Peer
    text: str
    kind: str


class Close(NamedTuple):
    """Close ``peer``'s connection with ``code`` once its queue is sent."""

    peer: Peer
    code: int
    reason: str


class SetTimer(NamedTuple):
    """Call ``MatchRules.timer_fired(key, now)`` at ``at`` (the clock of ``now``)."""

    key: str
    at: float


class CancelTimer(NamedTuple):
    key: str


class TickDue(NamedTuple):
    """Lockstep: the inputs awaited for the current tick are in (or will not come): play it."""


class RecordStart(NamedTuple):
    """Every open seat has joined: store the match as running."""


class RecordEvent(NamedTuple):
    """Store a seat event (joined, dropped, freed...) of trial ``trial`` at ``tick``."""

    trial: int
    tick: int
    kind: str
    detail: dict[str, object]


class RecordTrial(NamedTuple):
    """Store a finished trial; once committed, call ``MatchRules.trial_recorded``."""

    row: TrialRow
    result: TrialResult
    misses: dict[str, int]


Effect = (
    Send
    | Frame
    | Close
    | SetTimer
    | CancelTimer
    | TickDue
    | RecordStart
    | RecordEvent
    | RecordTrial
)


def error_reason(e: BaseException) -> str:
    """A crashed match's ``end_reason``: ``error: TypeError: what it said`` (one line, bounded)."""
    text = " ".join(str(e).split())
    reason = f"{ERROR_PREFIX}{type(e).__name__}" + (f": {text}" if text else "")
    return reason if len(reason) <= 200 else reason[:199] + "…"
