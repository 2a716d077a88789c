"""The play, study and lobby pages as a person meets them, in Debian's headless Chromium.

Layout at 1280x800, 1920x1080 and 390x844 (a phone watching), a full set played to the
end screen and "Play again", the study's one card at a time, and the words the pages
use for outcomes and for why a match ended. Every test saves its screenshots to
tests/web/live.py's SCREENSHOTS folder (docs/screenshots with `make screenshots`).
"""

from __future__ import annotations

import re
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from playwright.sync_api import Browser, Page, Response, expect

from tests.flows.readme import readme_argv
from tests.loopback import REPO
from tests.web.live import LiveServer, screenshot, start_server
from tests.web.study_protocols import protocol, write_protocol

pytestmark = pytest.mark.browser

SIZES = [(1280, 800), (1920, 1080), (390, 844)]
VIEWER_URL = "http://127.0.0.1:8181/"
README_SIZES = {(1280, 800): "{}.png", (390, 844): "{}-phone.png"}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """A server told where its viewer is (`arena serve --viewer-url`)."""
    d = tmp_path_factory.mktemp("pages")
    study = write_protocol(d, protocol(("striker", "hag", 2, 30.0), ("keeper", "bis", 2, 30.0)))
    s = start_server(d / "arena.sqlite3", viewer_url=VIEWER_URL, study_file=study)
    yield s
    s.stop()


class Tab:
    """A page in a context of its own, with the failures a person would notice collected."""

    def __init__(self, browser: Browser, size: tuple[int, int]) -> None:
        self.ctx = browser.new_context(viewport={"width": size[0], "height": size[1]})
        self.page = self.ctx.new_page()
        self.errors: list[str] = []
        self.missing: list[str] = []
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.on("response", self._response)

    def _response(self, r: Response) -> None:
        if r.status >= 400:
            self.missing.append(f"{r.status} {r.url}")

    def close(self) -> None:
        self.ctx.close()
        assert not self.errors, f"uncaught errors in the page: {self.errors}"
        assert not self.missing, f"requests that failed: {self.missing}"


@pytest.fixture
def tab(browser: Browser, request: pytest.FixtureRequest) -> Iterator[Tab]:
    size = getattr(request, "param", (1280, 800))
    t = Tab(browser, size)
    yield t
    t.close()


def human_match(s: LiveServer, role: str = "striker", **spec: Any) -> tuple[str, str]:
    seats = {"striker": {"kind": "human"}, "keeper": {"kind": "agent", "agent": "hag"}}
    if role == "keeper":
        seats = {"striker": {"kind": "agent", "agent": "feint"}, "keeper": {"kind": "human"}}
    m = s.create(clock="realtime", **seats, **spec)
    return m["id"], m["seats"][role]["token"]


def open_play(page: Page, s: LiveServer, mid: str, token: str, role: str = "striker") -> None:
    page.goto(f"{s.http}/play.html?match={mid}&role={role}#token={token}")
    page.wait_for_function("() => window.arena && window.arena.game.conn.state === 'connected'")


# What the layout checks measure, in the page: every element of a panel inside the panel,
# nothing wider than its box, the document no larger than the window.
LAYOUT = """(sel) => {
  const box = (e) => e.getBoundingClientRect();
  const out = [];
  for (const panel of document.querySelectorAll(sel)) {
    if (panel.offsetParent === null) continue;
    const p = box(panel);
    // A panel that scrolls sideways (a wide table on a phone) holds what sticks out.
    const scrolls = ['auto', 'scroll'].includes(getComputedStyle(panel).overflowX);
    for (const e of panel.querySelectorAll('*')) {
      if (e.offsetParent === null) continue;
      const r = box(e);
      if (r.width === 0 && r.height === 0) continue;
      if (!scrolls && (r.left < p.left - 1 || r.right > p.right + 1))
        out.push(`${e.tagName}.${e.className} [${e.textContent.slice(0, 30)}] sticks out`);
      if (e.scrollWidth > e.clientWidth + 1 && getComputedStyle(e).overflowX !== 'auto')
        out.push(`${e.tagName}.${e.className} [${e.textContent.slice(0, 30)}] overflows itself`);
    }
  }
  const d = document.documentElement;
  return { problems: out, docW: d.scrollWidth, docH: d.scrollHeight,
           winW: innerWidth, winH: innerHeight };
}"""


def layout(page: Page, selector: str) -> dict[str, Any]:
    got: dict[str, Any] = page.evaluate(LAYOUT, selector)
    return got


