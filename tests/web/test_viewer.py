"""The viser viewer: the scene from frames, a session per browser, live following, replays."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest
import viser
from playwright.sync_api import Browser, Page
from viser import _messages

from arena_core.geometry import DEFAULT_GEOMETRY
from arena_core.metrics import blocking_point
from arena_core.types import Pose, Vec2
from tests.waiting import wait_for
from tests.web.live import LiveServer, screenshot
from web.camera import TOP_HEIGHT, place_camera
from web.frames import ViewFrame
from web.overlays import read_bis_annotation
from web.plots import MAX_POINTS, thinned
from web.scene import FieldScene
from web.session import ViewerSession
from web.viewer import Viewer


def latest_position(server: viser.ViserServer, name: str) -> tuple[float, ...] | None:
    """The newest position of node ``name`` queued for the browsers (viser keeps the latest)."""
    buf = server._websock_server.get_message_buffer()  # what a newly connecting page receives
    found = None
    for m in list(buf.message_from_id.values()):
        if isinstance(m, _messages.SetPositionMessage) and m.name == name:
            found = tuple(float(v) for v in m.position)
    return found


@pytest.fixture
def viser_server() -> Iterator[viser.ViserServer]:
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


def frame(tick: int, sx: float, ky: float, bx: float) -> ViewFrame:
    return ViewFrame(tick, tick * 0.02, Pose(sx, 0.0, 0.0), Pose(4.36, ky, math.pi), Vec2(bx, 0.0))


def test_scene_places_robots_ball_and_the_blocking_point(viser_server: viser.ViserServer) -> None:
    scene = FieldScene(viser_server, DEFAULT_GEOMETRY)
    striker = Pose(3.0, 0.1, math.atan(0.2))
    f = ViewFrame(
        10, 0.2, striker, Pose(4.36, -0.3, math.pi), Vec2(3.2, 0.05), keeper_dive=1, d_star=0.6
    )
    scene.show(f)
    assert np.allclose(scene.robots["striker"]["root"].position, (3.0, 0.1, 0.0))
    w, _, _, z = scene.robots["striker"]["root"].wxyz
    assert 2 * math.atan2(z, w) == pytest.approx(striker.theta)
    assert np.allclose(scene.ball.position, (3.2, 0.05, DEFAULT_GEOMETRY.ball_radius))
    assert scene.robots["keeper"]["leg"].visible
    # Heading slope 0.2 from (3.0, 0.1) meets x = 4.36 at y = 0.1 + 0.2 * 1.36 = 0.372.
    bp = blocking_point(striker, DEFAULT_GEOMETRY.keeper_line_x)
    assert bp is not None and bp[1] == pytest.approx(0.372)
    assert np.allclose(scene.block_point.position[:2], bp)
    assert scene.d_label.text == "d* = 0.60 m"
    assert latest_position(viser_server, "/robots/striker") == pytest.approx((3.0, 0.1, 0.0))
    # The toggle hides figure 8(a)'s construction and brings it back.
    scene.set_blocking_visible(False)
    assert not scene.block_point.visible and not scene.d_label.visible
    scene.set_blocking_visible(True)
    assert scene.block_point.visible
    # Facing away from the goal: no blocking point, no d* drawn.
    scene.show(ViewFrame(11, 0.22, Pose(3.0, 0.0, math.pi), f.keeper, f.ball))
    assert not scene.block_point.visible and not scene.d_label.visible


def test_scene_draws_and_clears_bis_overlays(viser_server: viser.ViserServer) -> None:
    scene = FieldScene(viser_server, DEFAULT_GEOMETRY)
    cov = np.diag([0.04, 0.01, 0.1, 0.0025, 0.09, 0.2]).tolist()
    overlay = read_bis_annotation(
        {
            "current_region": {"mean": [3.0, 0.0, 0.0, 4.36, 0.0, 0.0], "cov": cov},
            "target_regions": [{"mean": [3.1, 0.1, 0.3, 4.36, -0.3, 0.0], "cov": cov}],
            "plan": [{"name": "left", "target": [3.0, 0.0, 0.4, 4.36, 0.2, 0.0]}],
        }
    )
    scene.show_overlay(overlay)
    # Two ellipses of 48 segments each (striker and keeper marginals).
    assert scene.current_lines.count == 96 and scene.current_lines.handle.visible
    assert scene.target_lines.count == 96
    assert scene.plan_lines.count > 0
    assert not scene.next_lines.handle.visible  # the annotation had no expected next region
    assert "plan: left" in scene.bis_label.text
    # Each overlay has its own toggle; hiding one keeps the others and comes back the same.
    scene.set_overlay_parts({"current", "plan"})
    assert scene.current_lines.count == 96 and not scene.target_lines.handle.visible
    assert scene.plan_lines.count > 0
    scene.set_overlay_parts({"current", "targets", "next", "plan"})
    assert scene.target_lines.count == 96
    scene.show_overlay(None)
    assert not scene.current_lines.handle.visible and not scene.bis_label.visible


def test_trails_follow_the_frames_so_far(viser_server: viser.ViserServer) -> None:
    scene = FieldScene(viser_server, DEFAULT_GEOMETRY)
    frames = [frame(k, 3.0 + 0.01 * k, -0.02 * k, 3.2 + 0.05 * k) for k in range(11)]
    scene.show_trails(frames)
    # 11 points make 10 segments per trail, from the first position to the last.
    seg = scene.trails["striker"].handle.points
    assert scene.trails["striker"].count == 10
    assert seg[0][0][:2] == pytest.approx((3.0, 0.0)) and seg[-1][1][:2] == pytest.approx((3.1, 0))
    assert scene.trails["keeper"].handle.points[-1][1][:2] == pytest.approx((4.36, -0.2))
    assert scene.trails["ball"].handle.points[-1][1][:2] == pytest.approx((3.7, 0.0))
    scene.show_trails(None)
    assert not any(t.handle.visible for t in scene.trails.values())


def test_top_camera_looks_down_on_the_penalty_area(viser_server: viser.ViserServer) -> None:
    cam = viser_server.initial_camera
    place_camera(cam, DEFAULT_GEOMETRY, "top")
    pos, look = np.asarray(cam.position), np.asarray(cam.look_at)
    assert pos[2] == TOP_HEIGHT and look[2] == 0.0
    # Within about a degree of straight down, the goal (+x) at the top of the screen.
    tilt = math.degrees(math.atan2(float(np.hypot(*(look - pos)[:2])), pos[2]))
    assert 0 < tilt < 1.2 and look[0] > pos[0]
    assert look[0] == pytest.approx(DEFAULT_GEOMETRY.goal_line_x - 1.2)


def test_plot_thinning_keeps_the_cursor_and_the_last_sample() -> None:
    idx = thinned(3001, 1234)
    assert 1234 in idx and idx[0] == 0 and idx[-1] == 3000
    assert len(idx) <= MAX_POINTS + 2 and idx == sorted(set(idx))
    assert thinned(5, 2) == [0, 1, 2, 3, 4]
    assert thinned(0, None) == []


# --- in a browser -------------------------------------------------------------------------


def wait_text(page: Page, text: str, timeout_ms: float = 20000) -> None:
    """Wait until the page shows ``text`` (the status panel is markdown, re-rendered often)."""
    page.wait_for_function(
        "(t) => document.body.innerText.includes(t)", arg=text, timeout=timeout_ms
    )


def open_viewer(browser: Browser, viewer: Viewer, size: tuple[int, int] = (1280, 800)) -> Page:
    page = browser.new_context(viewport={"width": size[0], "height": size[1]}).new_page()
    page.goto(f"http://127.0.0.1:{viewer.port}/")
    wait_text(page, "d* against time", 60000)
    # The "software WebGL" notice of a GPU-less machine covers part of the scene.
    page.evaluate(
        "() => document.querySelectorAll('.mantine-Notification-closeButton')"
        ".forEach((b) => b.click())"
    )
    return page


def session_of(viewer: Viewer, known: set[int]) -> ViewerSession:
    """The session of the browser that connected after those in ``known``."""
    wait_for(lambda: set(viewer.sessions) - known, what="the browser's session")
    (cid,) = set(viewer.sessions) - known
    return viewer.sessions[cid]


def frames_drawn(page: Page, n: int = 20) -> None:
    """Wait until the page has drawn ``n`` more animation frames (the WebGL scene is up)."""
    page.evaluate(
        "(n) => new Promise((r) => { let k = 0;"
        " const f = () => (++k >= n ? r() : requestAnimationFrame(f));"
        " requestAnimationFrame(f); })",
        n,
    )


def unfocus(page: Page) -> None:
    """Keys go to the page's shortcuts, not to a GUI field that last had the focus."""
    page.evaluate("() => document.activeElement && document.activeElement.blur()")


