"""A player gives a trial up with the pad's B button (issue 22), in Debian's headless Chromium.

The page reads the pad through the Gamepad API (web/static/js/input.js); the rehearsal's
stub pad (tournament/rehearsal_page.py's PAD_SCRIPT) stands in for one. B pressed during a
trial gives it up as G and the page's button do (stored ``conceded``); B held on into the
next trial gives nothing up (a press is its edge).
"""

from __future__ import annotations

import pytest
from playwright.sync_api import Page, expect

from tests.web.live import LiveServer
from tournament.rehearsal_page import PAD_SCRIPT

pytestmark = pytest.mark.browser


def pad(page: Page, b: bool) -> None:
    page.evaluate("b => window.__rehearsalPad.set({axes: [0, 0, 0, 0], a: false, b})", b)


def test_the_pads_b_button_gives_the_trial_up(live: LiveServer, page: Page) -> None:
    m = live.create(
        clock="realtime",
        trials=2,
        seed=4,
        time_limit_s=3.0,
        intermission_s=0.5,
        striker={"kind": "human"},
        keeper={"kind": "agent", "agent": "hag"},
    )
    token = m["seats"]["striker"]["token"]
    page.add_init_script(PAD_SCRIPT)
    page.goto(f"{live.http}/play.html?match={m['id']}&role=striker#token={token}")
    expect(page.locator(".keys")).to_contain_text("B (right face button)")
    page.wait_for_function("() => window.arena.game.inTrial && window.arena.game.trial === 0")
    pad(page, True)  # pressed: trial 1 given up
    expect(page.locator("[data-hud=outcome-big]")).to_contain_text("Given up", timeout=5000)
    # still held through the pause and into trial 2: no new press, so trial 2 runs out
    page.wait_for_function("() => window.arena.game.inTrial && window.arena.game.trial === 1")
    trials = live.wait_trials(m["id"], 2)
    assert [t["outcome"] for t in trials] == ["conceded", "timeout"]
