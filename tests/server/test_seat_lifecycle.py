"""Joining and leaving a seat: the welcome comes first, a leave frees the seat at once,
and a player that also watches the state still gets its observation every tick."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Iterator
from dataclasses import replace
from typing import Any

import httpx
import pytest

from tests.server.conftest import (
    TEST_SETTINGS,
    LiveServer,
    drop,
    recv_json,
    recv_until,
    send,
    start_server,
    ws_connect,
)
from tests.server.test_reconnect import events_once_ended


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


@pytest.fixture(scope="module")
def long_grace(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """A server whose grace period (3 s) is long next to a message's way on a loaded machine."""
    s = start_server(
        tmp_path_factory.mktemp("grace") / "arena.sqlite3", replace(TEST_SETTINGS, grace_s=3.0)
    )
    yield s
    s.stop()


SeatEvent = tuple[str, str, str | None]  # kind, role, reason


async def seat_events_until(
    spec: Any, kind: str, role: str, timeout: float = 20.0
) -> list[SeatEvent]:
    """The spectator's seat events up to and including the first ``kind`` of ``role``."""
    out: list[SeatEvent] = []

    def seat_event(x: dict[str, Any]) -> bool:
        if x.get("type") != "event" or not str(x.get("kind", "")).startswith("seat_"):
            return False
        out.append((x["kind"], x["detail"]["role"], x["detail"].get("reason")))
        return x["kind"] == kind and x["detail"]["role"] == role

    await recv_until(spec, seat_event, timeout)
    return out


def _leave_case(live: LiveServer, how: str) -> None:
    """The striker leaves while the keeper's grace period runs: its seat is freed first.

    No clock is read; the keeper's grace periods are the reference. The keeper's connection
    drops first, so its grace period is running when the striker leaves: a seat freed "at
    once" is freed before that period ends (one freed by a grace period of its own would come
    after it). Then the keeper's seat, claimed again, is dropped again: that grace period
    started after the leave, so a timer the leave might have started fires before it ends,
    and a second freeing of the striker's (still empty) seat would show before the keeper's.
    """
    # Programs' open seats: a human seat left empty would end the match (test_abandoned.py).
    m = _match(live, striker={"kind": "remote_agent"}, keeper={"kind": "remote_agent"})
    tokens = {r: m["seats"][r]["token"] for r in ("striker", "keeper")}

    async def go() -> list[SeatEvent]:
        async with (
            ws_connect(live.ws(m["id"])) as spec,
            httpx.AsyncClient(base_url=live.http, timeout=10) as http,
        ):
            await send(spec, type="join", role="spectator")
            await recv_json(spec)
            keeper = await ws_connect(live.ws(m["id"]))
            await send(keeper, type="join", role="keeper", token=tokens["keeper"], client="k")
            ws = await ws_connect(live.ws(m["id"]))
            await send(ws, type="join", role="striker", token=tokens["striker"], client="me")
            await recv_until(ws, lambda x: x["type"] == "observation")
            await drop(keeper)
            seen = await seat_events_until(spec, "seat_dropped", "keeper")
            if how == "left":
                await send(ws, type="leave")
                await asyncio.wait_for(ws.wait_closed(), 5)
                assert ws.close_code == 1000  # the server closes normally after a leave
            else:
                await ws.close()  # close code 1000
            seen += await seat_events_until(spec, "seat_freed", "keeper")
            # the token is gone and the seat can be claimed again at once
            async with ws_connect(live.ws(m["id"])) as late:
                await send(late, type="join", role="striker", token=tokens["striker"])
                assert (await recv_json(late))["code"] == "bad_token"
            claim = await http.post(f"/api/matches/{m['id']}/seats/striker")
            assert claim.status_code == 200 and claim.json()["token"] != tokens["striker"]
            # the keeper again: a grace period that starts after the leave's
            claim = await http.post(f"/api/matches/{m['id']}/seats/keeper")
            assert claim.status_code == 200
            keeper = await ws_connect(live.ws(m["id"]))
            await send(keeper, type="join", role="keeper", token=claim.json()["token"])
            assert (await recv_json(keeper))["type"] == "welcome"
            await drop(keeper)
            seen += await seat_events_until(spec, "seat_freed", "keeper")
            assert (await http.post(f"/api/matches/{m['id']}/end")).status_code == 200
            return seen

    seen = asyncio.run(asyncio.wait_for(go(), 60))
    assert seen == [
        ("seat_joined", "keeper", None),
        ("seat_joined", "striker", None),
        ("seat_dropped", "keeper", None),
        ("seat_freed", "striker", how),  # at once: before the keeper's grace period ended
        ("seat_freed", "keeper", "grace_expired"),
        ("seat_joined", "keeper", None),
        ("seat_dropped", "keeper", None),
        ("seat_freed", "keeper", "grace_expired"),  # and no second freeing of the striker
    ]
    stored = [(k, json.loads(d)) for k, d in events_once_ended(live, m["id"])]
    assert [(k, d["role"], d.get("reason")) for k, d in stored] == seen
    assert stored[3][1] == {"role": "striker", "client": "me", "reason": how}


def test_leave_message_frees_the_seat_at_once(long_grace: LiveServer) -> None:
    _leave_case(long_grace, "left")


def test_normal_close_frees_the_seat_at_once(long_grace: LiveServer) -> None:
    _leave_case(long_grace, "closed")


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
