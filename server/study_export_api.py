"""The study's exports over REST: ``GET /api/study/trials.csv`` and ``/api/study/participants.csv``.

Admin only (a participant's records are the experimenter's). The tables and their
columns are ``server/study_data.py``'s, documented in docs/study.md, "Records and
exports". Plain ``def`` handlers: FastAPI runs them in its thread pool, off the loop
that ticks the matches.
"""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request
from fastapi.responses import Response

from server.access import require_admin
from server.hub import MatchHub
from server.study_data import (
    PARTICIPANT_COLUMNS,
    TRIAL_COLUMNS,
    participant_rows,
    to_csv,
    trial_rows,
)

router = APIRouter(
    prefix="/api/study", tags=["study exports"], dependencies=[Depends(require_admin)]
)

CSV = "text/csv; charset=utf-8"


def _hub(request: Request) -> MatchHub:
    hub: MatchHub = request.app.state.hub
    return hub


def _csv(text: str, name: str) -> Response:
    return Response(
        text, media_type=CSV, headers={"Content-Disposition": f'attachment; filename="{name}"'}
    )


@router.get("/trials.csv", response_class=Response)
def trials_csv(request: Request) -> Response:
    """One row per trial of a participant (practice and excluded trials too: see ``data``)."""
    with _hub(request).records.reading() as conn:
        rows = trial_rows(conn)
    return _csv(to_csv(rows, TRIAL_COLUMNS), "trials.csv")


@router.get("/participants.csv", response_class=Response)
def participants_csv(request: Request) -> Response:
    """One row per participant and condition, counted over the data trials."""
    with _hub(request).records.reading() as conn:
        rows = participant_rows(trial_rows(conn))
    return _csv(to_csv(rows, PARTICIPANT_COLUMNS), "participants.csv")
