"""Real-time factor of a lockstep agent-vs-agent match over the network.

    .venv/bin/python benchmarks/bench_server_lockstep.py [--trials 10]

Server, striker and keeper are three processes: ``arena serve`` and two
``arena agent`` clients (feint, HAG) over loopback websockets. Real-time factor
= simulated seconds played / wall-clock seconds from the start of the match to
its end. Target: 50x or faster.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import httpx

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from server_process import CHECKOUT, ServerProcess


def main(args: argparse.Namespace) -> None:
    srv = ServerProcess()
    try:
        m = srv.create(
            trials=args.trials,
            clock="lockstep",
            seed=0,
            striker={"kind": "remote_agent", "agent": "feint"},
            keeper={"kind": "remote_agent", "agent": "hag"},
        )
        url = srv.ws(str(m["id"]))
        seats = m["seats"]
        procs = [
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "server.cli",
                    "agent",
                    "--agent",
                    agent,
                    "--role",
                    role,
                    "--url",
                    url,
                    "--token",
                    seats[role]["token"],
                    "--json",
                    "-",
                ],  # type: ignore[index]
                stdout=subprocess.PIPE,
                cwd=CHECKOUT,
                text=True,
            )
            for agent, role in (("feint", "striker"), ("hag", "keeper"))
        ]
        # the match starts when both have joined; time from there to its end. One
        # kept-alive HTTP connection polled every 10 ms: a new connection every few
        # milliseconds would load the server it measures.
        info = {}
        with httpx.Client(base_url=srv.http) as http:
            while True:
                info = http.get(f"/api/matches/{m['id']}").json()
                if info["status"] != "waiting":
                    break
                time.sleep(0.002)
            t0 = time.perf_counter()
            while info["status"] != "ended":
                time.sleep(0.01)
                info = http.get(f"/api/matches/{m['id']}").json()
            wall = time.perf_counter() - t0
        outs = [json.loads(p.communicate(timeout=60)[0]) for p in procs]
    finally:
        srv.close()
    simulated = sum(r["duration_s"] for r in info["results"])
    print(
        f"lockstep over the network: {len(info['results'])} trials feint vs hag, "
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"
    )
    print(
        f"  simulated {simulated:.1f} s in {wall:.2f} s wall: real-time factor "
        f"{simulated / wall:.1f}x (target >= 50x); ticks/s {simulated / 0.02 / wall:.0f}"
    )
    print(f"  misses {info['misses']}; both clients saw {[len(o['trials']) for o in outs]} trials")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=10)
    main(ap.parse_args())
