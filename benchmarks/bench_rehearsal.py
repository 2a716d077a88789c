"""The dress rehearsal at the paper's scale, and the same server's tick lateness without pages.

    .venv/bin/python benchmarks/bench_rehearsal.py [--participants 30] [--browsers 10]
        [--protocol studies/paper2013.toml] [--baseline-s 120] [--out DIR] [--pin]

1. Without pages: ``arena serve --study`` (as the rehearsal starts it) plays ``--browsers``
   realtime matches at once with in-process agents in both seats, the same pairings the
   pages play (human-model strikers against HAG, BIS against the human-model keeper), for
   ``--baseline-s``; realtime tick lateness from ``GET /api/stats``.
2. The rehearsal (tournament/rehearsal.py): ``--participants`` people-like participants
   through ``--browsers`` headless Chromium pages at once, then the records checked and the
   report written. Its lateness over the whole run, from the same route.

``--pin`` makes it fair to the server: in a lab each page is on its own machine, here the
pages would share the server's cores. The server (in both runs) is pinned to the first CPU
and the pages (this process, Playwright's driver, Chromium) to the others.

Target (issue 22): the rehearsal's p99 within 2 ms of the server without pages, and the
records exactly the trials the protocol asks for. Prints both, the load average before and
after, and the check.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import httpx

from tournament.rehearsal import cpu_seconds, rehearse, start_server, stop_server


def baseline(
    protocol: Path, matches: int, seconds: float, tmp: Path, cpus: set[int] | None
) -> dict[str, float]:
    proc, url = start_server(protocol, tmp / "baseline.sqlite3", None, tmp / "baseline.log", cpus)
    try:
        with httpx.Client(base_url=url, timeout=30) as http:
            for i in range(matches):
                striker, keeper = ("bis", f"human-keeper:{i}") if i % 6 == 0 else (
                    f"human-model:{i}", "hag"
                )  # fmt: skip
                spec = {
                    "trials": 1000,
                    "clock": "realtime",
                    "striker": {"kind": "agent", "agent": striker},
                    "keeper": {"kind": "agent", "agent": keeper},
                }
                r = http.post("/api/matches", json=spec)
                r.raise_for_status()
            http.post("/api/stats/reset")
            cpu0 = cpu_seconds(proc.pid)
            time.sleep(seconds)
            stats: dict[str, float] = http.get("/api/stats").json()
            cpu = cpu_seconds(proc.pid) - cpu0
            stats["server_cores"] = cpu / seconds
            stats["server_us_per_tick"] = 1e6 * cpu / stats["ticks"] if stats.get("ticks") else 0.0
            return stats
    finally:
        stop_server(proc)


def lateness(s: dict[str, float]) -> str:
    def v(k: str) -> float:
        return s.get(k, float("nan"))

    return (
        f"    p50 {v('p50_ms'):.3f} ms  p99 {v('p99_ms'):.3f} ms  p99.9 {v('p999_ms'):.3f} ms  "
        f"max {v('max_ms'):.2f} ms  ({v('ticks'):.0f} ticks)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--participants", type=int, default=30)
    ap.add_argument("--browsers", type=int, default=10)
    ap.add_argument("--protocol", type=Path, default=Path("studies/paper2013.toml"))
    ap.add_argument("--baseline-s", type=float, default=120.0)
    ap.add_argument("--out", type=Path, default=None, help="default: a temporary directory")
    ap.add_argument(
        "--pin",
        action="store_true",
        help="the server (both runs) on the first CPU, the pages (this process, Playwright, "
        "Chromium) on the others, as in a lab where each page has its own machine",
    )
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="arena-rehearsal-"))
    out = args.out or tmp / "report"
    server_cpus: set[int] | None = None
    if args.pin:
        cpus = sorted(os.sched_getaffinity(0))
        if len(cpus) < 2:
            raise SystemExit("--pin needs two CPUs at least")
        server_cpus = {cpus[0]}
        os.sched_setaffinity(0, set(cpus[1:]))  # the pages inherit it
        print(f"pinned: the server on CPU {cpus[0]}, the pages on {cpus[1:]}")
    load0 = os.getloadavg()
    base = baseline(args.protocol, args.browsers, args.baseline_s, tmp, server_cpus)
    load1 = os.getloadavg()
    line, ok = rehearse(
        args.protocol,
        tmp / "rehearsal.sqlite3",
        args.participants,
        args.browsers,
        out,
        server_cpus=server_cpus,
    )
    load2 = os.getloadavg()
    result = json.loads((out / "rehearsal.json").read_text())
    late = result["tick_lateness"]
    print(f"without pages ({args.browsers} agent matches, {args.baseline_s:.0f} s):")
    print(lateness(base))
    base_us = base.get("server_us_per_tick", float("nan"))
    cores = base.get("server_cores", float("nan"))
    print(f"    server CPU {cores:.3f} cores, {base_us:.0f} us a tick")
    print(f"    load average {load0[0]:.2f} before, {load1[0]:.2f} after")
    print(f"rehearsal: {line}")
    print(lateness(late))
    print(f"    server CPU {result['server_cpu_s'] / result['wall_s']:.3f} cores (whole run)")
    page_us = result.get("server_us_per_tick")
    if page_us is not None:
        # a page's match against the same pairing in-process: what the page adds (its
        # websocket and REST) less its model's act, which the baseline's server ran itself
        print(f"    server CPU {page_us} us a tick ({page_us - base_us:+.0f} us a page-tick)")
    print(f"    load average after (1, 5, 15 min): {', '.join(f'{v:.2f}' for v in load2)}")
    if "p99_ms" in base and "p99_ms" in late:
        d = late["p99_ms"] - base["p99_ms"]
        print(f"p99 difference: {d:+.3f} ms -> {'met' if d <= 2.0 else 'NOT met'} (target +2 ms)")
    print(f"records exact: {result['exact']} ({result['stored_data_trials']}/"
          f"{result['expected_data_trials']}); all pages done: {ok}; out: {out}")  # fmt: skip


if __name__ == "__main__":
    main()
