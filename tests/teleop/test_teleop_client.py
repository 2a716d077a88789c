"""The whole teleop client against a real server: uvicorn on a free loopback port,
a real SQLite file, a human striker seat played by a scripted pad, HAG keeping.

Everything is checked in the server's REST records (trials, traces, export,
demonstrations), not in the client's own account of what it did.
"""

from __future__ import annotations

import asyncio
import io
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from arena_core.types import Role
from teleop.pad import DISCONNECTED, PadState, ScriptedPad, state
from teleop.pad_client import ClientOptions, TeleopClient
from teleop.status import StatusLine

from .live_server import GRACE_S, LiveServer, live_server
from .scripts import striker_approach_and_kick

__all__ = ["live_server"]  # the fixture


def create_match(server: LiveServer, **spec: Any) -> dict[str, Any]:
    body = {
        "trials": 1,
        "clock": "realtime",
        "seed": 3,
        "time_limit_s": 20.0,
        "striker": {"kind": "human"},
        "keeper": {"kind": "agent", "agent": "hag"},
        "intermission_s": 0.2,
    } | spec
    r = httpx.post(f"{server.url}/api/matches", json=body, timeout=10)
    assert r.status_code == 201, r.text
    return dict(r.json())


def play(
    server: LiveServer,
    match: dict[str, Any],
    script: Callable[[TeleopClient, int], PadState],
    linger_s: float = 5.0,
) -> tuple[TeleopClient, int, str]:
    """Run the client on ``match``'s striker seat; ``script(client, n)`` is the pad's n-th poll."""
    out = io.StringIO()
    holder: list[TeleopClient] = []
    pad = ScriptedPad(lambda n: script(holder[0], n))
    options = ClientOptions(
        role=Role.STRIKER,
        url=f"{server.ws_url}/ws/matches/{match['id']}",
        token=match["seats"]["striker"]["token"],
        linger_s=linger_s,
    )

    async def main() -> int:
        client = TeleopClient(options, pad, StatusLine(out, tty=False))
        holder.append(client)
        return await asyncio.wait_for(client.run(), 40.0)

    rc = asyncio.run(main())
    return holder[0], rc, out.getvalue()


def get(server: LiveServer, path: str) -> Any:
    r = httpx.get(f"{server.url}{path}", timeout=10)
    assert r.status_code == 200, r.text
    return r.json()


def trace_of(server: LiveServer, match_id: str, index: int = 0) -> dict[str, Any]:
    return dict(get(server, f"/api/matches/{match_id}/trials/{index}/trace")["trace"])


def column(trace: dict[str, Any], name: str) -> list[Any]:
    i = trace["columns"].index(name)
    return [row[i] for row in trace["rows"]]


def mark_after_the_trial(client: TeleopClient, n: int) -> PadState:
    """The approach-and-kick script; once the trial is recorded, mark it against its
    default (a goal is marked not successful, anything else successful)."""
    outcome = client.status.status.last_outcome
    if outcome is None or client.status.status.connection != "match over":
        return striker_approach_and_kick(n)
    return state(buttons=("x",) if outcome == "goal" else ("y",))


def test_a_realtime_trial_with_a_scripted_pad(live_server: LiveServer) -> None:
    match = create_match(live_server)
    client, rc, log = play(live_server, match, mark_after_the_trial)
    assert rc == 0, log
    mid = match["id"]

    trials = get(live_server, f"/api/matches/{mid}/trials")
    assert len(trials) == 1 and trials[0]["human_roles"] == ["striker"]
    trace = trace_of(live_server, mid)
    xs = column(trace, "striker_x")
    assert xs[-1] > xs[0] + 0.2  # the robot walked up to the ball
    assert max(column(trace, "striker_action_dx")) == pytest.approx(1.0)
    kicks = [e for e in trace["events"] if e["kind"] == "kick"]
    assert len(kicks) == 1  # tapped many times, kicked once
    assert trials[0]["kick_time_s"] is not None

    outcome = trials[0]["outcome"]
    marked = outcome != "goal"  # the script marks against the default
    assert trials[0]["successful"] == {"striker": marked}
    demos = [d for d in get(live_server, "/api/demonstrations") if d["match_id"] == mid]
    assert demos == [
        {
            "match_id": mid,
            "trial": 0,
            "role": "striker",
            "outcome": outcome,
            "successful": marked,
            "source": "manual",
            "participant": None,
            "trace_url": demos[0]["trace_url"],
        }
    ]
    assert client.marks == [(0, marked)]
    assert client.status.status.rtt_ms is not None  # pings were answered
    assert "server error" not in log


