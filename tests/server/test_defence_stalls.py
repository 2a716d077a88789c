"""A player whose connection stalls now and then keeps its seat (issue 23, item 3).

A 50 Hz client whose connection stalls for 0.5 s sends the inputs it queued in one
burst when it comes back. Those were ``rate_limited`` errors (more than 8 inputs
between two ticks), which count towards ``too_many_errors``: after a few stalls the
seat's player was closed with 4008, which clients treat as final. Now the late
inputs of a burst are dropped as stale, and the player plays its whole set.
"""

from __future__ import annotations

import asyncio
import json
import time
from typing import Any

import httpx
import websockets

from tests.server.conftest import LiveServer, recv_json, send, ws_connect

STALL_S = 0.5
STALL_EVERY_S = 1.0  # harsher than a bad Wi-Fi's "every few seconds": the test is short


async def _stalling_player(live: LiveServer, m: dict[str, Any]) -> dict[str, Any]:
    """Plays the striker at 50 Hz, stalling for STALL_S every STALL_EVERY_S; what it saw."""
    seen: dict[str, Any] = {"errors": [], "stalls": 0, "sent": 0}
    async with ws_connect(live.ws(m["id"])) as ws:
        await send(ws, type="join", role="striker", token=m["seats"]["striker"]["token"])
        assert (await recv_json(ws))["type"] == "welcome"
        last_tick = [0]
        running = asyncio.Event()  # cleared while stalled: nothing is read nor sent
        running.set()

        async def read() -> None:
            while True:
                await running.wait()
                msg = json.loads(await ws.recv())
                if msg["type"] == "observation":
                    last_tick[0] = msg["tick"]
                elif msg["type"] == "error":
                    seen["errors"].append(msg["code"])
                elif msg["type"] == "event" and msg["kind"] == "match_end":
                    seen["match_end"] = msg
                    return

        reader = asyncio.create_task(read())
        queued: list[str] = []
        seq, t0 = 0, time.monotonic()
        try:
            while not reader.done():
                seq += 1
                text = json.dumps(
                    {"type": "input", "seq": seq, "tick": last_tick[0], "action": {"dx": 0.3}}
                )
                phase = (time.monotonic() - t0) % STALL_EVERY_S
                if phase >= STALL_EVERY_S - STALL_S:  # stalled: the input waits in a queue
                    if not queued:
                        seen["stalls"] += 1
                        running.clear()
                    queued.append(text)
                else:
                    running.set()
                    try:
                        for q in [*queued, text]:  # the queue flushed at once, then this one
                            await ws.send(q)
                    except websockets.ConnectionClosedOK:
                        # The set ended during a stall: the match_end is still in the
                        # socket's buffer, for the reader to read.
                        await asyncio.wait_for(reader, 5)
                        break
                    seen["sent"] += len(queued) + 1
                    queued.clear()
                await asyncio.sleep(0.02)
        finally:
            reader.cancel()
        seen["close_code"] = ws.close_code
    return seen


def test_a_player_with_stalls_plays_its_whole_set(live: LiveServer) -> None:
    m = live.create(
        trials=3,
        time_limit_s=2.0,
        intermission_s=0.0,
        striker={"kind": "human"},
        keeper={"kind": "agent", "agent": "hag"},
    )
    before = httpx.get(f"{live.http}/api/stats").json()["stale_inputs"]
    seen = asyncio.run(asyncio.wait_for(_stalling_player(live, m), 40))
    assert seen.get("match_end", {}).get("kind") == "match_end", seen
    assert seen["errors"] == [] and seen["close_code"] != 4008, seen
    assert seen["stalls"] >= 5, seen  # about one a second through the 6 s set
    info = httpx.get(f"{live.http}/api/matches/{m['id']}").json()
    assert len(info["results"]) == 3 and info["end_reason"] == "set complete", info
    # the late inputs of each burst (25 queued, 8 taken a tick) were dropped as stale
    stale = httpx.get(f"{live.http}/api/stats").json()["stale_inputs"] - before
    assert stale >= 5 * 10, stale


def test_a_flood_of_old_ticks_is_still_rate_limited(live: LiveServer) -> None:
    """Stale is not a way round the cap: past the stale budget, rate_limited as before."""
    m = live.create(
        trials=1,
        time_limit_s=30.0,
        striker={"kind": "human"},
        keeper={"kind": "agent", "agent": "hag"},
    )

    async def go() -> list[str]:
        codes: list[str] = []
        async with ws_connect(live.ws(m["id"])) as ws:
            await send(ws, type="join", role="striker", token=m["seats"]["striker"]["token"])
            assert (await recv_json(ws))["type"] == "welcome"
            for seq in range(1, 400):  # 400 inputs of tick 0 at once: 100 may be dropped
                await send(ws, type="input", seq=seq, tick=0, action={})
            t_end = time.monotonic() + 5
            while time.monotonic() < t_end and "too_many_errors" not in codes:
                try:
                    msg = await recv_json(ws, max(0.01, t_end - time.monotonic()))
                except Exception:
                    break
                if msg["type"] == "error":
                    codes.append(msg["code"])
        return codes

    codes = asyncio.run(asyncio.wait_for(go(), 30))
    httpx.post(f"{live.http}/api/matches/{m['id']}/end")
    assert "rate_limited" in codes and "too_many_errors" in codes, codes
