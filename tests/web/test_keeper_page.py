"""The play page scores from its player's side, in Debian's headless Chromium.

A person in the keeper's seat against the ``corner`` striker (seed 10, a 4 s limit: its
first trial runs out of time, its second shot goes in, against a keeper who stands still):
the timeout is no goal but no stop (plain), the goal against is bad (red, "Goal against"),
and the score reads "0 saves, 1 goal against";
then the keeper gives the third trial up with the page's button. A save would be good
(green): the same function says so in the page.
"""

from __future__ import annotations

import pytest
from playwright.sync_api import Page, expect

from tests.web.live import LiveServer, screenshot

pytestmark = pytest.mark.browser


def test_the_keepers_page_scores_from_the_keepers_side(live: LiveServer, page: Page) -> None:
    m = live.create(
        clock="realtime",
        trials=3,
        seed=10,
        time_limit_s=4.0,
        intermission_s=0.0,
        striker={"kind": "agent", "agent": "corner"},
        keeper={"kind": "human"},
    )
    token = m["seats"]["keeper"]["token"]
    page.goto(f"{live.http}/play.html?match={m['id']}&role=keeper#token={token}")
    page.wait_for_selector("[data-hud=results] li:nth-child(2)", timeout=30_000)
    verdicts = page.eval_on_selector_all(
        "[data-hud=results] li", "(els) => els.map((e) => [e.dataset.outcome, e.dataset.verdict])"
    )
    assert verdicts == [["timeout", "neutral"], ["goal", "bad"]]
    colours = page.eval_on_selector_all(
        "[data-hud=results] li", "(els) => els.map((e) => getComputedStyle(e).color)"
    )
    assert colours[1] == "rgb(229, 72, 77)" and colours[0] != colours[1]  # --bad: #e5484d
    expect(page.locator("[data-hud=score]")).to_have_text("0 saves, 1 goal against in 2 trials")
    expect(page.locator("[data-hud=results]")).to_contain_text("trial 2: Goal against")
    # the goal against stays on the field until the next trial starts: bad, not good
    page.wait_for_function("() => window.arena.game.inTrial && window.arena.game.trial === 2")
    page.locator("[data-hud=concede]").click()
    expect(page.locator("[data-hud=outcome-big][data-kind=bad]")).to_have_text(
        "Given up by the keeper"
    )
    expect(page.locator("[data-hud=end]")).to_be_visible()
    expect(page.locator("[data-end=summary]")).to_have_text(
        "You: 0 saves, 1 goal against in 3 trials"
    )
    screenshot(page, "keeper-end-screen.png")
    words = page.evaluate(
        """async () => {
          const w = await import('/js/words.js');
          return [w.verdict('keeper', 'saved'), w.verdict('keeper', 'timeout'),
                  w.verdict('keeper', 'conceded', 'the striker conceded'),
                  w.verdict('striker', 'goal'), w.verdict('striker', 'conceded')];
        }"""
    )
    assert words == ["good", "neutral", "neutral", "good", "bad"]
    trials = live.wait_trials(m["id"], 3)
    assert [t["outcome"] for t in trials] == ["timeout", "goal", "conceded"]
    # a keeper's conceded trial is no successful demonstration of the keeper
    assert trials[2]["successful"] == {"keeper": False}
