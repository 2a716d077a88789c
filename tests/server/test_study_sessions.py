"""The study session API against a real server on loopback: who may open a session, the
order of the steps, the seat handed out again, and a server that serves no study."""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.server.conftest import TEST_SETTINGS, LiveServer, start_server
from tests.web.study_protocols import write_protocol

PROTOCOL = """
[study]
name = "api-test"
participant_codes = "P[0-9]{2}|K[0-9]{2}"
intermission_s = 0.2

[[group]]
name = "strikers"
codes = "P.*"
conditions = ["s"]

[[condition]]
name = "s"
role = "striker"
opponent = "hag"
time_limit_s = 30

[[condition.block]]
name = "s-practice"
practice = true
trials = 1

[[condition.block]]
name = "s-main"
trials = 4
"""


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    d = tmp_path_factory.mktemp("sessions")
    study = write_protocol(d, PROTOCOL)
    s = start_server(d / "arena.sqlite3", replace(TEST_SETTINGS, study_file=study))
    yield s
    s.stop()


def post(live: LiveServer, path: str, body: Any = None) -> httpx.Response:
    return httpx.post(f"{live.http}/api/study{path}", json=body, timeout=10)


def test_codes_outside_the_study_are_refused(live: LiveServer) -> None:
    r = post(live, "/sessions", {"participant": "K01"})  # a code of the study, in no group
    assert r.status_code == 422 and "in no group" in r.json()["detail"]
    r = post(live, "/sessions", {"participant": "P1"})
    assert r.status_code == 422 and "does not match" in r.json()["detail"]
    r = post(live, "/sessions", {"participant": "P 01"})
    assert r.status_code == 422  # not a code at all (the body's own check)
    assert httpx.get(f"{live.http}/api/study/sessions", timeout=10).json() == []


def test_a_session_in_order_and_its_seat_handed_out_again(live: LiveServer) -> None:
    s = post(live, "/sessions", {"participant": "P07"}).json()
    sid = s["id"]
    assert s["state"] == "active" and s["position"] == {"block": 0, "trial": 0}
    assert [(b["name"], b["practice"], b["played"]) for b in s["blocks"]] == [
        ("s-practice", True, 0),
        ("s-main", False, 0),
    ]
    assert post(live, "/sessions", {"participant": "P07"}).json()["id"] == sid  # resumed
    r = post(live, f"/sessions/{sid}/next")
    assert r.status_code == 409 and "consented" in r.json()["detail"]
    assert post(live, f"/sessions/{sid}/consent").json()["consented_at"] is not None
    seat = post(live, f"/sessions/{sid}/next").json()
    assert (seat["role"], seat["block"], seat["block_name"], seat["first_trial"]) == (
        "striker",
        0,
        "s-practice",
        0,
    )
    assert seat["ws_url"].endswith(seat["ws_path"])
    again = post(live, f"/sessions/{sid}/next").json()  # a reload: the same match and seat
    assert (again["match_id"], again["token"]) == (seat["match_id"], seat["token"])
    view = httpx.get(f"{live.http}/api/study/sessions/{sid}", timeout=10).json()
    assert view["match"]["id"] == seat["match_id"] and view["match"]["running"] is True
    m = httpx.get(f"{live.http}/api/matches/{seat['match_id']}", timeout=10).json()
    assert m["trials"] == 1 and m["seats"]["keeper"]["agent"] == "hag" and m["has_study"]
    conn = sqlite3.connect(live.db)
    try:
        row = conn.execute(
            "SELECT participant, study_session, study_condition, study_block, study_block_name,"
            " study_first_trial, study_block_trials, study_practice, protocol_digest"
            " FROM matches WHERE id = ?",
            (seat["match_id"],),
        ).fetchone()
    finally:
        conn.close()
    digest = httpx.get(f"{live.http}/api/study/protocol", timeout=10).json()["digest"]
    assert row == ("P07", sid, "s", 0, "s-practice", 0, 1, 1, digest)


def test_an_unknown_session_is_404(live: LiveServer) -> None:
    assert httpx.get(f"{live.http}/api/study/sessions/s_nope", timeout=10).status_code == 404
    assert post(live, "/sessions/s_nope/next").status_code == 404


def test_a_server_without_a_study_says_so(tmp_path: Path) -> None:
    s = start_server(tmp_path / "arena.sqlite3", replace(TEST_SETTINGS, study_file=None))
    try:
        r = httpx.get(f"{s.http}/api/study/protocol", timeout=10)
        assert r.status_code == 404 and "--study" in r.json()["detail"]
    finally:
        s.stop()


