"""Real-time factor of a lockstep agent-vs-agent match over the network.

    .venv/bin/python benchmarks/bench_server_lockstep.py [--trials 5] [--rounds 2]
        [--loops uvloop,asyncio]

Server, striker and keeper are three processes: ``arena serve`` and two
``arena agent`` clients (feint, HAG) over loopback websockets. Real-time factor
= simulated seconds played / wall-clock seconds from the start of the match
(both seats joined) to its end. Target: 50x or faster.

Each event loop named in ``--loops`` (``--loop`` of both commands) plays one
match per round, alternately, so their figures come from the same minutes of a
shared machine. The match is not polled while it plays (that loaded the server
it measured): its start is seen by polling while it waits for its seats, its
end is the server's ``ended_at``, read once the clients have exited.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import httpx

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from server_process import CHECKOUT, ServerProcess


def one_match(trials: int, loop: str) -> tuple[float, float, dict[str, object]]:
    """(simulated s, wall s, final MatchInfo) of one feint-vs-hag lockstep match."""
    srv = ServerProcess(["--loop", loop])
    procs: list[subprocess.Popen[str]] = []
    try:
        m = srv.create(
            trials=trials,
            clock="lockstep",
            seed=0,
            striker={"kind": "remote_agent", "agent": "feint"},
            keeper={"kind": "remote_agent", "agent": "hag"},
        )
        url = srv.ws(str(m["id"]))
        seats: dict[str, dict[str, str]] = m["seats"]  # type: ignore[assignment]
        procs = [
            subprocess.Popen(
                [sys.executable, "-m", "arena_cli.main", "agent", "--agent", agent, "--role", role,
                 "--url", url, "--token", seats[role]["token"], "--json", "-", "--loop", loop],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                cwd=CHECKOUT,
                text=True,
            )
            for agent, role in (("feint", "striker"), ("hag", "keeper"))
        ]  # fmt: skip
        with httpx.Client(base_url=srv.http) as http:
            deadline = time.monotonic() + 60.0
            while True:
                info = http.get(f"/api/matches/{m['id']}").json()
                if info["status"] != "waiting":
                    break
                for p in procs:
                    if p.poll() is not None:
                        raise RuntimeError(f"an agent exited before the match began: {_err(p)}")
                if time.monotonic() > deadline:
                    raise RuntimeError("the match did not begin within 60 s")
                time.sleep(0.002)
            t0 = time.time()  # the server's ended_at is time.time() too
            outs = []
            for p in procs:
                out, err = p.communicate(timeout=600)
                if p.returncode != 0:
                    raise RuntimeError(f"an agent failed ({p.returncode}): {err.strip()}")
                outs.append(json.loads(out))
            info = http.get(f"/api/matches/{m['id']}").json()
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        srv.close()
    if info["end_reason"] != "set complete" or any(len(o["trials"]) != trials for o in outs):
        raise RuntimeError(f"the match did not complete: {info['end_reason']}")
    simulated = sum(r["duration_s"] for r in info["results"])
    return simulated, info["ended_at"] - t0, info


def _err(p: subprocess.Popen[str]) -> str:
    _, err = p.communicate(timeout=10)
    return f"exit status {p.returncode}: {err.strip()[-2000:]}"


def main(args: argparse.Namespace) -> None:
    loops = args.loops.split(",")
    factors: dict[str, list[float]] = {loop: [] for loop in loops}
    print(
        f"lockstep over the network: feint vs hag, {args.trials} trials a match, "
        f"3 processes, {os.cpu_count()} cores"
    )
    for r in range(args.rounds):
        for loop in loops:
            load = os.getloadavg()[0]
            simulated, wall, info = one_match(args.trials, loop)
            factors[loop].append(simulated / wall)
            ticks = simulated / 0.02  # 50 Hz control
            print(
                f"  round {r + 1} --loop {loop:7s}: simulated {simulated:.1f} s in {wall:.2f} s "
                f"wall: real-time factor {simulated / wall:5.1f}x, "
                f"{ticks / wall:5.0f} ticks/s, {wall / ticks * 1e6:5.0f} us a tick; "
                f"misses {info['misses']}; load average {load:.2f}"
            )
    for loop, f in factors.items():
        print(
            f"  --loop {loop}: median real-time factor {statistics.median(f):.1f}x over "
            f"{len(f)} matches (target >= 50x)"
        )


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=2, help="matches per event loop")
    ap.add_argument("--loops", default="uvloop,asyncio", help="comma-separated --loop values")
    main(ap.parse_args())
