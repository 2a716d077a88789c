"""The REST rate per address counts big answers by their bytes (server/access.py), and the
listing is answered from its kept bytes on the loop while nothing changed (match_listing.py)."""

from __future__ import annotations

import asyncio
from typing import Any

import httpx
from pytest import approx
from starlette.types import Message

from server.access import BYTES_A_REQUEST, MAX_EXTRA_REQUESTS, RequestRate
from server.admission import ReconnectGuard
from server.settings import ServerSettings
from server.tick_stats import ClientFaults
from tests.server.conftest import LiveServer


def test_charge_takes_more_and_the_debt_is_bounded() -> None:
    g = ReconnectGuard(20.0, 60.0, 0.0, 0.0, ("127.0.0.1",))
    assert g.admit("10.0.0.1", 0.0) == 0.0  # 59 left
    g.charge("10.0.0.1", 9.0, 0.0)
    assert g.addresses["10.0.0.1"].handshakes.level == 50.0
    g.charge("10.0.0.1", 1000.0, 0.0)
    assert g.addresses["10.0.0.1"].handshakes.level == -60.0  # at most a burst of debt
    assert g.admit("10.0.0.1", 0.0) == (1.0 + 60.0) / 20.0  # paid off at the rate
    g.charge("127.0.0.1", 5.0, 0.0)  # the exempt address owes nothing
    assert "127.0.0.1" not in g.addresses


def _body_app(size: int) -> Any:
    async def app(scope: Any, receive: Any, send: Any) -> None:
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"x" * size})

    return app


def _request(rate: RequestRate, host: str) -> int:
    sent: list[Message] = []

    async def receive() -> dict[str, Any]:
        return {"type": "http.request", "body": b"", "more_body": False}

    async def send(message: Message) -> None:
        sent.append(message)

    scope = {"type": "http", "method": "GET", "path": "/", "client": (host, 1), "headers": []}
    asyncio.run(rate(scope, receive, send))
    status: int = sent[0]["status"]
    return status


def test_a_big_answer_counts_one_request_more_for_each_64_kib() -> None:
    # a slow refill, so that the levels read are what was taken
    settings = ServerSettings(rest_requests_per_s=0.001, rest_burst=60.0)
    big = RequestRate(_body_app(5 * BYTES_A_REQUEST + 10), settings, ClientFaults())
    assert _request(big, "10.0.0.2") == 200
    assert big.guard.addresses["10.0.0.2"].handshakes.level == approx(60.0 - 1.0 - 5.0, abs=0.01)
    huge = RequestRate(_body_app(100 * BYTES_A_REQUEST), settings, ClientFaults())
    assert _request(huge, "10.0.0.3") == 200
    b = huge.guard.addresses["10.0.0.3"].handshakes
    assert b.level == approx(60.0 - 1.0 - MAX_EXTRA_REQUESTS, abs=0.01)  # at most 17 in all
    assert _request(huge, "127.0.0.1") == 200 and "127.0.0.1" not in huge.guard.addresses


def test_the_listing_is_answered_from_its_kept_bytes(live: LiveServer) -> None:
    url = f"{live.http}/api/matches?limit=7"
    first = httpx.get(url, timeout=10)
    listing = live.app.state.listing
    on_loop = listing.answered_on_loop
    again = httpx.get(url, timeout=10)
    assert again.content == first.content and listing.answered_on_loop == on_loop + 1
    m = live.create(trials=1, striker={"kind": "human"}, label="kept no more")
    now = httpx.get(url, timeout=10).json()  # a new match: built again, never stale
    assert now[0]["id"] == m["id"] and listing.answered_on_loop == on_loop + 1
    httpx.post(f"{live.http}/api/matches/{m['id']}/end", timeout=10)
    assert httpx.get(url, timeout=10).json()[0]["status"] == "ended"
