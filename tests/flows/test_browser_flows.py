"""The lobby's three buttons and the study page, in a real headless Chromium against
`arena serve` as a process, each played to an outcome that the server's records hold.

The buttons are found by the words the README tells people to click
(``*Play striker*``, ``*Play goalkeeper*``), so the README and the page agree.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import pytest
from playwright.sync_api import Page, expect

from tests.flows.conftest import Served, ServeFactory
from tests.flows.readme import readme_emphasis, readme_text
from tests.web.study_protocols import protocol, write_protocol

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
    (button,) = readme_emphasis(1)
    assert "W/S walk" in readme_text(1) and "Space kicks" in readme_text(1)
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
    (button,) = readme_emphasis(2)
    mid = click_lobby_button(page, served, button)
    info = served.get(f"/api/matches/{mid}")
    assert info["seats"]["striker"]["agent"] == "bis" and info["seats"]["keeper"]["kind"] == "human"
    # The page tells the keeper what it faces (docs/bis.md, "The target test").
    hint = page.locator("[data-hud=hint]")
    expect(hint).to_be_visible(timeout=15000)
    expect(hint).to_contain_text("standing still does not stop it")
    # The keeper stands still, no key pressed (issue 21: a keeper on the centre line once
    # waited out the 60 s limit): BIS shoots within the limit all the same.
    page.wait_for_function("() => window.arena.game.inTrial", timeout=30000)
    (trial, *_) = served.wait_trials(mid, 1, timeout_s=90)
    assert trial["outcome"] != "timeout" and trial["kick_time_s"] is not None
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
    arena_serve: ServeFactory, page: Page, tmp_path: Path
) -> None:
    """Example 13 with a protocol of one striker trial against HAG, then one keeper trial
    against BIS (`arena serve --study FILE`): the page follows it to the results."""
    blocks = (("striker", "hag", 1, 8.0), ("keeper", "bis", 1, 8.0))
    study = write_protocol(tmp_path, protocol(*blocks))
    served = arena_serve("--study", str(study))
    assert "study.html" in readme_text(13) and "--study FILE" in readme_text(13)
    page.goto(served.url + "/study.html")
    page.fill("input[name=participant]", "P42")
    page.click("#setup-form button[type=submit]")
    page.click("#consent-agree")
    for role in ("striker", "keeper"):
        page.wait_for_function(
            "(r) => !document.querySelector('#instructions').hidden"
            " && document.querySelector('#instr-title').innerText.includes(r)",
            arg=role,
            timeout=30000,
        )
        page.click("#begin")
        page.wait_for_function(
            "(r) => window.arena && window.arena.game && window.arena.game.role === r",
            arg=role,
            timeout=15000,
        )
        mid = page.evaluate("() => window.arena.game.matchId")
        if role == "striker":
            hold_forward_and_kick(page, served, mid, 60)
        served.wait_trials(mid, 1, timeout_s=60)
    page.wait_for_selector("#results:visible", timeout=30000)
    demos = served.get("/api/demonstrations", params={"participant": "P42"})
    assert sorted(d["role"] for d in demos) == ["keeper", "striker"]
    rows = page.locator("#results-table tbody tr")
    assert rows.count() == len(demos) == 2  # the results page counts what the records hold
    summary = page.inner_text("#results-summary")
    goals = sum(d["outcome"] == "goal" for d in demos if d["role"] == "striker")
    assert f"block-0: {goals} goal{'' if goals == 1 else 's'} in 1 trial" in summary
    assert "block-1: " in summary and "in 1 trial" in summary.split("block-1: ")[1]
    for d in demos:
        match = served.get(f"/api/matches/{d['match_id']}")
        assert match["has_study"] is True and match["end_reason"] == "set complete"


def test_example_5_the_lobby_lists_running_matches_with_seats_and_score(
    arena_serve: ServeFactory, page: Page
) -> None:
    served = arena_serve()
    assert readme_text(5).startswith("`arena serve` and open http://127.0.0.1:8000/")
    m = served.create(
        trials=3,
        clock="lockstep",
        striker={"kind": "agent", "agent": "feint"},
        keeper={"kind": "agent", "agent": "hag"},
        intermission_s=3.0,
    )
    served.wait_trials(m["id"], 1)
    page.goto(served.url + "/")
    row = page.locator(f"#matches tr[data-match={m['id']}]")
    goals = sum(t["outcome"] == "goal" for t in served.get(f"/api/matches/{m['id']}/trials"))
    for says in (str(goals), "feint", "hag"):
        expect(row).to_contain_text(says)


def test_example_4_the_custom_match_form(arena_serve: ServeFactory, page: Page) -> None:
    served = arena_serve()
    for part in ("who you play", "the opponent", "trials", "time limit", "clock",
                 "opponent delay", "full"):  # fmt: skip
        assert part in readme_text(4)
    page.goto(served.url + "/")
    page.wait_for_selector("#custom select[name=opponent] option[value=hag]", state="attached")
    page.select_option("#custom select[name=me]", "keeper")
    page.select_option("#custom select[name=opponent]", "feint")
    page.fill("#custom input[name=trials]", "2")
    page.fill("#custom input[name=time_limit_s]", "7")
    page.select_option("#custom select[name=clock]", "realtime")
    page.fill("#custom input[name=delay]", "0.4")
    page.check("#custom input[name=full]")
    page.click("#custom button[type=submit]")
    page.wait_for_url("**/play.html?match=*")
    mid = page.url.split("match=")[1].split("&")[0]
    info = served.get(f"/api/matches/{mid}")
    assert info["seats"]["keeper"]["kind"] == "human"
    assert info["seats"]["striker"]["agent"] == "feint"
    assert (info["trials"], info["time_limit_s"], info["clock"]) == (2, 7.0, "realtime")
    assert info["sensing"]["opponent_delay_s"] == 0.4 and info["sensing"]["full_visibility"]
    served.end(mid)


GAMEPAD_STUB = """
window.__pad = {axes: [0, 0, 0, 0],
  buttons: Array.from({length: 17}, () => ({pressed: false, value: 0}))};