def test_an_unplugged_pad_is_neutral_from_the_next_tick(live_server: LiveServer) -> None:
    # Lockstep, so that the tick each input answers is the tick it is applied at.
    match = create_match(live_server, clock="lockstep", time_limit_s=2.0)
    unplug, replug = 30, 60

    def script(client: TeleopClient, n: int) -> PadState:
        tick = client.latest_tick
        if tick is not None and unplug <= tick < replug:
            return DISCONNECTED
        return state({"lefty": -1.0})

    _, rc, log = play(live_server, match, script, linger_s=0.0)
    assert rc == 0, log
    trace = trace_of(live_server, match["id"])
    dx = dict(zip(column(trace, "tick"), column(trace, "striker_action_dx"), strict=True))
    assert dx[unplug - 1] == pytest.approx(1.0)
    # Neutral from the tick the pad went away, and for as long as it stays away.
    assert [dx[t] for t in range(unplug, replug)] == [0.0] * (replug - unplug)
    assert dx[replug] == pytest.approx(1.0)  # plugged in again: driving again
    assert "pad disconnected: sending neutral inputs" in log
    assert "pad connected again" in log


def test_a_dropped_connection_resumes_the_seat(live_server: LiveServer) -> None:
    match = create_match(live_server)
    dropped: list[int] = []

    def script(client: TeleopClient, n: int) -> PadState:
        tick = client.latest_tick
        if not dropped and tick is not None and tick >= 25:
            dropped.append(tick)
            client.drop_connection()
        return mark_after_the_trial(client, n)

    client, rc, log = play(live_server, match, script)
    assert rc == 0, log
    assert client.joins == 2
    assert "reconnected: the seat is resumed" in log
    mid = match["id"]
    lines = httpx.get(f"{live_server.url}/api/matches/{mid}/export", timeout=10).text
    events = [e for e in map(_json, lines.splitlines()) if e["kind"] == "event"]
    seat_events = [(e["event"], e["detail"]["role"]) for e in events if e["event"] != "set_end"]
    assert ("seat_dropped", "striker") in seat_events
    assert seat_events.count(("seat_resumed", "striker")) == 1
    trace = trace_of(live_server, mid)
    assert len([e for e in trace["events"] if e["kind"] == "kick"]) == 1
    assert "bad_seq" not in log  # input numbering went on above the server's last_seq


def _json(line: str) -> dict[str, Any]:
    import json

    return dict(json.loads(line))


def test_a_keeper_creates_its_own_match_dives_and_marks(live_server: LiveServer) -> None:
    """``--url`` naming only the server: the client creates a match against an agent."""
    out = io.StringIO()
    holder: list[TeleopClient] = []
    tapped: list[int] = []

    def script(n: int) -> PadState:
        client = holder[0]
        if client.status.status.connection == "match over":
            return state(buttons=("y",))
        # A tapped with the stick left at tick 10: a dive to the keeper's own left.
        if client.latest_tick == 10 and not tapped:
            tapped.append(n)
            return state({"leftx": -1.0}, ("a",))
        return state({"leftx": -1.0} if tapped else {})

    options = ClientOptions(
        role=Role.KEEPER, url=live_server.url, trials=1, opponent="corner", linger_s=5.0
    )

    async def main() -> int:
        client = TeleopClient(options, ScriptedPad(script), StatusLine(out, tty=False))
        holder.append(client)
        return await asyncio.wait_for(client.run(), 40.0)

    assert asyncio.run(main()) == 0, out.getvalue()
    mid = holder[0].match_id
    assert mid is not None and f"created match {mid}" in out.getvalue()
    info = get(live_server, f"/api/matches/{mid}")
    assert info["seats"]["keeper"]["kind"] == "human"
    assert info["seats"]["striker"]["kind"] == "agent"
    assert info["seats"]["striker"]["agent"] == "corner"
    trace = trace_of(live_server, mid)
    dive = dict(zip(column(trace, "tick"), column(trace, "keeper_action_dive"), strict=True))
    dive_ticks = [t for t, d in dive.items() if d]
    # Realtime: the input answering tick 10 is applied at the next step the server takes.
    assert len(dive_ticks) == 1 and dive_ticks[0] in (10, 11)
    assert [e["detail"] for e in trace["events"] if e["kind"] == "dive"] == [{"side": 1}]
    demos = [d for d in get(live_server, "/api/demonstrations") if d["match_id"] == mid]
    assert [(d["role"], d["successful"], d["source"]) for d in demos] == [
        ("keeper", True, "manual")
    ]


