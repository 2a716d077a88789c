"""Realtime tick lateness with 32 concurrent realtime matches and 64 spectators.

    .venv/bin/python benchmarks/bench_server_realtime.py [--matches 32] [--spectators 64]

The server runs in its own process (``arena serve``); the matches are agent vs
agent (feint vs HAG, in-process on the server) at 50 Hz; the spectators, in
this process, read every frame. Lateness is how long after its scheduled time
each tick started, measured by the server itself (``GET /api/stats``).
Target: p99 within 2 ms.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
import time

import httpx
from websockets.asyncio.client import connect

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from server_process import ServerProcess


async def spectate(url: str, stop: asyncio.Event, counts: list[int]) -> None:
    async with connect(url, compression=None, max_queue=None) as ws:
        await ws.send(json.dumps({"type": "join", "role": "spectator"}))
        while not stop.is_set():
            try:
                text = await asyncio.wait_for(ws.recv(), 1.0)
            except TimeoutError:
                continue
            if '"type":"state"' in text:
                counts[0] += 1


async def main(args: argparse.Namespace) -> None:
    srv = ServerProcess()
    try:
        ids = []
        for i in range(args.matches):
            m = srv.create(
                trials=1000,
                seed=i,
                intermission_s=0.5,
                striker={"kind": "agent", "agent": "feint"},
                keeper={"kind": "agent", "agent": "hag"},
            )
            ids.append(str(m["id"]))
        stop = asyncio.Event()
        counts = [0]
        tasks = [
            asyncio.create_task(spectate(srv.ws(ids[j % len(ids)]), stop, counts))
            for j in range(args.spectators)
        ]
        await asyncio.sleep(3.0)  # warm up
        async with httpx.AsyncClient() as c:
            await c.post(f"{srv.http}/api/stats/reset")
            counts[0] = 0
            t0 = time.monotonic()
            await asyncio.sleep(args.seconds)
            stats = (await c.get(f"{srv.http}/api/stats")).json()
            elapsed = time.monotonic() - t0
        stop.set()
        await asyncio.gather(*tasks, return_exceptions=True)
    finally:
        srv.close()
    expected = args.matches * elapsed / 0.02
    print(f"load average {os.getloadavg()[0]:.2f}")
    print(
        f"realtime: {args.matches} matches at 50 Hz, {args.spectators} spectators, "
        f"{elapsed:.1f} s measured on {os.cpu_count()} cores"
    )
    print(
        f"  ticks played      {stats['ticks']:.0f} (schedule: about {expected:.0f}, "
        "less the pauses between trials)"
    )
    print(
        f"  tick lateness     p50 {stats['p50_ms']:.3f} ms   p99 {stats['p99_ms']:.3f} ms   "
        f"p99.9 {stats['p999_ms']:.3f} ms   max {stats['max_ms']:.3f} ms   (target p99 <= 2 ms)"
    )
    print(f"  schedule re-bases {stats['overruns']:.0f}")
    print(
        f"  state frames read by the spectators: {counts[0]} "
        f"({counts[0] / elapsed / max(1, args.spectators):.1f} per spectator per s)"
    )


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--matches", type=int, default=32)
    ap.add_argument("--spectators", type=int, default=64)
    ap.add_argument("--seconds", type=float, default=20.0)
    asyncio.run(main(ap.parse_args()))