navigator.getGamepads = () => [{id: "stub pad", index: 0, connected: true, mapping: "standard",
  timestamp: performance.now(), axes: window.__pad.axes.slice(),
  buttons: window.__pad.buttons.map((b) => ({...b}))}];
"""


def test_example_3_the_gamepad_and_its_dead_zone(arena_serve: ServeFactory, page: Page) -> None:
    served = arena_serve()
    text = readme_text(3)
    default = float(re.search(r"dead zone \((\d\.\d+)", text).group(1))  # type: ignore[union-attr]
    asked = re.search(r"`\?deadzone=(\d\.\d+)`", text).group(1)  # type: ignore[union-attr]
    assert default < 0.25 < float(asked)
    page.add_init_script(GAMEPAD_STUB)
    forward: dict[str, list[float]] = {}
    for zone in (None, asked):
        m = served.create(
            trials=1, time_limit_s=3, striker={"kind": "human"},
            keeper={"kind": "agent", "agent": "hag"}, intermission_s=0.5,
        )  # fmt: skip
        token = m["seats"]["striker"]["token"]
        query = f"match={m['id']}&role=striker" + (f"&deadzone={zone}" if zone else "")
        page.goto(f"{served.url}/play.html?{query}#token={token}")
        # the left stick a quarter up: above the default dead zone, under the asked one
        page.evaluate("() => { window.__pad.axes = [0, -0.25, 0, 0]; }")
        served.wait_trials(m["id"], 1, timeout_s=30)
        trace = served.get(f"/api/matches/{m['id']}/trials/0/trace")["trace"]
        i = trace["columns"].index("striker_action_dx")
        forward[zone or "default"] = [r[i] for r in trace["rows"]]
    # (0.25 - 0.2) / (1 - 0.2): the stick past the dead zone, rescaled
    assert max(forward["default"]) == pytest.approx((0.25 - default) / (1 - default), abs=1e-6)
    assert set(forward[asked]) == {0.0}, "a stick under ?deadzone= reached the server"
