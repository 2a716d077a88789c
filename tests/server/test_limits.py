"""Limits that bound what one client costs, against a real server on loopback (issue 12).

Each finding of the probe is a test: the slowloris request, the ping flood, the
reader that stops reading, the lock-out by idle sockets, the expensive message,
the budgets, the decaying error count, the per-trial annotation caps, the close
codes, and the 4xx answers for NaN and overflowing numbers. Timeouts are made
short here so the tests are quick; docs/server.md gives the defaults.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import time
from collections.abc import Iterator
from dataclasses import replace
from typing import Any

import httpx
import pytest
from websockets.exceptions import ConnectionClosed

from tests.server import rawclient
from tests.server.conftest import (
    TEST_SETTINGS,
    LiveServer,
    assert_still_ticking,
    recv_json,
    recv_until,
    send,
    start_server,
    ws_connect,
)
from tests.waiting import wait_for

LIMITS = replace(
    TEST_SETTINGS,
    header_timeout_s=1.0,
    body_timeout_s=1.0,
    write_timeout_s=1.5,
    join_timeout_s=1.0,
    max_write_buffer_bytes=256 * 1024,
    socket_send_buffer_bytes=16 * 1024,
    control_frames_per_s=1e6,  # the pong cap, not the frame budget, cuts the flood here
    max_connections=6,
    max_connections_per_match=6,
    max_spectators_per_address=4,
    errors_decay_per_s=40.0,
    annotation_bytes_per_trial=8 * 1024,
    max_waiting_matches=3,
    waiting_expiry_s=2.0,
)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    s = start_server(tmp_path_factory.mktemp("limits") / "arena.sqlite3", LIMITS)
    yield s
    s.stop()


@pytest.fixture(scope="module")
def background(server: LiveServer) -> Iterator[str]:
    """A realtime agent match that must keep ticking whatever the other clients do."""
    m = server.create(
        trials=1000,
        intermission_s=0.0,
        striker={"kind": "agent", "agent": "feint"},
        keeper={"kind": "agent", "agent": "hag"},
    )
    yield m["id"]
    httpx.post(f"{server.http}/api/matches/{m['id']}/end")


def _run(coro: Any) -> Any:
    return asyncio.run(asyncio.wait_for(coro, 60))


def _player_match(server: LiveServer, clock: str = "realtime") -> dict[str, Any]:
    return server.create(
        clock=clock,
        trials=1,
        time_limit_s=30.0,
        striker={"kind": "human"},
        keeper={"kind": "agent", "agent": "hag"},
    )


def _end(server: LiveServer, m: dict[str, Any]) -> None:
    httpx.post(f"{server.http}/api/matches/{m['id']}/end")


# --- the transport ---------------------------------------------------------------------


def test_half_sent_request_is_dropped_after_the_header_timeout(server: LiveServer) -> None:
    s = rawclient.tcp(server.port)
    s.sendall(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")  # never finished
    # dropped by the header timer (1 s here): without it the connection stays open
    assert rawclient.closed_by_peer(s, timeout=5.0)
    s.close()
    assert httpx.get(f"{server.http}/api/health").status_code == 200


def test_a_body_that_trickles_is_answered_408_after_the_body_timeout(
    server: LiveServer,
) -> None:
    s = rawclient.tcp(server.port)
    s.sendall(
        b"POST /api/matches HTTP/1.1\r\nHost: 127.0.0.1\r\n"
        b"Content-Type: application/json\r\nContent-Length: 200\r\n\r\n{"
    )
    t0 = time.monotonic()
    got = b""
    s.settimeout(0.3)
    while time.monotonic() - t0 < LIMITS.body_timeout_s + 5.0:
        with contextlib.suppress(BrokenPipeError):
            s.sendall(b" ")  # a byte at a time, never the whole body
        try:
            chunk = s.recv(65536)
        except TimeoutError:
            continue
        if not chunk:
            break
        got += chunk
    assert got.startswith(b"HTTP/1.1 408"), got
    assert b"too slowly" in got
    s.close()
    # a body sent at once is unaffected, on the same server
    r = httpx.post(f"{server.http}/api/matches", json={"trials": 1})
    assert r.status_code == 201, r.text
    _end(server, r.json())


def test_an_idle_keep_alive_connection_gets_its_timeout_again(server: LiveServer) -> None:
    s = rawclient.tcp(server.port)
    s.sendall(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    assert s.recv(65536).startswith(b"HTTP/1.1 200")
    s.sendall(b"GET /api/health HTTP/1.1\r\n")  # the second request stalls half-way
    assert rawclient.closed_by_peer(s, timeout=8.0)
    s.close()


def test_ping_flood_that_reads_no_pong_is_cut(server: LiveServer, background: str) -> None:
    s = rawclient.open_ws(server.port, f"/ws/matches/{background}", rcvbuf=4096)
    s.settimeout(10)
    ping = rawclient.frame(rawclient.OP_PING, b"x" * 125)
    sent = 0
    with pytest.raises((BrokenPipeError, ConnectionResetError)):
        while sent < 200 * 1024 * 1024:  # 200 MB of pings: the server must cut long before
            s.sendall(ping * 64)
            sent += len(ping) * 64
    # the server cut the connection once its unread pongs passed the cap
    assert sent < 64 * 1024 * 1024, f"{sent} bytes of pings taken"
    s.close()
    _run(assert_still_ticking(server, background))


def test_pings_past_the_control_frame_budget_are_cut(live: LiveServer) -> None:
    """The default budget (10 a second, 20 at once): a flood is cut even if it reads."""
    m = live.create(trials=1, striker={"kind": "agent", "agent": "feint"})
    s = rawclient.open_ws(live.port, f"/ws/matches/{m['id']}")
    s.sendall(rawclient.frame(rawclient.OP_PING, b"p") * 100)
    assert rawclient.closed_by_peer(s, timeout=5.0)  # pongs read, then the cut
    s.close()
    httpx.post(f"{live.http}/api/matches/{m['id']}/end")


def test_a_spectator_that_stops_reading_is_released(server: LiveServer, background: str) -> None:
    match = server.hub.matches[background]
    s = rawclient.open_ws(server.port, f"/ws/matches/{background}", rcvbuf=4096)
    s.sendall(rawclient.frame(rawclient.OP_TEXT, b'{"type": "join", "role": "spectator"}'))
    wait_for(lambda: len(match.rules.spectators) == 1, 5.0, "the spectator joined")
    # it reads nothing from now on: the server's writes back up, and the write timeout
    # aborts the connection, which frees its slot
    wait_for(lambda: len(match.rules.spectators) == 0, 30.0, "the stalled spectator released")
    wait_for(lambda: server.app.state.watchers.total == 0, 5.0, "its slot given back")
    s.close()
    _run(assert_still_ticking(server, background))


def test_failed_frames_get_their_close_codes(server: LiveServer) -> None:
    m = _player_match(server)

    async def go() -> None:
        async with ws_connect(server.ws(m["id"])) as ws:
            await send(ws, type="join", role="striker", token=m["seats"]["striker"]["token"])
            assert (await recv_json(ws))["type"] == "welcome"
            await ws.send(b'{"type": "ping", "id": 1, "x": "\xff"}', text=True)  # not UTF-8
            await asyncio.wait_for(ws.wait_closed(), 10)
            assert ws.close_code == 1007
        async with ws_connect(server.ws(m["id"])) as ws:
            await send(ws, type="join", role="spectator")
            await recv_json(ws)
            with contextlib.suppress(ConnectionClosed):
                await ws.send("x" * (3 * 1024 * 1024))  # above the transport's 1 MiB
            await asyncio.wait_for(ws.wait_closed(), 10)
            assert ws.close_code == 1009  # the close frame, not a reset (1006)

    _run(go())
    _end(server, m)


# --- connection limits --------------------------------------------------------------------


def test_idle_sockets_and_spectators_never_lock_a_player_out(server: LiveServer) -> None:
    m = _player_match(server)

    async def go() -> None:
        idle = [await ws_connect(server.ws(m["id"])) for _ in range(8)]  # never join
        watchers = []
        for _ in range(LIMITS.max_spectators_per_address):
            ws = await ws_connect(server.ws(m["id"]))
            await send(ws, type="join", role="spectator")
            assert (await recv_json(ws))["type"] == "welcome"
            watchers.append(ws)
        async with ws_connect(server.ws(m["id"])) as extra:  # one spectator too many
            await send(extra, type="join", role="spectator")
            err = await recv_json(extra)
            assert err["code"] == "too_many_connections" and "address" in err["message"]
            await asyncio.wait_for(extra.wait_closed(), 5)
            assert extra.close_code == 4029
        async with ws_connect(server.ws(m["id"])) as player:  # the seat's own player: in
            await send(player, type="join", role="striker", token=m["seats"]["striker"]["token"])
            assert (await recv_json(player))["type"] == "welcome"
        for ws in idle:  # the sockets that never joined were closed after the join timeout
            await asyncio.wait_for(ws.wait_closed(), LIMITS.join_timeout_s + 5)
            assert ws.close_code == 4000
        for ws in watchers:
            await ws.close()

    _run(go())
    _end(server, m)


def test_tcp_connections_per_address(tmp_path: Any) -> None:
    s = start_server(tmp_path / "a.sqlite3", replace(TEST_SETTINGS, max_tcp_per_address=5))
    try:
        held = [rawclient.tcp(s.port) for _ in range(5)]
        sixth = rawclient.tcp(s.port)
        assert rawclient.closed_by_peer(sixth, timeout=5.0)  # closed at once
        sixth.close()
        for h in held:
            h.close()
        wait_for(lambda: _answers(s), 5.0, "health answers again")
    finally:
        s.stop()


def _answers(s: LiveServer) -> bool:
    try:
        return httpx.get(f"{s.http}/api/health", timeout=2).status_code == 200
    except httpx.HTTPError:
        return False


# --- what messages cost ---------------------------------------------------------------------


def test_expensive_messages_are_refused_cheaply(server: LiveServer, background: str) -> None:
    m = _player_match(server, clock="lockstep")
    keys = ",".join(f'"k{i}": 1' for i in range(5000))
    costly = [
        '{"type": "input", "seq": 1, "tick": 0, ' + keys + "}",  # unknown keys
        '{"type": "annotation", "tick": 0, "data": {}, ' + keys + "}",
        '{"type": "input", "seq": 1, "tick": 0, "action": {' + keys + "}}",
        '{"type": "annotation", "tick": 0, "data": {' + keys + "}}",  # valid, but 5000 keys
    ]

    async def go() -> None:
        async with ws_connect(server.ws(m["id"])) as ws:
            await send(ws, type="join", role="striker", token=m["seats"]["striker"]["token"])
            await recv_until(ws, lambda x: x["type"] == "welcome")
            for text in costly:
                await ws.send(text)
                err, _ = await recv_until(ws, lambda x: x["type"] == "error")
                assert err["code"] in ("too_large", "invalid"), err
            await send(ws, type="ping", id=7)  # the connection goes on
            pong, _ = await recv_until(ws, lambda x: x["type"] == "pong")
            assert pong["id"] == 7
        await assert_still_ticking(server, background)

    _run(go())
    _end(server, m)


def test_a_spectators_bytes_are_budgeted(server: LiveServer, background: str) -> None:
    async def go() -> None:
        async with ws_connect(server.ws(background)) as ws:
            await send(ws, type="join", role="spectator")
            await recv_until(ws, lambda x: x["type"] == "welcome")
            big = json.dumps({"type": "annotation", "tick": 0, "data": {"x": "a" * 30_000}})
            codes = []
            for _ in range(4):  # 120 KB at once: above the 64 KiB burst
                await ws.send(big)
                err, _ = await recv_until(ws, lambda x: x["type"] == "error")
                codes.append((err["code"], err["message"]))
            assert codes[0][0] == "wrong_role"  # parsed: spectators only watch
            assert ("rate_limited", "too many bytes a second") in codes  # not parsed at all

    _run(go())


def test_errors_are_forgiven_over_time(server: LiveServer) -> None:
    """A client with a bad moment now and then is not closed (4008 only for a steady stream)."""
    m = _player_match(server)

    async def go() -> None:
        async with ws_connect(server.ws(m["id"])) as ws:
            await send(ws, type="join", role="striker", token=m["seats"]["striker"]["token"])
            await recv_until(ws, lambda x: x["type"] == "welcome")
            for burst in range(3):  # 3 x 40 errors: 120 > 50, but with pauses between
                for _ in range(40):
                    await ws.send("{")
                await send(ws, type="ping", id=burst)
                await recv_until(ws, lambda x, b=burst: x["type"] == "pong" and x["id"] == b)
                await asyncio.sleep(40 / LIMITS.errors_decay_per_s)  # the decay is the point
            for _ in range(60):  # a steady stream is still closed
                try:
                    await ws.send("{")
                except ConnectionClosed:
                    break
            await recv_until(ws, lambda x: x.get("code") == "too_many_errors")
            await asyncio.wait_for(ws.wait_closed(), 5)
            assert ws.close_code == 4008

    _run(go())
    _end(server, m)


def test_annotations_are_capped_per_trial_and_nan_refused(server: LiveServer) -> None:
    m = _player_match(server)

    async def go() -> None:
        async with ws_connect(server.ws(m["id"])) as ws:
            await send(ws, type="join", role="striker", token=m["seats"]["striker"]["token"])
            await recv_until(ws, lambda x: x["type"] == "observation", 15)
            await ws.send('{"type": "annotation", "tick": 0, "data": {"x": NaN}}')
            err, _ = await recv_until(ws, lambda x: x["type"] == "error")
            assert err["code"] == "out_of_range" and err["ref"] == "annotation"
            note = {"type": "annotation", "tick": 0, "data": {"pad": "a" * 1000}}
            refused = None
            for _ in range(12):  # 12 KB against an 8 KiB cap a trial
                await send(ws, **note)
                await asyncio.sleep(0.025)  # one a tick (8 a tick is the other limit)
            while refused is None:
                msg = await recv_json(ws)
                if msg["type"] == "error":
                    refused = msg
            assert refused["code"] == "too_large" and "a trial holds" in refused["message"]

    _run(go())
    _end(server, m)


# --- REST input -----------------------------------------------------------------------------


@pytest.mark.parametrize("number", ["NaN", "Infinity", "-Infinity", "1e309"])
def test_non_finite_numbers_get_422(server: LiveServer, number: str) -> None:
    for field in ("time_limit_s", "lockstep_deadline_s", "intermission_s"):
        r = httpx.post(
            f"{server.http}/api/matches",
            content=f'{{"{field}": {number}}}',
            headers={"content-type": "application/json"},
        )
        assert r.status_code == 422, (field, r.status_code, r.text)
        assert r.json()["detail"][0]["loc"][-1] == field
    r = httpx.post(
        f"{server.http}/api/matches",
        content=f'{{"sensing": {{"opponent_delay_s": {number}}}}}',
        headers={"content-type": "application/json"},
    )
    assert r.status_code == 422


def test_overflowing_path_numbers_get_422(server: LiveServer, background: str) -> None:
    base = f"{server.http}/api/matches/{background}/trials"
    for index in ("99999999999999999999", "-1", "1e3"):
        assert httpx.get(f"{base}/{index}/trace").status_code == 422, index
        r = httpx.patch(f"{base}/{index}/annotation", json={"successful": True})
        assert r.status_code == 422, index
    assert httpx.get(f"{base}/5000/trace").status_code == 404


def test_big_bodies_get_413(server: LiveServer) -> None:
    schedule = ["striker-hag"] * 200_000  # a few MB of study schedule
    body = {"study": {"participant": "P01", "schedule": schedule}}
    r = httpx.post(f"{server.http}/api/matches", json=body)
    assert r.status_code == 413


def test_waiting_matches_are_capped_and_expire(server: LiveServer) -> None:
    hub = server.hub
    waiting = [m for m in hub.matches.values() if m.rules.status.value == "waiting"]
    for m in waiting:
        m.end("test: clear")
    made = [_player_match(server) for _ in range(LIMITS.max_waiting_matches)]
    r = httpx.post(f"{server.http}/api/matches", json={"striker": {"kind": "human"}})
    assert r.status_code == 429 and "waiting" in r.json()["detail"]
    agents_only = {"striker": {"kind": "agent", "agent": "feint"}, "trials": 1}
    assert httpx.post(f"{server.http}/api/matches", json=agents_only).status_code == 201

    def expired() -> bool:
        infos = [httpx.get(f"{server.http}/api/matches/{m['id']}").json() for m in made]
        return all(i["status"] == "ended" for i in infos)

    wait_for(expired, LIMITS.waiting_expiry_s + 10, "the waiting matches expired")
    info = httpx.get(f"{server.http}/api/matches/{made[0]['id']}").json()
    assert info["end_reason"].startswith("expired")
    assert _player_match(server)["status"] == "waiting"


def test_a_socket_server_side_is_never_left_half_open(server: LiveServer) -> None:
    """After the attacks above, the server holds no connection of theirs."""
    wait_for(lambda: server.hub.stats.connections == 0, 15.0, "every connection closed")
    assert server.app.state.watchers.total == 0


def test_a_seat_closed_for_its_errors_keeps_its_count_when_it_comes_back(
    live: LiveServer,
) -> None:
    """Joining again does not wipe the slate: the count is the seat's, not the socket's."""
    hag = {"kind": "agent", "agent": "hag"}
    m = live.create(trials=1, time_limit_s=30.0, striker={"kind": "human"}, keeper=hag)
    token = m["seats"]["striker"]["token"]

    async def go() -> None:
        first = await _count_bad(live, m["id"], token)
        assert first == live.hub.settings.max_errors  # a fresh seat: 50
        # back at once: fewer errors close it again (the count falls by 5 a second only; how
        # many fewer depends on how long the rejoin took, at load 47 more than 2 s)
        again = await _count_bad(live, m["id"], token)
        assert again < first, again

    _run(go())
    httpx.post(f"{live.http}/api/matches/{m['id']}/end")


async def _count_bad(live: LiveServer, match_id: str, token: str) -> int:
    """Bad messages a rejoined seat may send before it is closed with 4008."""
    async with ws_connect(live.ws(match_id)) as ws:
        await send(ws, type="join", role="striker", token=token)
        await recv_until(ws, lambda x: x["type"] == "welcome")
        errors = 0
        with contextlib.suppress(ConnectionClosed):
            while errors < 60:
                await ws.send("{")
                err, _ = await recv_until(ws, lambda x: x["type"] == "error")
                errors += err["code"] == "bad_json"
        await asyncio.wait_for(ws.wait_closed(), 5)
        assert ws.close_code == 4008
        return errors
