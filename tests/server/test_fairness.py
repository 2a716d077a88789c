"""`arena serve` as a process: realtime matches play on while another client attacks or
lockstep matches run flat out beside them, and the `--lan` preset as the operator starts it.

What is checked is behaviour (the ticks go on, the attacker is cut, the server answers),
not how late the ticks are: benchmarks/bench_server_abuse.py and
benchmarks/bench_lockstep_pacing.py print those figures.
"""

from __future__ import annotations

import asyncio
import json
import re
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import httpx
import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed, InvalidStatus

from tests.loopback import start_serve_process
from tests.server import rawclient
from tests.waiting import wait_for

SECONDS = 2.0
# The attacker's address: another machine of the LAN, as far as the server can tell
# (127.0.0.1, the server's own machine, is exempt from the reconnect limits).
ATTACKER = "127.0.0.2"


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    d = tmp_path_factory.mktemp("served")
    proc, url = start_serve_process(d / "arena.sqlite3", d / "serve.log")
    yield url
    proc.terminate()
    proc.wait(20)


def _stats(url: str, reset: bool = False) -> dict[str, Any]:
    if reset:
        httpx.post(f"{url}/api/stats/reset", timeout=10)
        return {}
    out: dict[str, Any] = httpx.get(f"{url}/api/stats", timeout=10).json()
    return out


FROM_ATTACKER: dict[str, Any] = {"max_queue": None, "local_addr": (ATTACKER, 0)}


async def _attack(url: str, port: int, seat_match: dict[str, Any], seconds: float) -> int:
    """Costly messages from a seat, malformed ones from a spectator, a ping flood, all
    from ``ATTACKER`` (the reconnect limits refuse it for a while after each close)."""
    ws_base = url.replace("http://", "ws://") + "/ws/matches/"
    keys = ",".join(f'"k{i}":1' for i in range(5000))
    costly = '{"type":"input","seq":1,"tick":0,' + keys + "}"
    token = seat_match["seats"]["striker"]["token"]
    end = time.monotonic() + seconds
    sent = [0]

    async def repeat(session: Any) -> None:
        while time.monotonic() < end:
            try:
                await session()
            except (ConnectionClosed, OSError, InvalidStatus, rawclient.Refused):
                await asyncio.sleep(0.05)

    async def seat() -> None:
        async with connect(ws_base + seat_match["id"], **FROM_ATTACKER) as ws:
            await ws.send(json.dumps({"type": "join", "role": "striker", "token": token}))
            while time.monotonic() < end:
                await ws.send(costly)
                sent[0] += 1
                await asyncio.sleep(1 / 150)

    async def malformed() -> None:
        async with connect(ws_base + seat_match["id"], **FROM_ATTACKER) as ws:
            await ws.send(json.dumps({"type": "join", "role": "spectator"}))
            while time.monotonic() < end:
                await ws.send('{"type": "input", "seq": ')
                sent[0] += 1
                await asyncio.sleep(1 / 100)

    async def pings() -> None:
        loop = asyncio.get_running_loop()
        path = f"/ws/matches/{seat_match['id']}"
        s = await asyncio.to_thread(rawclient.open_ws, port, path, None, ATTACKER)
        s.setblocking(False)
        burst = rawclient.frame(rawclient.OP_PING, b"p" * 125) * 64
        try:
            while time.monotonic() < end:
                await loop.sock_sendall(s, burst)
                sent[0] += 64
        finally:
            s.close()

    await asyncio.gather(repeat(seat), repeat(malformed), repeat(pings))
    return sent[0]


HAG = {"kind": "agent", "agent": "hag"}


def _recorded(trials_url: str) -> bool:
    return bool(httpx.get(trials_url, timeout=10).json())


@dataclass(frozen=True)
class Realtime:
    url: str
    matches: list[str]  # the realtime agent matches under way


@pytest.fixture(scope="module")
def realtime(served: str) -> Realtime:
    """The served server with 4 realtime agent matches under way (for the module)."""
    ids = []
    for i in range(4):
        body = {"trials": 1000, "seed": i, "intermission_s": 0.0, "keeper": HAG}
        body["striker"] = {"kind": "agent", "agent": "feint"}
        r = httpx.post(f"{served}/api/matches", json=body)
        assert r.status_code == 201, r.text
        ids.append(r.json()["id"])
    # under way: the realtime ticks are counted once the matches' first trials tick
    _stats(served, reset=True)
    wait_for(lambda: _stats(served)["ticks"] > 0, 60.0, "the realtime matches ticking")
    return Realtime(served, ids)