@pytest.mark.parametrize("tab", SIZES, indirect=True, ids=lambda s: f"{s[0]}x{s[1]}")
def test_play_page_fits_the_window(server: LiveServer, tab: Tab) -> None:
    page = tab.page
    w, h = page.viewport_size["width"], page.viewport_size["height"]  # type: ignore[index]
    mid, token = human_match(server, trials=2, time_limit_s=30)
    open_play(page, server, mid, token)
    # Before the first trial: a countdown on the field.
    page.wait_for_selector("[data-hud=countdown]:has-text('Trial 1 of 2')")
    page.wait_for_function("() => window.arena.game.inputsSent > 3", timeout=20000)
    assert page.locator("[data-hud=countdown]").is_hidden()
    # Score, trial and time left are on the field.
    assert page.inner_text("[data-hud=trial]") == "1 of 2"
    assert page.inner_text("[data-hud=score]") == "0 goals in 0 trials"
    assert page.inner_text("[data-hud=timer]").endswith(" s")
    # The keys are in a box that opens and closes; measured open.
    was_open = page.evaluate("() => document.querySelector('details.keys-box').open")
    assert was_open == (h >= 900)  # open where there is room to spare
    if not was_open:
        page.click("details.keys-box summary")
    page.wait_for_selector("[data-hud=keys] table.keys:visible")
    assert "kick" in page.inner_text("[data-hud=keys]")
    got = layout(page, ".hud")
    assert got["problems"] == []
    assert got["problems"] == layout(page, ".pitch")["problems"] == []
    assert got["docW"] <= got["winW"], "the page scrolls sideways"
    canvas = page.locator("canvas.field").bounding_box()
    hud = page.locator(".field-hud").bounding_box()
    assert canvas is not None and hud is not None
    assert (
        hud["x"] >= canvas["x"] - 1 and hud["x"] + hud["width"] <= canvas["x"] + canvas["width"] + 1
    )
    if w >= 1280:  # the whole game in the window, no scrolling
        assert got["docH"] <= got["winH"], f"the page scrolls: {got['docH']} > {got['winH']}"
        assert canvas["y"] + canvas["height"] <= h
        assert canvas["width"] >= 0.45 * w or canvas["height"] >= 0.8 * h
    else:  # a phone: the field across the width, the panel under it
        assert canvas["width"] >= 0.9 * w
    screenshot(page, f"play-{w}x{h}.png")
    if (w, h) in README_SIZES:
        screenshot(page, README_SIZES[(w, h)].format("play"))
    server.end(mid)
    page.wait_for_selector("[data-hud=end]:has-text('An operator ended the match.')")


@pytest.mark.parametrize("tab", SIZES, indirect=True, ids=lambda s: f"{s[0]}x{s[1]}")
def test_lobby_links_the_viewer_and_says_why_matches_ended(server: LiveServer, tab: Tab) -> None:
    page = tab.page
    w, h = page.viewport_size["width"], page.viewport_size["height"]  # type: ignore[index]
    ended, _ = human_match(server, trials=1, time_limit_s=30, label="ended early")
    server.end(ended)
    page.goto(server.http + "/")
    link = page.wait_for_selector("#viewer-link:visible")
    assert link is not None and link.get_attribute("href") == VIEWER_URL
    assert server.get("/api/health")["viewer_url"] == VIEWER_URL
    expect(page.locator(f"#matches tr[data-match={ended}] .reason")).to_have_text(
        "An operator ended the match."
    )
    assert (
        page.locator(f"#matches tr[data-match={ended}] .reason").get_attribute("data-reason")
        == "ended by admin"
    )
    page.wait_for_selector("#health:has-text('server ok')")
    got = layout(page, ".card")
    assert got["problems"] == [] and got["docW"] <= got["winW"]
    screenshot(page, f"lobby-{w}x{h}.png")
    if (w, h) == (1280, 800):
        screenshot(page, "lobby.png")


def answers(url: str) -> bool:
    try:
        return httpx.get(f"{url}/api/health", timeout=2).status_code == 200
    except httpx.HTTPError:
        return False


