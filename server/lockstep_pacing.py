"""How a lockstep match of in-process agents shares the event loop with realtime matches.

Such a match never waits for inputs: left alone it would tick flat out and hold
the loop. Realtime ticks wake on the metronome's thread (server/metronome.py),
which needs the GIL to hand a wake-up to the loop: while the loop thread is
busy it gets the GIL only when the loop next blocks, or after the
interpreter's switch interval (5 ms). So lockstep work must not merely be
short, it must keep away from the instants at which realtime ticks fall due.

``LockstepPacer`` does three things, in the match runner's lockstep loop:

- ``make_room(need)``: before each tick (and before a trial's set-up, the
  biggest piece of work) wait until no realtime tick is due within ``need``,
  twice the piece's last measured cost; the loop is then idle at the due time.
  A tick the metronome has already handed to the loop but whose task has not
  run yet counts as due now (``Metronome.next_due``), so the work yields to it;
- ``slice_over(now)``: after ``LOCKSTEP_SLICE_S`` of work in a row, give the
  loop back to the other connections;
- ``give_way()``: while realtime trials run, rest ``LOCKSTEP_REST_S`` at each
  such yield (a lockstep match then takes at most a fifth of the loop).

Measured on the shared 2-core VM. In one process (benchmarks/bench_lockstep_pacing.py,
8 realtime and 2 lockstep matches of feint vs HAG): the realtime ticks due while a
lockstep callback ran fell from 32-39% (slices and rests only) to 0.6-8%. Through a
real server (bench_server_abuse.py --attacks lockstep, load 0.6-1.0): realtime p99
over quiet +3.3 ms with the due times alone (p50 0.64 ms against 0.16 quiet: the
heap was empty from the hand-over until the tick ran, so work started in exactly
that gap), +1.1 to +1.4 ms with the hand-over counted (p50 0.13 ms), at 114-125
lockstep trials a phase against 116 (docs/server.md, "Security and limits").
"""

from __future__ import annotations

import asyncio
import math
import time

from server.metronome import Metronome

LOCKSTEP_SLICE_S = 0.0005  # a lockstep match of in-process agents yields after this much work
LOCKSTEP_REST_S = 0.002  # ... and rests this long when realtime trials are running
MIN_ROOM_S = 0.0003  # room kept before the next realtime tick, at least
ROOM_MARGIN_S = 0.0002  # wait this much past a realtime tick's due time before working
SETUP_ROOM_S = 0.002  # a trial's set-up needs this much room before its cost is measured
MIN_SLEEP_S = 0.001  # the event loop's timer granularity (server/metronome.py)


class LockstepPacer:
    def __init__(self, metronome: Metronome, longest_wait_s: float) -> None:
        self.metronome = metronome
        self.longest_wait_s = longest_wait_s  # make_room gives up after this (a control period)
        self.tick_room = MIN_ROOM_S
        self.setup_room = SETUP_ROOM_S
        self.since = time.monotonic()  # the start of the current slice of work

    async def give_way(self) -> None:
        """Yield the loop; rest while realtime trials run."""
        await asyncio.sleep(LOCKSTEP_REST_S if self.metronome.realtime_busy else 0.0)
        self.since = time.monotonic()

    async def slice_over(self, now: float) -> bool:
        """After ``LOCKSTEP_SLICE_S`` of work since the slice began, give way; whether it did."""
        if now - self.since <= LOCKSTEP_SLICE_S:
            return False
        await self.give_way()
        return True

    async def make_room(self, need: float) -> bool:
        """Wait until no realtime tick falls due within ``need`` s (at most ``longest_wait_s``);
        whether it waited."""
        clock, next_due = time.monotonic, self.metronome.next_due
        now = clock()
        if next_due() - now >= need:
            return False
        give_up = now + self.longest_wait_s
        while (now := clock()) < give_up and (gap := next_due() - now) < need:
            if gap == -math.inf:
                # A wake-up handed to the loop whose tick has not run yet: it runs
                # within an iteration or two, so yield rather than sleep.
                await asyncio.sleep(0)
                continue
            # Never less than the loop's timer granularity: uvloop counts whole
            # milliseconds and may fire early, so a shorter sleep spun the loop (and
            # kept the GIL from the metronome) through the very due time it waits out.
            await asyncio.sleep(max(gap + ROOM_MARGIN_S, MIN_SLEEP_S))
        self.since = clock()
        return True

    def measured_tick(self, cost: float) -> None:
        self.tick_room = max(MIN_ROOM_S, 2.0 * cost)

    def measured_setup(self, cost: float) -> None:
        self.setup_room = max(MIN_ROOM_S, 2.0 * cost)
