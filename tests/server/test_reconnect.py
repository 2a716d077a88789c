"""A dropped player keeps its seat for the grace period (0.6 s in these tests)."""

from __future__ import annotations

import asyncio
import sqlite3
from typing import Any

import httpx

from tests.server.conftest import LiveServer, drop, recv_json, recv_until, send, ws_connect


def _match(live: LiveServer, clock: str = "lockstep") -> dict[str, Any]:
    return live.create(
        clock=clock,
        trials=1,
        time_limit_s=30.0,
        lockstep_deadline_s=0.05,
        striker={"kind": "human"},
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
    m = _match(live, "realtime")  # lockstep would finish the trial at once without its striker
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
            await asyncio.sleep(live.hub.settings.grace_s + 0.3)  # a second drop, a second freeing

    asyncio.run(asyncio.wait_for(go(), 20))
    httpx.post(f"{live.http}/api/matches/{m['id']}/end")
    conn = sqlite3.connect(live.db)
    kinds = [
        k
        for (k,) in conn.execute(
            "SELECT kind FROM match_events WHERE match_id = ? ORDER BY id", (m["id"],)
        )
    ]
    conn.close()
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
