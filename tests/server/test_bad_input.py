"""Every kind of bad input gets its documented error (and close code); other matches go on."""

from __future__ import annotations

import asyncio
import json
import threading
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
import websockets
from websockets.exceptions import ConnectionClosed

from agents import registry
from agents.goalkeeper_heuristic import HeuristicGoalkeeper
from arena_core.geometry import FieldGeometry
from arena_core.types import Role
from tests.server.conftest import (
    LiveServer,
    assert_still_ticking,
    recv_json,
    recv_until,
    send,
    ws_connect,
)


@pytest.fixture(scope="module")
def background(live: LiveServer) -> Iterator[str]:
    """A realtime agent match that must keep ticking whatever the other clients do."""
    m = live.create(
        trials=1000,
        intermission_s=0.0,
        striker={"kind": "agent", "agent": "feint"},
        keeper={"kind": "agent", "agent": "hag"},
    )
    yield m["id"]
    httpx.post(f"{live.http}/api/matches/{m['id']}/end")


def _is_error(m: dict[str, Any]) -> bool:
    return m["type"] == "error"


async def _error(ws: Any) -> dict[str, Any]:
    err, _ = await recv_until(ws, _is_error, 5.0)
    return err


async def _closed_with(ws: Any) -> int:
    await asyncio.wait_for(ws.wait_closed(), 5.0)
    code: int = ws.close_code
    return code


def _run(coro: Any) -> Any:
    return asyncio.run(asyncio.wait_for(coro, 30))


def _player_match(
    live: LiveServer, role: str = "striker", clock: str = "lockstep"
) -> dict[str, Any]:
    other = "keeper" if role == "striker" else "striker"
    agent = "hag" if other == "keeper" else "corner"
    return live.create(
        clock=clock,
        trials=1,
        time_limit_s=30.0,
        **{role: {"kind": "human"}, other: {"kind": "agent", "agent": agent}},
    )


async def _join_player(live: LiveServer, m: dict[str, Any], role: str = "striker") -> Any:
    ws = await ws_connect(live.ws(m["id"]))
    await send(ws, type="join", role=role, token=m["seats"][role]["token"])
    w = await recv_json(ws)
    assert w["type"] == "welcome", w
    return ws


def _end(live: LiveServer, m: dict[str, Any]) -> None:
    httpx.post(f"{live.http}/api/matches/{m['id']}/end")


@pytest.mark.parametrize(
    ("text", "code"),
    [
        ("{not json", "bad_json"),
        ('{"type": "input", "seq": 1', "bad_json"),
        ("[1, 2]", "invalid"),
        ('{"type": "teleport"}', "unknown_type"),
        ('{"seq": 1}', "unknown_type"),
        ('{"type": "input", "seq": 1, "tick": 0}', "invalid"),
        ('{"type": "input", "seq": 1, "tick": 0, "action": {"dx": "fast"}}', "invalid"),
        ('{"type": "input", "seq": 1, "tick": 0, "action": {}, "extra": 1}', "invalid"),
        ('{"type": "input", "seq": 1, "tick": 0, "action": {"dx": NaN}}', "out_of_range"),
        ('{"type": "input", "seq": 1, "tick": 0, "action": {"dy": Infinity}}', "out_of_range"),
        ('{"type": "input", "seq": 1, "tick": 0, "action": {"dtheta": -1.01}}', "out_of_range"),
        ('{"type": "input", "seq": 1, "tick": 0, "action": {"dx": 1e400}}', "out_of_range"),
        ('{"type": "input", "seq": -1, "tick": 0, "action": {}}', "out_of_range"),
    ],
)
def test_malformed_messages(live: LiveServer, background: str, text: str, code: str) -> None:
    m = _player_match(live)

    async def go() -> None:
        ws = await _join_player(live, m)
        await ws.send(text)
        err = await _error(ws)
        assert err["code"] == code, err
        await send(ws, type="ping", id=1)  # the connection goes on
        pong, _ = await recv_until(ws, lambda x: x["type"] == "pong")
        assert pong["id"] == 1
        await ws.close()
        await assert_still_ticking(live, background)

    _run(go())
    _end(live, m)


def test_size_limits(live: LiveServer, background: str) -> None:
    m = _player_match(live)

    async def go() -> None:
        ws = await _join_player(live, m)
        big = json.dumps({"type": "annotation", "tick": 0, "data": {"x": "a" * 70_000}})
        await ws.send(big)
        assert (await _error(ws))["code"] == "too_large"
        await send(ws, type="ping", id=2)
        await recv_until(ws, lambda x: x["type"] == "pong")
        try:
            await ws.send("x" * (2 * 1024 * 1024))  # above the transport's 1 MiB
        except ConnectionClosed as e:
            # the server may close before the client has written the whole frame
            assert e.rcvd is not None and e.rcvd.code == 1009
        assert await _closed_with(ws) == 1009
        await assert_still_ticking(live, background)

    _run(go())
    _end(live, m)


