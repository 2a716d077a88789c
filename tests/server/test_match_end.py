"""How a match ends: a crash names its error, the exhibition comes back, a stop says 1001."""

from __future__ import annotations

import asyncio
import json
import sqlite3
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import httpx
import pytest
from websockets.asyncio.client import connect

from agents import registry
from agents.base import Agent
from arena_core.types import Action, Observation, Role
from tests.server.conftest import TEST_SETTINGS, LiveServer, start_server
from tests.waiting import wait_for


class CrashingStriker(Agent):
    """Plays 20 ticks, then raises: a stand-in for any agent bug."""

    name = "crash-test"
    roles = (Role.STRIKER,)

    def __init__(self) -> None:
        super().__init__()
        self.ticks = 0

    def act(self, obs: Observation) -> Action:
        self.ticks += 1
        if self.ticks > 20:
            raise RuntimeError("boom at tick 21")
        return Action(0.5, 0.0, 0.0)


@pytest.fixture
def crashing_agent() -> Iterator[str]:
    registry.register("crash-test", lambda variant: CrashingStriker())
    yield "crash-test"
    registry.unregister("crash-test")


def test_a_crashed_match_names_its_error_and_the_exhibition_comes_back(
    tmp_path: Path, crashing_agent: str
) -> None:
    settings = replace(
        TEST_SETTINGS, exhibition=True, exhibition_striker=crashing_agent, exhibition_trials=2
    )
    live = start_server(tmp_path / "arena.sqlite3", settings)
    try:
        first = wait_for(lambda: live.hub.exhibition_id)
        info = wait_for(lambda: _ended(live, first))
        assert info["end_reason"] == "error: RuntimeError: boom at tick 21"
        # the exhibition starts again after its back-off (1 s for the first failure)
        second = wait_for(
            lambda: None if live.hub.exhibition_id == first else live.hub.exhibition_id
        )
        assert second != first
        info2 = wait_for(lambda: _ended(live, second))
        assert info2["end_reason"].startswith("error: RuntimeError")
        assert live.hub.exhibition_failures >= 2  # the next wait is 2 s, then 4, ...
        # the records keep the reason too
        with sqlite3.connect(live.db) as db:
            (reason,) = db.execute(
                "SELECT end_reason FROM matches WHERE id = ?", (first,)
            ).fetchone()
        assert reason == "error: RuntimeError: boom at tick 21"
    finally:
        live.stop()


def _ended(live: LiveServer, match_id: str) -> dict[str, Any] | None:
    info: dict[str, Any] = httpx.get(f"{live.http}/api/matches/{match_id}", timeout=5).json()
    return info if info["status"] == "ended" else None


def test_a_server_that_stops_sends_match_end_then_closes_with_1001(tmp_path: Path) -> None:
    live = start_server(tmp_path / "arena.sqlite3")
    m = live.create(
        trials=3,
        clock="realtime",
        seed=0,
        striker={"kind": "agent", "agent": "feint"},
        keeper={"kind": "agent", "agent": "hag"},
    )

    async def watch() -> tuple[list[dict[str, Any]], int | None]:
        ends: list[dict[str, Any]] = []
        async with connect(live.ws(m["id"])) as ws:
            await ws.send(json.dumps({"type": "join", "role": "spectator"}))
            while True:
                msg = json.loads(await ws.recv())
                if msg["type"] == "state":
                    break  # the match is under way
            live.server.should_exit = True  # what SIGINT/SIGTERM do in uvicorn
            try:
                async for raw in ws:
                    msg = json.loads(raw)
                    if msg["type"] == "event" and msg["kind"] == "match_end":
                        ends.append(msg["detail"])
            except Exception:
                pass
            return ends, ws.close_code

    try:
        ends, code = asyncio.run(asyncio.wait_for(watch(), 30))
    finally:
        live.stop()
    assert [e["reason"] for e in ends] == ["server stopped"]
    assert code == 1001


def test_the_records_say_waiting_running_then_ended(tmp_path: Path) -> None:
    live = start_server(tmp_path / "arena.sqlite3")

    def status(match_id: str) -> str:
        with sqlite3.connect(live.db) as db:
            row = db.execute("SELECT status FROM matches WHERE id = ?", (match_id,)).fetchone()
        return str(row[0]) if row else ""

    try:
        m = live.create(
            trials=1,
            clock="lockstep",
            striker={"kind": "remote_agent", "agent": "feint"},
            keeper={"kind": "agent", "agent": "hag"},
        )
        wait_for(lambda: status(m["id"]) == "waiting")

        async def join_and_play() -> None:
            async with connect(live.ws(m["id"])) as ws:
                token = m["seats"]["striker"]["token"]
                await ws.send(json.dumps({"type": "join", "role": "striker", "token": token}))
                async for raw in ws:
                    msg = json.loads(raw)
                    if msg["type"] == "observation":
                        return  # the match runs: its seat is joined

        asyncio.run(asyncio.wait_for(join_and_play(), 20))
        wait_for(lambda: status(m["id"]) == "running")
        httpx.post(f"{live.http}/api/matches/{m['id']}/end", timeout=10)
        wait_for(lambda: status(m["id"]) == "ended")
    finally:
        live.stop()


def test_a_match_says_ended_only_once_its_last_trial_is_stored(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A client that reads ``/trials`` as soon as the match says ``ended`` finds every trial."""
    from server.records import Records

    reached, gate = threading.Event(), threading.Event()
    original = Records.add_trial

    def hold(c: sqlite3.Connection) -> None:  # in the writer thread, before the trial's row
        reached.set()
        gate.wait(30)

    def held_add_trial(self: Records, row: Any) -> Any:
        self.writer.submit(hold)
        return original(self, row)

    monkeypatch.setattr(Records, "add_trial", held_add_trial)
    server = start_server(tmp_path / "arena.sqlite3")
    try:
        m = server.create(
            trials=1,
            clock="lockstep",
            striker={"kind": "agent", "agent": "corner"},
            keeper={"kind": "agent", "agent": "hag"},
        )
        assert reached.wait(60), "the trial was never handed to the writer"
        # Played, not stored: for as long as the row waits, the match is not over.
        for _ in range(20):
            info = httpx.get(f"{server.http}/api/matches/{m['id']}", timeout=10).json()
            assert info["status"] != "ended", "ended before its trial was stored"
            time.sleep(0.05)
        gate.set()
        url = f"{server.http}/api/matches/{m['id']}"
        assert wait_for(lambda: httpx.get(url, timeout=10).json()["status"] == "ended")
        assert len(httpx.get(url + "/trials", timeout=10).json()) == 1
    finally:
        gate.set()
        server.stop()
