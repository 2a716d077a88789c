"""Through-the-server tournaments (``--via``): trials per second against in-process.

Starts ``arena serve`` in a process of its own on a free loopback port, plays
the same tournament in-process (1 worker) and through the server (``--via``,
1, 2 and 4 matches at a time), prints the trials per second of each, the ratios,
and whether the outcomes are identical (they must be).
Run: .venv/bin/python benchmarks/bench_via.py [--sets N] [--trials T]
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

from tournament.plan import TournamentSpec
from tournament.runner import run_tournament
from tournament.store import Records

REPO = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def start_server(db: Path) -> tuple[subprocess.Popen[bytes], str]:
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "arena_cli.main", "serve", "--port", str(port), "--db", str(db),
         "--no-exhibition", "--log-level", "warning"],
        cwd=REPO,
    )  # fmt: skip
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"{url}/api/health", timeout=1).status_code == 200:
                return proc, url
        except httpx.HTTPError:
            time.sleep(0.1)
    proc.kill()
    raise SystemExit("the server did not start")


def timed(
    spec: TournamentSpec, db: Path, workers: int, via: str | None
) -> tuple[float, list[tuple[str, ...]]]:
    with Records(db) as rec:
        start = time.perf_counter()
        run_tournament("bench", spec, rec, workers=workers, progress=False, via=via)
        elapsed = time.perf_counter() - start
        return elapsed, [s.outcomes for s in rec.sets_of("bench")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sets", type=int, default=4, help="sets per pairing (default 4)")
    ap.add_argument("--trials", type=int, default=5, help="trials per set (default 5)")
    args = ap.parse_args()
    spec = TournamentSpec(("feint", "corner"), ("hag",), args.sets, args.trials, seed=1)
    n = spec.total_trials
    print(
        f"{n} trials: {len(spec.pairings)} pairings x {spec.sets} sets x {spec.trials} trials;"
        f" {os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        proc, url = start_server(d / "server.sqlite3")
        try:
            local, want = timed(spec, d / "local.sqlite3", 1, None)
            via = {w: timed(spec, d / f"via{w}.sqlite3", w, url) for w in (1, 2, 4)}
        finally:
            proc.terminate()
            proc.wait(timeout=15)
    print(f"in-process, 1 worker:        {local:7.2f} s  {n / local:7.1f} trials/s")
    for w, (t, _) in via.items():
        print(f"--via, {w} match(es) at a time: {t:7.2f} s  {n / t:7.1f} trials/s")
    one = via[1][0]
    print(f"--via (1 at a time) vs in-process: {local / one:.3f}x the throughput")
    print(f"--via 2 vs 1 at a time: {one / via[2][0]:.2f}x; 4 vs 1: {one / via[4][0]:.2f}x")
    print(f"identical outcomes: {all(got == want for _, got in via.values())}")


if __name__ == "__main__":
    main()
