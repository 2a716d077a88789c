"""How ``arena teleop`` gets its seat over REST: the given token, a claimed seat, or a new match.

``take_seat`` is the one place the client asks the server for a seat before it joins:
with a match and a token it asks nothing; with a match only it claims the role's seat
(``POST /api/matches/{id}/seats/{role}``); with neither it creates a match of the person
against an agent (``DEFAULT_OPPONENT``) and takes the seat token of the answer. A refusal
is a ``TeleopError`` that says why in one line.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import httpx

from arena_core.protocol import MatchCreate, MatchInfo, SeatKind, SeatSpec, SeatToken
from arena_core.types import Role

# The opponent of a match the client creates, by the person's own role: a striker
# plays against HAG, a keeper against the BIS striker (the paper's two studies).
DEFAULT_OPPONENT = {Role.STRIKER: "hag", Role.KEEPER: "bis"}


class TeleopError(Exception):
    """A refusal the client cannot go on from (said in one line, exit status 1)."""


class Taken(NamedTuple):
    match_id: str
    token: str | None  # None: an open seat needs none (the server's own rule)
    created: MatchInfo | None  # the match the client created, if it did


def detail(r: httpx.Response) -> str:
    """The server's reason in a response (its ``detail``), else the start of its body."""
    try:
        body = r.json()
    except ValueError:
        return r.text[:200]
    return str(body.get("detail", body)) if isinstance(body, dict) else str(body)[:200]


async def take_seat(
    http: httpx.AsyncClient,
    role: Role,
    match_id: str | None,
    token: str | None,
    trials: int,
    opponent: str | None = None,
) -> Taken:
    """The match and the seat token to join with (see the module's text)."""
    if match_id is None:
        human = SeatSpec(kind=SeatKind.HUMAN)
        agent = SeatSpec(kind=SeatKind.AGENT, agent=opponent or DEFAULT_OPPONENT[role])
        striker, keeper = (human, agent) if role is Role.STRIKER else (agent, human)
        body = MatchCreate(trials=trials, striker=striker, keeper=keeper)
        r = await http.post("/api/matches", json=body.model_dump(mode="json"))
        if r.status_code != 201:
            raise TeleopError(f"cannot create a match: HTTP {r.status_code}: {detail(r)}")
        info = MatchInfo.model_validate(r.json())
        key: Literal["striker", "keeper"] = "striker" if role is Role.STRIKER else "keeper"
        return Taken(info.id, info.seats[key].token, info)
    if token is None:
        r = await http.post(f"/api/matches/{match_id}/seats/{role.value}")
        if r.status_code != 200:
            why = {409: "is claimed already; pass its --token", 400: "is an agent seat"}
            reason = why.get(r.status_code, f"cannot be claimed: {detail(r)}")
            raise TeleopError(f"the {role.value} seat of {match_id} {reason}")
        token = SeatToken.model_validate(r.json()).token
    return Taken(match_id, token, None)
