"""What a browser page costs the server a tick, by what the page asks for (issue 22).

    .venv/bin/python benchmarks/bench_page_cost.py [--pages 10] [--seconds 20] [--rounds 2]

``arena serve`` (a fresh one for each run) plays ``--pages`` realtime matches at once, a
human striker against HAG, each striker seat held by a websocket client that behaves as
a play page on the wire: it joins ``with_state`` and answers the frames with a still
stick (the neutral action, as a page whose player does not touch the keys). The server's
CPU time (from /proc) over ``--seconds`` of one long trial, divided by the realtime ticks
it played (``GET /api/stats``), for each way a page can ask:

- ``agent``: no page; the striker seat is the ``corner`` agent in-process (the match's
  own cost, with a cheap striker's act instead of a page);
- ``obs+state``: the page before issue 22's change: observation and state frames, one
  input each tick;
- ``state``: ``observations: false`` (state frames only), one input each tick;
- ``state+hold``: state frames only, an unchanged action sent again every 4 ticks (the
  page now, with a still stick or a held key).

The runs are interleaved (``--rounds`` times each) so that a load that changes meanwhile
falls on all of them. Prints us a tick per run and each mode's median, and the load.
The clients run in this process; pin with ``taskset`` to keep them off the server's CPU.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import sys
import time
from typing import Any

import httpx
from websockets.asyncio.client import connect

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from server_process import ServerProcess

from tournament.rehearsal import cpu_seconds

MODES = ("agent", "obs+state", "state", "state+hold")
STILL = {"dx": 0.0, "dy": 0.0, "dtheta": 0.0, "kick": False, "dive": 0}
RESEND_TICKS = 4  # the page's: hold_s / control_dt / 3 at the defaults


async def page(url: str, token: str, mode: str, stop: asyncio.Event) -> None:
    """One page's striker seat on the wire: the join of ``mode``, an input per frame."""
    async with connect(url, max_queue=None) as ws:
        join: dict[str, Any] = {"type": "join", "role": "striker", "token": token}
        join["with_state"] = True
        if mode != "obs+state":
            join["observations"] = False
        await ws.send(json.dumps(join))
        seq, last = 0, -(10**9)
        while not stop.is_set():
            try:
                text = await asyncio.wait_for(ws.recv(), 1.0)
            except TimeoutError:
                continue
            if not isinstance(text, str) or not text.startswith(
                ('{"type":"state"', '{"type":"observation"')
            ):
                continue
            tick = json.loads(text)["tick"]
            if tick <= last or (mode == "state+hold" and tick - last < RESEND_TICKS):
                continue  # answered already (the other frame of this tick), or held
            last = tick
            seq += 1
            await ws.send(json.dumps({"type": "input", "seq": seq, "tick": tick, "action": STILL}))


async def one_run(mode: str, pages: int, seconds: float) -> float:
    """Server CPU us per realtime tick, over ``seconds`` of ``pages`` matches in ``mode``."""
    server = ServerProcess(["--log-level", "warning"])
    stop = asyncio.Event()
    tasks: list[asyncio.Task[None]] = []
    try:
        striker = {"kind": "agent", "agent": "corner"} if mode == "agent" else {"kind": "human"}
        for _ in range(pages):
            m = server.create(
                trials=1,
                clock="realtime",
                time_limit_s=600.0,
                striker=striker,
                keeper={"kind": "agent", "agent": "hag"},
            )
            if mode != "agent":
                token = m["seats"]["striker"]["token"]  # type: ignore[index]
                tasks.append(asyncio.create_task(page(server.ws(str(m["id"])), token, mode, stop)))
        await asyncio.sleep(3.0)  # every page joined and its trial under way
        async with httpx.AsyncClient(base_url=server.http, timeout=30) as http:
            await http.post("/api/stats/reset")
            cpu0 = cpu_seconds(server.proc.pid)
            await asyncio.sleep(seconds)
            cpu = cpu_seconds(server.proc.pid) - cpu0
            stats = (await http.get("/api/stats")).json()
        for t in tasks:
            if t.done() and t.exception() is not None:
                raise RuntimeError(f"a page failed: {t.exception()!r}")
        return 1e6 * cpu / max(1, int(stats.get("ticks", 0)))
    finally:
        stop.set()
        await asyncio.gather(*tasks, return_exceptions=True)
        server.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pages", type=int, default=10)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--modes", default=",".join(MODES), help=f"a subset of {','.join(MODES)}")
    args = ap.parse_args()
    modes = args.modes.split(",")
    if unknown := set(modes) - set(MODES):
        raise SystemExit(f"unknown modes {sorted(unknown)}; choose from {', '.join(MODES)}")
    if args.pages < 1 or args.seconds <= 0 or args.rounds < 1:
        raise SystemExit("--pages and --rounds must be at least 1, --seconds above 0")
    got: dict[str, list[float]] = {m: [] for m in modes}
    load0 = os.getloadavg()
    started = time.monotonic()
    for r in range(args.rounds):
        for mode in modes:
            us = asyncio.run(one_run(mode, args.pages, args.seconds))
            got[mode].append(us)
            print(f"round {r + 1} {mode:>11}: {us:6.0f} us a tick  (load {os.getloadavg()[0]:.1f})")
    print(
        f"{args.pages} pages, {args.seconds:g} s a run, {time.monotonic() - started:.0f} s in all"
    )
    for mode in modes:
        med = statistics.median(got[mode])
        runs = ", ".join(f"{v:.0f}" for v in got[mode])
        print(f"{mode:>11}: median {med:6.0f} us a tick ({runs})")
    print(f"load average {load0[0]:.2f} before, {os.getloadavg()[0]:.2f} after")


if __name__ == "__main__":
    main()
