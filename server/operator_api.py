"""REST under ``/api/operator``: the operator's console (web/static/operator.html).

Admin only (the admin token, or the operator's login cookie on a ``--lan`` server,
server/access.py). What the console reads and does:

- ``GET /live``: every participant's session of the study served (``arena serve
  --study``, server/study_sessions.py) with their block and trial, whether their
  seat is connected, the live match (trial in play, paused) and the outcomes so far;
  and every match that runs now (a study or not), for servers with no protocol.
- ``POST /sessions/{id}/pause`` and ``/resume``: the session's live match is held
  (``Match.pause``: no tick, no trial start, the trial clock stands) and goes on
  where it stood; with no live match (between blocks) the session itself is paused
  (``StudySessions.set_state``) so that no block starts.
- ``POST /sessions/{id}/skip-block`` and ``/end``: ``StudySessions.skip_block`` and
  ``set_state("ended")``.
- ``POST /matches/{id}/pause`` and ``/resume``: any running match.
- ``POST /matches/{id}/trials/{index}/note``: an operator's note on a recorded trial,
  stored as a ``match_events`` row of kind ``operator_note`` (detail ``{"text": ...}``,
  and ``successful`` when the operator also marked the trial, which sets the
  demonstration's annotation as ``PATCH .../annotation`` does); ``GET
  /matches/{id}/notes`` reads them back.
"""

from __future__ import annotations

import asyncio
import json
from typing import TYPE_CHECKING, Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Path, Request
from pydantic import BaseModel, ConfigDict, Field

from arena_core.protocol import ApiError, MatchStatus, SeatKind
from arena_core.types import Role
from server.access import require_admin
from server.hub import MatchHub

if TYPE_CHECKING:
    from server.matches import Match
    from server.study_sessions import StudySessions

router = APIRouter(prefix="/api/operator", dependencies=[Depends(require_admin)])

# The refusals each route gives, declared so the OpenAPI document holds them (tests/fuzz).
_MATCH_STEP: dict[int | str, dict[str, Any]] = {
    404: {"model": ApiError, "description": "no running match of that id"},
    409: {"model": ApiError, "description": "not running (pause), or not paused (resume)"},
}
_SESSION_STEP: dict[int | str, dict[str, Any]] = {
    404: {"model": ApiError, "description": "no study protocol served, or no such session"},
    409: {"model": ApiError, "description": "the session (or its match) is not in a state for it"},
}
Id = Annotated[str, Path(max_length=64)]
TrialIndex = Annotated[int, Path(ge=0, le=100_000)]
NOTE = "operator_note"


class PauseBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    note: Annotated[str, Field(max_length=500)] = ""


class NoteBody(BaseModel):
    """An operator's note on a trial; ``successful`` also marks its human seats' demonstration."""

    model_config = ConfigDict(extra="forbid", strict=True)  # a boolean is never 1 or "yes"
    text: Annotated[str, Field(max_length=2000)] = ""
    successful: bool | None = None


def _hub(request: Request) -> MatchHub:
    hub: MatchHub = request.app.state.hub
    return hub


Hub = Annotated[MatchHub, Depends(_hub)]


def _studies(hub: MatchHub) -> StudySessions | None:
    return getattr(hub, "studies", None)


def _match_view(m: Match) -> dict[str, Any]:
    """A running match as the console shows it: who plays, the trial, seats, outcomes."""
    rules = m.rules
    trial = rules.trial
    seats = {}
    for role in (Role.STRIKER, Role.KEEPER):
        s = m.rules.seats[role]
        seats[role.value] = {
            "kind": s.kind.value,
            "agent": s.agent_name,
            "connected": s.connected or s.kind is SeatKind.AGENT,
            "client": s.client_name,
        }
    return {
        "id": m.id,
        "label": rules.spec.label,
        "status": m.rules.status.value,
        "paused": m.paused,
        "trials": rules.spec.trials,
        "trial": rules.trial_index,
        "in_trial": trial is not None and not trial.done,
        "t": None if trial is None else round(trial.t, 2),
        "seats": seats,
        "outcomes": [r.outcome.value for r in rules.results],
        "participant": None if rules.spec.study is None else rules.spec.study.participant,
        "end_reason": m.rules.end_reason,
    }


@router.get("/live")
async def live(hub: Hub) -> dict[str, Any]:
    """Every participant's session (when a protocol is served) and every running match.

    The sessions are read from SQLite in a worker thread; the matches on the event loop,
    which is the only thread that changes them (so no route here is a plain ``def``)."""
    studies = _studies(hub)
    sessions: list[dict[str, Any]] = []
    if studies is not None:
        sessions = await asyncio.to_thread(studies.list_sync)
        for s in sessions:
            m = studies.live_match(s["id"])
            s["live_match"] = None if m is None else _match_view(m)
    matches = [_match_view(m) for m in list(hub.matches.values()) if not m.rules.ended]
    return {"protocol": studies is not None, "sessions": sessions, "matches": matches}


def _running(hub: MatchHub, match_id: str) -> Match:
    m = hub.get(match_id)
    if m is None or m.rules.ended:
        raise HTTPException(404, f"no running match {match_id!r}")
    return m


