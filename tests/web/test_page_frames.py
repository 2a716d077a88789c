"""The play page asks for the state frames only: its join says ``observations: false``.

A real server, headless Chromium: the page's websocket, as Playwright sees it, sends that
join, receives state frames and no observation frame, and the page still answers each
frame with an input (the striker it plays walks, in the server's stored trace).
"""

from __future__ import annotations

import json
from typing import Any

import pytest
from playwright.sync_api import Page

from tests.web.live import LiveServer

pytestmark = pytest.mark.browser


def test_play_page_joins_without_observation_frames(live: LiveServer, page: Page) -> None:
    """Also: a held key is not sent every tick (the server holds an input 0.25 s)."""
    m = live.create(trials=1, time_limit_s=4, striker={"kind": "human"})
    token = m["seats"]["striker"]["token"]
    sent: list[dict[str, Any]] = []
    kinds: dict[str, int] = {}

    def on_ws(ws: Any) -> None:
        def got(payload: str | bytes) -> None:
            if isinstance(payload, str):
                kind = json.loads(payload).get("type", "?")
                kinds[kind] = kinds.get(kind, 0) + 1

        def out(payload: str | bytes) -> None:
            if isinstance(payload, str):
                sent.append(json.loads(payload))

        ws.on("framereceived", got)
        ws.on("framesent", out)

    page.on("websocket", on_ws)
    page.goto(f"{live.http}/play.html?match={m['id']}&role=striker#token={token}")
    page.wait_for_function("() => window.arena && window.arena.game.conn.state === 'connected'")
    page.keyboard.down("KeyW")  # forward, held for the whole trial
    live.wait_trials(m["id"], 1)
    page.keyboard.up("KeyW")
    joins = [s for s in sent if s.get("type") == "join"]
    assert joins and joins[0]["observations"] is False and joins[0]["with_state"] is True
    assert kinds.get("state", 0) > 50, kinds
    assert "observation" not in kinds, kinds
    inputs = [s for s in sent if s.get("type") == "input"]
    assert inputs and all(s["action"]["dx"] == 1.0 for s in inputs[1:]), inputs[:3]
    # the same action again goes out every few ticks, not with every state frame
    assert len(inputs) < kinds["state"] / 2, (len(inputs), kinds)
    trace = live.trace(m["id"], 0)
    i = trace["columns"].index("striker_action_dx")
    assert 1.0 in [r[i] for r in trace["rows"]]
    xs = [r[trace["columns"].index("striker_x")] for r in trace["rows"]]
    ys = [r[trace["columns"].index("striker_y")] for r in trace["rows"]]
    walked = ((xs[-1] - xs[0]) ** 2 + (ys[-1] - ys[0]) ** 2) ** 0.5
    assert walked > 0.3, walked  # about 3 s forward at a walk; it would stand still without
