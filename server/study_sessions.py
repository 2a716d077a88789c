"""Participants' sessions of the protocol study a server serves (``arena serve --study``).

A session is a participant's walk through their plan (``StudyProtocol.plan_for``):
consent, then block after block, each played as one match against the block's
in-process opponent. The position (block, trial within the block) lives in SQLite
(``study_sessions``) and moves in the same transaction that stores a block's trial
(``server/records.py``), so a reload, a dropped connection or a restart of the server
resumes at the next trial: nothing lost, nothing played twice. The only state kept
in memory is the live match of each session and its seat token, which a reloaded
page (or ``arena teleop --study``) is handed again to take its seat back; after a
restart there is no live match, and the block goes on in a new match whose first
trial is the next one (``matches.study_first_trial``).

docs/study.md describes the flow and the records.
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import logging
import secrets
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from agents import registry
from arena_core.protocol import Clock, MatchCreate, SeatKind, SeatSpec, StudySpec
from arena_core.study_protocol import BlockPlan, ProtocolError, StudyProtocol, load_protocol
from arena_core.types import Role
from server.hub import SeatError, TooManyWaiting
from server.study_resume import SeenTrial, block_history, delay_s

if TYPE_CHECKING:
    import sqlite3

    from server.hub import MatchHub
    from server.matches import Match
    from server.records import TrialRow

ACTIVE, PAUSED, ENDED, DONE = "active", "paused", "ended", "done"
log = logging.getLogger(__name__)

PAUSED_REASON = "paused by the operator"
SKIPPED_REASON = "block skipped by the operator"
ENDED_REASON = "session ended by the operator"
REPLACED_REASON = "replaced: the block went on in a new match"
NOT_HELD_REASON = "replaced: the seat was empty during a trial, which is played again"


class StudyError(Exception):
    """A request the session cannot take; ``status`` is the HTTP status to answer with."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


def load_study(path: Path) -> StudyProtocol:
    """The protocol at ``path``, its opponents checked against the registered agents;
    ProtocolError (naming the file and the line) otherwise."""
    protocol = load_protocol(path)
    known = registry.names()
    for i, c in enumerate(protocol.conditions):
        if c.opponent.partition(":")[0] not in known:
            raise ProtocolError(
                protocol.source,
                protocol.line_of("condition", i, "opponent"),
                f"condition {c.name!r}: unknown agent {c.opponent!r}; known: {', '.join(known)}",
            )
    return protocol


def block_seed(digest: str, participant: str, block: int) -> int:
    """The set seed of a block's matches: the same participant and block give the same
    trials on any run of the same protocol file; a match that resumes the block plays its
    trial first_trial + i as trial i (``MatchRules.first_trial``), the block's own seeds."""
    text = f"{digest}:{participant}:{block}:0"  # ':0': the seeds of the blocks before resumes
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "big")


@dataclass(slots=True)
class LiveBlock:
    """A session's block being played now: its match and the participant's seat token."""

    match_id: str
    token: str
    block: int
    first_trial: int


