"""The lobby and the study page on a server with an admin token (arena serve --lan).

In a real headless Chromium: before the operator logs in the lobby cannot start
a match and says where to log in; after the login on /operator.html (once per
browser) the quick match starts and its seat plays, and the study page reads
the participant's demonstrations.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import httpx
import pytest
from playwright.sync_api import Page, expect

from server.settings import LOOPBACK_HOSTS
from tests.web.live import LiveServer, start_server
from tests.web.study_protocols import protocol, write_protocol

pytestmark = pytest.mark.browser
TOKEN = "operator-token-1"


@pytest.fixture(scope="module")
def locked(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    d = tmp_path_factory.mktemp("lan")
    study = write_protocol(d, protocol(("striker", "hag", 1, 5.0)))
    s = start_server(
        d / "arena.sqlite3", admin_token=TOKEN, allowed_hosts=LOOPBACK_HOSTS, study_file=study
    )
    yield s
    s.stop()


def _login(page: Page, base: str, token: str) -> None:
    page.goto(base + "/operator.html")
    page.wait_for_selector("#operator-state[data-operator=false]")
    page.fill("#login input[name=token]", token)
    page.click("#login button[type=submit]")


def test_lobby_needs_the_operator_then_plays(locked: LiveServer, page: Page) -> None:
    page.goto(locked.http + "/")
    page.click("[data-quick=striker-hag]")
    err = page.locator("#quick-error:not([hidden])")
    expect(err).to_contain_text("401")
    expect(err).to_contain_text("/operator.html")

    _login(page, locked.http, "not-the-token")
    page.wait_for_selector("#login-error:not([hidden])")
    assert "401" in page.inner_text("#login-error")
    page.fill("#login input[name=token]", TOKEN)
    page.click("#login button[type=submit]")
    page.wait_for_selector("#operator-state[data-operator=true]")
    cookies = page.context.cookies()
    ours = [c for c in cookies if c["name"] == "arena_operator"]
    assert ours and ours[0]["httpOnly"] and ours[0]["sameSite"] == "Strict"

    page.goto(locked.http + "/")
    page.click("[data-quick=striker-hag]")
    page.wait_for_url("**/play.html?match=*&role=striker")
    page.wait_for_function("() => window.arena.game.conn.state === 'connected'")
    page.wait_for_function("() => window.arena.game.inputsSent > 3", timeout=15000)
    mid = page.url.split("match=")[1].split("&")[0]
    info = httpx.get(f"{locked.http}/api/matches/{mid}").json()
    assert info["seats"]["striker"]["connected"] is True
    r = httpx.post(
        f"{locked.http}/api/matches/{mid}/end", headers={"Authorization": f"Bearer {TOKEN}"}
    )
    assert r.status_code == 200


def test_study_page_after_the_login(locked: LiveServer, page: Page) -> None:
    _login(page, locked.http, TOKEN)
    page.wait_for_selector("#operator-state[data-operator=true]")
    page.goto(locked.http + "/study.html")
    page.fill("input[name=participant]", "P42")
    page.click("#setup-form button[type=submit]")  # the session, read and written with the cookie
    page.click("#consent-agree")
    page.click("#begin")
    page.wait_for_function("() => window.arena && window.arena.game.inputsSent > 3", timeout=15000)
    page.keyboard.down("KeyW")
    time.sleep(0.5)  # a key held for half a second, as a person would
    page.keyboard.up("KeyW")
    page.wait_for_selector("#results-table tbody tr", timeout=20000)
    assert "P42" in page.inner_text("#results-summary")
    open_read = httpx.get(f"{locked.http}/api/demonstrations?participant=P42")
    assert open_read.status_code == 401  # without the operator's cookie: nothing
    assert httpx.get(f"{locked.http}/api/study/sessions").status_code == 401
    demos = httpx.get(
        f"{locked.http}/api/demonstrations?participant=P42",
        headers={"Authorization": f"Bearer {TOKEN}"},
    ).json()
    assert [d["role"] for d in demos] == ["striker"]
