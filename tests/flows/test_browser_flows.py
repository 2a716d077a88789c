"""The lobby's three buttons and the study page, in a real headless Chromium against
`arena serve` as a process, each played to an outcome that the server's records hold.

The buttons are found by the words the README tells people to click
(``*Play striker*``, ``*Play goalkeeper*``), so the README and the page agree.
"""

from __future__ import annotations

import re
import time

import pytest
from playwright.sync_api import Page

from tests.flows.conftest import Served, ServeFactory
from tests.flows.readme import readme_emphasis, readme_text

pytestmark = [pytest.mark.slow, pytest.mark.browser]

# what a person reads for each outcome (the page may say it in plainer words)
OUTCOME_WORDS = {
    "goal": ("goal",),
    "saved": ("saved",),
    "missed": ("missed", "wide", "short"),
    "timeout": ("time up", "timeout"),
}


def click_lobby_button(page: Page, served: Served, words: str) -> str:
    """Click the lobby button whose label starts with ``words``; the new match's id."""
    page.goto(served.url + "/")
    page.locator("button", has_text=re.compile("^" + re.escape(words))).first.click()
    page.wait_for_url("**/play.html?match=*")
    return page.url.split("match=")[1].split("&")[0]


def page_shows_outcome(page: Page, outcome: str) -> None:
    words = list(OUTCOME_WORDS[outcome])
    page.wait_for_function(
        "(words) => words.some((w) => document.body.innerText.toLowerCase().includes(w))",
        arg=words,
        timeout=15000,
    )


def hold_forward_and_kick(page: Page, served: Served, match_id: str, limit_s: float) -> None:
    """W held (walk at the ball), Space tapped (kick when in reach), until a trial is recorded."""
    page.wait_for_function("() => document.body.innerText.length > 0")
    deadline = time.monotonic() + limit_s
    page.keyboard.down("KeyW")
    try:
        while not served.get(f"/api/matches/{match_id}/trials"):
            assert time.monotonic() < deadline, "no outcome in time"
            page.keyboard.press("Space")
            time.sleep(0.25)
    finally:
        page.keyboard.up("KeyW")


def test_play_striker_against_hag_to_an_outcome(arena_serve: ServeFactory, page: Page) -> None:
    served = arena_serve()
    (button,) = readme_emphasis(11)
    assert "W/S walk" in readme_text(11) and "Space kicks" in readme_text(11)
    mid = click_lobby_button(page, served, button)
    info = served.get(f"/api/matches/{mid}")
    assert info["seats"]["striker"]["kind"] == "human"
    assert info["seats"]["keeper"]["agent"] == "hag"
    hold_forward_and_kick(page, served, mid, 90)
    (trial, *_) = served.wait_trials(mid, 1)
    page_shows_outcome(page, trial["outcome"])
    trace = served.get(f"/api/matches/{mid}/trials/0/trace")["trace"]
    dx = trace["columns"].index("striker_action_dx")
    assert 1.0 in [r[dx] for r in trace["rows"]], "the W key never reached the server"
    served.end(mid)


def test_play_goalkeeper_against_bis_to_an_outcome(arena_serve: ServeFactory, page: Page) -> None:
    served = arena_serve()
    (button,) = readme_emphasis(12)
    mid = click_lobby_button(page, served, button)
    info = served.get(f"/api/matches/{mid}")
    assert info["seats"]["striker"]["agent"] == "bis" and info["seats"]["keeper"]["kind"] == "human"
    # The keeper stands still; the BIS striker plays its trial out against it.
    (trial, *_) = served.wait_trials(mid, 1, timeout_s=90)
    page_shows_outcome(page, trial["outcome"])
    after = served.get(f"/api/matches/{mid}")
    assert after["status"] in ("running", "ended") and after["end_reason"] in (None, "set complete")
    served.end(mid)


def test_watch_bis_against_hag_to_an_outcome(arena_serve: ServeFactory, page: Page) -> None:
    served = arena_serve()
    mid = click_lobby_button(page, served, "Watch")
    assert "role=spectator" in page.url
    info = served.get(f"/api/matches/{mid}")
    assert (info["seats"]["striker"]["agent"], info["seats"]["keeper"]["agent"]) == ("bis", "hag")
    (trial, *_) = served.wait_trials(mid, 1, timeout_s=90)
    page_shows_outcome(page, trial["outcome"])
    assert served.get(f"/api/matches/{mid}")["spectators"] >= 1
    served.end(mid)


def test_study_with_a_striker_and_a_keeper_block_against_bis(
    arena_serve: ServeFactory, page: Page
) -> None:
    served = arena_serve()
    assert "study.html" in readme_text(15)
    page.goto(served.url + "/study.html")
    page.fill("input[name=participant]", "P42")
    page.select_option("select[name=schedule]", "both")  # striker v HAG, then keeper v BIS
    page.fill("input[name=trials]", "1")
    page.fill("input[name=time_limit_s]", "8")
    page.click("#setup-form button[type=submit]")
    for role in ("striker", "keeper"):
        page.wait_for_selector("#begin", state="visible", timeout=30000)
        assert role in page.inner_text("#instr-title")
        page.click("#begin")
        page.wait_for_function("() => window.arena && window.arena.game", timeout=15000)
        mid = page.evaluate("() => window.arena.game.opts ? window.arena.game.opts.matchId : null")
        mid = mid or served.get("/api/matches")[0]["id"]
        if role == "striker":
            hold_forward_and_kick(page, served, mid, 60)
        served.wait_trials(mid, 1, timeout_s=60)
    page.wait_for_selector("#results-table tbody tr", timeout=30000)
    demos = served.get("/api/demonstrations", params={"participant": "P42"})
    assert sorted(d["role"] for d in demos) == ["keeper", "striker"]
    rows = page.locator("#results-table tbody tr")
    assert rows.count() == len(demos) == 2  # the results page counts what the records hold
    summary = page.inner_text("#results-summary")
    goals = sum(d["outcome"] == "goal" for d in demos if d["role"] == "striker")
    stops = sum(d["outcome"] != "goal" for d in demos if d["role"] == "keeper")
    assert f"{goals} goals in 1 trials" in summary or f"{goals} goal" in summary
    assert f"{stops} stop" in summary
    for d in demos:
        match = served.get(f"/api/matches/{d['match_id']}")
        assert match["has_study"] is True and match["end_reason"] == "set complete"