def test_first_message_must_be_join(live: LiveServer, background: str) -> None:
    m = _player_match(live)

    async def go() -> None:
        async with ws_connect(live.ws(m["id"])) as ws:
            await send(ws, type="ping", id=1)
            assert (await _error(ws))["code"] == "join_required"
            assert await _closed_with(ws) == 4000
        async with ws_connect(live.ws(m["id"])) as ws:
            await ws.send("nonsense")
            assert (await _error(ws))["code"] == "bad_json"
            assert await _closed_with(ws) == 4000
        await assert_still_ticking(live, background)

    _run(go())
    _end(live, m)


def test_tokens(live: LiveServer, background: str) -> None:
    m = _player_match(live)

    async def attempt(**join: Any) -> tuple[str, int]:
        async with ws_connect(live.ws(m["id"])) as ws:
            await send(ws, type="join", **join)
            err = await _error(ws)
            return err["code"], await _closed_with(ws)

    async def go() -> None:
        assert await attempt(role="striker", token="not-the-token") == ("bad_token", 4001)
        assert await attempt(role="striker") == ("bad_token", 4001)
        keeper_token = m["seats"]["striker"]["token"]
        assert await attempt(role="keeper", token=keeper_token) == ("bad_token", 4001)
        await assert_still_ticking(live, background)

    _run(go())
    _end(live, m)


def test_unknown_match_and_origin(live: LiveServer, background: str) -> None:
    async def go() -> None:
        async with ws_connect(live.ws("m_nope")) as ws:
            assert (await _error(ws))["code"] == "match_not_found"
            assert await _closed_with(ws) == 4004
        url = live.ws(background)
        async with ws_connect(url, origin="http://evil.example") as ws:
            assert (await _error(ws))["code"] == "bad_origin"
            assert await _closed_with(ws) == 4003
        async with ws_connect(url, origin=f"http://127.0.0.1:{live.port}") as ws:
            await send(ws, type="join", role="spectator")
            assert (await recv_json(ws))["type"] == "welcome"  # its own origin is fine
        await assert_still_ticking(live, background)

    _run(go())


def test_wrong_role(live: LiveServer, background: str) -> None:
    striker_m = _player_match(live, "striker")
    keeper_m = _player_match(live, "keeper")

    async def go() -> None:
        ws = await _join_player(live, striker_m, "striker")
        await send(ws, type="input", seq=1, tick=0, action={"dive": 1})
        assert (await _error(ws))["code"] == "wrong_role"
        await send(ws, type="input", seq=2, tick=0, action={}, role="keeper")
        assert (await _error(ws))["code"] == "wrong_role"
        await ws.close()
        ws = await _join_player(live, keeper_m, "keeper")
        await send(ws, type="input", seq=1, tick=0, action={"kick": True})
        assert (await _error(ws))["code"] == "wrong_role"
        await ws.close()
        async with ws_connect(live.ws(background)) as spec:
            await send(spec, type="join", role="spectator")
            await send(spec, type="input", seq=1, tick=0, action={"dx": 1.0})
            assert (await _error(spec))["code"] == "wrong_role"
            await send(spec, type="annotation", tick=0, data={})
            assert (await _error(spec))["code"] == "wrong_role"
            await send(spec, type="join", role="spectator")
            assert (await _error(spec))["code"] == "already_joined"
        await assert_still_ticking(live, background)

    _run(go())
    _end(live, striker_m)
    _end(live, keeper_m)


def test_seq_tick_and_rate_limits(live: LiveServer, background: str) -> None:
    m = _player_match(live)  # lockstep: the trial starts as the striker joins

    async def go() -> None:
        ws = await _join_player(live, m)
        obs, _ = await recv_until(ws, lambda x: x["type"] == "observation")
        tick = obs["tick"]
        await send(ws, type="input", seq=5, tick=tick + 3, action={})
        assert (await _error(ws))["code"] == "bad_tick"
        await send(ws, type="input", seq=5, tick=tick, action={})
        await send(ws, type="input", seq=5, tick=tick, action={})
        assert (await _error(ws))["code"] == "bad_seq"
        await ws.close()
        # realtime, still waiting for its keeper: no ticks, so only the clock resets the count;
        # between trials every input is stale, and past the cap 100 of them are dropped at
        # once (a stalled client's queue, server/seats.py), then they are rate_limited
        rm = live.create(striker={"kind": "human"}, keeper={"kind": "human"})
        ws = await _join_player(live, rm)
        await asyncio.gather(
            *(send(ws, type="input", seq=i, tick=0, action={}) for i in range(1, 141))
        )
        assert (await _error(ws))["code"] == "rate_limited"
        await asyncio.gather(*(send(ws, type="ping", id=i) for i in range(40)))
        err, _ = await recv_until(ws, lambda x: _is_error(x) and x.get("ref") == "ping")
        assert err["code"] == "rate_limited"
        await ws.close()
        _end(live, rm)
        await assert_still_ticking(live, background)

    _run(go())
    _end(live, m)


