"""The REST API under ``/api``: matches, seats, trials, traces, export, demonstrations.

Live matches answer from memory; ended ones (and those of earlier runs) from
the records. Handlers that read SQLite are plain ``def``: FastAPI runs them in
its thread pool, off the event loop that ticks the matches.
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Iterator
from typing import Annotated, Literal

from fastapi import APIRouter, Depends, HTTPException, Path, Query, Request
from fastapi.responses import Response, StreamingResponse
from pydantic import TypeAdapter
from starlette.concurrency import run_in_threadpool

from agents import registry
from arena_core.protocol import (
    PROTOCOL_VERSION,
    AnnotationPatch,
    ApiError,
    Demonstration,
    Health,
    MatchCreate,
    MatchInfo,
    SeatToken,
    TemplateSet,
    TrialRecord,
)
from arena_core.types import Role
from server import jsonl_export, match_views, mcap_export
from server.access import holds_token, is_admin, require_admin, unauthorized
from server.hub import MatchHub, SeatError, TooManyWaiting
from server.match_listing import listing_of
from server.record_models import demonstrations_of, info_from_row, result_of, trial_records
from server.trace_stream import trace_json

RoleName = Literal["striker", "keeper"]
MAX_TRIAL_INDEX = 1_000_000  # above any set's trials (at most 1000); SQLite's integers are 64-bit
TrialIndex = Annotated[int, Path(ge=0, le=MAX_TRIAL_INDEX)]
MatchId = Annotated[str, Path(max_length=64)]
router = APIRouter(prefix="/api")


# Each route's own refusals in the OpenAPI document (the layers' ones, and 422's two
# forms: server/api_document.py)
NO_MATCH: dict[int | str, dict[str, object]] = {
    404: {"model": ApiError, "description": "no such match"}
}
NO_TRIAL: dict[int | str, dict[str, object]] = {
    404: {"model": ApiError, "description": "no such match or recorded trial"}
}


async def hub_of(request: Request) -> MatchHub:
    """``async``: FastAPI runs a plain ``def`` dependency in its thread pool, a thread hop
    for every request (whose wake-ups took the GIL from the tick loop) to read an attribute."""
    hub: MatchHub = request.app.state.hub
    return hub


Hub = Annotated[MatchHub, Depends(hub_of)]


Admin = Depends(require_admin)  # server/access.py: the roles


# Handlers that only read the live matches are ``async def``: they run on the event
# loop, between ticks, instead of in a worker thread that would read the matches
# while the loop changes them and take the GIL from the tick loop (clients poll them).


@router.get("/health")
async def health(hub: Hub) -> Health:
    import time

    return Health(
        status="ok",
        protocol_version=PROTOCOL_VERSION,
        matches=len(hub.matches),
        running=hub.running,
        connections=hub.stats.connections,
        uptime_s=time.monotonic() - hub.started,
        db=str(hub.records.path),
        viewer_url=hub.settings.viewer_url,
    )


@router.get("/stats")
async def stats(hub: Hub, request: Request) -> dict[str, float]:
    """Realtime tick lateness (ms after schedule) since start or the last reset."""
    out = await run_in_threadpool(hub.stats.summary)  # percentiles off the loop
    out["connections"] = hub.stats.connections
    out["running"] = hub.running
    out["overruns"] = sum(m.overruns for m in list(hub.matches.values()))
    out["stale_inputs"] = sum(  # late inputs of a burst, dropped: server/seats.py
        s.stale_inputs for m in list(hub.matches.values()) for s in m.rules.seats.values()
    )
    out.update(request.app.state.faults.summary())  # fault_<reason>: server/tick_stats.py
    return out


@router.post("/stats/reset", dependencies=[Admin])
def reset_stats(hub: Hub, request: Request) -> dict[str, str]:
    hub.stats.clear()
    request.app.state.faults.clear()
    return {"status": "ok"}


@router.get("/agents")
def agents() -> list[str]:
    return registry.names()


@router.post(
    "/matches",
    status_code=201,
    dependencies=[Admin],
    responses={
        429: {"model": ApiError, "description": "64 matches wait for their players already"}
    },
)
async def create_match(spec: MatchCreate, hub: Hub) -> MatchInfo:
    try:
        match = hub.create(spec)
    except TooManyWaiting as e:
        raise HTTPException(429, str(e)) from None
    except ValueError as e:
        raise HTTPException(422, str(e)) from None
    return match_views.info(match.rules, with_tokens=True)


@router.get("/matches", response_model=list[MatchInfo])
async def list_matches(
    request: Request, hub: Hub, limit: Annotated[int, Query(ge=1, le=1000)] = 200
) -> Response:
    """Newest first. The bytes kept from the last listing while nothing changed, else built
    in a worker thread as JSON, ended matches from a cache (server/match_listing.py)."""
    listing = listing_of(request.app.state, info_from_row)
    body = listing.kept(hub, limit)
    if body is None:
        body = await run_in_threadpool(listing.json, hub, limit)
    return Response(body, media_type="application/json")


def _match_or_404(hub: MatchHub, match_id: str) -> MatchInfo:
    m = hub.get(match_id)
    if m is not None:
        return match_views.info(m.rules)
    row = hub.records.match_row(match_id)
    if row is None:
        raise HTTPException(404, f"no match {match_id!r}")
    return info_from_row(hub, row)


@router.get("/matches/{match_id}", responses=NO_MATCH)
async def get_match(match_id: str, hub: Hub) -> MatchInfo:
    m = hub.get(match_id)
    if m is not None:
        return match_views.info(m.rules)
    return await run_in_threadpool(_match_or_404, hub, match_id)  # from SQLite


@router.post("/matches/{match_id}/end", dependencies=[Admin], responses=NO_MATCH)
async def end_match(match_id: str, hub: Hub) -> MatchInfo:
    m = hub.get(match_id)
    if m is None:
        raise HTTPException(404, f"no running match {match_id!r}")
    m.next_match = None
    m.end("ended by admin")
    await m.wait_done()
    return match_views.info(m.rules)


@router.post(
    "/matches/{match_id}/seats/{role}",
    dependencies=[Admin],
    responses={
        400: {"model": ApiError, "description": "the seat is played by the server"},
        **NO_MATCH,
        409: {"model": ApiError, "description": "the seat is claimed already"},
    },
)
async def claim_seat(match_id: MatchId, role: RoleName, request: Request, hub: Hub) -> SeatToken:
    """A new token for a free seat (the creator's token, if any, stops working)."""
    try:
        token = hub.claim(match_id, role)
    except SeatError as e:
        raise HTTPException(e.status, str(e)) from None
    scheme = "wss" if request.url.scheme == "https" else "ws"
    url = f"{scheme}://{request.url.netloc}/ws/matches/{match_id}"
    return SeatToken(match_id=match_id, role=role, token=token, ws_url=url)


@router.get("/matches/{match_id}/trials", responses=NO_MATCH, response_model=list[TrialRecord])
def list_trials(match_id: str, hub: Hub) -> Response:
    """As JSON made here, in the worker thread (up to 1000 trials: not on the tick loop)."""
    _match_or_404(hub, match_id)
    records = trial_records(hub.records, match_id)
    return Response(_TRIALS.dump_json(records), media_type="application/json")


_TRIALS = TypeAdapter(list[TrialRecord])


@router.get(
    "/matches/{match_id}/trials/{index}/trace",
    response_class=StreamingResponse,
    responses={200: {"content": {"application/json": {}}}, **NO_TRIAL},
)
def get_trace(match_id: MatchId, index: TrialIndex, hub: Hub) -> StreamingResponse:
    """``{"match_id", "index", "result", "trace"}``, the trace sent in bounded pieces."""
    row = hub.records.trial_row(match_id, index)
    if row is None:
        raise HTTPException(404, f"no recorded trial {index} of {match_id!r}")
    blob = row["trace_gz"]
    if blob is None:
        raise HTTPException(404, "this match keeps results only, not traces (an exhibition)")
    head = {"match_id": match_id, "index": index, "result": result_of(row).model_dump()}

    def body() -> Iterator[bytes]:
        yield json.dumps(head, separators=(",", ":")).encode()[:-1] + b',"trace":'
        yield from trace_json(blob)
        yield b"}"

    return StreamingResponse(body(), media_type="application/json")


@router.get(
    "/matches/{match_id}/export",
    dependencies=[Admin],
    response_class=StreamingResponse,
    responses={200: {"content": {"application/x-ndjson": {}}}, **NO_MATCH},
)
def export_match(match_id: MatchId, hub: Hub) -> StreamingResponse:
    info = _match_or_404(hub, match_id)
    lines = jsonl_export.match_lines(hub.records, info, match_id)  # server/jsonl_export.py
    headers = {"Content-Disposition": f'attachment; filename="{match_id}.jsonl"'}
    return StreamingResponse(lines, media_type="application/x-ndjson", headers=headers)


@router.get(
    "/matches/{match_id}/export.mcap",
    dependencies=[Admin],
    response_class=StreamingResponse,
    responses={200: {"content": {"application/octet-stream": {}}}, **NO_MATCH},
)
def export_mcap(match_id: MatchId, hub: Hub) -> StreamingResponse:
    """The recorded match as one MCAP file for Foxglove (topics: docs/mcap.md)."""
    _match_or_404(hub, match_id)
    # In memory up to 16 MB; the response's iterator closes it.
    out = tempfile.SpooledTemporaryFile(max_size=16 << 20)  # noqa: SIM115
    try:
        with hub.records.reading() as c:
            mcap_export.write_match(out, c, match_id)
    except mcap_export.ExportError as e:
        out.close()
        raise HTTPException(404, str(e)) from None
    out.seek(0)

    def chunks() -> Iterator[bytes]:
        with out:
            while chunk := out.read(1 << 16):
                yield chunk

    headers = {"Content-Disposition": f'attachment; filename="{match_id}.mcap"'}
    return StreamingResponse(chunks(), media_type="application/octet-stream", headers=headers)


@router.patch(
    "/matches/{match_id}/trials/{index}/annotation",
    responses={
        401: {
            "model": ApiError,
            "description": "neither the admin nor a seat token",
            "headers": {"WWW-Authenticate": {"schema": {"type": "string"}}},
        },
        403: {"model": ApiError, "description": "a seat token that is not this role's"},
        **NO_TRIAL,
    },
)
def patch_annotation(
    match_id: MatchId, index: TrialIndex, body: AnnotationPatch, request: Request, hub: Hub
) -> TrialRecord:
    """The admin, or the holder of that role's seat token of this (live) match."""
    admin = is_admin(request)
    if not admin and bearer_free(request):
        raise unauthorized("admin or the seat's token: 'Authorization: Bearer <token>'")
    recs = [r for r in trial_records(hub.records, match_id) if r.index == index]
    if not recs:
        raise HTTPException(404, f"no recorded trial {index} of {match_id!r}")
    humans = recs[0].human_roles
    role = body.role
    if role is None:
        if len(humans) != 1:
            raise HTTPException(422, "say which human seat: 'role' is striker or keeper")
        role = humans[0]
    if role not in humans:
        raise HTTPException(404, f"the {role} of trial {index} was not played by a human")
    if not admin and not _holds_seat(request, hub, match_id, role):
        raise HTTPException(403, f"this token is not the {role} seat's of {match_id}")
    hub.records.set_successful(match_id, index, role, body.successful).result(timeout=30)
    return next(r for r in trial_records(hub.records, match_id) if r.index == index)


@router.get("/demonstrations", dependencies=[Admin])
def demonstrations(
    hub: Hub,
    participant: str | None = None,
    successful: bool | None = None,
    role: RoleName | None = None,
) -> list[Demonstration]:
    return demonstrations_of(hub.records, participant, successful, role)


@router.get("/templates")
def templates(hub: Hub) -> list[TemplateSet]:
    """The template files BIS seats can play from (``arena serve --templates``), default first."""
    return hub.templates.listing()


@router.get(
    "/exhibition", responses={404: {"model": ApiError, "description": "no exhibition is running"}}
)
def exhibition(hub: Hub) -> dict[str, str]:
    mid = hub.exhibition_id
    if mid is None or (m := hub.get(mid)) is None or m.rules.ended:
        raise HTTPException(404, "no exhibition match is running")
    return {"match_id": mid}


def bearer_free(request: Request) -> bool:
    return "authorization" not in request.headers


def _holds_seat(request: Request, hub: MatchHub, match_id: str, role: str) -> bool:
    match = hub.get(match_id)
    if match is None:
        return False  # the match is gone from memory: admin only
    return any(holds_token(request, t) for t in match.rules.seats[Role(role)].issued_tokens)
