"""REST under ``/api/study``: the protocol served, participants' sessions, their next seat.

Guarded like the rest of the study (the admin token or the operator's login on a
``--lan`` server): a session hands out seat tokens and names participants. The
protocol itself is open: it holds no participant's data. docs/study.md has the flow.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, HTTPException, Path, Request
from pydantic import BaseModel, Field

from arena_core.protocol import ApiError
from server.access import require_admin
from server.study_sessions import StudyError, StudySessions

router = APIRouter(prefix="/api/study")
# A 422 is FastAPI's validation answer or a one-line detail (a code the study does not take,
# a block's match that cannot be made): server/api_document.py declares both forms.
Admin = Depends(require_admin)
SessionId = Annotated[str, Path(max_length=64)]


class Position(BaseModel):
    block: int  # 0-based, in the participant's plan
    trial: int  # the block trial reached (the next one to play), 0-based


class TrialOutcome(BaseModel):
    block_trial: int
    outcome: str
    match_id: str
    index: int  # the trial's index in its match
    seat_held: bool | None  # False: not the participant's data (played again)


class BlockView(BaseModel):
    """A block of the participant's plan (``BlockPlan``) with what was played of it."""

    name: str
    condition: str
    role: Literal["striker", "keeper"]
    opponent: str
    templates: str | None
    trials: int
    time_limit_s: float
    practice: bool
    instructions: str
    break_s: float | None
    index: int
    played: int  # trials that count (their seat held all through)
    goals: int  # of those
    outcomes: list[TrialOutcome]


class LiveMatch(BaseModel):
    id: str
    running: bool
    block: int
    first_trial: int  # the block trial of the match's trial 0
    seat_connected: bool


class SessionView(BaseModel):
    id: str
    participant: str
    protocol_digest: str
    state: Literal["active", "paused", "ended", "done"]
    created_at: float
    updated_at: float
    consented_at: float | None
    position: Position
    block_started: bool  # the current block had a match already
    blocks: list[BlockView]
    match: LiveMatch | None
    break_until: float | None  # unix s: the break after the previous block ends
    now: float  # the server's unix time, to count a break down with


class StudySeat(BaseModel):
    """The seat of the current block's match: join ``ws_url`` with ``token`` as ``role``."""

    session_id: str
    match_id: str
    role: Literal["striker", "keeper"]
    token: str
    ws_path: str
    ws_url: str
    block: int
    block_name: str
    first_trial: int
    trials: int  # the block's


def _error(description: str) -> dict[str, Any]:
    return {"model": ApiError, "description": description}


class SessionOpen(BaseModel):
    """Body of ``POST /api/study/sessions``: the participant's code (never a name)."""

    model_config = {"extra": "forbid"}
    participant: Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_\-]+$")]


def studies_of(request: Request) -> StudySessions:
    studies: StudySessions | None = request.app.state.hub.studies
    if studies is None:
        raise HTTPException(404, "this server serves no study protocol (arena serve --study FILE)")
    return studies


Studies = Annotated[StudySessions, Depends(studies_of)]


def _http(e: StudyError) -> HTTPException:
    return HTTPException(e.status, str(e))


@router.get("/protocol")
def protocol(studies: Studies) -> dict[str, Any]:
    """The protocol served: conditions, their blocks, groups, order, consent and texts."""
    return studies.protocol.to_json()


@router.get("/protocol/plan/{participant}")
def plan(participant: Annotated[str, Path(max_length=64)], studies: Studies) -> dict[str, Any]:
    """The blocks ``participant`` would play, in their order (nothing is stored)."""
    try:
        blocks = studies.protocol.plan_for(participant)
    except ValueError as e:
        raise HTTPException(422, str(e)) from None
    return {"participant": participant, "blocks": [b.to_json() for b in blocks]}


@router.post("/sessions", dependencies=[Admin])
async def open_session(body: SessionOpen, studies: Studies) -> SessionView:
    """The participant's session of the protocol served: created, or theirs resumed."""
    try:
        return SessionView.model_validate(await studies.open(body.participant))
    except StudyError as e:
        raise _http(e) from None


@router.get("/sessions", dependencies=[Admin])
def list_sessions(studies: Studies) -> list[SessionView]:
    return [SessionView.model_validate(v) for v in studies.list_sync()]


@router.get("/sessions/{session_id}", dependencies=[Admin])
def get_session(session_id: SessionId, studies: Studies) -> SessionView:
    """Position, blocks with their outcomes, the live match (if any) and a break's end."""
    try:
        return SessionView.model_validate(studies.view_sync(session_id))
    except StudyError as e:
        raise _http(e) from None


@router.post("/sessions/{session_id}/consent", dependencies=[Admin])
async def consent(session_id: SessionId, studies: Studies) -> SessionView:
    try:
        return SessionView.model_validate(await studies.consent(session_id))
    except StudyError as e:
        raise _http(e) from None


@router.post(
    "/sessions/{session_id}/next",
    dependencies=[Admin],
    responses={
        409: _error("not consented yet, not active (paused, ended), or every block played"),
        429: _error("too many matches wait for their players already"),
    },
)
async def next_seat(session_id: SessionId, request: Request, studies: Studies) -> StudySeat:
    """The seat of the current block's match (started now if none runs): match id, role,
    token, the block and the block trial it starts at."""
    try:
        out = await studies.next(session_id)
    except StudyError as e:
        raise _http(e) from None
    scheme = "wss" if request.url.scheme == "https" else "ws"
    return StudySeat.model_validate(
        out | {"ws_url": f"{scheme}://{request.url.netloc}{out['ws_path']}"}
    )
