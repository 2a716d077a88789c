"""Joining and leaving a seat: the welcome comes first, a leave frees the seat at once,
and a player that also watches the state still gets its observation every tick."""

from __future__ import annotations

import asyncio
import sqlite3
import time
from typing import Any

import httpx

from tests.server.conftest import LiveServer, drop, recv_json, recv_until, send, ws_connect


def _match(live: LiveServer, clock: str = "realtime", **kw: Any) -> dict[str, Any]:
    body: dict[str, Any] = {
        "clock": clock,
        "trials": 1,
        "time_limit_s": 30.0,
        "intermission_s": 0.0,
        "striker": {"kind": "human"},
        "keeper": {"kind": "agent", "agent": "hag"},
    }
    body.update(kw)
    return live.create(**body)


def _events(live: LiveServer, match_id: str) -> list[tuple[str, str]]:
    conn = sqlite3.connect(live.db)
    rows = conn.execute(
        "SELECT kind, detail_json FROM match_events WHERE match_id = ? ORDER BY id", (match_id,)
    ).fetchall()
    conn.close()
    return [(k, d) for k, d in rows]


def test_welcome_comes_before_the_seats_own_join_event(live: LiveServer) -> None:
    """Fresh join (the one that starts a lockstep match), resumption and takeover."""
    m = _match(live, "lockstep", keeper={"kind": "remote_agent"}, lockstep_deadline_s=0.05)
    tokens = {r: m["seats"][r]["token"] for r in ("striker", "keeper")}

    async def first_two(ws: Any) -> list[tuple[str, str | None]]:
        out = []
        for _ in range(2):
            x = await recv_json(ws)
            out.append((x["type"], x.get("kind")))
        return out

    async def go() -> None:
        keeper = await ws_connect(live.ws(m["id"]))
        await send(keeper, type="join", role="keeper", token=tokens["keeper"])
        assert await first_two(keeper) == [("welcome", None), ("event", "seat_joined")]
        striker = await ws_connect(live.ws(m["id"]))
        await send(striker, type="join", role="striker", token=tokens["striker"], client="s")
        # this join starts the match: welcome, then its own seat_joined, then the trial
        assert await first_two(striker) == [("welcome", None), ("event", "seat_joined")]
        start, _ = await recv_until(striker, lambda x: x.get("kind") == "trial_start")
        assert start["detail"]["index"] == 0
        await drop(striker)
        striker = await ws_connect(live.ws(m["id"]))
        await send(striker, type="join", role="striker", token=tokens["striker"])
        assert await first_two(striker) == [("welcome", None), ("event", "seat_resumed")]
        taker = await ws_connect(live.ws(m["id"]))  # takes the seat over from ``striker``
        await send(taker, type="join", role="striker", token=tokens["striker"])
        assert await first_two(taker) == [("welcome", None), ("event", "seat_resumed")]
        for ws in (striker, taker, keeper):
            await drop(ws)

    asyncio.run(asyncio.wait_for(go(), 20))
    httpx.post(f"{live.http}/api/matches/{m['id']}/end")


def _leave_case(live: LiveServer, how: str) -> None:
    m = _match(live)
    token = m["seats"]["striker"]["token"]
    grace = live.hub.settings.grace_s

    async def go() -> float:
        async with ws_connect(live.ws(m["id"])) as spec:
            await send(spec, type="join", role="spectator")
            await recv_json(spec)
            ws = await ws_connect(live.ws(m["id"]))
            await send(ws, type="join", role="striker", token=token, client="me")
            await recv_until(ws, lambda x: x["type"] == "observation")
            t0 = time.monotonic()
            if how == "left":
                await send(ws, type="leave")
                await asyncio.wait_for(ws.wait_closed(), 5)
                assert ws.close_code == 1000  # the server closes normally after a leave
            else:
                await ws.close()  # close code 1000
            freed, seen = await recv_until(spec, lambda x: x.get("kind") == "seat_freed", 5)
            waited = time.monotonic() - t0
            assert freed["detail"] == {"role": "striker", "client": "me", "reason": how}
            assert "seat_dropped" not in [x.get("kind") for x in seen]
            # the token is gone and the seat can be claimed again at once
            async with ws_connect(live.ws(m["id"])) as late:
                await send(late, type="join", role="striker", token=token)
                assert (await recv_json(late))["code"] == "bad_token"
            claim = httpx.post(f"{live.http}/api/matches/{m['id']}/seats/striker")
            assert claim.status_code == 200 and claim.json()["token"] != token
            await asyncio.sleep(grace + 0.3)  # no second freeing when a grace period would end
            return waited

    waited = asyncio.run(asyncio.wait_for(go(), 20))
    # freed at once, not after the grace period (0.6 s here); generous for a loaded machine
    assert waited < grace, f"seat freed after {waited:.2f} s"
    httpx.post(f"{live.http}/api/matches/{m['id']}/end")
    kinds = [k for k, _ in _events(live, m["id"])]
    assert kinds == ["seat_joined", "seat_freed"]


def test_leave_message_frees_the_seat_at_once(live: LiveServer) -> None:
    _leave_case(live, "left")


def test_normal_close_frees_the_seat_at_once(live: LiveServer) -> None:
    _leave_case(live, "closed")


def test_spectator_leave_closes_normally(live: LiveServer) -> None:
    m = _match(live)

    async def go() -> int | None:
        async with ws_connect(live.ws(m["id"])) as spec:
            await send(spec, type="join", role="spectator")
            await recv_json(spec)
            await send(spec, type="leave")
            await asyncio.wait_for(spec.wait_closed(), 5)
            return spec.close_code

    assert asyncio.run(go()) == 1000
    assert httpx.get(f"{live.http}/api/matches/{m['id']}").json()["status"] == "waiting"
    httpx.post(f"{live.http}/api/matches/{m['id']}/end")


def test_player_with_state_gets_every_observation(live: LiveServer) -> None:
    """State frames do not overwrite observation frames: one latest-wins slot per kind."""
    m = _match(live)
    token = m["seats"]["striker"]["token"]

    async def go() -> tuple[list[int], list[int]]:
        async with ws_connect(live.ws(m["id"])) as ws:
            await send(ws, type="join", role="striker", token=token, with_state=True)
            assert (await recv_json(ws))["type"] == "welcome"
            obs: list[int] = []
            states: list[int] = []
            while len(states) < 40:
                x = await recv_json(ws)
                if x["type"] == "observation":
                    obs.append(x["tick"])
                elif x["type"] == "state":
                    states.append(x["tick"])
            return obs, states

    obs, states = asyncio.run(asyncio.wait_for(go(), 20))
    httpx.post(f"{live.http}/api/matches/{m['id']}/end")
    assert obs == sorted(set(obs)) and states == sorted(set(states))
    # a reader this quick skips few frames (40 ticks at 50 Hz); before the fix it saw no
    # observation at all, because each tick's state frame replaced its observation frame
    assert len(obs) >= 0.9 * len(states), (len(obs), len(states))
    assert set(states[5:-5]) <= set(obs), "the observation of a tick whose state was sent"
