"""All live matches of one server: creating, finding, ending, the exhibition chain.

Matches live in memory while they run (and ``ended_match_linger_s`` after);
the records in SQLite outlast them, and the REST API reads those for ended
matches.
"""

from __future__ import annotations

import asyncio
import json
import secrets
import time

from agents import registry
from server.core.types import Role
from server.matches import ROLES, Match
from server.metronome import Metronome
from server.protocol import Clock, MatchCreate, SeatKind, SeatSpec
from server.records import Records
from server.seats import Seat, new_token
from server.settings import ServerSettings
from server.stats import TickStats


class SeatError(Exception):
    """A seat that cannot be claimed; ``status`` is the HTTP status to answer with."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


class MatchHub:
    def __init__(self, settings: ServerSettings, records: Records) -> None:
        self.settings = settings
        self.records = records
        self.matches: dict[str, Match] = {}
        self.stats = TickStats()
        self.metronome = Metronome()  # realtime ticks' wake-ups; started by start()
        self.started = time.monotonic()
        self.exhibition_id: str | None = None
        self._exhibition_sets = 0
        self._reapers: set[asyncio.Task[None]] = set()

    # --- creating -----------------------------------------------------------------------

    def _seat(self, role: Role, spec: SeatSpec) -> Seat:
        if spec.kind is SeatKind.AGENT:
            if spec.agent is None:
                raise ValueError(f"the {role.value} seat of kind 'agent' needs an agent name")
            agent = registry.make_agent(spec.agent, role)
            return Seat(role, spec.kind, spec.agent, agent=agent)
        return Seat(role, spec.kind, spec.agent, token=new_token())

    def create(self, spec: MatchCreate, keep_traces: bool = True) -> Match:
        """Start a match; ValueError with a one-line reason for an unknown agent or bad config."""
        seats = {role: self._seat(role, getattr(spec, role.value)) for role in ROLES}
        match_id = "m_" + secrets.token_hex(6)
        match = Match(
            match_id, spec, seats, self.settings, self.records, self.stats, keep_traces,
            self.metronome,
        )  # fmt: skip
        study = spec.study
        self.records.add_match(
            {
                "id": match_id,
                "created_at": match.created_at,
                "label": spec.label,
                "clock": spec.clock.value,
                "trials": spec.trials,
                "seed": spec.seed,
                "striker_kind": spec.striker.kind.value,
                "striker_agent": spec.striker.agent,
                "keeper_kind": spec.keeper.kind.value,
                "keeper_agent": spec.keeper.agent,
                "config_json": spec.model_dump_json(exclude={"study"}),
                "trial_config_json": json.dumps(match.config_dict()),
                "study_json": None if study is None else study.model_dump_json(),
                "participant": None if study is None else study.participant,
                "keep_traces": int(keep_traces),
                "status": "waiting",
            }
        )
        self.matches[match_id] = match
        match.start()
        reaper = asyncio.get_running_loop().create_task(self._reap(match))
        self._reapers.add(reaper)
        reaper.add_done_callback(self._reapers.discard)
        return match

    async def _reap(self, match: Match) -> None:
        await match.wait_done()
        await asyncio.sleep(self.settings.ended_match_linger_s)
        self.matches.pop(match.id, None)

    def get(self, match_id: str) -> Match | None:
        return self.matches.get(match_id)

    def claim(self, match_id: str, role: str) -> str:
        match = self.matches.get(match_id)
        if match is None or match.ended:
            raise SeatError(404, f"no running match {match_id!r}")
        seat = match.seats[Role(role)]
        if not seat.is_open:
            raise SeatError(400, f"the {role} seat is played by the server")
        if seat.claimed or seat.connected:
            raise SeatError(409, f"the {role} seat is taken")
        if seat.token is None:
            seat.claim()
        seat.claimed = True
        assert seat.token is not None
        return seat.token

    # --- exhibition ---------------------------------------------------------------------

    def exhibition_striker(self) -> str:
        if self.settings.exhibition_striker is not None:
            return self.settings.exhibition_striker
        return "bis" if "bis" in registry.names() else "feint"

    def start_exhibition(self) -> str | None:
        striker = self.exhibition_striker()
        keeper = self.settings.exhibition_keeper
        spec = MatchCreate(
            trials=self.settings.exhibition_trials,
            clock=Clock.REALTIME,
            seed=self._exhibition_sets,
            striker=SeatSpec(kind=SeatKind.AGENT, agent=striker),
            keeper=SeatSpec(kind=SeatKind.AGENT, agent=keeper),
            label=f"exhibition: {striker} vs {keeper}",
        )
        self._exhibition_sets += 1
        match = self.create(spec, keep_traces=False)
        match.next_match = self.start_exhibition
        self.exhibition_id = match.id
        return match.id

    # --- stopping -----------------------------------------------------------------------

    def start(self) -> None:
        self.metronome.start()

    async def shutdown(self) -> None:
        live = [m for m in self.matches.values() if not m.ended]
        for m in live:
            m.next_match = None
            m.end("server stopped")
        await asyncio.gather(*(m.wait_done() for m in live), return_exceptions=True)
        for r in list(self._reapers):
            r.cancel()
        self.metronome.stop()

    @property
    def running(self) -> int:
        return sum(1 for m in self.matches.values() if not m.ended)
