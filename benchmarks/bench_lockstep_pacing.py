"""How often lockstep agent matches stand in the way of realtime ticks (in one process).

    .venv/bin/python benchmarks/bench_lockstep_pacing.py [--lockstep 2] [--seconds 10]
        [--loop asyncio|uvloop]

8 realtime matches (feint vs HAG, 50 Hz) and ``--lockstep`` lockstep matches of
in-process agents run on one ``MatchHub`` with the server's runtime tuning
(``server.app.tune_runtime``), no sockets. Every realtime wake-up asked of the
metronome is logged with its due time, and every event-loop callback that steps a
lockstep match with its start and end (``time.monotonic``). It prints the share of
realtime due times that fell inside a lockstep callback, and by how much such a
callback outlasted the due time: the lateness the lockstep matches cause, apart from
what the machine's own load causes (which the lateness figures include).
Run it at two commits with ``PYTHONPATH`` to compare (server/lockstep_pacing.py).
It runs on asyncio's own loop, whose callbacks it can time; the server runs on uvloop
(timers in whole milliseconds): ``--loop uvloop`` runs on it, with the lateness and
lockstep figures only. ``bench_server_abuse.py --attacks lockstep`` measures the same
through a real server.
"""

from __future__ import annotations

import argparse
import asyncio
import asyncio.events
import bisect
import os
import tempfile
import time
from collections.abc import Coroutine
from pathlib import Path
from typing import Any

import numpy as np

from arena_core.protocol import Clock, MatchCreate, SeatKind, SeatSpec
from server.app import tune_runtime
from server.hub import MatchHub
from server.match_rules import MatchRules
from server.metronome import Metronome
from server.records import Records
from server.settings import ServerSettings

SPANS: list[tuple[float, float]] = []  # (start, end) of callbacks stepping a lockstep match
DUES: list[float] = []
LOCKSTEP_TASKS: set[str] = set()
LOCKSTEP_TICKS = [0]  # ticks the lockstep matches played


def instrument() -> None:
    run = asyncio.events.Handle._run
    sleep_until = Metronome.sleep_until

    def timed_run(self: asyncio.events.Handle) -> None:
        task = getattr(self._callback, "__self__", None)  # type: ignore[attr-defined]
        if isinstance(task, asyncio.Task) and task.get_name() in LOCKSTEP_TASKS:
            t0 = time.monotonic()
            run(self)
            SPANS.append((t0, time.monotonic()))
        else:
            run(self)

    def logged_sleep(self: Metronome, due: float) -> Coroutine[Any, Any, None]:
        DUES.append(due)
        return sleep_until(self, due)

    tick = MatchRules.tick

    def counted_tick(self: MatchRules, *args: Any) -> Any:
        if self.lockstep:
            LOCKSTEP_TICKS[0] += 1
        return tick(self, *args)

    asyncio.events.Handle._run = timed_run  # type: ignore[method-assign]
    Metronome.sleep_until = logged_sleep  # type: ignore[method-assign]
    MatchRules.tick = counted_tick  # type: ignore[method-assign]


async def main(args: argparse.Namespace) -> None:
    records = Records(Path(tempfile.mkdtemp(prefix="arena-pacing-")) / "bench.sqlite3")
    records.open()
    hub = MatchHub(ServerSettings(static_dir=None, exhibition=False), records)
    tune_runtime()
    hub.start()

    def agent(name: str) -> SeatSpec:
        return SeatSpec(kind=SeatKind.AGENT, agent=name)

    for i in range(8):
        spec = MatchCreate(
            trials=1000, seed=i, intermission_s=0.5, striker=agent("feint"), keeper=agent("hag")
        )
        hub.create(spec)
    for _ in range(args.lockstep):
        spec = MatchCreate(
            clock=Clock.LOCKSTEP, trials=1000, striker=agent("feint"), keeper=agent("hag")
        )
        LOCKSTEP_TASKS.add(f"match {hub.create(spec).id}")
    await asyncio.sleep(2.0)  # warm up
    hub.stats.clear()
    SPANS.clear()
    DUES.clear()
    LOCKSTEP_TICKS[0] = 0
    load0 = os.getloadavg()[0]
    await asyncio.sleep(args.seconds)
    end = time.monotonic()
    played = LOCKSTEP_TICKS[0]
    late = hub.stats.summary()
    spans = sorted(SPANS)
    starts = [a for a, _ in spans]
    dues = [d for d in DUES if d < end - 0.05]
    hits = []
    for due in dues:
        i = bisect.bisect_right(starts, due) - 1
        if i >= 0 and spans[i][1] > due:
            hits.append(spans[i][1] - due)
    held = np.array([b - a for a, b in spans] or [0.0]) * 1e3
    by = np.array(hits or [0.0]) * 1e3
    print(
        f"8 realtime + {args.lockstep} lockstep matches, {args.seconds:.0f} s; load average "
        f"{load0:.2f} before, {os.getloadavg()[0]:.2f} after\n"
        f"  realtime lateness p50 {late.get('p50_ms', 0.0):.3f} ms, "
        f"p99 {late.get('p99_ms', 0.0):.3f} ms ({late.get('ticks', 0):.0f} ticks)\n"
        f"  realtime due times inside a lockstep callback: {len(hits)} of {len(dues)} "
        f"({100 * len(hits) / max(1, len(dues)):.1f}%), outlasted by p50 "
        f"{np.percentile(by, 50):.2f} ms, p99 {np.percentile(by, 99):.2f} ms\n"
        f"  lockstep callbacks: {len(spans)}, p99 {np.percentile(held, 99):.2f} ms, "
        f"max {held.max():.2f} ms\n"
        f"  lockstep ticks played: {played} ({played / args.seconds:.0f} a second)"
    )
    await hub.shutdown()
    records.close()


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--lockstep", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument(
        "--loop",
        choices=("asyncio", "uvloop"),
        default="asyncio",
        help="uvloop: the server's loop (its callbacks cannot be timed: lateness figures only)",
    )
    a = ap.parse_args()
    instrument()
    if a.loop == "uvloop":
        import uvloop

        uvloop.run(main(a))
    else:
        asyncio.run(main(a))
