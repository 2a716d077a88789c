"""A dropped player keeps its seat for the grace period (0.6 s in these tests)."""

from __future__ import annotations

import asyncio
import sqlite3
import time
from typing import Any

import httpx

from tests.server.conftest import LiveServer, drop, recv_json, recv_until, send, ws_connect


def events_once_ended(
    live: LiveServer, match_id: str, timeout_s: float = 20.0
) -> list[tuple[str, str]]:
    """The match's stored seat events, read once its end is committed.

    The records writer commits in order, so once the match row says ``ended`` every event
    of the match before its end is in the file too (the writer thread runs behind the loop).
    """
    deadline = time.monotonic() + timeout_s
    while True:
        conn = sqlite3.connect(live.db)
        try:
            row = conn.execute("SELECT status FROM matches WHERE id = ?", (match_id,)).fetchone()
            if row is not None and row[0] == "ended":
                rows = conn.execute(
                    "SELECT kind, detail_json FROM match_events WHERE match_id = ? ORDER BY id",
                    (match_id,),
                ).fetchall()
                return [(k, d) for k, d in rows]
        finally:
            conn.close()
        assert time.monotonic() < deadline, f"match {match_id} not recorded as ended"
        time.sleep(0.02)


def _match(live: LiveServer, clock: str = "lockstep", striker: str = "human") -> dict[str, Any]:
    return live.create(
        clock=clock,
        trials=1,
        time_limit_s=30.0,
        lockstep_deadline_s=0.05,
        striker={"kind": striker},
        keeper={"kind": "agent", "agent": "hag"},
    )


def test_reconnect_within_grace_resumes_with_snapshot(live: LiveServer) -> None:
    m = _match(live)
    token = m["seats"]["striker"]["token"]

    async def go() -> None:
        async with ws_connect(live.ws(m["id"])) as spec:
            await send(spec, type="join", role="spectator")
            await recv_json(spec)
            ws = await ws_connect(live.ws(m["id"]))
            await send(ws, type="join", role="striker", token=token)
            assert (await recv_json(ws))["resumed"] is False
            for seq in range(1, 6):
                obs, _ = await recv_until(ws, lambda x: x["type"] == "observation")
                await send(ws, type="input", seq=seq, tick=obs["tick"], action={"dx": 1.0})
            await recv_until(ws, lambda x: x["type"] == "observation")
            await drop(ws)
            dropped, _ = await recv_until(spec, lambda x: x.get("kind") == "seat_dropped")
            assert dropped["detail"]["role"] == "striker"
            ws = await ws_connect(live.ws(m["id"]))
            await send(ws, type="join", role="striker", token=token)
            w = await recv_json(ws)
            snap = w["snapshot"]
            assert w["resumed"] is True and snap["in_trial"] and snap["last_seq"] == 5
            assert snap["observation"] is not None and snap["tick"] >= 5
            _resumed, seen = await recv_until(spec, lambda x: x.get("kind") == "seat_resumed")
            assert "seat_freed" not in [x.get("kind") for x in seen]
            # a state the robot was left in while away: neutral, as the frames say
            states = [x for x in seen if x["type"] == "state"]
            assert states and states[-1]["actions"]["striker"]["dx"] == 0.0
            await send(ws, type="input", seq=5, tick=snap["tick"], action={})
            assert (await recv_until(ws, lambda x: x["type"] == "error"))[0]["code"] == "bad_seq"
            await ws.close()

    asyncio.run(asyncio.wait_for(go(), 20))
    httpx.post(f"{live.http}/api/matches/{m['id']}/end")


def test_after_grace_the_seat_is_freed_once(live: LiveServer) -> None:
    """A program's open seat (a human one ends the match: test_abandoned.py)."""
    # lockstep would finish the trial at once without its striker
    m = _match(live, "realtime", striker="remote_agent")
    token = m["seats"]["striker"]["token"]

    async def go() -> None:
        async with ws_connect(live.ws(m["id"])) as spec:
            await send(spec, type="join", role="spectator")
            await recv_json(spec)
            ws = await ws_connect(live.ws(m["id"]))
            await send(ws, type="join", role="striker", token=token)
            await recv_json(ws)
            await drop(ws)
            freed, _ = await recv_until(spec, lambda x: x.get("kind") == "seat_freed", 5)
            assert freed["detail"] == {"role": "striker", "client": "", "reason": "grace_expired"}
            async with ws_connect(live.ws(m["id"])) as late:
                await send(late, type="join", role="striker", token=token)
                err = await recv_json(late)
                assert err["code"] == "bad_token"
            claim = httpx.post(f"{live.http}/api/matches/{m['id']}/seats/striker")
            assert claim.status_code == 200 and claim.json()["token"] != token
            again = await ws_connect(live.ws(m["id"]))
            await send(again, type="join", role="striker", token=claim.json()["token"])
            w = await recv_json(again)
            assert w["type"] == "welcome" and w["resumed"] is False
            await drop(again)
            # A second drop, a second freeing: waited for as the spectator sees it.
            freed, _ = await recv_until(spec, lambda x: x.get("kind") == "seat_freed", 10)
            assert freed["detail"]["reason"] == "grace_expired"
            async with httpx.AsyncClient(base_url=live.http, timeout=10) as http:
                r = await http.post(f"/api/matches/{m['id']}/end")
                assert r.status_code == 200, r.text
            _, seen = await recv_until(spec, lambda x: x.get("kind") == "match_end", 10)
            assert "seat_freed" not in [x.get("kind") for x in seen]

    asyncio.run(asyncio.wait_for(go(), 30))
    kinds = [k for k, _ in events_once_ended(live, m["id"])]
    assert kinds == [
        "seat_joined",
        "seat_dropped",
        "seat_freed",
        "seat_joined",
        "seat_dropped",
        "seat_freed",
    ]


def test_second_connection_replaces_the_first(live: LiveServer) -> None:
    m = _match(live)
    token = m["seats"]["striker"]["token"]

    async def go() -> None:
        first = await ws_connect(live.ws(m["id"]))
        await send(first, type="join", role="striker", token=token)
        await recv_json(first)
        async with ws_connect(live.ws(m["id"])) as second:
            await send(second, type="join", role="striker", token=token)
            assert (await recv_json(second))["resumed"] is True
            err, _ = await recv_until(first, lambda x: x["type"] == "error")
            assert err["code"] == "replaced"
            await asyncio.wait_for(first.wait_closed(), 5)
            assert first.close_code == 4010

    asyncio.run(asyncio.wait_for(go(), 20))
    httpx.post(f"{live.http}/api/matches/{m['id']}/end")
