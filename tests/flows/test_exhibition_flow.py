"""`make run`'s flow: `arena serve` on its embedded defaults, watched by a spectator and the viewer.

The exhibition (BIS against HAG) must play whole trials while both watch it,
the viewer's page must answer, and Ctrl-C must end the match with
``match_end`` ("server stopped") and close 1001, with no traceback in either log.
"""

from __future__ import annotations

import asyncio
import json
import re
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from playwright.sync_api import Page
from websockets.asyncio.client import connect

from tests.flows.conftest import ServeFactory, run_async
from tests.flows.readme import readme_argv
from tests.loopback import REPO

pytestmark = [pytest.mark.slow, pytest.mark.browser]


def start_viewer(server_url: str, log: Path) -> tuple[subprocess.Popen[bytes], str]:
    # README example 11, with the server this test started and a free port
    argv = readme_argv(11, subs={"http://127.0.0.1:8000": server_url, "--port 8080": "--port 0"})
    with log.open("w") as out:
        proc = subprocess.Popen(argv, cwd=REPO, stdout=out, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 60
    while True:
        found = re.search(r"arena view: (http://127\.0\.0\.1:\d+)", log.read_text())
        if found:
            return proc, found.group(1)
        assert proc.poll() is None, f"arena view exited: {log.read_text()}"
        assert time.monotonic() < deadline, f"arena view did not start: {log.read_text()}"
        time.sleep(0.1)


async def watch(ws_url: str, match_id: str, trials: int) -> dict[str, Any]:
    """A spectator of the exhibition until ``trials`` trials are recorded."""
    seen: dict[str, Any] = {"recorded": [], "outcomes": [], "states": 0}
    async with connect(f"{ws_url}/ws/matches/{match_id}") as ws:
        await ws.send(json.dumps({"type": "join", "role": "spectator", "client": "flow-test"}))
        async for raw in ws:
            msg = json.loads(raw)
            if msg["type"] == "state":
                seen["states"] += 1
            elif msg["type"] == "event" and msg["kind"] == "outcome":
                seen["outcomes"].append(msg["detail"]["outcome"])
            elif msg["type"] == "event" and msg["kind"] == "trial_recorded":
                seen["recorded"].append(msg["trial"])
                if len(seen["recorded"]) >= trials:
                    return seen
            elif msg["type"] == "event" and msg["kind"] == "match_end":
                raise AssertionError(f"the exhibition ended: {msg['detail']}")
    raise AssertionError(f"the connection closed: {seen}")


async def stopped(ws_url: str, match_id: str, stop: Any) -> tuple[list[str], int | None]:
    """Join as a spectator, call ``stop()`` once frames flow, collect match_end reasons."""
    reasons: list[str] = []
    async with connect(f"{ws_url}/ws/matches/{match_id}") as ws:
        await ws.send(json.dumps({"type": "join", "role": "spectator"}))
        while json.loads(await ws.recv())["type"] != "state":
            pass
        stop()
        try:
            async for raw in ws:
                msg = json.loads(raw)
                if msg["type"] == "event" and msg["kind"] == "match_end":
                    reasons.append(msg["detail"]["reason"])
        except Exception:
            pass
        return reasons, ws.close_code


def test_the_exhibition_plays_whole_trials_watched_by_a_spectator_and_the_viewer(
    arena_serve: ServeFactory, tmp_path: Path, page: Page
) -> None:
    served = arena_serve(exhibition=True)  # README example 30's `arena serve`, its defaults
    assert readme_argv(30)[-1] == "serve"  # what example 30 starts (the test adds --port/--db)
    ex = served.wait_for(lambda: served.get("/api/exhibition").get("match_id"), what="exhibition")
    info = served.get(f"/api/matches/{ex}")
    assert info["seats"]["striker"]["agent"] == "bis" and info["seats"]["keeper"]["agent"] == "hag"
    viewer_log = tmp_path / "view.log"
    viewer, viewer_url = start_viewer(served.url, viewer_log)
    try:
        seen = run_async(asyncio.wait_for(watch(served.ws, ex, 2), 150))
        assert len(seen["recorded"]) == 2 and len(seen["outcomes"]) >= 2
        assert seen["states"] > 100  # 50 frames a second through whole trials
        assert set(seen["outcomes"]) <= {"goal", "saved", "missed", "timeout"}
        assert httpx.get(viewer_url, timeout=10).status_code == 200
        # the viewer's page open in a browser: the viewer follows the exhibition as a spectator
        page.goto(viewer_url)

        def watched_by_the_viewer() -> bool:
            now = served.get("/api/exhibition")["match_id"]
            return bool(served.get(f"/api/matches/{now}")["spectators"] >= 1)

        served.wait_for(watched_by_the_viewer, what="the viewer among the spectators")
        trials = served.get(f"/api/matches/{ex}/trials")
        assert [t["index"] for t in trials][:2] == [0, 1]
        # Ctrl-C: the spectator hears match_end ("server stopped"), then 1001
        ex_now = served.get("/api/exhibition")["match_id"]
        reasons, code = run_async(
            asyncio.wait_for(
                stopped(served.ws, ex_now, lambda: served.proc.send_signal(signal.SIGINT)), 30
            )
        )
        assert reasons == ["server stopped"]
        assert code == 1001
        assert served.proc.wait(20) == 0  # that one Ctrl-C stops it, with status 0
        served.stop()
    finally:
        viewer.send_signal(signal.SIGINT)
        try:
            viewer.wait(15)
        except subprocess.TimeoutExpired:
            viewer.kill()
    assert "Traceback" not in viewer_log.read_text(), viewer_log.read_text()
