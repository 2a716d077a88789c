"""What the match rules hand to the record writer (``server.records``), as plain data.

Pure like the rules (no sqlite3, no clock): ``TrialRow`` is the payload of the
``RecordTrial`` effect (``server.match_effects``), and ``PackedTrace`` the trace of a
trial played in the lockstep worker (``server.lockstep_worker``), packed there.
"""

from __future__ import annotations

from dataclasses import dataclass

from arena_core.packed_trace import pack_trace
from arena_core.trace import Trace
from arena_core.types import TrialResult


@dataclass(frozen=True, slots=True)
class PackedTrace:
    """A trace packed where it was played (server/lockstep_worker.py): what its row needs."""

    blob: bytes | None  # pack_trace's bytes; None when traces are not kept
    ticks: int
    annotations: int

    @classmethod
    def of(cls, trace: Trace, keep: bool) -> PackedTrace:
        return cls(pack_trace(trace) if keep else None, trace.ticks, len(trace.annotations))


@dataclass(frozen=True, slots=True)
class TrialRow:
    match_id: str
    result: TrialResult
    trace: Trace | PackedTrace
    misses: dict[str, int]
    human_roles: tuple[str, ...]
    keep_trace: bool
    seat_held: bool = True  # every human seat held for the whole trial; else no demonstration
