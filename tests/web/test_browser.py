"""The browser client end to end: a real server, Debian's headless Chromium, Playwright.

Each test plays a short realtime match through the page and checks the result
in the server's REST records (the trial's stored trace), never in the page.
"""

from __future__ import annotations

from typing import Any

import pytest
from playwright.sync_api import Page, expect

from agents.session_client import Backoff
from tests.web.live import CuttingProxy, LiveServer

pytestmark = pytest.mark.browser


def column(trace: dict[str, Any], name: str) -> list[Any]:
    i = trace["columns"].index(name)
    return [r[i] for r in trace["rows"]]


def start_custom(page: Page, base: str, me: str, opponent: str, trials: int, limit_s: int) -> str:
    """Fill the lobby's custom match form; returns the new match id from the play URL."""
    page.goto(base + "/")
    page.wait_for_selector("#custom select[name=opponent] option[value=hag]", state="attached")
    page.select_option("#custom select[name=me]", me)
    page.select_option("#custom select[name=opponent]", opponent)
    page.fill("#custom input[name=trials]", str(trials))
    page.fill("#custom input[name=time_limit_s]", str(limit_s))
    page.click("#custom button[type=submit]")
    page.wait_for_url("**/play.html?match=*")
    page.wait_for_function("() => window.arena && window.arena.game.conn.state === 'connected'")
    return page.url.split("match=")[1].split("&")[0]


def wait_in_trial(page: Page) -> None:
    page.wait_for_function("() => window.arena.game.inputsSent > 3", timeout=15000)


def hold_until(page: Page, key: str, condition: str, timeout_ms: float = 10000) -> None:
    """Hold ``key`` until ``condition`` (JS, on ``s``: the newest state the page drew) holds."""
    page.keyboard.down(key)
    page.wait_for_function(
        f"() => {{ const f = window.arena.game.buffer.latest(); const s = f && f.state;"
        f" return Boolean(s) && ({condition}); }}",
        timeout=timeout_ms,
    )


def test_lobby_lists_matches_and_quick_match_makes_one(live: LiveServer, page: Page) -> None:
    watched = live.create(trials=1, time_limit_s=30, striker={"kind": "agent", "agent": "feint"})
    page.goto(live.http + "/")
    expect(page.locator(f"#matches tr[data-match={watched['id']}]")).to_contain_text(
        "feint (agent)"
    )
    page.wait_for_selector("#health:has-text('server ok')")
    page.click("[data-quick=striker-hag]")
    page.wait_for_url("**/play.html?match=*&role=striker")
    mid = page.url.split("match=")[1].split("&")[0]
    info = live.get(f"/api/matches/{mid}")
    assert info["seats"]["striker"]["kind"] == "human"
    assert info["seats"]["keeper"] == {**info["seats"]["keeper"], "kind": "agent", "agent": "hag"}
    page.wait_for_function("() => window.arena.game.conn.state === 'connected'")
    page.click("details.keys-box summary")  # the keys are documented on the page, in a box
    assert "walk forward" in page.inner_text("[data-hud=keys]")
    live.end(mid)
    live.end(watched["id"])


def test_keyboard_striker_moves_and_trial_ends(live: LiveServer, page: Page) -> None:
    mid = start_custom(page, live.http, "striker", "hag", trials=1, limit_s=6)
    wait_in_trial(page)
    x0, th0 = page.evaluate(
        "() => { const s = window.arena.game.buffer.latest().state;"
        " return [s.striker.x, s.striker.theta]; }"
    )
    hold_until(page, "KeyW", f"s.striker.x > {x0 + 0.15}")
    hold_until(page, "KeyQ", f"s.striker.theta > {th0 + 0.15}")
    page.keyboard.up("KeyQ")
    page.keyboard.up("KeyW")
    (trial,) = live.wait_trials(mid, 1)
    assert trial["outcome"] == "timeout"  # nobody kicked within the 4 s limit
    trace = live.trace(mid, 0)
    xs, thetas = column(trace, "striker_x"), column(trace, "striker_theta")
    assert max(xs) - xs[0] > 0.1, "the striker did not walk forward"
    assert max(thetas) - thetas[0] > 0.1, "the striker did not turn left"
    assert 1.0 in column(trace, "striker_action_dx")
    page.wait_for_selector("[data-hud=end]:has-text('All trials played.')")
    assert "trial 1: Time up" in page.inner_text("[data-hud=results]")


