"""SIGKILL the server mid lockstep match: every acknowledged trial is in an intact database."""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import sqlite3
from pathlib import Path

import httpx

from agents.client import RemoteSeat
from agents.registry import make_agent
from arena_core.types import Role
from tests.loopback import start_serve_process


def test_sigkill_keeps_every_acknowledged_trial(tmp_path: Path) -> None:
    db = tmp_path / "crash.sqlite3"
    proc, base = start_serve_process(db, tmp_path / "serve.log")
    try:
        m = httpx.post(
            f"{base}/api/matches",
            json={
                "trials": 200,
                "clock": "lockstep",
                "time_limit_s": 8.0,
                "striker": {"kind": "remote_agent", "agent": "corner"},
                "keeper": {"kind": "agent", "agent": "hag"},
            },
        ).json()
        seat = RemoteSeat(
            make_agent("corner"),
            f"ws{base.removeprefix('http')}/ws/matches/{m['id']}",
            Role.STRIKER,
            m["seats"]["striker"]["token"],
        )

        async def play_until_kill() -> None:
            task = asyncio.create_task(seat.run(retries=0))
            while len(seat.result.recorded) < 4:
                await asyncio.sleep(0.005)
                assert not task.done(), "the client stopped before the kill"
            os.kill(proc.pid, signal.SIGKILL)  # mid trial: the client is answering ticks
            proc.wait(10)
            with contextlib.suppress(Exception):  # it cannot reconnect to a dead server
                await asyncio.wait_for(task, 10)

        asyncio.run(play_until_kill())
        acked = list(seat.result.recorded)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(10)
    assert len(acked) >= 4
    conn = sqlite3.connect(db)
    try:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        stored = {
            i for (i,) in conn.execute("SELECT idx FROM trials WHERE match_id = ?", (m["id"],))
        }
        outcomes = dict(
            conn.execute("SELECT idx, outcome FROM trials WHERE match_id = ?", (m["id"],))
        )
    finally:
        conn.close()
    assert set(acked) <= stored
    for r in seat.result.results:
        assert outcomes[r["index"]] == r["outcome"]
