"""The play page asks for the state frames only: its join says ``observations: false``.

A real server, headless Chromium: the page's websocket, as Playwright sees it, sends that
join, receives state frames and no observation frame, and the page still answers each
frame with an input (the striker it plays walks, in the server's stored trace).
"""

from __future__ import annotations

import json
from typing import Any

import httpx
import pytest
from playwright.sync_api import Page

from tests.web.live import LiveServer

pytestmark = pytest.mark.browser


def test_play_page_joins_without_observation_frames(live: LiveServer, page: Page) -> None:
    m = live.create(trials=1, time_limit_s=20, striker={"kind": "human"})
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
    page.wait_for_function("() => window.arena && window.arena.game.inputsSent > 3")
    page.keyboard.down("KeyW")  # forward
    page.wait_for_function("() => window.arena.game.inputsSent > 60", timeout=20000)
    page.keyboard.up("KeyW")
    httpx.post(f"{live.http}/api/matches/{m['id']}/end", timeout=10)
    joins = [s for s in sent if s.get("type") == "join"]
    assert joins and joins[0]["observations"] is False and joins[0]["with_state"] is True
    assert kinds.get("state", 0) > 50, kinds
    assert "observation" not in kinds, kinds
    inputs = [s for s in sent if s.get("type") == "input"]
    assert len(inputs) > 60 and any(s["action"]["dx"] > 0 for s in inputs), inputs[-3:]