def agents_match(live: LiveServer, trials: int, limit_s: float, clock: str = "realtime") -> str:
    m = live.create(
        trials=trials,
        time_limit_s=limit_s,
        clock=clock,
        striker={"kind": "agent", "agent": "feint"},
        keeper={"kind": "agent", "agent": "hag"},
    )
    return str(m["id"])


@pytest.mark.browser
def test_viewer_follows_a_live_match_and_then_the_next_one(
    live: LiveServer, browser: Browser
) -> None:
    # Long enough to still run once the viewer's page is up on a loaded machine.
    first = agents_match(live, trials=3, limit_s=8)
    viewer = Viewer(live.http, port=0).start()
    try:
        page = open_viewer(browser, viewer)
        s = session_of(viewer, set())
        wait_for(lambda: s.status.match_id == first and s.states_received > 25, what="frames")
        assert s.playback.mode == "live" and not s.playback.pinned
        # The scene follows the match: the keeper node sits where the last frame put it.
        k = s.scene.robots["keeper"]["root"].position
        assert k[0] == pytest.approx(DEFAULT_GEOMETRY.keeper_line_x, abs=0.3)
        assert (
            len(s.playback.timeline.frames) > 10
            and s.playback.index == len(s.playback.timeline.frames) - 1
        )
        frames_drawn(page)
        screenshot(page, "viewer-live.png")
        # A second browser pins the first match: it stays on it after the end.
        pinned_page = open_viewer(browser, viewer)
        pinned = session_of(viewer, {cid for cid, x in viewer.sessions.items() if x is s})
        pinned.follow(first, pinned=True)
        # Five trials: it must still be running when the first match ends (ended at the end)
        second = agents_match(live, trials=5, limit_s=20)
        live.wait_trials(first, 3, timeout_s=90)
        wait_for(lambda: s.status.match_id == second, what="following the second match")
        wait_for(lambda: len(s.playback.timeline.frames) > 5, what="frames of the second match")
        assert (
            s.playback.mode == "live"
            and s.status.connection == "connected"
            and not s.playback.pinned
        )
        wait_text(page, f"{second}")  # the status says so
        wait_for(lambda: pinned.live_over, what="the pinned match's end")
        assert pinned.status.match_id == first and pinned.status.end_reason == "set complete"
        wait_text(pinned_page, "ended: all trials played")
        live.end(second)
        pinned_page.context.close()
        page.context.close()
    finally:
        viewer.close()