def _beside(rt: Realtime, other: Callable[[], int]) -> tuple[int, dict[str, Any]]:
    """Run ``other`` (it says how much it did) beside the realtime matches,
    which must go on ticking meanwhile and after it; the server answers after it. Also
    gives the server's stats of that window."""
    _stats(rt.url, reset=True)
    done = other()
    during = _stats(rt.url)
    assert during["ticks"] > 0, during  # the realtime matches ticked meanwhile
    for match_id in rt.matches:  # and each still does: a spectator sees its ticks rise
        asyncio.run(_still_ticking(rt.url, match_id))
    assert httpx.get(f"{rt.url}/api/health", timeout=5).status_code == 200
    return done, during


async def _still_ticking(url: str, match_id: str, frames: int = 5) -> None:
    ws_url = url.replace("http://", "ws://") + f"/ws/matches/{match_id}"
    async with connect(ws_url, max_queue=None) as ws:
        await ws.send(json.dumps({"type": "join", "role": "spectator"}))
        ticks: list[tuple[int, int]] = []
        while len(ticks) < frames:
            m = json.loads(await asyncio.wait_for(ws.recv(), 10.0))
            if m["type"] == "state":
                ticks.append((m["trial"], m["tick"]))
    assert ticks == sorted(ticks) and len(set(ticks)) == len(ticks), ticks


def test_realtime_matches_play_on_while_a_client_attacks(realtime: Realtime) -> None:
    url = realtime.url
    port = int(url.rsplit(":", 1)[1])
    human = {"trials": 1000, "striker": {"kind": "human"}, "keeper": HAG}
    seat = httpx.post(f"{url}/api/matches", json=human).json()
    sent, during = _beside(realtime, lambda: asyncio.run(_attack(url, port, seat, SECONDS)))
    assert sent > 100  # the attack ran
    assert during.get("fault_control_frame_flood", 0) > 0, during  # and its ping flood was cut


def test_realtime_matches_play_on_beside_lockstep_agent_matches(realtime: Realtime) -> None:
    """Two lockstep matches of in-process agents, flat out, on the realtime matches' loop
    (server/lockstep_pacing.py: before the pacing they took the realtime p99 from 0.5
    to 34 ms; benchmarks/bench_lockstep_pacing.py measures it)."""
    spec = {"clock": "lockstep", "trials": 1000, "keeper": HAG}
    spec["striker"] = {"kind": "agent", "agent": "feint"}

    def lockstep_matches() -> int:
        url = realtime.url
        ids = [httpx.post(f"{url}/api/matches", json=spec).json()["id"] for _ in range(2)]
        for i in ids:  # they play flat out meanwhile, a trial each at least
            wait_for(partial(_recorded, f"{url}/api/matches/{i}/trials"), 120.0, f"a trial of {i}")
        ended = [httpx.post(f"{url}/api/matches/{i}/end", timeout=30).json() for i in ids]
        return sum(len(m["results"]) for m in ended)

    played, _ = _beside(realtime, lockstep_matches)
    assert played >= 2  # the lockstep matches played, beside the realtime ones


def test_serve_lan_as_the_operator_starts_it(tmp_path: Path) -> None:
    proc, url = start_serve_process(
        tmp_path / "arena.sqlite3",
        tmp_path / "serve.log",
        args=("--lan", "--host", "127.0.0.1", "--no-exhibition", "--log-level", "warning"),
    )
    try:
        log = (tmp_path / "serve.log").read_text()
        found = re.search(r"operator login: (http://\S+/operator\.html)\s+admin token: (\S+)", log)
        assert found is not None, log
        token = found.group(2)
        assert httpx.post(f"{url}/api/matches", json={"trials": 1}).status_code == 401
        rebound = httpx.get(f"{url}/api/health", headers={"Host": "evil.example"})
        assert rebound.status_code == 400
        with httpx.Client(base_url=url, timeout=10) as c:
            assert c.post("/api/operator/login", json={"token": token}).status_code == 200
            m = c.post("/api/matches", json={"trials": 1, "striker": {"kind": "human"}})
            assert m.status_code == 201
            assert c.get("/operator.html").status_code == 200
            assert c.post(f"/api/matches/{m.json()['id']}/end").status_code == 200
    finally:
        proc.terminate()
        proc.wait(20)
    assert proc.returncode is not None
    assert "Traceback" not in (tmp_path / "serve.log").read_text()


def test_serve_rejects_a_bad_per_address_limit(tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "arena_cli.main", "serve", "--max-per-address", "-1",
         "--db", str(tmp_path / "a.sqlite3")],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert r.returncode == 2 and "--max-per-address" in r.stderr
