"""REST under ``/api/study``: the protocol served, participants' sessions, their next seat.

Guarded like the rest of the study (the admin token or the operator's login on a
``--lan`` server): a session hands out seat tokens and names participants. The
protocol itself is open: it holds no participant's data. docs/study.md has the flow.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Path, Request
from pydantic import BaseModel, Field

from server.access import require_admin
from server.study_sessions import StudyError, StudySessions

router = APIRouter(prefix="/api/study")
Admin = Depends(require_admin)
SessionId = Annotated[str, Path(max_length=64)]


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
async def open_session(body: SessionOpen, studies: Studies) -> dict[str, Any]:
    """The participant's session of the protocol served: created, or theirs resumed."""
    try:
        return await studies.open(body.participant)
    except StudyError as e:
        raise _http(e) from None


@router.get("/sessions", dependencies=[Admin])
def list_sessions(studies: Studies) -> list[dict[str, Any]]:
    return studies.list_sync()


@router.get("/sessions/{session_id}", dependencies=[Admin])
def get_session(session_id: SessionId, studies: Studies) -> dict[str, Any]:
    """Position, blocks with their outcomes, the live match (if any) and a break's end."""
    try:
        return studies.view_sync(session_id)
    except StudyError as e:
        raise _http(e) from None


@router.post("/sessions/{session_id}/consent", dependencies=[Admin])
async def consent(session_id: SessionId, studies: Studies) -> dict[str, Any]:
    try:
        return await studies.consent(session_id)
    except StudyError as e:
        raise _http(e) from None


@router.post("/sessions/{session_id}/next", dependencies=[Admin])
async def next_seat(session_id: SessionId, request: Request, studies: Studies) -> dict[str, Any]:
    """The seat of the current block's match (started now if none runs): match id, role,
    token, the block and the block trial it starts at."""
    try:
        out = await studies.next(session_id)
    except StudyError as e:
        raise _http(e) from None
    scheme = "wss" if request.url.scheme == "https" else "ws"
    return out | {"ws_url": f"{scheme}://{request.url.netloc}{out['ws_path']}"}
