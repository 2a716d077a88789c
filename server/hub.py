"""All live matches of one server: creating, finding, ending, the exhibition chain.

Matches live in memory while they run (and ``ended_match_linger_s`` after);
the records in SQLite outlast them, and the REST API reads those for ended
matches.
"""

from __future__ import annotations

import asyncio
import json
import logging
import secrets
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from agents import registry
from arena_core.protocol import Clock, MatchCreate, MatchStatus, SeatKind, SeatSpec
from arena_core.types import Role
from server import match_views
from server.lockstep_worker import AgentSeat, LockstepWorker, WorkerMatch, offloaded
from server.match_effects import ERROR_PREFIX, SERVER_STOPPED, SET_COMPLETE
from server.match_rules import ROLES
from server.matches import Match, new_token
from server.metronome import Metronome
from server.records import Records
from server.seats import Seat
from server.settings import ServerSettings
from server.templates_library import TemplateLibrary, ref_of
from server.tick_stats import TickStats

if TYPE_CHECKING:
    from server.study_sessions import StudySessions

log = logging.getLogger("arena.hub")
EXHIBITION_BACKOFF_MAX_S = 60.0


def templates_json(seats: dict[Role, Seat]) -> str | None:
    """The templates of the in-process BIS seats, by role, as the match row keeps them."""
    refs = {r.value: s.templates.model_dump() for r, s in seats.items() if s.templates}
    return json.dumps(refs) if refs else None