GAMEPAD_STUB = """
window.__pad = {axes: [0, 0, 0, 0],
  buttons: Array.from({length: 17}, () => ({pressed: false, value: 0}))};
navigator.getGamepads = () => [{id: "stub pad", index: 0, connected: true, mapping: "standard",
  timestamp: performance.now(), axes: window.__pad.axes.slice(),
  buttons: window.__pad.buttons.map((b) => ({...b}))}];
"""


def test_gamepad_striker_walks_and_dead_zone_drops_noise(live: LiveServer, page: Page) -> None:
    page.add_init_script(GAMEPAD_STUB)
    mid = start_custom(page, live.http, "striker", "hag", trials=1, limit_s=3)
    wait_in_trial(page)
    x0 = page.evaluate("() => window.arena.game.buffer.latest().state.striker.x")
    # Left stick fully up (forward) and right stick drifting by 0.1: noise under the 0.2 dead zone.
    page.evaluate("() => { window.__pad.axes = [0.05, -1, 0.1, 0]; }")
    expect(page.locator("[data-hud=source]")).to_have_text("gamepad")
    # Held until the page draws the striker 0.15 m on: every input meanwhile carried the noise.
    page.wait_for_function(
        f"() => window.arena.game.buffer.latest().state.striker.x > {x0 + 0.15}", timeout=10000
    )
    page.evaluate("() => { window.__pad.axes = [0, 0, 0, 0]; }")
    live.wait_trials(mid, 1)
    trace = live.trace(mid, 0)
    dx, dtheta = column(trace, "striker_action_dx"), column(trace, "striker_action_dtheta")
    assert 1.0 in dx
    assert set(dtheta) == {0.0}, "stick noise under the dead zone reached the server"
    assert set(column(trace, "striker_action_dy")) == {0.0}
    xs = column(trace, "striker_x")
    assert max(xs) - xs[0] > 0.1


def test_gamepad_keeper_dives_to_the_stick_side(live: LiveServer, page: Page) -> None:
    page.add_init_script(GAMEPAD_STUB)
    mid = start_custom(page, live.http, "keeper", "corner", trials=1, limit_s=4)
    wait_in_trial(page)
    # Left stick to the left (the keeper's own left, +y of its frame) and face button A.
    page.evaluate(
        "() => { window.__pad.axes = [-0.9, 0, 0, 0];"
        " window.__pad.buttons[0] = {pressed: true, value: 1}; }"
    )
    # A held until the page draws the keeper diving (the server took the dive), then let go.
    page.wait_for_function(
        "() => { const f = window.arena.game.buffer.latest();"
        " return Boolean(f) && f.state.keeper_dive !== 0; }",
        timeout=10000,
    )
    page.evaluate("() => { window.__pad.buttons[0] = {pressed: false, value: 0}; }")
    live.wait_trials(mid, 1)
    dives = [e for e in live.trace(mid, 0)["events"] if e["kind"] == "dive"]
    assert [d["detail"]["side"] for d in dives] == [1]


def test_reconnection_resumes_the_seat(live: LiveServer, page: Page) -> None:
    proxy = CuttingProxy(live.port)
    try:
        mid = start_custom(page, proxy.http, "striker", "hag", trials=1, limit_s=6)
        wait_in_trial(page)
        seq_before = page.evaluate("() => window.arena.game.conn.seq")
        proxy.cut()
        page.wait_for_function(
            "() => window.arena.game.conn.state === 'reconnecting'", timeout=5000
        )
        assert "reconnecting" in page.inner_text("[data-hud=conn]")
        page.wait_for_function("() => window.arena.game.conn.state === 'connected'", timeout=10000)
        expect(page.locator("[data-hud=banner]")).to_contain_text("seat resumed")
        # After the resume the same seat still drives the robot: W held until it has walked.
        x1 = page.evaluate("() => window.arena.game.buffer.latest().state.striker.x")
        hold_until(page, "KeyW", f"s.striker.x > {x1 + 0.15}")
        page.keyboard.up("KeyW")
        seq_after = page.evaluate("() => window.arena.game.conn.seq")
        errors = page.evaluate("() => window.arena.game.conn.errors.map((e) => e.code)")
        assert seq_after > seq_before + 10
        assert "bad_seq" not in errors and "bad_token" not in errors
        live.wait_trials(mid, 1)
        xs = column(live.trace(mid, 0), "striker_x")
        assert max(xs) - xs[0] > 0.1, "inputs after the reconnection did not move the striker"
        assert proxy.cuts == 1
    finally:
        proxy.close()


