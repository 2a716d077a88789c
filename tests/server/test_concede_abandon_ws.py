"""Conceding, pausing and abandonment over a real server's websocket (grace 0.6 s here)."""

from __future__ import annotations

import asyncio
import json
import sqlite3
import subprocess
from typing import Any

import httpx

from tests.flows.readme import readme_argv
from tests.server.conftest import LiveServer, drop, recv_json, recv_until, send, ws_connect
from tests.waiting import wait_for


def _match(live: LiveServer, **kw: Any) -> dict[str, Any]:
    body: dict[str, Any] = {
        "clock": "realtime",
        "trials": 3,
        "time_limit_s": 20.0,
        "intermission_s": 0.2,
        "striker": {"kind": "human"},
        "keeper": {"kind": "agent", "agent": "hag"},
    }
    return live.create(**(body | kw))


def _events(live: LiveServer, match_id: str) -> list[tuple[int, str, dict[str, Any]]]:
    with sqlite3.connect(live.db) as c:
        rows = c.execute(
            "SELECT trial, kind, detail_json FROM match_events WHERE match_id = ? ORDER BY id",
            (match_id,),
        ).fetchall()
    return [(t, k, json.loads(d)) for t, k, d in rows]


def _ended(live: LiveServer, match_id: str, timeout_s: float = 10.0) -> dict[str, Any]:
    def ended() -> dict[str, Any] | None:
        m: dict[str, Any] = httpx.get(f"{live.http}/api/matches/{match_id}", timeout=5).json()
        return m if m["status"] == "ended" else None

    return wait_for(ended, timeout_s, f"{match_id} ended")


def test_a_concede_over_the_websocket_is_stored_as_conceded(live: LiveServer) -> None:
    m = _match(live, trials=2)
    token = m["seats"]["striker"]["token"]

    async def go() -> None:
        async with ws_connect(live.ws(m["id"])) as ws, ws_connect(live.ws(m["id"])) as spec:
            await send(spec, type="join", role="spectator")
            await recv_json(spec)
            await send(spec, type="concede")  # a spectator gives nothing up
            err, _ = await recv_until(spec, lambda x: x["type"] == "error")
            assert (err["code"], err["ref"]) == ("wrong_role", "concede")
            await send(ws, type="join", role="striker", token=token)
            await recv_until(ws, lambda x: x["type"] == "observation")
            await send(ws, type="concede")
            out, _ = await recv_until(ws, lambda x: x.get("kind") == "outcome")
            assert out["detail"] == {
                "outcome": "conceded",
                "reason": "the striker conceded",
                "role": "striker",
            }
            rec, _ = await recv_until(ws, lambda x: x.get("kind") == "trial_recorded")
            assert rec["detail"]["result"]["outcome"] == "conceded"
            await send(ws, type="concede")  # between trials: nothing to give up
            err, _ = await recv_until(ws, lambda x: x["type"] == "error")
            assert err["code"] == "not_now" and err["ref"] == "concede"
            await recv_until(ws, lambda x: x["type"] == "observation")  # trial 2
            await send(ws, type="concede")
            await recv_until(ws, lambda x: x.get("kind") == "match_end")

    asyncio.run(asyncio.wait_for(go(), 30))
    trials = httpx.get(f"{live.http}/api/matches/{m['id']}/trials", timeout=5).json()
    assert [(t["outcome"], t["seat_held"]) for t in trials] == [("conceded", True)] * 2
    assert [t["successful"] for t in trials] == [{"striker": False}] * 2
    concedes = [(t, d) for t, k, d in _events(live, m["id"]) if k == "concede"]
    assert concedes == [(0, {"role": "striker"}), (1, {"role": "striker"})]


def test_a_human_seat_dropped_past_the_grace_ends_the_match_as_abandoned(
    live: LiveServer,
) -> None:
    m = _match(live, time_limit_s=1.5)
    token = m["seats"]["striker"]["token"]

    async def go() -> None:
        ws = await ws_connect(live.ws(m["id"]))
        await send(ws, type="join", role="striker", token=token)
        await recv_until(ws, lambda x: x.get("kind") == "trial_recorded", 10)  # trial 1: timeout
        await recv_until(ws, lambda x: x["type"] == "observation", 5)  # trial 2 is in play
        await drop(ws)

    asyncio.run(asyncio.wait_for(go(), 30))
    ended = _ended(live, m["id"])
    assert ended["end_reason"] == "abandoned: striker seat empty past the 0.6 s grace"
    trials = httpx.get(f"{live.http}/api/matches/{m['id']}/trials", timeout=5).json()
    assert [(t["index"], t["outcome"], t["seat_held"]) for t in trials] == [(0, "timeout", True)]
    with sqlite3.connect(live.db) as c:
        row = c.execute(
            "SELECT status, end_reason FROM matches WHERE id = ?", (m["id"],)
        ).fetchone()
    assert row == ("ended", ended["end_reason"])


def _trial_clock(live_view: dict[str, Any], match_id: str) -> float:
    """The trial clock of ``match_id`` in a ``GET /api/operator/live`` answer."""
    return float(next(x["t"] for x in live_view["matches"] if x["id"] == match_id))


