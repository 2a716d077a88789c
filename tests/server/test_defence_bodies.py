"""REST bodies hold JSON's types as the OpenAPI document states them (issue 23, Schemathesis).

pydantic's lax mode took ``false`` for a number (``time_limit_s: false`` was 0.0,
then refused by its bound, ``trials: true`` was a set of 1 trial), ``"5"`` for an
integer and ``1`` or ``"yes"`` for a boolean: Schemathesis's negative cases
(POST /api/matches, ST201) were accepted. Now each is a 422 naming the field,
and what JSON allows (an integer where a number is asked for, an enum by its
string) is still taken. Against a real server on loopback.
"""

from __future__ import annotations

from typing import Any

import httpx
import pytest

from arena_core.protocol import MatchCreate
from tests.server.conftest import LiveServer

HUMAN = {"kind": "human"}


@pytest.mark.parametrize(
    ("body", "field", "expected"),
    [
        ({"trials": True}, "trials", "a valid integer"),
        ({"trials": "5"}, "trials", "a valid integer"),
        ({"trials": 2.0}, "trials", "a valid integer"),
        ({"seed": False}, "seed", "a valid integer"),
        ({"time_limit_s": False}, "time_limit_s", "a valid number"),
        ({"time_limit_s": "30"}, "time_limit_s", "a valid number"),
        ({"intermission_s": True}, "intermission_s", "a valid number"),
        ({"lockstep_deadline_s": True}, "lockstep_deadline_s", "a valid number"),
        ({"sensing": {"opponent_delay_s": True}}, "sensing.opponent_delay_s", "a valid number"),
        ({"sensing": {"full_visibility": 1}}, "sensing.full_visibility", "a valid boolean"),
        ({"sensing": {"full_visibility": "yes"}}, "sensing.full_visibility", "a valid boolean"),
        ({"clock": 1}, "clock", "'realtime' or 'lockstep'"),
        ({"striker": {"kind": True}}, "striker.kind", "'human', 'agent' or 'remote_agent'"),
        ({"label": 5}, "label", "a valid string"),
    ],
)
def test_a_match_body_of_the_wrong_json_type_gets_422_naming_the_field(
    live: LiveServer, body: dict[str, Any], field: str, expected: str
) -> None:
    before = len(live.hub.matches)
    r = httpx.post(f"{live.http}/api/matches", json={"striker": HUMAN, **body}, timeout=10)
    assert r.status_code == 422, (body, r.status_code, r.text)
    detail = r.json()["detail"]
    assert [".".join(map(str, d["loc"])) for d in detail] == [f"body.{field}"], detail
    assert expected in detail[0]["msg"], detail
    assert len(live.hub.matches) == before  # nothing was created


def test_what_json_allows_is_still_taken(live: LiveServer) -> None:
    """An integer for a number (JSON has one number type), enums and roles by their strings."""
    m = live.create(
        trials=2,
        clock="lockstep",
        seed=7,
        time_limit_s=30,
        intermission_s=0,
        lockstep_deadline_s=2,
        sensing={"opponent_delay_s": 0, "full_visibility": True},
        striker=HUMAN,
        keeper={"kind": "agent", "agent": "hag"},
    )
    assert (m["clock"], m["time_limit_s"], m["intermission_s"]) == ("lockstep", 30.0, 0.0)
    assert m["sensing"] == {"opponent_delay_s": 0.0, "full_visibility": True}
    httpx.post(f"{live.http}/api/matches/{m['id']}/end", timeout=10)
    # in Python, too: the server's own code builds bodies from enum members and strings
    spec = MatchCreate.model_validate({"clock": "lockstep", "striker": {"kind": "agent"}})
    assert spec.clock.value == "lockstep" and spec.striker.kind.value == "agent"


def test_booleans_of_the_annotation_and_the_note_are_booleans(live: LiveServer) -> None:
    m = live.create(trials=1, striker=HUMAN)
    base = f"{live.http}/api/matches/{m['id']}/trials/0/annotation"
    for bad in (1, "true", None):
        r = httpx.patch(base, json={"successful": bad}, timeout=10)
        assert r.status_code == 422, (bad, r.text)
        assert r.json()["detail"][0]["loc"] == ["body", "successful"]
    note = f"{live.http}/api/operator/matches/{m['id']}/trials/0/note"
    for bad in (0, "false"):
        r = httpx.post(note, json={"text": "x", "successful": bad}, timeout=10)
        assert r.status_code == 422, (bad, r.text)
        assert r.json()["detail"][0]["loc"] == ["body", "successful"]
    # the same match and trial, with a boolean: past validation (no trial was played: 404)
    r = httpx.patch(base, json={"successful": True}, timeout=10)
    assert r.status_code == 404, r.text
    httpx.post(f"{live.http}/api/matches/{m['id']}/end", timeout=10)
