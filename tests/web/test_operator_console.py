"""The operator's console (operator.html, server/operator_api.py) in Debian's headless Chromium,
behind the operator login of a server with an admin token (as ``arena serve --lan`` runs).

A participant plays a two-block protocol on the study page (a second tab of the same
browser); the console shows them live (block, trial, seat connected, outcomes), pauses and
resumes their match (the study page says so and its trial clock stands), puts a note on
the trial the participant gave up with the G key, skips the block (the study page goes on
to the next block's instructions) and ends the session.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from playwright.sync_api import Browser, Locator, Page, expect

from server.settings import LOOPBACK_HOSTS
from tests.flows.readme import readme_emphasis
from tests.web.live import LiveServer, screenshot, start_server
from tests.web.study_protocols import protocol, write_protocol

pytestmark = pytest.mark.browser
TOKEN = "console-token-1"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture(scope="module")
def lan(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    d = tmp_path_factory.mktemp("console")
    study = write_protocol(
        d, protocol(("striker", "hag", 3, 20.0), ("keeper", "bis", 2, 20.0), pause=0.3)
    )
    s = start_server(
        d / "arena.sqlite3", admin_token=TOKEN, allowed_hosts=LOOPBACK_HOSTS, study_file=study
    )
    yield s
    s.stop()


def _post(s: LiveServer, path: str, body: Any = None) -> Any:
    r = httpx.post(s.http + path, json=body, headers=AUTH, timeout=10)
    assert r.status_code == 200, f"POST {path}: {r.status_code} {r.text}"
    return r.json()


def _get(s: LiveServer, path: str) -> Any:
    r = httpx.get(s.http + path, headers=AUTH, timeout=10)
    assert r.status_code == 200, f"GET {path}: {r.status_code} {r.text}"
    return r.json()


def _cell(page: Page, session_id: str, col: str) -> Locator:
    return page.locator(f"tr[data-session={session_id}] [data-col={col}]")


def _wait_cell(page: Page, session_id: str, col: str, pattern: str) -> None:
    expect(_cell(page, session_id, col)).to_have_text(re.compile(pattern), timeout=10_000)


def test_the_console_shows_participants_live_and_acts_on_them(
    lan: LiveServer, browser: Browser
) -> None:
    assert httpx.get(lan.http + "/api/operator/live", timeout=5).status_code == 401
    # Two windows (a context each), as an operator's screen and a participant's: a second
    # tab of one window is hidden, and a hidden page draws no frames (clicks on it wait).
    ctx = browser.new_context(viewport={"width": 1280, "height": 900})
    player_ctx = browser.new_context(viewport={"width": 1280, "height": 800})
    console, player = ctx.new_page(), player_ctx.new_page()
    errors: list[str] = []
    for p in (console, player):
        p.on("pageerror", lambda e: errors.append(str(e)))
    console.goto(lan.http + "/operator.html")
    console.wait_for_selector("#operator-state[data-operator=false]")
    assert console.locator("#console").is_hidden()
    console.fill("#login input[name=token]", TOKEN)
    console.click("#login button[type=submit]")
    console.wait_for_selector("#console:not([hidden])")

    player_ctx.add_cookies(ctx.cookies())  # the operator's login lets the study page start
    player.goto(lan.http + "/study.html")
    player.fill("input[name=participant]", "P01")
    player.click("#setup-form button[type=submit]")
    player.click("#consent-agree")
    player.click("#begin")
    player.wait_for_function("() => window.arena && window.arena.game && window.arena.game.inTrial")
    [session] = [s for s in _get(lan, "/api/study/sessions") if s["participant"] == "P01"]
    sid, mid = session["id"], player.evaluate("() => window.arena.game.matchId")

    _wait_cell(console, sid, "seat", "^connected$")
    expect(_cell(console, sid, "participant")).to_have_text("P01")
    expect(_cell(console, sid, "block")).to_have_text("1 of 2: block-0")
    expect(_cell(console, sid, "trial")).to_have_text("1 of 3")
    console.wait_for_selector(f"tr[data-match={mid}]")  # and among the running matches

    row = console.locator(f"tr[data-session={sid}]")
    row.locator("button[data-act=pause]").click()
    player.wait_for_selector("[data-hud=banner]:has-text('Paused by the operator')")
    assert _get(lan, f"/api/matches/{mid}")["paused"] is True
    _wait_cell(console, sid, "state", "paused")
    t0 = player.evaluate("() => window.arena.game.timeLeft")
    time.sleep(0.4)
    assert player.evaluate("() => window.arena.game.timeLeft") == t0  # the trial clock stands
    assert player.locator("[data-hud=concede]").is_disabled()  # the study page has it too
    screenshot(console, "operator-console.png")
    buttons = set(console.locator("#sessions button").all_inner_texts())
    assert set(readme_emphasis(19)) == buttons | {"Pause"}  # the README's buttons
    row.locator("button[data-act=resume]").click()
    player.wait_for_selector("[data-hud=banner]:has-text('Resumed')")
    assert _get(lan, f"/api/matches/{mid}")["paused"] is False

    player.keyboard.press("KeyG")  # the participant gives the trial up: an outcome to note
    console.wait_for_selector(f"tr[data-session={sid}] .outcome[data-outcome=conceded]")
    _wait_cell(console, sid, "trial", "^2 of 3$")
    chip = console.locator(f"tr[data-session={sid}] .outcome").first
    expect(chip).to_have_text("1.1 gave up")
    chip.click()
    assert console.input_value("#note input[name=match]") == mid
    assert console.input_value("#note input[name=trial]") == "1"
    console.fill("#note input[name=text]", "gave up at once")
    console.select_option("#note select[name=successful]", "false")
    console.click("#note button[type=submit]")
    console.wait_for_selector("#note-result[data-state=ok]")
    notes = _get(lan, f"/api/operator/matches/{mid}/notes")
    assert [(n["trial"], n["text"], n["successful"]) for n in notes] == [
        (0, "gave up at once", False)
    ]

    row.locator("button[data-act=skip]").click()
    _wait_cell(console, sid, "block", "^2 of 2: block-1$")
    player.wait_for_selector("#instructions:visible", timeout=10_000)  # the next block's
    assert "Block 2 of 2" in player.inner_text("#instr-title")
    console.on("dialog", lambda d: d.accept())
    row.locator("button[data-act=end]").click()
    _wait_cell(console, sid, "state", "^ended$")
    assert _get(lan, f"/api/study/sessions/{sid}")["state"] == "ended"
    assert row.locator("button").count() == 0  # nothing more to do with an ended session
    trials = _get(lan, f"/api/matches/{mid}/trials")
    assert [(t["outcome"], t["seat_held"]) for t in trials] == [("conceded", True)]
    assert not errors, errors
    player_ctx.close()
    ctx.close()