def test_page_helpers_dead_zone_and_interpolation(live: LiveServer, page: Page) -> None:
    page.goto(live.http + "/")
    got = page.evaluate(
        """async () => {
          const { deadZone } = await import('/js/input.js');
          const { FrameBuffer, INTERP_DELAY_S, blockingPoint } = await import('/js/field.js');
          const b = new FrameBuffer();
          const s = (x, th) => ({ striker: { x, y: 0, theta: th },
                                  keeper: { x: 4.36, y: 0, theta: 3.1 },
                                  ball: { x, y: 0 }, keeper_dive: 0, d_star: 0 });
          b.push(0, 0.00, s(0, 3.0), 100.00);
          b.push(0, 0.02, s(1, -3.0), 100.02);
          const mid = b.sample(100.01 + INTERP_DELAY_S);
          const late = b.sample(200);
          return { dz: [deadZone(0.1, 0.2), deadZone(0.6, 0.2), deadZone(-1, 0.2),
                        deadZone(NaN, 0.2)],
                   x: mid.striker.x, th: mid.striker.theta, late: late.striker.x,
                   bp: blockingPoint({ x: 3.2, y: 0, theta: Math.atan(0.5) }, 4.2),
                   away: blockingPoint({ x: 3.2, y: 0, theta: 2.0 }, 4.2) };
        }"""
    )
    # |0.1| < 0.2 is noise; 0.6 -> (0.6 - 0.2) / 0.8 = 0.5; -1 stays -1; NaN is neutral.
    assert got["dz"] == pytest.approx([0, 0.5, -1, 0])
    # Halfway between x = 0 and x = 1; headings 3.0 and -3.0 are 0.283 rad apart across pi,
    # so halfway is pi (or -pi), not 0.
    assert got["x"] == pytest.approx(0.5)
    assert abs(abs(got["th"]) - 3.14159265) < 1e-6
    assert got["late"] == 1  # past the newest frame the picture holds it: no extrapolation
    # Heading with slope 0.5 from (3.2, 0) meets x = 4.2 at y = 0.5; facing away: none.
    assert got["bp"] == pytest.approx({"x": 4.2, "y": 0.5})
    assert got["away"] is None


class _Fixed:
    """A ``random.Random`` stand-in that draws the given values in turn."""

    def __init__(self, values: list[float]) -> None:
        self.values = iter(values)

    def random(self) -> float:
        return next(self.values)


def test_page_reconnects_with_the_python_clients_jittered_backoff(
    live: LiveServer, page: Page
) -> None:
    page.goto(live.http + "/")
    draws = [0.0, 1.0, 0.5, 0.0, 0.0, 0.0]
    got = page.evaluate(
        """async (draws) => {
          const { reconnectDelayS } = await import('/js/connection.js');
          return draws.map((r, n) => reconnectDelayS(n, () => r));
        }""",
        draws,
    )
    # 0.2 s, 0.4 (drawn at the bottom of [0.2, 0.4]), 0.8 at the middle of [0.4, 0.8]
    # (0.6), 1.6, then the 2 s cap
    assert got == pytest.approx([0.2, 0.2, 0.6, 1.6, 2.0, 2.0])
    delays = Backoff().delays(_Fixed(draws))  # type: ignore[arg-type]
    assert [next(delays) for _ in draws] == pytest.approx(got)