def test_a_block_stopped_with_the_server_is_interrupted_and_goes_on(tmp_path: Path) -> None:
    """SIGTERM's path (uvicorn's should_exit, the hub's shutdown): the block's running match
    is 'interrupted'; the same file served again starts the block anew at its next trial."""
    import asyncio
    import json

    from websockets.asyncio.client import connect

    study = write_protocol(tmp_path, PROTOCOL)
    settings = replace(TEST_SETTINGS, study_file=study)
    s = start_server(tmp_path / "arena.sqlite3", settings)
    try:
        sid = post(s, "/sessions", {"participant": "P09"}).json()["id"]
        post(s, f"/sessions/{sid}/consent")
        seat = post(s, f"/sessions/{sid}/next").json()

        async def join() -> None:
            async with connect(s.http.replace("http", "ws") + seat["ws_path"]) as ws:
                await ws.send(
                    json.dumps({"type": "join", "role": "striker", "token": seat["token"]})
                )
                while json.loads(await ws.recv()).get("kind") != "trial_start":
                    pass

        asyncio.run(join())
    finally:
        s.stop()
    conn = sqlite3.connect(tmp_path / "arena.sqlite3")
    try:
        row = conn.execute(
            "SELECT status, end_reason FROM matches WHERE id = ?", (seat["match_id"],)
        ).fetchone()
    finally:
        conn.close()
    assert row == ("interrupted", "interrupted: the server stopped during trial 1")
    again = start_server(tmp_path / "arena.sqlite3", settings)
    try:
        view = httpx.get(f"{again.http}/api/study/sessions/{sid}", timeout=10).json()
        assert view["position"] == {"block": 0, "trial": 0} and view["block_started"] is True
        assert view["match"] is None
        seat2 = post(again, f"/sessions/{sid}/next").json()
        assert seat2["match_id"] != seat["match_id"] and seat2["first_trial"] == 0
    finally:
        again.stop()


def test_trials_given_up_at_their_start_store_a_trace_the_records_and_report_read(
    live: LiveServer,
) -> None:
    """A concede sent on trial_start: the trial ends before (or just after) its first tick.
    Its row is data (``conceded``, a striker's miss), its trace unpacks to at most one row,
    and the exports and the report read it (figure 8 gets at most its first sample)."""
    import asyncio
    import json

    from websockets.asyncio.client import connect

    from arena_core.packed_trace import unpack_trace
    from server.study_data import trial_rows
    from tournament.study_report import study_report

    sid = post(live, "/sessions", {"participant": "P11"}).json()["id"]
    post(live, f"/sessions/{sid}/consent")

    async def give_up(seat: dict[str, Any]) -> None:
        async with connect(live.http.replace("http", "ws") + seat["ws_path"]) as ws:
            await ws.send(json.dumps({"type": "join", "role": "striker", "token": seat["token"]}))
            while True:
                m = json.loads(await asyncio.wait_for(ws.recv(), 30))
                if m.get("kind") == "trial_start":
                    await ws.send(json.dumps({"type": "concede"}))
                if m.get("kind") == "match_end":
                    return

    for _ in range(2):  # the practice block, then the data block
        asyncio.run(give_up(post(live, f"/sessions/{sid}/next").json()))
    view = httpx.get(f"{live.http}/api/study/sessions/{sid}", timeout=10).json()
    assert view["state"] == "done"
    conn = sqlite3.connect(live.db)
    conn.row_factory = sqlite3.Row
    try:
        stored = conn.execute(
            "SELECT t.outcome, t.ticks, t.duration_s, t.trace_gz FROM trials t"
            " JOIN matches m ON m.id = t.match_id WHERE m.study_session = ?",
            (sid,),
        ).fetchall()
        rows = [r for r in trial_rows(conn) if r["participant"] == "P11"]
        report = study_report(conn)
    finally:
        conn.close()
    assert [r["outcome"] for r in stored] == ["conceded"] * 5
    for r in stored:
        trace = unpack_trace(r["trace_gz"])
        assert r["ticks"] <= 1 and len(trace["rows"]) == r["ticks"]
        assert r["duration_s"] == pytest.approx(0.02 * r["ticks"])
        assert [e["kind"] for e in trace["events"]][-1] == "outcome"
    assert sum(r["data"] for r in rows) == 4 and not any(r["outcome"] == "goal" for r in rows)
    assert all(len(s) <= 1 for s in report.figure8["s"])
