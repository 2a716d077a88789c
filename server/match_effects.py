"""What the match rules (``server.match_rules``) ask their runner to do, as plain data.

The rules never touch a socket, a timer or the database: each event they take
(a join, an input, a tick, a timer that fired) appends effects to a list the
runner (``server.matches.Match``) drains with ``MatchRules.effects()`` and
carries out in order. A test reads the same list.

Effects are slotted dataclasses, compared by class and fields, and never
changed once made. They are not frozen: a realtime match makes a few of them
every tick for each client, and a frozen dataclass costs three times as much to
build (1.9 against 0.6 us here).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from arena_core.types import Role, TrialResult
from server.record_types import TrialRow

SET_COMPLETE = "set complete"
SERVER_STOPPED = "server stopped"
ERROR_PREFIX = "error: "  # end_reason of a match that crashed: "error: TypeError: ..."
DEADLINE = "deadline"  # the lockstep deadline's timer key
ABANDONED = "abandoned"  # end_reason prefix: "abandoned: striker seat empty past the 10 s grace"


def grace_timer(role: Role) -> str:
    """The timer key of a dropped seat's grace period."""
    return f"grace:{role.value}"


def empty_timer(role: Role) -> str:
    """The timer key of a human seat left empty in a running match (abandoned when it fires)."""
    return f"empty:{role.value}"


def abandoned_reason(role: Role, grace_s: float) -> str:
    return f"{ABANDONED}: {role.value} seat empty past the {grace_s:g} s grace"


class Peer(Protocol):
    """A client of the match as the runner knows it (``server.outbox.Outbox``).

    The rules only keep peers and name them in effects; they never call them.
    """

    def event(self, text: str) -> None: ...

    def frame(self, text: str, kind: str) -> None: ...

    def close(self, code: int, reason: str = "") -> None: ...

    async def wait_closed(self, timeout: float = 5.0) -> None: ...


@dataclass(slots=True)
class Send:
    """Queue the event ``text`` to each of ``peers``, in order."""

    peers: tuple[Peer, ...]
    text: str


@dataclass(slots=True)
class Frame:
    """Queue the frame ``text`` (``kind``: observation or state; newest wins) to ``peer``."""

    peer: Peer
    text: str
    kind: str


@dataclass(slots=True)
class Close:
    """Close ``peer``'s connection with ``code`` once its queue is sent."""

    peer: Peer
    code: int
    reason: str


@dataclass(slots=True)
class SetTimer:
    """Call ``MatchRules.timer_fired(key, now)`` at ``at`` (the clock of ``now``)."""

    key: str
    at: float


@dataclass(slots=True)
class CancelTimer:
    key: str


@dataclass(slots=True)
class TickDue:
    """Lockstep: the inputs awaited for the current tick are in (or will not come): play it."""


@dataclass(slots=True)
class RecordStart:
    """Every open seat has joined: store the match as running."""


@dataclass(slots=True)
class RecordEvent:
    """Store a seat event (joined, dropped, freed...) of trial ``trial`` at ``tick``."""

    trial: int
    tick: int
    kind: str
    detail: dict[str, object]


@dataclass(slots=True)
class StopMatch:
    """The rules ended the match themselves (a seat abandoned): the runner stops its loop."""


@dataclass(slots=True)
class RecordTrial:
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
    | StopMatch
)


def error_reason(e: BaseException) -> str:
    """A crashed match's ``end_reason``: ``error: TypeError: what it said`` (one line, bounded)."""
    text = " ".join(str(e).split())
    reason = f"{ERROR_PREFIX}{type(e).__name__}" + (f": {text}" if text else "")
    return reason if len(reason) <= 200 else reason[:199] + "…"