@pytest.mark.browser
def test_browsers_on_one_match_are_one_spectator_of_the_server(
    live: LiveServer, browser: Browser
) -> None:
    mid = agents_match(live, trials=100, limit_s=20)  # still running when the pages are up
    viewer = Viewer(live.http, port=0).start()
    try:
        pages: list[Page] = []
        sessions: list[ViewerSession] = []
        for _ in range(3):
            pages.append(open_viewer(browser, viewer))
            sessions.append(session_of(viewer, _ids(viewer, sessions)))
        for s in sessions:
            seen = s.states_received
            wait_for(lambda: s.states_received > seen + 5, what="each browser's frames")  # noqa: B023
            assert s.status.match_id == mid and s.playback.mode == "live"
        assert live.get(f"/api/matches/{mid}")["spectators"] == 1
        assert viewer.feed_count() == 1
        for p in pages:
            p.context.close()
        wait_for(lambda: live.get(f"/api/matches/{mid}")["spectators"] == 0, what="closed")
    finally:
        viewer.close()
        live.end(mid)


def _ids(viewer: Viewer, sessions: list[ViewerSession]) -> set[int]:
    return {cid for cid, x in viewer.sessions.items() if x in sessions}


@pytest.mark.browser
def test_two_browsers_step_seek_and_play_at_their_own_speeds(
    live: LiveServer, browser: Browser
) -> None:
    mid = agents_match(live, trials=1, limit_s=5, clock="lockstep")
    live.wait_trials(mid, 1)
    trace = live.trace(mid, 0)
    viewer = Viewer(live.http, port=0, match_id=mid).start()
    try:
        page_a = open_viewer(browser, viewer)
        a = session_of(viewer, set())
        page_b = open_viewer(browser, viewer)
        b = session_of(viewer, {id_ for id_, x in viewer.sessions.items() if x is a})
        for s in (a, b):
            s.load_replay(mid, 0)
            assert s.playback.mode == "replay" and s.playback.index == 0 and not s.playback.playing
        # Keyboard: "5" is speed 4 in this browser only.
        unfocus(page_a)
        page_a.keyboard.press("5")
        wait_for(lambda: a.playback.speed == 4.0, what="speed 4 in browser A")
        wait_text(page_a, "speed 4x")
        assert b.playback.speed == 1.0
        wait_text(page_b, "speed 1x")
        # One tick forward in B: the shown time moves by one control tick; A stays at 0.
        dt = trace["rows"][1][1] - trace["rows"][0][1]
        unfocus(page_b)
        page_b.keyboard.press("ArrowRight")
        wait_for(lambda: b.playback.index == 1, what="one tick forward")
        assert b.playback.timeline.frames[b.playback.index].t - b.playback.timeline.frames[
            0
        ].t == pytest.approx(dt)
        assert dt == pytest.approx(0.02)
        wait_text(page_b, f"t = {dt:.2f} /")
        page_b.keyboard.press("ArrowLeft")
        wait_for(lambda: b.playback.index == 0, what="one tick back")
        assert a.playback.index == 0
        # Typing a time seeks, and the status matches the scene.
        page_a.get_by_label("Go to (s)").fill("1.5")
        page_a.get_by_label("Go to (s)").press("Enter")
        wait_for(lambda: a.playback.index == 75, what="the typed time")
        wait_text(page_a, "t = 1.50 /")
        col = trace["columns"]
        row = trace["rows"][75]
        assert np.allclose(
            a.scene.robots["striker"]["root"].position[:2],
            (row[col.index("striker_x")], row[col.index("striker_y")]),
        )
        assert b.playback.index == 0
        assert a.plots.cursor_t == pytest.approx(1.5)
        # Space plays A at speed 4; pausing stops it while the playback thread runs on.
        unfocus(page_a)
        page_a.keyboard.press("Space")
        wait_for(lambda: a.playback.replay_t > 2.5, what="A playing at speed 4")
        assert b.playback.index == 0 and not b.playback.playing
        page_a.keyboard.press("Space")
        wait_for(lambda: not a.playback.playing)
        shown, ticks = a.playback.index, viewer.playback_ticks
        wait_for(lambda: viewer.playback_ticks > ticks + 10, what="playback rounds")
        assert a.playback.index == shown
        page_a.context.close()
        page_b.context.close()
    finally:
        viewer.close()