def test_example_12_arena_serve_viewer_url_links_the_lobby_to_the_viewer(
    tab: Tab, tmp_path: Path
) -> None:
    argv = readme_argv(12)  # the README's command, on a free port and a scratch database
    assert argv[-2:] == ["--viewer-url", "http://127.0.0.1:8080/"]
    argv += ["--port", "0", "--db", str(tmp_path / "arena.sqlite3"), "--no-exhibition"]
    log = tmp_path / "serve.log"
    with log.open("w") as out:
        proc = subprocess.Popen(argv, cwd=REPO, stdout=out, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        url = None
        while url is None or not answers(url):
            assert proc.poll() is None, f"arena serve exited: {log.read_text()}"
            assert time.monotonic() < deadline, f"arena serve did not start: {log.read_text()}"
            found = re.search(r"(http://127\.0\.0\.1:\d+)/", log.read_text())
            url = found.group(1) if found else None
            time.sleep(0.05)
        tab.page.goto(url + "/")
        link = tab.page.locator("#viewer-link")
        expect(link).to_be_visible(timeout=30000)
        expect(link).to_have_attribute("href", "http://127.0.0.1:8080/")
        expect(link).to_have_text("3D viewer")
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    bad = subprocess.run(
        [*readme_argv(12, subs={"http://127.0.0.1:8080/": "ftp://x"}), "--port", "0"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and "--viewer-url must be http://host:port" in bad.stderr


def test_a_play_link_to_an_ended_match_says_so(server: LiveServer, tab: Tab) -> None:
    mid, token = human_match(server, trials=1, time_limit_s=30)
    server.end(mid)
    tab.page.goto(f"{server.http}/play.html?match={mid}&role=striker#token={token}")
    expect(tab.page.locator("[data-hud=end]")).to_contain_text("No such match, or it has ended.")
    assert tab.page.locator("[data-end=again]").is_hidden()  # nothing to play again from
    assert tab.page.locator("[data-end=lobby]").is_visible()


def test_lobby_hides_the_viewer_link_without_a_viewer(live: LiveServer, tab: Tab) -> None:
    tab.page.goto(live.http + "/")
    tab.page.wait_for_selector("#health:has-text('server ok')")
    assert tab.page.locator("#viewer-link").is_hidden()


def test_a_set_ends_on_the_end_screen_and_play_again_starts_a_new_match(
    server: LiveServer, tab: Tab
) -> None:
    page = tab.page
    mid, token = human_match(server, trials=2, time_limit_s=2, seed=7)
    open_play(page, server, mid, token)
    page.wait_for_selector("[data-hud=countdown]:has-text('Trial 1 of 2')")
    # Nobody kicks: the first trial is time up, said on the field, then trial 2 counts down.
    page.wait_for_selector("[data-hud=outcome-big]:has-text('Time up')", timeout=20000)
    page.wait_for_selector("[data-hud=countdown]:has-text('Trial 2 of 2')")
    assert page.inner_text("[data-hud=timer]") == "2.0 s"  # the next trial's time, not frozen
    assert page.inner_text("[data-hud=trial]") == "2 of 2"
    # once the server has recorded the trial (trial_recorded), the score counts it
    page.wait_for_selector("[data-hud=score]:text-is('0 goals in 1 trial')")
    # The last trial's outcome stays on the field until the end screen covers it.
    page.wait_for_function("() => window.arena.game.lastOutcome?.trial === 1", timeout=20000)
    assert page.locator("[data-hud=outcome-big]").is_visible()
    assert page.locator("[data-hud=banner]").is_hidden()  # no "Match over: set complete"
    end = page.locator("[data-hud=end]")
    expect(end).to_be_visible()
    for says in ("Set over", "All trials played.", "You: 0 goals in 2 trials"):
        expect(end).to_contain_text(says)
    items = page.locator("[data-end=results] li").all_inner_texts()
    assert [i.split(",")[0] for i in items] == ["trial 1: Time up", "trial 2: Time up"]
    assert [r["outcome"] for r in server.get(f"/api/matches/{mid}/trials")] == ["timeout"] * 2
    screenshot(page, "end-screen.png")
    page.click("[data-end=again]")
    page.wait_for_url(lambda url: "play.html?match=" in url and mid not in url)
    new = page.url.split("match=")[1].split("&")[0]
    assert new != mid
    page.wait_for_function("() => window.arena && window.arena.game.conn.state === 'connected'")
    info = server.get(f"/api/matches/{new}")
    assert (info["trials"], info["time_limit_s"], info["seed"]) == (2, 2.0, 8)
    assert info["seats"]["striker"]["kind"] == "human" and info["seats"]["keeper"]["agent"] == "hag"
    page.wait_for_selector("[data-hud=countdown]:has-text('Trial 1 of 2')")
    server.end(new)


def test_the_pages_words_for_outcomes_and_end_reasons(live: LiveServer, tab: Tab) -> None:
    tab.page.goto(live.http + "/")
    got = tab.page.evaluate(
        """async () => {
          const w = await import('/js/words.js');
          return {
            outcomes: [w.outcomeText('goal'),
                       w.outcomeText('saved', 'ball at rest before the line'),
                       w.outcomeText('missed', 'ball out of play'),
                       w.outcomeText('missed', 'ball at rest before the line'),
                       w.outcomeText('timeout', 'no kick in time')],
            reasons: [w.endReasonText('set complete'), w.endReasonText('server stopped'),
                      w.endReasonText('ended by admin'),
                      w.endReasonText('error: TypeError: float32 is not JSON serializable')],
            failed: [w.failed('error: TypeError: x'), w.failed('set complete')],
            counts: [w.count(1, 'goal'), w.count(2, 'goal'), w.count(0, 'trial')],
            scores: [w.scoreText([{outcome: 'goal'}, {outcome: 'saved'}], 'striker'),
                     w.scoreText([{outcome: 'goal'}, {outcome: 'saved'}], 'keeper')],
            first: w.trialNumber(0),
          };
        }"""
    )
    assert got["outcomes"] == ["Goal!", "Saved", "Missed: wide", "Missed: stopped short", "Time up"]
    assert got["reasons"] == [
        "All trials played.",
        "The server was stopped.",
        "An operator ended the match.",
        "The match failed: TypeError: float32 is not JSON serializable.",
    ]
    assert got["failed"] == [True, False]
    assert got["counts"] == ["1 goal", "2 goals", "0 trials"]
    # the keeper's stops are its saves: a miss, a timeout or a trial given up is none
    assert got["scores"] == ["1 goal in 2 trials", "1 save, 1 goal against in 2 trials"]
    assert got["first"] == 1


def visible_cards(page: Page) -> list[str]:
    cards: list[str] = page.evaluate(
        "() => [...document.querySelectorAll('section.card')]"
        ".filter((e) => e.offsetParent !== null).map((e) => e.id)"
    )
    return cards


@pytest.mark.parametrize("tab", [(1280, 800), (390, 844)], indirect=True, ids=["1280", "390"])
def test_study_shows_one_card_and_a_block_that_fails_says_why(server: LiveServer, tab: Tab) -> None:
    page = tab.page
    w = page.viewport_size["width"]  # type: ignore[index]
    page.goto(server.http + "/study.html")
    page.wait_for_selector("#study-protocol:has-text('protocol test')")
    assert visible_cards(page) == ["setup"]
    assert page.locator("#game").is_hidden() and page.locator("canvas.field").is_hidden()
    screenshot(page, f"study-setup-{w}.png")
    page.fill("input[name=participant]", f"P{w}")
    page.click("#setup-form button[type=submit]")
    page.wait_for_selector("#consent:visible")
    assert visible_cards(page) == ["consent"]
    page.click("#consent-agree")
    page.wait_for_selector("#instructions:visible")
    assert visible_cards(page) == ["instructions"]
    assert "Block 1 of 2: you play the striker" in page.inner_text("#instr-title")
    assert page.locator("#game").is_hidden()
    page.click("#begin")
    page.wait_for_function("() => window.arena && window.arena.game.inputsSent > 3", timeout=20000)
    assert visible_cards(page) == [] and page.locator("canvas.field").is_visible()
    got = layout(page, ".hud")
    assert got["problems"] == [] and got["docW"] <= got["winW"]
    if w >= 1280:
        assert got["docH"] <= got["winH"]
    screenshot(page, f"study-block-{w}.png")
    # The block's match is ended from outside (as a crash would): not a silent "Thank you!".
    first = page.evaluate("() => window.arena.game.matchId")
    server.end(first)
    page.wait_for_selector("#failed:visible", timeout=20000)
    assert visible_cards(page) == ["failed"]
    assert page.inner_text("#failed-reason") == "An operator ended the match."
    assert "Block 1 did not finish" in page.inner_text("#failed-title")
    # Going on plays the block's trials that are left (all of them: none was recorded) in a
    # new match, straight away: its instructions were read.
    page.click("#failed-next")
    page.wait_for_function(
        "(m) => window.arena.game && window.arena.game.matchId !== m"
        " && window.arena.game.conn.state === 'connected'",
        arg=first,
    )
    assert page.evaluate("() => window.arena.game.role") == "striker"
    server.end(page.evaluate("() => window.arena.game.matchId"))
    page.wait_for_selector("#failed:visible", timeout=20000)
    page.click("#failed-end")
    page.wait_for_selector("#results:visible")
    assert visible_cards(page) == ["results"]
    assert page.inner_text("#results-title") == "Results so far"
    assert "no counted trials" in page.inner_text("#results-summary")


@pytest.mark.parametrize("striker", ["bis", "bis:no-update", "feint"])
def test_a_keeper_against_bis_is_told_what_it_faces(
    server: LiveServer, tab: Tab, striker: str
) -> None:
    """A keeper against BIS reads what it faces (docs/bis.md, "The target test"): it
    feints, shoots when the keeper cannot reach the shot, and standing still does not
    stop it (issue 21). No word against another striker."""
    seats = {"striker": {"kind": "agent", "agent": striker}, "keeper": {"kind": "human"}}
    m = server.create(clock="realtime", trials=1, time_limit_s=30, **seats)
    open_play(tab.page, server, m["id"], m["seats"]["keeper"]["token"], role="keeper")
    tab.page.wait_for_function("() => window.arena.game.match !== null")
    hint = tab.page.locator("[data-hud=hint]")
    if striker.startswith("bis"):
        expect(hint).to_be_visible()
        expect(hint).to_contain_text("standing still does not stop it")
        expect(hint).not_to_contain_text("centre of the goal")
    else:
        assert hint.is_hidden()
    server.end(m["id"])