def test_a_paused_match_plays_no_tick_until_resumed(live: LiveServer) -> None:
    m = _match(live, trials=1)
    token = m["seats"]["striker"]["token"]
    url = f"{live.http}/api/operator/matches/{m['id']}"

    async def go() -> None:
        async with ws_connect(live.ws(m["id"])) as ws:
            await send(ws, type="join", role="striker", token=token)
            await recv_until(ws, lambda x: x["type"] == "observation")
            async with httpx.AsyncClient(timeout=5) as http:
                r = await http.post(url + "/pause", json={"note": "a break"})
                assert r.status_code == 200 and r.json()["paused"] is True
                await recv_until(ws, lambda x: x.get("kind") == "match_paused")
                before = (await http.get(f"{live.http}/api/operator/live")).json()
                await asyncio.sleep(0.5)
                during = (await http.get(f"{live.http}/api/operator/live")).json()
                t = [
                    next(x["t"] for x in v["matches"] if x["id"] == m["id"])
                    for v in (before, during)
                ]
                assert t[0] == t[1]  # the trial's clock stood still
                assert (await http.post(url + "/pause")).status_code == 409
                assert (await http.post(url + "/resume")).status_code == 200
                await recv_until(ws, lambda x: x.get("kind") == "match_resumed")
                frame, _ = await recv_until(ws, lambda x: x["type"] == "observation")
                assert frame["t"] > t[0]
            await send(ws, type="concede")
            await recv_until(ws, lambda x: x.get("kind") == "match_end")

    asyncio.run(asyncio.wait_for(go(), 30))
    kinds = [(k, d) for _, k, d in _events(live, m["id"]) if k.startswith("match_")]
    assert kinds == [
        ("match_paused", {"by": "operator", "note": "a break"}),
        ("match_resumed", {"by": "operator"}),
    ]


def _curl(argv: list[str]) -> Any:
    r = subprocess.run(argv, capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_readme_examples_19_and_20_read_the_console_and_pause_a_match(live: LiveServer) -> None:
    m = _match(live, trials=1)
    token = m["seats"]["striker"]["token"]
    subs = {"127.0.0.1:8000": f"127.0.0.1:{live.port}", "m_XXXX": m["id"]}

    async def go() -> None:
        async with ws_connect(live.ws(m["id"])) as ws:
            await send(ws, type="join", role="striker", token=token)
            await recv_until(ws, lambda x: x["type"] == "observation")
            paused = await asyncio.to_thread(_curl, readme_argv(20, 0, subs=subs))
            assert paused["id"] == m["id"] and paused["paused"] is True
            view = await asyncio.to_thread(_curl, readme_argv(19, subs=subs))
            ours = [x for x in view["matches"] if x["id"] == m["id"]]
            assert ours and ours[0]["paused"] and ours[0]["seats"]["striker"]["connected"]
            assert isinstance(view["sessions"], list)  # the served study's participants
            resumed = await asyncio.to_thread(_curl, readme_argv(20, 1, subs=subs))
            assert resumed["paused"] is False
            await send(ws, type="concede")
            await recv_until(ws, lambda x: x.get("kind") == "match_end")

    asyncio.run(asyncio.wait_for(go(), 30))


def test_a_trial_with_a_drop_is_not_held_and_no_demonstration(live: LiveServer) -> None:
    from agents.bis.server_trials import NOT_HELD, TrialFilter, select, sqlite_trials

    m = _match(live, trials=2)
    token = m["seats"]["striker"]["token"]

    async def go() -> None:
        ws = await ws_connect(live.ws(m["id"]))
        await send(ws, type="join", role="striker", token=token)
        await recv_until(ws, lambda x: x["type"] == "observation")
        await drop(ws)  # a moment away in trial 1, back within the grace period
        async with ws_connect(live.ws(m["id"])) as again:
            await send(again, type="join", role="striker", token=token)
            assert (await recv_json(again))["resumed"] is True
            await send(again, type="concede")
            await recv_until(again, lambda x: x.get("kind") == "trial_recorded")
            # trial 2, held: a few ticks (a demonstration's trace has two rows at least)
            await recv_until(again, lambda x: x["type"] == "observation" and x["tick"] >= 5)
            await send(again, type="concede")
            await recv_until(again, lambda x: x.get("kind") == "match_end")

    asyncio.run(asyncio.wait_for(go(), 30))
    trials = httpx.get(f"{live.http}/api/matches/{m['id']}/trials", timeout=5).json()
    assert [(t["seat_held"], t["successful"]) for t in trials] == [
        (False, {}),
        (True, {"striker": False}),
    ]
    demos = httpx.get(f"{live.http}/api/demonstrations", timeout=5).json()
    assert [d["trial"] for d in demos if d["match_id"] == m["id"]] == [1]
    ours = (t for t in sqlite_trials(live.db) if t.match_id == m["id"])
    sel = select(ours, TrialFilter(include_unsuccessful=True), "the test's records")
    assert sel.dropped[NOT_HELD] == 1 and len(sel.kept) == 1  # arena learn's selection
