"""A participant gives a trial up with the G key, then closes the tab mid-block: against
`arena serve --study FILE --grace 1` as a process, in a real headless Chromium.

The records keep the trial given up (outcome ``conceded``, seat held) and nothing after
it: the match ends as abandoned a second after the tab closed, its trial in play is not
stored, and no timeout is ever stored for the empty seat (the time limit is 20 s).
"""

from __future__ import annotations

import json
import re
import sqlite3
from pathlib import Path
from typing import Any

import httpx
import pytest
from playwright.sync_api import Browser, expect

from tests.flows.conftest import ServeFactory
from tests.flows.readme import readme_emphasis
from tests.web.study_protocols import protocol, write_protocol

pytestmark = pytest.mark.browser


def _post(url: str, path: str, body: Any = None) -> Any:
    r = httpx.post(url + path, json=body, timeout=10)
    assert r.status_code == 200, f"POST {path}: {r.status_code} {r.text}"
    return r.json()


def test_a_tab_closed_mid_block_gives_an_abandoned_match_and_no_timeouts(
    arena_serve: ServeFactory, browser: Browser, tmp_path: Path
) -> None:
    study = write_protocol(tmp_path, protocol(("striker", "hag", 3, 20.0), pause=0.5))
    served = arena_serve("--study", str(study), "--grace", "1")
    session = _post(served.url, "/api/study/sessions", {"participant": "P07"})
    _post(served.url, f"/api/study/sessions/{session['id']}/consent")
    seat = _post(served.url, f"/api/study/sessions/{session['id']}/next")
    mid = seat["match_id"]
    ctx = browser.new_context(viewport={"width": 1280, "height": 800})
    page = ctx.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(f"{served.url}/play.html?match={mid}&role=striker#token={seat['token']}")
    page.wait_for_function("() => window.arena && window.arena.game.inTrial")
    keys = page.locator("[data-hud=keys]").text_content() or ""
    assert "give this trial up" in keys  # the Controls box says so
    button = page.locator("[data-hud=concede]")
    (label,) = readme_emphasis(21)
    expect(button).to_be_enabled()
    expect(button).to_have_text(label)
    page.keyboard.press("KeyG")
    expect(page.locator("[data-hud=results] li[data-outcome=conceded]")).to_contain_text(
        "Given up by the striker"
    )
    # the next trial starts: the tab is closed while it is in play
    page.wait_for_function("() => window.arena.game.inTrial && window.arena.game.trial === 1")
    assert not errors, errors
    ctx.close()
    ended = served.wait_for(
        lambda: (m := served.get(f"/api/matches/{mid}"))["status"] == "ended" and m,
        timeout_s=15,
        what="the match ends after the grace period",
    )
    assert ended["end_reason"] == "abandoned: striker seat empty past the 1 s grace"
    trials = served.get(f"/api/matches/{mid}/trials")
    assert [(t["index"], t["outcome"], t["seat_held"]) for t in trials] == [(0, "conceded", True)]
    with sqlite3.connect(served.db) as c:
        outcomes = [
            r[0] for r in c.execute("SELECT outcome FROM trials WHERE match_id = ?", (mid,))
        ]
        events = c.execute(
            "SELECT trial, kind, detail_json FROM match_events WHERE match_id = ? AND kind = ?",
            (mid, "concede"),
        ).fetchall()
    assert outcomes == ["conceded"] and "timeout" not in outcomes
    assert [(t, k, json.loads(d)) for t, k, d in events] == [(0, "concede", {"role": "striker"})]
    # the lobby says why the match ended, in words
    lobby = browser.new_page()
    lobby.goto(served.url + "/")
    reason = lobby.locator(f"tr:has-text('{mid}') .reason")
    expect(reason).to_have_text(re.compile(r"^Abandoned: the striker's seat was empty"))
    lobby.close()
