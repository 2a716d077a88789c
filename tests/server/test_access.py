"""Roles on a real server with an admin token: what each client may do, Origin and Host checks.

The findings of issue 12 (access): a claim handed out the creator's token, the
admin token left annotations, exports and demonstrations open, state-changing
requests were taken from any Origin, no Host check, ``Authorization: TOKEN``
without ``Bearer`` was accepted.
"""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import httpx
import pytest

from server.access import OPERATOR_COOKIE
from server.settings import LOOPBACK_HOSTS
from tests.server.conftest import (
    TEST_SETTINGS,
    LiveServer,
    recv_json,
    send,
    start_server,
    ws_connect,
)

TOKEN = "s3cret-admin-token"
ADMIN = {"Authorization": f"Bearer {TOKEN}"}
FOREIGN = {"Origin": "http://evil.example"}


@pytest.fixture(scope="module")
def locked(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    settings = replace(TEST_SETTINGS, admin_token=TOKEN, allowed_hosts=LOOPBACK_HOSTS)
    s = start_server(tmp_path_factory.mktemp("locked") / "arena.sqlite3", settings)
    yield s
    s.stop()


def _create(live: LiveServer, **body: Any) -> dict[str, Any]:
    r = httpx.post(f"{live.http}/api/matches", json=body, headers=ADMIN, timeout=10)
    assert r.status_code == 201, r.text
    out: dict[str, Any] = r.json()
    return out


def _play_one_trial(live: LiveServer) -> dict[str, Any]:
    """A lockstep match whose human striker (a test client) plays one short trial."""
    m = _create(
        live,
        clock="lockstep",
        trials=1,
        time_limit_s=0.2,
        striker={"kind": "human"},
        keeper={"kind": "agent", "agent": "hag"},
    )

    async def go() -> None:
        async with ws_connect(live.ws(m["id"])) as ws:
            await send(ws, type="join", role="striker", token=m["seats"]["striker"]["token"])
            seq = 0
            while True:
                msg = await recv_json(ws)
                if msg["type"] == "observation":
                    seq += 1
                    await send(ws, type="input", seq=seq, tick=msg["tick"], action={})
                if msg["type"] == "event" and msg["kind"] == "trial_recorded":
                    return

    asyncio.run(asyncio.wait_for(go(), 30))
    return m


@pytest.fixture(scope="module")
def played(locked: LiveServer) -> dict[str, Any]:
    return _play_one_trial(locked)


ADMIN_ROUTES = [
    ("POST", "/api/matches", {"trials": 1}),
    ("POST", "/api/stats/reset", None),
    ("GET", "/api/demonstrations", None),
]


@pytest.mark.parametrize(("method", "path", "body"), ADMIN_ROUTES)
def test_admin_routes_refuse_without_the_token(
    locked: LiveServer, method: str, path: str, body: Any
) -> None:
    r = httpx.request(method, locked.http + path, json=body, timeout=10)
    assert r.status_code == 401, r.text
    assert r.headers["www-authenticate"].startswith("Bearer")
    ok = httpx.request(method, locked.http + path, json=body, headers=ADMIN, timeout=10)
    assert ok.status_code in (200, 201), ok.text
    if method == "POST" and path == "/api/matches":
        httpx.post(f"{locked.http}/api/matches/{ok.json()['id']}/end", headers=ADMIN)


def test_match_routes_refuse_without_the_token(locked: LiveServer, played: dict[str, Any]) -> None:
    mid = played["id"]
    for method, path in [
        ("GET", f"/api/matches/{mid}/export"),
        ("POST", f"/api/matches/{mid}/seats/striker"),
        ("POST", f"/api/matches/{mid}/end"),
        ("PATCH", f"/api/matches/{mid}/trials/0/annotation"),
    ]:
        body = {"successful": True} if method == "PATCH" else None
        r = httpx.request(method, locked.http + path, json=body, timeout=10)
        assert r.status_code == 401, (path, r.text)
        assert "Bearer" in r.headers["www-authenticate"]
    export = httpx.get(f"{locked.http}/api/matches/{mid}/export", headers=ADMIN, timeout=10)
    assert export.status_code == 200 and export.text.startswith('{"kind":"match"')
    # reading the public records needs nothing
    assert httpx.get(f"{locked.http}/api/matches/{mid}/trials").status_code == 200
    assert httpx.get(f"{locked.http}/api/matches/{mid}/trials/0/trace").status_code == 200


def test_a_seat_token_annotates_its_own_role_only(
    locked: LiveServer, played: dict[str, Any]
) -> None:
    mid, token = played["id"], played["seats"]["striker"]["token"]
    url = f"{locked.http}/api/matches/{mid}/trials/0/annotation"
    mine = {"Authorization": f"Bearer {token}"}
    r = httpx.patch(url, json={"successful": True, "role": "striker"}, headers=mine)
    assert r.status_code == 200 and r.json()["successful"] == {"striker": True}
    wrong = {"Authorization": "Bearer not-the-token"}
    r = httpx.patch(url, json={"successful": False, "role": "striker"}, headers=wrong)
    assert r.status_code == 403
    other = _play_one_trial(locked)  # another match's seat token is not this one's
    theirs = {"Authorization": f"Bearer {other['seats']['striker']['token']}"}
    assert httpx.patch(url, json={"successful": False}, headers=theirs).status_code == 403
    stored = httpx.get(f"{locked.http}/api/matches/{mid}/trials").json()[0]["successful"]
    assert stored == {"striker": True}  # the refused patches changed nothing


@pytest.mark.parametrize(
    "header", [TOKEN, f"Basic {TOKEN}", f"Bearer{TOKEN}", f"Bearer {TOKEN} x", "Bearer"]
)
def test_only_a_well_formed_bearer_is_accepted(locked: LiveServer, header: str) -> None:
    r = httpx.post(
        f"{locked.http}/api/matches", json={"trials": 1}, headers={"Authorization": header}
    )
    assert r.status_code == 401, header
    assert "Bearer" in r.headers["www-authenticate"]


def test_lowercase_bearer_scheme_is_accepted(locked: LiveServer) -> None:
    r = httpx.post(f"{locked.http}/api/stats/reset", headers={"Authorization": f"bearer {TOKEN}"})
    assert r.status_code == 200


def test_claiming_a_seat_never_hands_out_the_creators_token(locked: LiveServer) -> None:
    m = _create(locked, striker={"kind": "human"}, keeper={"kind": "agent", "agent": "hag"})
    creator = m["seats"]["striker"]["token"]
    url = f"{locked.http}/api/matches/{m['id']}/seats/striker"
    assert httpx.post(url).status_code == 401  # not the operator: nothing
    claimed = httpx.post(url, headers=ADMIN)
    assert claimed.status_code == 200 and claimed.json()["token"] != creator
    assert httpx.post(url, headers=ADMIN).status_code == 409

    async def go() -> None:
        async with ws_connect(locked.ws(m["id"])) as ws:
            await send(ws, type="join", role="striker", token=creator)
            assert (await recv_json(ws))["code"] == "bad_token"
        async with ws_connect(locked.ws(m["id"])) as ws:
            await send(ws, type="join", role="striker", token=claimed.json()["token"])
            assert (await recv_json(ws))["type"] == "welcome"

    asyncio.run(asyncio.wait_for(go(), 20))
    httpx.post(f"{locked.http}/api/matches/{m['id']}/end", headers=ADMIN)


def test_foreign_origin_is_refused_on_state_changes(
    locked: LiveServer, played: dict[str, Any]
) -> None:
    mid = played["id"]
    for method, path in [
        ("POST", "/api/matches"),
        ("POST", "/api/stats/reset"),
        ("POST", f"/api/matches/{mid}/end"),
        ("POST", f"/api/matches/{mid}/seats/striker"),
        ("PATCH", f"/api/matches/{mid}/trials/0/annotation"),
        ("POST", "/api/operator/login"),
    ]:
        r = httpx.request(
            method, locked.http + path, json={}, headers={**ADMIN, **FOREIGN}, timeout=10
        )
        assert r.status_code == 403 and "origin" in r.json()["detail"], (path, r.text)
    own = {**ADMIN, "Origin": locked.http}
    assert httpx.post(f"{locked.http}/api/stats/reset", headers=own).status_code == 200


def test_foreign_origin_websocket_is_closed_4003(locked: LiveServer) -> None:
    m = _create(locked, striker={"kind": "agent", "agent": "feint"}, trials=1)

    async def go() -> None:
        async with ws_connect(locked.ws(m["id"]), origin="http://evil.example") as ws:
            err = await recv_json(ws)
            assert err["code"] == "bad_origin"
            await asyncio.wait_for(ws.wait_closed(), 5)
            assert ws.close_code == 4003

    asyncio.run(asyncio.wait_for(go(), 20))
    httpx.post(f"{locked.http}/api/matches/{m['id']}/end", headers=ADMIN)


def test_unknown_host_is_refused(locked: LiveServer) -> None:
    """DNS rebinding: a page of another name that resolves to this server."""
    r = httpx.get(f"{locked.http}/api/health", headers={"Host": "rebind.evil.example"})
    assert r.status_code == 400
    assert httpx.get(f"{locked.http}/api/health", headers={"Host": "localhost"}).status_code == 200
    ipv6 = {"Host": f"[::1]:{locked.port}"}
    assert httpx.get(f"{locked.http}/api/health", headers=ipv6).status_code == 200

    async def go() -> None:
        with pytest.raises(Exception, match="400"):
            async with ws_connect(
                locked.ws("m_x"), additional_headers={"Host": "rebind.evil.example"}
            ):
                pass

    asyncio.run(asyncio.wait_for(go(), 20))


def test_operator_login_sets_a_strict_cookie_that_acts_as_admin(locked: LiveServer) -> None:
    with httpx.Client(base_url=locked.http, timeout=10) as c:
        assert c.get("/api/operator").json() == {"required": True, "operator": False}
        bad = c.post("/api/operator/login", json={"token": "wrong"})
        assert bad.status_code == 401 and OPERATOR_COOKIE not in c.cookies
        ok = c.post("/api/operator/login", json={"token": TOKEN})
        assert ok.status_code == 200
        cookie = ok.headers["set-cookie"]
        assert "HttpOnly" in cookie and "SameSite=strict" in cookie.replace("Strict", "strict")
        assert TOKEN not in cookie  # an HMAC of the token, not the token
        assert c.get("/api/operator").json() == {"required": True, "operator": True}
        assert c.get("/api/demonstrations").status_code == 200
        created = c.post("/api/matches", json={"trials": 1, "striker": {"kind": "human"}})
        assert created.status_code == 201
        assert c.post(f"/api/matches/{created.json()['id']}/end").status_code == 200
        c.post("/api/operator/logout")
        assert c.get("/api/demonstrations").status_code == 401


def test_guessing_the_token_is_stopped_after_ten_tries(tmp_path: Path) -> None:
    settings = replace(TEST_SETTINGS, admin_token=TOKEN, allowed_hosts=LOOPBACK_HOSTS)
    s = start_server(tmp_path / "g.sqlite3", settings)
    try:
        url = f"{s.http}/api/operator/login"
        codes = [httpx.post(url, json={"token": f"guess{i}"}).status_code for i in range(11)]
        assert codes == [401] * 10 + [429]
        # even the right token waits now: a guesser learns nothing from the answer
        assert httpx.post(url, json={"token": TOKEN}).status_code == 429
    finally:
        s.stop()


def test_open_server_needs_no_login(live: LiveServer) -> None:
    """The loopback default: no admin token, every route open, the lobby's calls unchanged."""
    assert httpx.get(f"{live.http}/api/operator").json() == {"required": False, "operator": True}
    assert httpx.get(f"{live.http}/api/demonstrations").status_code == 200


def test_serve_lan_flags(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``arena serve --lan`` settings: a token made up, Host list, per-address limit."""
    import argparse

    monkeypatch.delenv("ARENA_ADMIN_TOKEN", raising=False)

    from arena_cli.commands import serve

    p = argparse.ArgumentParser()
    sub = p.add_subparsers()
    serve.register(sub)
    args = p.parse_args(["serve", "--lan", "--db", str(tmp_path / "a.sqlite3")])
    s = serve.settings_from(args)
    assert args.host == "0.0.0.0"
    assert s.admin_token is not None and len(s.admin_token) >= 16
    assert "127.0.0.1" in s.allowed_hosts and "*" not in s.allowed_hosts
    assert s.max_tcp_per_address > 0
    plain = serve.settings_from(p.parse_args(["serve", "--db", str(tmp_path / "b.sqlite3")]))
    assert plain.admin_token is None and plain.allowed_hosts == LOOPBACK_HOSTS
    assert plain.max_tcp_per_address == 0
    anyhost = p.parse_args(["serve", "--allow-host", "*", "--db", str(tmp_path / "c.sqlite3")])
    assert serve.settings_from(anyhost).allowed_hosts == ("*",)


def test_the_admin_token_from_the_environment(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """ARENA_ADMIN_TOKEN keeps the token off the command line (other users' ps shows it)."""
    import argparse

    from arena_cli.commands import serve

    p = argparse.ArgumentParser()
    serve.register(p.add_subparsers())
    monkeypatch.setenv("ARENA_ADMIN_TOKEN", "from-the-environment")
    args = p.parse_args(["serve", "--lan", "--db", str(tmp_path / "a.sqlite3")])
    assert serve.settings_from(args).admin_token == "from-the-environment"
    given = p.parse_args(["serve", "--admin-token", "given-token", "--db", str(tmp_path / "b")])
    assert serve.settings_from(given).admin_token == "given-token"  # the flag wins
