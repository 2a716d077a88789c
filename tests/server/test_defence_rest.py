"""REST off the tick loop (issue 23, item 3): the listing's cache, the rate per address, the
lobby's push instead of its polling, against a real server on loopback and in Chromium.

A client polling ``GET /api/matches?limit=1000`` flat out raised every match's
tick lateness p99 from 0.94 to 36 ms, and REST had no per-address rate. How much
the loop is spared is measured by benchmarks/bench_server_abuse.py (``rest``),
not asserted here.
"""

from __future__ import annotations

import asyncio
import itertools
import time
from collections.abc import Iterator
from dataclasses import replace
from typing import Any

import httpx
import pytest
from playwright.sync_api import Browser

from tests.server.conftest import (
    TEST_SETTINGS,
    LiveServer,
    recv_json,
    send,
    start_server,
    ws_connect,
)


def _ended_match(live: LiveServer, label: str) -> str:
    m = live.create(trials=1, striker={"kind": "human"}, label=label)
    httpx.post(f"{live.http}/api/matches/{m['id']}/end", timeout=10)
    mid: str = m["id"]
    return mid


def test_the_listing_builds_an_ended_match_once(live: LiveServer) -> None:
    ids = [_ended_match(live, f"listed {i}") for i in range(3)]
    for mid in ids:  # out of memory: the listing reads them from the records
        live.hub.matches.pop(mid, None)
    first = httpx.get(f"{live.http}/api/matches?limit=1000", timeout=10)
    assert first.status_code == 200 and first.headers["content-type"] == "application/json"
    listed = [m["id"] for m in first.json()]
    assert [i for i in listed if i in ids] == ids[::-1]  # newest first
    listing = live.app.state.listing
    built, bodies = listing.built, listing.bodies_built
    again = httpx.get(f"{live.http}/api/matches?limit=1000", timeout=10)
    assert again.json() == first.json()
    assert listing.built == built and listing.bodies_built == bodies  # nothing changed: kept
    newer = live.create(trials=1, striker={"kind": "human"}, label="newer")
    now = httpx.get(f"{live.http}/api/matches?limit=1000", timeout=10).json()
    assert now[0]["id"] == newer["id"] and now[0]["status"] == "waiting"  # never stale
    assert listing.built == built  # the ended ones still from the cache
    httpx.post(f"{live.http}/api/matches/{newer['id']}/end", timeout=10)
    ended = httpx.get(f"{live.http}/api/matches?limit=1000", timeout=10).json()
    assert ended[0]["id"] == newer["id"] and ended[0]["status"] == "ended"
    two = httpx.get(f"{live.http}/api/matches?limit=2", timeout=10).json()
    assert [m["id"] for m in two] == [m["id"] for m in ended[:2]]
    assert httpx.get(f"{live.http}/api/matches?limit=0", timeout=10).status_code == 422


RATE, BURST = 2.0, 10.0  # the rate server's budget: a client outpaces it at any load


@pytest.fixture(scope="module")
def rate_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """A budget of 2 requests a second: at 20 (the default) a client at load 38 was slower
    than the budget, got no 429, and the test failed on the machine's speed."""
    settings = replace(TEST_SETTINGS, rest_requests_per_s=RATE, rest_burst=BURST)
    s = start_server(tmp_path_factory.mktemp("rate") / "arena.sqlite3", settings)
    yield s
    s.stop()