class StudySessions:
    def __init__(self, hub: MatchHub, protocol: StudyProtocol) -> None:
        self.hub = hub
        self.records = hub.records
        self.protocol = protocol
        self.live: dict[str, LiveBlock] = {}
        self._locks: dict[str, asyncio.Lock] = {}
        self._loop: asyncio.AbstractEventLoop | None = None
        hub.records.trial_listeners.append(self._trial_stored)

    def _trial_stored(self, row: TrialRow) -> None:
        """(The writer's thread) A trial whose seat was not held all through is not data:
        its block trial is played again, in a new match so that the block's numbering
        stays one row per block trial (records.py moves the position only past data)."""
        if not row.seat_held and self._loop is not None:
            self._loop.call_soon_threadsafe(self._replay, row.match_id)

    def _replay(self, match_id: str) -> None:
        if not any(live.match_id == match_id for live in self.live.values()):
            return
        m = self.hub.get(match_id)
        if m is not None and not m.rules.ended:
            m.end(NOT_HELD_REASON)

    def _lock(self, session_id: str) -> asyncio.Lock:
        return self._locks.setdefault(session_id, asyncio.Lock())

    # --- reading ------------------------------------------------------------------------

    async def _row(self, session_id: str) -> sqlite3.Row:
        row = await asyncio.to_thread(self.records.session_row, session_id)
        if row is None:
            raise StudyError(404, f"no study session {session_id!r}")
        return row

    def plan_of(self, row: sqlite3.Row) -> list[BlockPlan]:
        return [BlockPlan(**b) for b in json.loads(row["plan_json"])]

    def live_match(self, session_id: str) -> Match | None:
        live = self.live.get(session_id)
        if live is None:
            return None
        m = self.hub.get(live.match_id)
        return None if m is None or m.rules.ended else m

    async def view(self, session_id: str) -> dict[str, Any]:
        return await asyncio.to_thread(self.view_sync, session_id)

    def view_sync(self, session_id: str) -> dict[str, Any]:
        """The session as the page, teleop and the console read it (docs/study.md)."""
        row = self.records.session_row(session_id)
        if row is None:
            raise StudyError(404, f"no study session {session_id!r}")
        return self._describe(row, self.records.session_trial_rows(session_id))

    def list_sync(self) -> list[dict[str, Any]]:
        return [
            self._describe(r, self.records.session_trial_rows(r["id"]))
            for r in self.records.session_rows()
        ]

    def _started(self, session_id: str, block: int) -> bool:
        """Whether the block had a match already (its instructions were read)."""
        with self.records.reading() as c:
            row = c.execute(
                "SELECT 1 FROM matches WHERE study_session = ? AND study_block = ? LIMIT 1",
                (session_id, block),
            ).fetchone()
        return row is not None

    def _describe(self, row: sqlite3.Row, trials: list[sqlite3.Row]) -> dict[str, Any]:
        plan = self.plan_of(row)
        by_block: dict[int, list[dict[str, Any]]] = {}
        last_at: dict[int, float] = {}
        for t in trials:
            held = t["seat_held"] if "seat_held" in t.keys() else None  # noqa: SIM118 (a Row)
            by_block.setdefault(t["study_block"], []).append(
                {
                    "block_trial": t["block_trial"],
                    "outcome": t["outcome"],
                    "match_id": t["match_id"],
                    "index": t["idx"],
                    "seat_held": None if held is None else bool(held),
                }
            )
            last_at[t["study_block"]] = max(last_at.get(t["study_block"], 0.0), t["recorded_at"])
        blocks = []
        for i, b in enumerate(plan):
            done = [x for x in by_block.get(i, []) if x["seat_held"] is not False]
            blocks.append(
                b.to_json()
                | {
                    "index": i,
                    "played": len(done),
                    "goals": sum(x["outcome"] == "goal" for x in done),
                    "outcomes": by_block.get(i, []),
                }
            )
        pos = row["position_block"]
        break_until = None
        if 0 < pos < len(plan) and row["position_trial"] == 0:
            brk = plan[pos - 1].break_s
            if brk and pos - 1 in last_at:
                break_until = last_at[pos - 1] + brk
        live = self.live.get(row["id"])
        m = None if live is None else self.hub.get(live.match_id)
        match = None
        if live is not None and m is not None:
            match = {
                "id": live.match_id,
                "running": not m.rules.ended,
                "block": live.block,
                "first_trial": live.first_trial,
                "seat_connected": m.rules.seats[Role(plan[live.block].role)].connected,
            }
        return {
            "id": row["id"],
            "participant": row["participant"],
            "protocol_digest": row["protocol_digest"],
            "state": row["state"],
            "created_at": row["created_at"],
            "updated_at": row["updated_at"],
            "consented_at": row["consented_at"],
            "position": {"block": pos, "trial": row["position_trial"]},
            "block_started": self._started(row["id"], pos),
            "blocks": blocks,
            "match": match,
            "break_until": break_until,
            "now": time.time(),
        }

    # --- the participant's steps --------------------------------------------------------

    async def open(self, participant: str) -> dict[str, Any]:
        """The participant's session of this protocol: their newest one, else a new one."""
        try:
            plan = self.protocol.plan_for(participant)
        except ValueError as e:
            raise StudyError(422, str(e)) from None
        digest = self.protocol.digest
        async with self._lock("participant:" + participant):
            rows = await asyncio.to_thread(self.records.session_rows, participant)
            mine = [r for r in rows if r["protocol_digest"] == digest]
            if mine:
                return await self.view(mine[-1]["id"])
            session_id = "s_" + secrets.token_hex(6)
            now = time.time()
            row = {
                "id": session_id,
                "participant": participant,
                "protocol_digest": digest,
                "created_at": now,
                "state": ACTIVE,
                "position_block": 0,
                "position_trial": 0,
                "updated_at": now,
                "blocks": len(plan),
                "plan_json": json.dumps([b.to_json() for b in plan]),
                "consented_at": None,
            }
            await asyncio.wrap_future(self.records.add_session(row))
        return await self.view(session_id)

    async def consent(self, session_id: str) -> dict[str, Any]:
        row = await self._row(session_id)
        if row["consented_at"] is None:
            fut = self.records.update_session(session_id, consented_at=time.time())
            await asyncio.wrap_future(fut)
        return await self.view(session_id)

    async def next(self, session_id: str) -> dict[str, Any]:
        """A seat for the session's current block: the live match's (a reload, a second
        client), else a new match from the block's next trial. What the client joins."""
        async with self._lock(session_id):
            row = await self._row(session_id)
            if row["consented_at"] is None:
                raise StudyError(409, "the participant has not consented yet")
            live = self.live.get(session_id)
            old = None if live is None else self.hub.get(live.match_id)
            if live is not None and old is not None and not old.rules.ended:
                if live.block == row["position_block"] and row["state"] == ACTIVE:
                    seat = old.rules.seats[Role(self.plan_of(row)[live.block].role)]
                    if seat.token != live.token:  # freed (a normal close): claim it again
                        try:
                            live.token = self.hub.claim(live.match_id, seat.role.value)
                        except SeatError as e:
                            raise StudyError(e.status, str(e)) from None
                    return self._seat_answer(row, live)
                old.end(REPLACED_REASON)
            if old is not None:
                await old.wait_done()  # its trials are committed, so the position is
                row = await self._row(session_id)
            self.live.pop(session_id, None)
            if row["state"] != ACTIVE:
                raise StudyError(409, f"the session is {row['state']}")
            plan = self.plan_of(row)
            block = row["position_block"]
            if block >= len(plan):
                raise StudyError(409, "the session has played every block")
            first = row["position_trial"]
            live = self._start_block(row, plan, block, first)
            self.live[session_id] = live
            if first > 0:
                await self._give_history(session_id, live, plan[block])
            return self._seat_answer(row, live)

    async def _give_history(self, session_id: str, live: LiveBlock, b: BlockPlan) -> None:
        """A block resumed past its first trial: the opponent agent gets the block's earlier
        trials after its reset, which comes once the participant joins, after this returns
        (server/study_resume.py)."""
        match = self.hub.get(live.match_id)
        if match is None:
            return
        role = Role.KEEPER if b.role == "striker" else Role.STRIKER
        delay = delay_s(match.rules.config, role)

        def read() -> list[SeenTrial]:
            rows = self.records.session_trial_rows(session_id)
            return block_history(rows, live.block, live.first_trial, role, delay)

        try:
            match.rules.history = {role: await asyncio.to_thread(read)}
        except ValueError as e:  # a trace not kept: the opponent starts afresh, said so
            log.warning("study %s block %s: the opponent starts afresh: %s", session_id, b.name, e)

    def _start_block(
        self, row: sqlite3.Row, plan: list[BlockPlan], block: int, first: int
    ) -> LiveBlock:
        b = plan[block]
        participant = row["participant"]
        human = SeatSpec(kind=SeatKind.HUMAN)
        agent = SeatSpec(kind=SeatKind.AGENT, agent=b.opponent, templates=b.templates)
        striker, keeper = (human, agent) if b.role == "striker" else (agent, human)
        spec = MatchCreate(
            trials=b.trials - first,
            clock=Clock.REALTIME,
            seed=block_seed(self.protocol.digest, participant, block),
            time_limit_s=b.time_limit_s,
            striker=striker,
            keeper=keeper,
            label=f"study {participant}: {b.name}" + (f" from trial {first + 1}" if first else ""),
            study=StudySpec(
                participant=participant,
                schedule=[p.name for p in plan],
                condition=b.condition,
                notes=f"block {block + 1} of {len(plan)} ({b.name})",
            ),
            intermission_s=self.protocol.intermission_s,
        )
        columns = {
            "study_session": row["id"],
            "study_condition": b.condition,
            "study_block": block,
            "study_block_name": b.name,
            "study_first_trial": first,
            "study_block_trials": b.trials,
            "study_practice": int(b.practice),
            "protocol_digest": self.protocol.digest,
        }
        self._loop = asyncio.get_running_loop()
        try:
            match = self.hub.create(spec, study_block=columns)
        except TooManyWaiting as e:
            raise StudyError(429, str(e)) from None
        except ValueError as e:
            raise StudyError(422, f"cannot start block {b.name!r}: {e}") from None
        match.rules.first_trial = first  # the block's trials (and seeds) from its trial first
        token = match.rules.seats[Role(b.role)].token
        assert token is not None
        return LiveBlock(match.id, token, block, first)

    def _seat_answer(self, row: sqlite3.Row, live: LiveBlock) -> dict[str, Any]:
        b = self.plan_of(row)[live.block]
        return {
            "session_id": row["id"],
            "match_id": live.match_id,
            "role": b.role,
            "token": live.token,
            "ws_path": f"/ws/matches/{live.match_id}",
            "block": live.block,
            "block_name": b.name,
            "first_trial": live.first_trial,
            "trials": b.trials,
        }

    # --- the operator's actions (H22b's console routes them) -----------------------------

    async def _stop_live(self, session_id: str, reason: str) -> None:
        live = self.live.pop(session_id, None)
        m = None if live is None else self.hub.get(live.match_id)
        if m is not None:
            if not m.rules.ended:
                m.end(reason)
            await m.wait_done()

    async def set_state(self, session_id: str, state: str) -> dict[str, Any]:
        """``paused`` (the live match ends; its unfinished trial is played again on resume),
        ``active`` again, or ``ended`` (the session is over)."""
        async with self._lock(session_id):
            row = await self._row(session_id)
            if row["state"] in (ENDED, DONE) and state != row["state"]:
                raise StudyError(409, f"the session is {row['state']}")
            if state in (PAUSED, ENDED):
                await self._stop_live(
                    session_id, PAUSED_REASON if state == PAUSED else ENDED_REASON
                )
            await asyncio.wrap_future(self.records.update_session(session_id, state=state))
        return await self.view(session_id)

    async def skip_block(self, session_id: str) -> dict[str, Any]:
        """The current block is left (its recorded trials stay); the next one is current."""
        async with self._lock(session_id):
            await self._stop_live(session_id, SKIPPED_REASON)
            row = await self._row(session_id)
            if row["state"] in (ENDED, DONE):
                raise StudyError(409, f"the session is {row['state']}")
            nxt = row["position_block"] + 1
            fields: dict[str, Any] = {"position_block": nxt, "position_trial": 0}
            if nxt >= row["blocks"]:
                fields["state"] = DONE
            await asyncio.wrap_future(self.records.update_session(session_id, **fields))
        return await self.view(session_id)
