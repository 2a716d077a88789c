"""The viser viewer: the scene from frames, a live match followed as a spectator, replays."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import viser
from playwright.sync_api import sync_playwright
from viser import _messages

from server.core.geometry import DEFAULT_GEOMETRY
from server.core.metrics import blocking_point
from server.core.types import Pose, Vec2
from tests.web.live import CHROMIUM, CHROMIUM_ARGS, SCREENSHOTS, LiveServer
from web.frames import Frame
from web.overlays import read_bis_annotation
from web.scene import FieldScene
from web.viewer import Viewer


def wait_for(cond: object, timeout_s: float = 15.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():  # type: ignore[operator]
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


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


def test_scene_places_robots_ball_and_the_blocking_point(viser_server: viser.ViserServer) -> None:
    scene = FieldScene(viser_server, DEFAULT_GEOMETRY)
    striker = Pose(3.0, 0.1, math.atan(0.2))
    f = Frame(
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
    # Facing away from the goal: no blocking point, no d* drawn.
    scene.show(Frame(11, 0.22, Pose(3.0, 0.0, math.pi), f.keeper, f.ball))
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
    scene.show_overlay(None)
    assert not scene.current_lines.handle.visible and not scene.bis_label.visible


@pytest.mark.browser
def test_viewer_follows_a_live_match_and_replays_it(live: LiveServer, tmp_path: Path) -> None:
    m = live.create(
        trials=1,
        time_limit_s=8,
        clock="realtime",
        striker={"kind": "agent", "agent": "feint"},
        keeper={"kind": "agent", "agent": "hag"},
    )
    viewer = Viewer(live.http, port=0, match_id=m["id"]).start()
    try:
        wait_for(lambda: viewer.states_received > 25, what="state frames")
        assert viewer.status.connection == "connected"
        # The scene follows the match: the keeper node sits where the last frame put it.
        pos = latest_position(viewer.server, "/robots/keeper")
        assert pos is not None and pos[0] == pytest.approx(DEFAULT_GEOMETRY.keeper_line_x, abs=0.3)
        assert len(viewer.plot.ts) > 10  # the live d* curve grows
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = b.new_page(viewport={"width": 1200, "height": 760})
            page.goto(f"http://127.0.0.1:{viewer.port}/")
            page.wait_for_selector("text=d* against time", timeout=20000)
            close = page.locator(".mantine-Notification-closeButton")
            if close.count():  # the "software WebGL" notice of a GPU-less machine
                close.first.click()
            time.sleep(1.0)  # let the WebGL scene draw a few frames
            page.screenshot(path=str(SCREENSHOTS / "viewer.png"))
            b.close()
        live.wait_trials(m["id"], 1)
        wait_for(lambda: viewer.status.connection == "ended", what="the match end")
        viewer.load_replay(m["id"], 0)
        assert viewer.mode == "replay" and viewer.replay is not None
        viewer.seek(1.0)
        f = viewer.replay.frames[viewer.replay_index]
        assert f.t == pytest.approx(1.0, abs=0.021)
        trace = live.trace(m["id"], 0)
        row = trace["rows"][viewer.replay_index]
        col = trace["columns"]
        assert np.allclose(
            viewer.scene.robots["striker"]["root"].position[:2],
            (row[col.index("striker_x")], row[col.index("striker_y")]),
        )
        assert len(viewer.plot.ts) == len(viewer.replay.d_star_series(viewer.replay_index)[0])
        # Playing at speed 4 moves the replay on; pausing stops it.
        viewer._set_speed("4")
        viewer.set_paused(False)
        wait_for(lambda: viewer.replay_t > 1.5, what="replay playback")
        viewer.set_paused(True)
        t = viewer.replay_t
        time.sleep(0.2)
        assert viewer.replay_t == t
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
    from server.cli import main

    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    assert why in capsys.readouterr().err