def test_rest_requests_per_address_get_429_with_retry_after(rate_server: LiveServer) -> None:
    """127.0.0.2 stands for another machine; the server's own (127.0.0.1) is exempt.

    Whatever the machine's speed: the first ``BURST`` requests are served; no more are
    served than the budget allows in the time taken (a token bucket: ``BURST`` plus
    ``RATE`` a second); a refusal is answered only once the budget has the next
    request's token (the next one is served, never two 429s in a row: a client polling
    flat out is paced, not spinning on refusals).
    """
    url = f"{rate_server.http}/api/health"
    other = httpx.Client(transport=httpx.HTTPTransport(local_address="127.0.0.2"), timeout=10)
    codes: list[int] = []
    with other:
        t0 = time.monotonic()
        while codes.count(429) < 3:
            r = other.get(url)
            codes.append(r.status_code)
            served = codes.count(200)
            allowed = BURST + RATE * (time.monotonic() - t0) + 1
            assert served <= allowed, (served, allowed, codes)
            assert len(codes) < 1000, codes  # a request takes more than 1 / RATE s?
            if r.status_code == 429:
                assert int(r.headers["retry-after"]) >= 1
                assert "requests a second from this address" in r.json()["detail"]
        assert codes[: int(BURST)] == [200] * int(BURST), codes
        assert set(codes) == {200, 429}, codes
        refused = [i for i, c in enumerate(codes) if c == 429]
        assert all(b - a > 1 for a, b in itertools.pairwise(refused)), codes
        time.sleep(1.5 / RATE)  # a token back
        assert other.get(url).status_code == 200
    with httpx.Client(timeout=10) as local:  # this machine is never limited (the tests poll)
        for _ in range(int(BURST) + 20):
            assert local.get(url).status_code == 200
    stats = httpx.get(f"{rate_server.http}/api/stats", timeout=10).json()
    assert stats["fault_http_rate_limited"] == codes.count(429)


def test_the_lobby_socket_pushes_changes(live: LiveServer) -> None:
    async def go() -> None:
        async with ws_connect(f"ws://127.0.0.1:{live.port}/ws/lobby") as ws:
            first = await recv_json(ws)
            assert first["type"] == "lobby" and isinstance(first["matches"], list)
            m = live.create(trials=1, striker={"kind": "human"}, label="pushed")
            deadline = time.monotonic() + 10
            while True:  # pushed within a second or so, never asked for
                msg = await recv_json(ws, max(0.01, deadline - time.monotonic()))
                if any(x["id"] == m["id"] for x in msg["matches"]):
                    break
            httpx.post(f"{live.http}/api/matches/{m['id']}/end", timeout=10)
            while True:
                msg = await recv_json(ws, max(0.01, deadline - time.monotonic()))
                row = next(x for x in msg["matches"] if x["id"] == m["id"])
                if row["status"] == "ended":
                    break
            for _ in range(200):  # a lobby that talks: ignored, then cut (its budget)
                try:
                    await send(ws, type="ping", id=1)
                except Exception:
                    break
            await asyncio.wait_for(ws.wait_closed(), 10)
            assert ws.close_code == 4008

    asyncio.run(asyncio.wait_for(go(), 30))


@pytest.fixture(scope="module")
def lobby_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    from web import STATIC_DIR

    settings = replace(TEST_SETTINGS, static_dir=STATIC_DIR)
    s = start_server(tmp_path_factory.mktemp("lobby") / "arena.sqlite3", settings)
    yield s
    s.stop()


@pytest.mark.browser
def test_the_lobby_page_is_pushed_new_matches_without_polling(
    lobby_server: LiveServer, browser: Browser
) -> None:
    ctx = browser.new_context()
    page = ctx.new_page()
    listings: list[str] = []
    errors: list[str] = []
    page.on("request", lambda r: listings.append(r.url) if "/api/matches" in r.url else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    try:
        page.goto(lobby_server.http + "/")
        page.wait_for_selector("#health:has-text('server ok')")
        m: dict[str, Any] = lobby_server.create(trials=1, striker={"kind": "human"}, label="new")
        page.wait_for_selector(f"#matches tr[data-match={m['id']}]", timeout=10_000)
        httpx.post(f"{lobby_server.http}/api/matches/{m['id']}/end", timeout=10)
        page.wait_for_selector(f"#matches tr[data-match={m['id']}][data-status=ended]")
        time.sleep(2.5)  # the old page polled every 2 s
        assert len(listings) == 1, listings  # the first listing only; the rest was pushed
        assert errors == []
    finally:
        ctx.close()