class SeatError(Exception):
    """A seat that cannot be claimed; ``status`` is the HTTP status to answer with."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


class TooManyWaiting(Exception):
    """``max_waiting_matches`` matches wait for their players already (HTTP 429)."""


class MatchHub:
    def __init__(self, settings: ServerSettings, records: Records) -> None:
        self.settings = settings
        self.records = records
        self.matches: dict[str, Match] = {}
        self.live: dict[str, Match] = {}  # the matches not ended yet
        self.version = 0  # one more at each match created, ended or out of memory
        self.stats = TickStats()
        self.metronome = Metronome()  # realtime ticks' wake-ups; started by start()
        self.started = time.monotonic()
        self.exhibition_id: str | None = None
        self._exhibition_sets = 0
        self._reapers: set[asyncio.Task[None]] = set()
        self.templates = TemplateLibrary(settings.template_files)
        self.exhibition_failures = 0  # crashed exhibition sets in a row (the back-off)
        self._exhibition_retry: asyncio.TimerHandle | None = None
        self._stopping = False
        # agents-only lockstep matches are played in this worker process (None: on the loop)
        self.lockstep_worker = LockstepWorker(settings) if settings.lockstep_worker else None
        # the protocol study served (arena serve --study; None: no study)
        self.studies: StudySessions | None = None
        if settings.study_file is not None:
            from server.study_sessions import StudySessions, load_study  # it uses this module

            self.studies = StudySessions(self, load_study(Path(settings.study_file)))

    # --- creating -----------------------------------------------------------------------

    def _seat(self, role: Role, spec: SeatSpec) -> Seat:
        if spec.kind is SeatKind.AGENT:
            if spec.agent is None:
                raise ValueError(f"the {role.value} seat of kind 'agent' needs an agent name")
            templates = self.templates.resolve(spec.agent, spec.templates)
            agent = registry.make_agent(
                spec.agent, role, None if templates is None else templates.templates
            )
            return Seat(role, spec.kind, spec.agent, agent=agent, templates=ref_of(templates))
        if spec.templates is not None:
            raise ValueError(
                f"templates are for 'agent' seats; a {spec.kind.value} seat's program brings "
                "its own (arena agent --templates)"
            )
        return Seat(
            role,
            spec.kind,
            spec.agent,
            token=new_token(),
            max_notes_per_trial=self.settings.annotations_per_trial,
            max_note_bytes_per_trial=self.settings.annotation_bytes_per_trial,
        )

    def create(
        self,
        spec: MatchCreate,
        keep_traces: bool = True,
        study_block: dict[str, Any] | None = None,
    ) -> Match:
        """Start a match; ValueError with a one-line reason for an unknown agent or bad config.

        ``study_block``: the ``study_*`` columns of a protocol study's block match
        (server/study_sessions.py), stored with the match row.
        """
        if any(getattr(spec, r.value).kind is not SeatKind.AGENT for r in ROLES):
            self._check_waiting()
        seats = {role: self._seat(role, getattr(spec, role.value)) for role in ROLES}
        match_id = "m_" + secrets.token_hex(6)
        match: Match
        if self.lockstep_worker is not None and offloaded(spec):
            match = WorkerMatch(
                match_id, spec, seats, self.settings, self.records, self.stats, keep_traces,
                self.lockstep_worker, self._agent_seats(spec),
            )  # fmt: skip
        else:
            match = Match(
                match_id, spec, seats, self.settings, self.records, self.stats, keep_traces,
                self.metronome,
            )  # fmt: skip
        study = spec.study
        self.records.add_match(
            {
                "id": match_id,
                "created_at": match.rules.created_at,
                "label": spec.label,
                "clock": spec.clock.value,
                "trials": spec.trials,
                "seed": spec.seed,
                "striker_kind": spec.striker.kind.value,
                "striker_agent": spec.striker.agent,
                "keeper_kind": spec.keeper.kind.value,
                "keeper_agent": spec.keeper.agent,
                "config_json": spec.model_dump_json(exclude={"study"}),
                "trial_config_json": json.dumps(match_views.config_dict(match.rules)),
                "study_json": None if study is None else study.model_dump_json(),
                "participant": None if study is None else study.participant,
                "keep_traces": int(keep_traces),
                "status": "waiting",
                "templates_json": templates_json(seats),
                **(study_block or {}),
            }
        )
        self.matches[match_id] = match
        self.live[match_id] = match
        self.version += 1
        match.start()
        reaper = asyncio.get_running_loop().create_task(self._reap(match))
        self._reapers.add(reaper)
        reaper.add_done_callback(self._reapers.discard)
        if any(s.is_open for s in seats.values()):
            loop = asyncio.get_running_loop()
            expiry = loop.call_later(self.settings.waiting_expiry_s, self._expire, match)
            reaper.add_done_callback(lambda _: expiry.cancel())
        return match

    def _agent_seats(self, spec: MatchCreate) -> dict[Role, AgentSeat]:
        """What the lockstep worker makes each agent seat from: its name and templates."""
        out: dict[Role, AgentSeat] = {}
        for role in ROLES:
            seat: SeatSpec = getattr(spec, role.value)
            assert seat.agent is not None
            tf = self.templates.resolve(seat.agent, seat.templates)
            if tf is None:
                out[role] = (seat.agent, None, None)
            else:
                out[role] = (seat.agent, f"{tf.name}@{tf.digest}", tf.templates)
        return out

    def _check_waiting(self) -> None:
        waiting = sum(1 for m in self.matches.values() if m.rules.status is MatchStatus.WAITING)
        if waiting >= self.settings.max_waiting_matches:
            raise TooManyWaiting(
                f"{waiting} matches are waiting for their players already; "
                "join or end one, or wait for one to expire"
            )

    def _expire(self, match: Match) -> None:
        if match.rules.status is MatchStatus.WAITING:
            match.end(f"expired: not all seats joined in {self.settings.waiting_expiry_s:g} s")

    async def _reap(self, match: Match) -> None:
        try:
            await match.wait_done()
        finally:
            self.live.pop(match.id, None)
            self.version += 1
        if match.id == self.exhibition_id:
            self._exhibition_ended(match)
        try:
            await asyncio.sleep(self.settings.ended_match_linger_s)
        finally:
            self.matches.pop(match.id, None)
            self.version += 1

    def get(self, match_id: str) -> Match | None:
        return self.matches.get(match_id)

    def claim(self, match_id: str, role: str) -> str:
        match = self.matches.get(match_id)
        if match is None or match.rules.ended:
            raise SeatError(404, f"no running match {match_id!r}")
        got = match.rules.claim_seat(Role(role))
        if isinstance(got, tuple):
            raise SeatError(*got)
        return got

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

    def _exhibition_ended(self, match: Match) -> None:
        """A set that did not complete (a crash) starts again after a back-off.

        A complete set has already chained the next one (``next_match``). Any
        other end but a stop or an admin's end is a failure: the next attempt
        waits 1, 2, 4 ... up to ``EXHIBITION_BACKOFF_MAX_S`` seconds, so a
        striker that crashes every set cannot spin the server, and there is
        soon something to watch again.
        """
        reason = match.rules.end_reason or ""
        if reason == SET_COMPLETE:
            self.exhibition_failures = 0
            return
        if self._stopping or not reason.startswith(ERROR_PREFIX):
            return
        self.exhibition_failures += 1
        delay = min(EXHIBITION_BACKOFF_MAX_S, 2.0 ** (self.exhibition_failures - 1))
        log.warning("exhibition %s ended (%s); next in %.0f s", match.id, reason, delay)
        loop = asyncio.get_running_loop()
        self._exhibition_retry = loop.call_later(delay, self._restart_exhibition)

    def _restart_exhibition(self) -> None:
        self._exhibition_retry = None
        if self._stopping:
            return
        try:
            self.start_exhibition()
        except Exception:
            log.exception("could not start the exhibition")

    # --- stopping -----------------------------------------------------------------------

    def start(self) -> None:
        self.metronome.start()

    async def shutdown(self, drain_s: float = 2.0) -> None:
        """End every match (``server stopped``): each client gets ``match_end`` and a 1001
        close, sent before this returns (at most ``drain_s`` for peers that do not read).

        Idempotent; ``arena serve`` calls it before uvicorn closes the connections.
        """
        self._stopping = True
        if self._exhibition_retry is not None:
            self._exhibition_retry.cancel()
            self._exhibition_retry = None
        live = [m for m in self.matches.values() if not m.rules.ended]
        clients = [c for m in live for c in m.rules.roster.clients()]
        for m in live:
            m.next_match = None
            m.end(SERVER_STOPPED)
        await asyncio.gather(*(m.wait_done() for m in live), return_exceptions=True)
        if clients:
            await asyncio.wait(
                [asyncio.ensure_future(c.wait_closed(drain_s)) for c in clients], timeout=drain_s
            )
        for r in list(self._reapers):
            r.cancel()
        if self.lockstep_worker is not None:
            await self.lockstep_worker.stop()
        self.metronome.stop()

    @property
    def running(self) -> int:
        return sum(1 for m in self.matches.values() if not m.rules.ended)