def _pause(m: Match, note: str) -> dict[str, Any]:
    why = m.pause(note)
    if why is not None:
        raise HTTPException(409, why)
    return _match_view(m)


def _resume(m: Match) -> dict[str, Any]:
    why = m.resume()
    if why is not None:
        raise HTTPException(409, why)
    return _match_view(m)


@router.post("/matches/{match_id}/pause", responses=_MATCH_STEP)
async def pause_match(match_id: Id, hub: Hub, body: PauseBody | None = None) -> dict[str, Any]:
    return _pause(_running(hub, match_id), body.note if body else "")


@router.post("/matches/{match_id}/resume", responses=_MATCH_STEP)
async def resume_match(match_id: Id, hub: Hub) -> dict[str, Any]:
    return _resume(_running(hub, match_id))


# --- a participant's session -------------------------------------------------------------


def _need_studies(hub: MatchHub) -> StudySessions:
    studies = _studies(hub)
    if studies is None:
        raise HTTPException(404, "this server serves no study protocol (arena serve --study FILE)")
    return studies


async def _session_call(studies: StudySessions, session_id: str, what: str) -> dict[str, Any]:
    from server.study_sessions import StudyError  # the study's module, present with a protocol

    try:
        if what == "skip":
            return await studies.skip_block(session_id)
        return await studies.set_state(session_id, what)
    except StudyError as e:
        raise HTTPException(e.status, str(e)) from None


@router.post("/sessions/{session_id}/pause", responses=_SESSION_STEP)
async def pause_session(session_id: Id, hub: Hub, body: PauseBody | None = None) -> dict[str, Any]:
    """Hold the participant's live match where it stands; with none, pause the session."""
    studies = _need_studies(hub)
    m = studies.live_match(session_id)
    if m is not None and m.rules.status is MatchStatus.RUNNING:
        return {"match": _pause(m, body.note if body else ""), "session": None}
    return {"match": None, "session": await _session_call(studies, session_id, "paused")}


@router.post("/sessions/{session_id}/resume", responses=_SESSION_STEP)
async def resume_session(session_id: Id, hub: Hub) -> dict[str, Any]:
    studies = _need_studies(hub)
    m = studies.live_match(session_id)
    if m is not None and m.paused:
        return {"match": _resume(m), "session": None}
    from server.study_sessions import StudyError

    try:
        view = await studies.view(session_id)
    except StudyError as e:  # no such session: 404, not a 500 (found by tests/fuzz)
        raise HTTPException(e.status, str(e)) from None
    if view["state"] != "paused":
        raise HTTPException(409, "neither the session nor its match is paused")
    return {"match": None, "session": await _session_call(studies, session_id, "active")}


@router.post("/sessions/{session_id}/skip-block", responses=_SESSION_STEP)
async def skip_block(session_id: Id, hub: Hub) -> dict[str, Any]:
    """The current block is left (its recorded trials stay); the next one is current."""
    return await _session_call(_need_studies(hub), session_id, "skip")


@router.post("/sessions/{session_id}/end", responses=_SESSION_STEP)
async def end_session(session_id: Id, hub: Hub) -> dict[str, Any]:
    """The participant's session is over: its live match ends, no further block starts."""
    return await _session_call(_need_studies(hub), session_id, "ended")


# --- notes on trials ---------------------------------------------------------------------


@router.post("/matches/{match_id}/trials/{index}/note")
def note_trial(match_id: Id, index: TrialIndex, body: NoteBody, hub: Hub) -> dict[str, Any]:
    """An operator's note on a recorded trial (and, with ``successful``, its annotation).
    In a worker thread: it only reads and writes SQLite."""
    rows = [r for r in hub.records.trial_rows(match_id) if r["idx"] == index]
    if not rows:
        raise HTTPException(404, f"no recorded trial {index} of {match_id!r}")
    if not body.text.strip() and body.successful is None:
        raise HTTPException(422, "a note needs a text, or 'successful' to mark the trial")
    detail: dict[str, Any] = {"text": body.text.strip(), "by": "operator"}
    if body.successful is not None:
        detail["successful"] = body.successful
        row = rows[0]
        for role in ("striker", "keeper"):
            if row[f"{role}_kind"] == SeatKind.HUMAN.value:
                hub.records.set_successful(match_id, index, role, body.successful).result(30)
    hub.records.add_event(match_id, index, 0, NOTE, detail).result(timeout=30)
    return {"match_id": match_id, "trial": index, "notes": _notes(hub, match_id, index)}


def _notes(hub: MatchHub, match_id: str, index: int | None = None) -> list[dict[str, Any]]:
    return [
        {"trial": e["trial"], "at": e["at"], **json.loads(e["detail_json"])}
        for e in hub.records.event_rows(match_id)
        if e["kind"] == NOTE and (index is None or e["trial"] == index)
    ]


@router.get("/matches/{match_id}/notes")
def notes(match_id: Id, hub: Hub) -> list[dict[str, Any]]:
    return _notes(hub, match_id)