def test_a_refused_token_ends_with_one_line(live_server: LiveServer) -> None:
    match = create_match(live_server)
    match["seats"]["striker"]["token"] = "not-the-token"
    _, rc, log = play(live_server, match, lambda c, n: state())
    assert rc == 1
    assert "arena teleop: the server refused to join: bad_token" in log


@pytest.fixture
def cli_env() -> Iterator[dict[str, str]]:
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy")
    yield env


def test_ctrl_c_leaves_and_the_seat_is_released(
    live_server: LiveServer, cli_env: dict[str, str]
) -> None:
    match = create_match(live_server, time_limit_s=60.0)
    mid, token = match["id"], match["seats"]["striker"]["token"]
    # No pad here: the command falls back to the keyboard window (dummy video driver).
    proc = subprocess.Popen(
        [
            *(sys.executable, "-m", "arena_cli.main", "teleop", "--role", "striker"),
            *("--url", f"{live_server.url}/matches/{mid}", "--token", token),
        ],
        env=cli_env,
        cwd=Path(__file__).resolve().parents[2],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 20
        while not get(live_server, f"/api/matches/{mid}")["seats"]["striker"]["connected"]:
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "left the match" in err
    assert "pad: keyboard" in err
    seat = get(live_server, f"/api/matches/{mid}")["seats"]["striker"]
    assert not seat["connected"]
    # The player left on purpose: the seat was freed at once (its token no longer
    # works), and a person's seat nobody took again within the grace period ends
    # the match as abandoned (server/match_rules.py).
    deadline = time.monotonic() + 10
    while (m := get(live_server, f"/api/matches/{mid}"))["status"] != "ended":
        assert time.monotonic() < deadline, m
        time.sleep(0.1)
    assert m["end_reason"] == f"abandoned: striker seat empty past the {GRACE_S:g} s grace"


def test_marks_on_a_server_with_an_admin_token_use_the_seat_token(tmp_path: Path) -> None:
    """A --lan server asks a token of every annotation: the seat's own is enough for its role."""
    from server.app import create_app
    from server.settings import ServerSettings
    from tests.loopback import serve_in_thread

    admin = "operator-secret"
    db = tmp_path / "arena.sqlite3"
    app = create_app(ServerSettings(db_path=db, static_dir=None, admin_token=admin))
    port, server, thread = serve_in_thread(app, timeout_s=10)
    lan = LiveServer(f"http://127.0.0.1:{port}", f"ws://127.0.0.1:{port}", db)
    try:
        body = {
            "trials": 1, "clock": "realtime", "seed": 3, "time_limit_s": 20.0,
            "striker": {"kind": "human"}, "keeper": {"kind": "agent", "agent": "hag"},
            "intermission_s": 0.2,
        }  # fmt: skip
        r = httpx.post(
            f"{lan.url}/api/matches",
            json=body,
            headers={"Authorization": f"Bearer {admin}"},
            timeout=10,
        )
        assert r.status_code == 201, r.text
        match = r.json()
        client, rc, log = play(lan, match, mark_after_the_trial)
        assert rc == 0, log
        (trial,) = get(lan, f"/api/matches/{match['id']}/trials")
        assert client.marks == [(0, trial["successful"]["striker"])]
        assert "could not mark" not in log
    finally:
        server.should_exit = True
        thread.join(10)
