"""Input-to-state latency over loopback, realtime clock.

    .venv/bin/python benchmarks/bench_server_latency.py [--samples 400]

A human-seat striker client (this process) against the in-process HAG: it sends
an input with a new seq, then waits for the first observation whose ``ack_seq``
says the input was applied; the time between is one sample. Inputs go out at
random moments within a tick, as a person's would. Target: p99 within one
tick (20 ms) plus 5 ms.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import sys
import time

import numpy as np
from websockets.asyncio.client import connect

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from server_process import ServerProcess


async def main(args: argparse.Namespace) -> None:
    srv = ServerProcess()
    try:
        m = srv.create(
            trials=1,
            time_limit_s=120.0,
            intermission_s=0.0,
            striker={"kind": "human"},
            keeper={"kind": "agent", "agent": "hag"},
        )
        token = m["seats"]["striker"]["token"]  # type: ignore[index]
        samples: list[float] = []
        rng = random.Random(0)
        async with connect(srv.ws(str(m["id"])), compression=None, max_queue=None) as ws:
            await ws.send(json.dumps({"type": "join", "role": "striker", "token": token}))
            while json.loads(await ws.recv())["type"] != "observation":
                pass
            seq = 0
            while len(samples) < args.samples:
                await asyncio.sleep(rng.uniform(0.0, 0.02))
                seq += 1
                action = {"dtheta": 0.05 if seq % 2 else -0.05}
                t0 = time.perf_counter()
                await ws.send(
                    json.dumps({"type": "input", "seq": seq, "tick": 0, "action": action})
                )
                while True:
                    msg = json.loads(await ws.recv())
                    if msg["type"] == "observation" and (msg["ack_seq"] or 0) >= seq:
                        samples.append(time.perf_counter() - t0)
                        break
    finally:
        srv.close()
    a = np.array(samples) * 1e3
    p50, p99 = np.percentile(a, [50, 99])
    print(
        f"input-to-state latency, realtime 50 Hz, loopback, {len(a)} samples, "
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"
    )
    print(
        f"  p50 {p50:.2f} ms   p99 {p99:.2f} ms   max {a.max():.2f} ms   "
        "(target p99 <= 25 ms: one tick + 5 ms)"
    )


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=400)
    asyncio.run(main(ap.parse_args()))
