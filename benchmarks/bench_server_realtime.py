"""Realtime tick lateness with 32 concurrent realtime matches and 64 spectators.

    .venv/bin/python benchmarks/bench_server_realtime.py [--matches 32] [--spectators 64]
        [--seconds 20] [--rounds 1] [--loops uvloop,asyncio]

The server runs in its own process (``arena serve``); the matches are agent vs
agent (feint vs HAG, in-process on the server) at 50 Hz; the spectators, in
this process, read every frame. Lateness is how long after its scheduled time
each tick started, measured by the server itself (``GET /api/stats``).
Target: p99 within 2 ms.

A bare sleeper process (``server_process.Sleeper``: the server's 50 Hz schedule
on the same event loop, doing nothing) runs over the same seconds; its
lateness is what the machine's scheduling alone gives, printed beside the
server's. Each event loop of ``--loops`` (``arena serve --loop``) is measured
in turn, ``--rounds`` times.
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
from server_process import ServerProcess, Sleeper, percentiles_ms

from arena_cli.commands.serve import loop_factory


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


def line(name: str, s: dict[str, float]) -> str:
    return (
        f"    {name:22s} p50 {s['p50_ms']:7.3f} ms   p99 {s['p99_ms']:7.3f} ms   "
        f"p99.9 {s['p999_ms']:7.3f} ms   max {s['max_ms']:7.2f} ms   ({s['ticks']:.0f} ticks)"
    )


async def one_run(args: argparse.Namespace, loop: str) -> None:
    load0 = os.getloadavg()[0]
    srv = ServerProcess(["--loop", loop])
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
            sleeper = Sleeper(args.seconds, loop)
            counts[0] = 0
            t0 = time.monotonic()
            await asyncio.sleep(args.seconds)
            stats = (await c.get(f"{srv.http}/api/stats")).json()
            elapsed = time.monotonic() - t0
        bare = percentiles_ms(await asyncio.to_thread(sleeper.lateness))
        stop.set()
        await asyncio.gather(*tasks, return_exceptions=True)
    finally:
        srv.close()
    expected = args.matches * elapsed / 0.02
    print(
        f"  --loop {loop}: {args.matches} matches at 50 Hz, {args.spectators} spectators, "
        f"{elapsed:.1f} s; load average {load0:.2f} before, {os.getloadavg()[0]:.2f} after"
    )
    print(line("server tick lateness", stats) + "   (target p99 <= 2 ms)")
    print(line("bare sleeper, same s", bare))
    print(
        f"    ticks played {stats['ticks']:.0f} (schedule: about {expected:.0f}, less the pauses "
        f"between trials); schedule re-bases {stats['overruns']:.0f}; state frames read "
        f"{counts[0] / elapsed / max(1, args.spectators):.1f} per spectator per s"
    )


async def main(args: argparse.Namespace) -> None:
    print(f"realtime tick lateness on {os.cpu_count()} cores")
    for _ in range(args.rounds):
        for loop in args.loops.split(","):
            await one_run(args, loop)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--matches", type=int, default=32)
    ap.add_argument("--spectators", type=int, default=64)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--loops", default="uvloop,asyncio", help="comma-separated --loop values")
    a = ap.parse_args()
    # the spectators' own process runs on uvloop: it competes with the server for 2 cores
    with asyncio.Runner(loop_factory=loop_factory("auto")) as runner:
        runner.run(main(a))
