"""Agents-only lockstep matches played in the lockstep worker process (server/lockstep_worker.py).

A real server in a thread, its real worker process and SQLite: the trials and traces
are ``iter_set``'s, spectators see the match as on the loop, and end, pause, a worker
that dies and a server that stops all end the match cleanly.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import httpx
import pytest

from agents.registry import make_agent
from arena_core.protocol import MatchCreate
from arena_core.rollout import iter_set
from server.lockstep_worker import LOST, Outgoing, WorkerMatch, offloaded
from server.match_config import trial_config_for
from server.matches import Match
from tests.server.conftest import (
    TEST_SETTINGS,
    LiveServer,
    recv_json,
    recv_until,
    send,
    start_server,
    ws_connect,
)
from tournament.sets import config_for

QUICK = {"time_limit_s": 12.0}
LONG = {"clock": "lockstep", "trials": 1000, "seed": 1, **QUICK}


@pytest.fixture(scope="module")
def worker_live(tmp_path_factory: pytest.TempPathFactory) -> Any:
    s = start_server(tmp_path_factory.mktemp("worker") / "arena.sqlite3")
    yield s
    s.stop()


def _agents(striker: str, keeper: str) -> dict[str, Any]:
    return {
        "striker": {"kind": "agent", "agent": striker},
        "keeper": {"kind": "agent", "agent": keeper},
    }


def _wait_ended(live: LiveServer, match_id: str, timeout: float = 60.0) -> dict[str, Any]:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        info: dict[str, Any] = httpx.get(f"{live.http}/api/matches/{match_id}").json()
        if info["status"] == "ended":
            return info
        time.sleep(0.05)
    raise AssertionError(f"{match_id} did not end in {timeout} s")


def _worker_pid(live: LiveServer) -> int:
    worker = live.hub.lockstep_worker
    assert worker is not None and worker.process is not None
    return worker.process.proc.pid


def test_which_matches_go_to_the_worker() -> None:
    agents = _agents("feint", "hag")
    assert offloaded(MatchCreate(clock="lockstep", **agents))  # type: ignore[arg-type]
    assert not offloaded(MatchCreate(clock="realtime", **agents))  # type: ignore[arg-type]
    one_open = {"striker": {"kind": "remote_agent", "agent": "feint"}, "keeper": agents["keeper"]}
    assert not offloaded(MatchCreate(clock="lockstep", **one_open))  # type: ignore[arg-type]


def test_outgoing_keeps_the_newest_frame_and_the_order_of_events() -> None:
    out = Outgoing()
    out.frame("m", 1, "s0", "state")
    out.frame("m", 2, "t0", "state")
    out.frame("m", 1, "s1", "state")  # replaces s0, goes last
    out.send("m", (1,), "e")  # fixes peer 1's frames before it
    out.frame("m", 1, "s2", "state")
    out.frame("m", 2, "t1", "state")
    got = [(i[0], i[-1] if i[0] == "send" else i[3]) for i in out.take()]
    assert got == [("frame", "s1"), ("send", "e"), ("frame", "s2"), ("frame", "t1")]
    assert out.take() == []


def test_trials_and_traces_equal_iter_set(worker_live: LiveServer) -> None:
    """feint against the annotating strategic keeper (exact sensing), in the worker."""
    seed, trials = 5, 3
    m = worker_live.create(
        trials=trials, clock="lockstep", seed=seed, **_agents("feint", "strategic"), **QUICK
    )
    match = worker_live.hub.get(m["id"])
    assert isinstance(match, WorkerMatch)
    assert _worker_pid(worker_live) != os.getpid()
    info = _wait_ended(worker_live, m["id"])
    assert info["end_reason"] == "set complete"
    striker, keeper = make_agent("feint"), make_agent("strategic")
    config = config_for(striker, keeper, trial_config_for(MatchCreate(**QUICK)))  # type: ignore[arg-type]
    local = list(iter_set(striker, keeper, trials, seed, config))
    want = [p.result.to_json() for p in local]
    assert info["results"] == want
    rows = httpx.get(f"{worker_live.http}/api/matches/{m['id']}/trials").json()
    assert [{k: t[k] for k in want[0]} for t in rows] == want
    for p in local:
        url = f"{worker_live.http}/api/matches/{m['id']}/trials/{p.result.index}/trace"
        got = httpx.get(url).json()
        assert got["trace"] == json.loads(json.dumps(p.trace.to_json()))
        assert got["trace"]["annotations"]


def test_bis_plays_from_its_templates_in_the_worker(worker_live: LiveServer) -> None:
    m = worker_live.create(trials=1, clock="lockstep", seed=2, **_agents("bis", "hag"), **QUICK)
    info = _wait_ended(worker_live, m["id"])
    config = trial_config_for(MatchCreate(**QUICK))  # type: ignore[arg-type]
    want = [
        p.result.to_json() for p in iter_set(make_agent("bis"), make_agent("hag"), 1, 2, config)
    ]
    assert info["results"] == want
    assert info["seats"]["striker"]["templates"] is not None


def test_a_spectator_sees_the_match_as_on_the_loop(worker_live: LiveServer) -> None:
    m = worker_live.create(
        trials=2, clock="lockstep", seed=3, intermission_s=0.5, **_agents("corner", "hag"), **QUICK
    )

    async def watch() -> tuple[dict[str, Any], list[dict[str, Any]], int | None]:
        async with ws_connect(worker_live.ws(m["id"])) as ws:
            await send(ws, type="join", role="spectator")
            welcome = await recv_json(ws)
            end, seen = await recv_until(ws, lambda x: x.get("kind") == "match_end", 60)
            await ws.wait_closed()
            return welcome, [*seen, end], ws.close_code

    welcome, seen, code = asyncio.run(watch())
    assert welcome["type"] == "welcome" and welcome["role"] == "spectator"
    assert welcome["match"]["id"] == m["id"]
    kinds = [x.get("kind") for x in seen if x["type"] == "event"]
    assert kinds.count("trial_start") == 2 and kinds[-2:] == ["set_end", "match_end"]
    assert any(x["type"] == "state" for x in seen)
    info = _wait_ended(worker_live, m["id"])
    recorded = [x["detail"]["result"] for x in seen if x.get("kind") == "trial_recorded"]
    assert recorded == info["results"] and len(recorded) == 2
    assert code == 1000


def test_end_pause_and_resume(worker_live: LiveServer) -> None:
    http = worker_live.http
    m = worker_live.create(**LONG, **_agents("feint", "hag"))
    with httpx.Client(base_url=http, timeout=30) as c:
        for _ in range(400):
            if c.get(f"/api/matches/{m['id']}").json()["results"]:
                break
            time.sleep(0.05)
        paused = c.post(f"/api/operator/matches/{m['id']}/pause", json={"note": "coffee"})
        assert paused.status_code == 200 and paused.json()["paused"] is True
        assert c.post(f"/api/operator/matches/{m['id']}/pause", json={}).status_code == 409
        time.sleep(0.3)  # the worker's view says paused, and no trial is added meanwhile
        held = c.get(f"/api/matches/{m['id']}").json()
        assert held["paused"] is True
        time.sleep(0.5)
        assert len(c.get(f"/api/matches/{m['id']}").json()["results"]) == len(held["results"])
        assert c.post(f"/api/operator/matches/{m['id']}/resume").status_code == 200
        ended = c.post(f"/api/matches/{m['id']}/end").json()
    assert ended["status"] == "ended" and ended["end_reason"] == "ended by admin"
    assert len(ended["results"]) >= len(held["results"])
    rows = httpx.get(f"{http}/api/matches/{m['id']}/trials").json()
    assert [r["index"] for r in rows] == list(range(len(ended["results"])))
    events = worker_live.hub.records.event_rows(m["id"])
    assert [e["kind"] for e in events] == ["match_paused", "match_resumed"]
    assert json.loads(events[0]["detail_json"]) == {"by": "operator", "note": "coffee"}


def test_a_worker_that_dies_ends_its_matches_and_the_next_match_gets_a_new_one(
    tmp_path: Path,
) -> None:
    live = start_server(tmp_path / "arena.sqlite3")
    try:
        m = live.create(**LONG, **_agents("feint", "hag"))
        for _ in range(200):
            if httpx.get(f"{live.http}/api/matches/{m['id']}").json()["results"]:
                break
            time.sleep(0.05)
        os.kill(_worker_pid(live), signal.SIGKILL)
        info = _wait_ended(live, m["id"])
        assert info["end_reason"] == LOST
        again = live.create(trials=1, clock="lockstep", seed=4, **_agents("feint", "hag"), **QUICK)
        assert _wait_ended(live, again["id"])["end_reason"] == "set complete"
        worker = live.hub.lockstep_worker
        assert worker is not None and worker.started == 2
    finally:
        live.stop()


def test_a_server_that_stops_ends_the_worker_and_its_matches(tmp_path: Path) -> None:
    live = start_server(tmp_path / "arena.sqlite3")
    m = live.create(**LONG, **_agents("feint", "hag"))
    for _ in range(200):
        if httpx.get(f"{live.http}/api/matches/{m['id']}").json()["results"]:
            break
        time.sleep(0.05)
    proc = live.hub.lockstep_worker.process.proc  # type: ignore[union-attr]
    live.stop()
    assert not live.thread.is_alive()
    assert proc.poll() is not None  # the worker exited with the server
    row = live.hub.records.match_row(m["id"])
    assert row is not None and row["status"] == "ended" and row["end_reason"] == "server stopped"


def test_without_the_worker_a_lockstep_match_runs_on_the_loop(tmp_path: Path) -> None:
    live = start_server(tmp_path / "arena.sqlite3", replace(TEST_SETTINGS, lockstep_worker=False))
    try:
        m = live.create(trials=1, clock="lockstep", seed=4, **_agents("feint", "hag"), **QUICK)
        match = live.hub.get(m["id"])
        assert type(match) is Match and live.hub.lockstep_worker is None
        assert _wait_ended(live, m["id"])["end_reason"] == "set complete"
    finally:
        live.stop()