def test_too_many_errors_closes(live: LiveServer, background: str) -> None:
    m = _player_match(live)

    async def go() -> None:
        ws = await _join_player(live, m)
        for _ in range(60):
            try:
                await ws.send("{")
            except websockets.ConnectionClosed:
                break
        _, seen = await recv_until(ws, lambda x: x.get("code") == "too_many_errors")
        assert [x["code"] for x in seen if _is_error(x)].count("bad_json") == 50
        assert await _closed_with(ws) == 4008
        await assert_still_ticking(live, background)

    _run(go())
    _end(live, m)


def test_connection_limit_per_match(live: LiveServer, background: str) -> None:
    m = _player_match(live)
    limit = live.hub.settings.max_connections_per_match

    async def go() -> None:
        conns = []
        for _ in range(limit):
            ws = await ws_connect(live.ws(m["id"]))
            await send(ws, type="join", role="spectator")
            assert (await recv_json(ws))["type"] == "welcome"
            conns.append(ws)
        async with ws_connect(live.ws(m["id"])) as ws:
            await send(ws, type="join", role="spectator")  # limits apply to spectators only
            assert (await _error(ws))["code"] == "too_many_connections"
            assert await _closed_with(ws) == 4029
        for ws in conns:
            await ws.close()
        await assert_still_ticking(live, background)

    _run(go())
    _end(live, m)


async def _states(live: LiveServer, match_id: str, n: int) -> list[tuple[int, int]]:
    """``n`` state frames of ``match_id`` from a spectator that joins now: (trial, tick) each.

    A fresh connection: its handshake, welcome and frames are all made by the server's loop
    from now on, so they cannot be frames that were already on their way.
    """
    async with ws_connect(live.ws(match_id)) as ws:
        await send(ws, type="join", role="spectator")
        assert (await recv_json(ws, 20.0))["type"] == "welcome"
        ticks: list[tuple[int, int]] = []
        while len(ticks) < n:
            m = await recv_json(ws, 20.0)
            if m["type"] == "state":
                ticks.append((m["trial"], m["tick"]))
    assert ticks == sorted(ticks) and len(set(ticks)) == len(ticks)
    return ticks


def test_reader_that_stops_reading_does_not_slow_the_match(
    live: LiveServer, background: str
) -> None:
    async def go() -> None:
        async with ws_connect(live.ws(background), max_queue=1) as lazy:
            await send(lazy, type="join", role="spectator")
            # The lazy spectator reads nothing while the match plays 75 ticks (1.5 s of match
            # time at 50 Hz) as another spectator sees them; then it still ticks on time.
            await _states(live, background, 75)
            await assert_still_ticking(live, background)
            await assert_still_ticking(live, background)

    _run(go())


class _GatedResetKeeper(HeuristicGoalkeeper):
    """HAG whose reset lasts until the test lets it go, as a big learned model's might."""

    name = "slow-reset"

    def __init__(self, entered: threading.Event, release: threading.Event) -> None:
        super().__init__()
        self.entered, self.release = entered, release

    def reset(self, geometry: FieldGeometry, role: Role, seed: int) -> None:
        self.entered.set()
        self.release.wait(60.0)
        super().reset(geometry, role, seed)


def test_a_slow_agent_reset_does_not_stall_other_matches(live: LiveServer, background: str) -> None:
    entered, release = threading.Event(), threading.Event()
    registry.register("slow-reset", lambda variant: _GatedResetKeeper(entered, release))
    created: list[dict[str, Any]] = []

    async def go() -> list[tuple[int, int]]:
        async with httpx.AsyncClient(base_url=live.http, timeout=20) as http:
            r = await http.post(
                "/api/matches",
                json={
                    "trials": 1,
                    "striker": {"kind": "agent", "agent": "feint"},
                    "keeper": {"kind": "agent", "agent": "slow-reset"},
                },
            )
            assert r.status_code == 201, r.text
            created.append(r.json())
        assert await asyncio.to_thread(entered.wait, 30.0), "the slow reset never began"
        # The new match's keeper is inside its reset, and stays there until released: the
        # other match still sends a second of frames to a spectator that joins now.
        ticks = await _states(live, background, 50)
        assert not release.is_set() and entered.is_set()
        return ticks

    try:
        ticks = _run(go())
    finally:
        release.set()
        for m in created:
            _end(live, m)
        registry.unregister("slow-reset")
    assert len(ticks) == 50