@pytest.mark.browser
def test_viewer_replays_bis_with_its_overlays_and_plots(live: LiveServer, browser: Browser) -> None:
    m = live.create(
        trials=1,
        time_limit_s=10,
        clock="lockstep",
        striker={"kind": "agent", "agent": "bis"},
        keeper={"kind": "agent", "agent": "hag"},
    )
    (trial,) = live.wait_trials(m["id"], 1, timeout_s=60)
    assert live.get(f"/api/matches/{m['id']}")["end_reason"] == "set complete"
    viewer = Viewer(live.http, port=0, match_id=m["id"]).start()
    try:
        page = open_viewer(browser, viewer)
        s = session_of(viewer, set())
        s.load_replay(m["id"], 0)
        s.seek(0.6 * s.playback.timeline.duration_s)
        t = s.playback.timeline.frames[s.playback.index].t
        # The striker's annotations at that tick: its region drawn, its label short enough.
        assert s.scene.current_lines.count > 0 and s.scene.bis_label.visible
        assert len(s.scene.bis_label.text) <= 48
        assert s.plots.cursor_t == pytest.approx(t)
        # The replay has the striker's estimate of the keeper for the third plot.
        assert sum(e is not None for e in s.playback.timeline.estimates) > 0.9 * len(
            s.playback.timeline.frames
        )
        wait_text(page, f"t = {t:.2f} /")
        wait_text(page, f"last: trial 1: {trial['outcome']}"[:24])
        frames_drawn(page)
        screenshot(page, "viewer.png")
        page.context.close()
    finally:
        viewer.close()


@pytest.mark.parametrize(
    ("argv", "why"),
    [
        (["view", "--url", "ftp://x"], "--url must be http://host:port"),
        (["view", "--port", "70000"], "port must be in 0..65535"),
        (["view", "--port", "abc"], "not a port number"),
    ],
)
def test_view_command_rejects_bad_arguments(
    argv: list[str], why: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from arena_cli.main import main

    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    assert why in capsys.readouterr().err
