"""Precise wake-ups for the realtime clock: one thread, sub-millisecond.

An event loop times its sleeps in whole milliseconds: asyncio passes epoll a
timeout rounded up to the millisecond, libuv (uvloop) keeps its timers in
milliseconds and may fire them up to one early. A 50 Hz schedule on
``asyncio.sleep`` therefore starts its ticks about half a millisecond off on
average and more than one in its tail, whatever the server does
(``benchmarks/bench_server_realtime.py`` measures it with a bare sleeper).

A thread waiting on a lock with a timeout is woken by the kernel's
high-resolution timers, within tens of microseconds. The metronome is one such
thread for the whole server: coroutines ask it to wake them at a
``time.monotonic()`` instant; it sleeps until the earliest one and hands every
wake-up that is due to its event loop with ``call_soon_threadsafe``. While the
thread sleeps it holds no lock and no GIL, so it costs nothing between ticks.

Ticks of different matches that fall due together run one after another, so
the last of them starts late by the work of the others. ``plan_start`` spreads
the matches' schedules over the control period: each new schedule takes the
phase (one of ``PHASES`` slots of the period) that the fewest running schedules
use, instead of the phase at which its trial happened to begin.

The clock is ``time.monotonic`` (seconds), the clock of the realtime schedule
in ``server.matches``.
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
import logging
import math
import threading
import time

Wake = tuple[float, int, asyncio.AbstractEventLoop, asyncio.Future[None]]
# Without the thread: a loop timer that fired early sleeps at least this long
# again; less would spin the loop, since uvloop's timers count whole milliseconds.
EARLY_RESLEEP_S = 0.001
log = logging.getLogger("arena.metronome")
PHASES = 16  # phase slots per control period that plan_start spreads schedules over


def _wake(futures: list[asyncio.Future[None]]) -> None:
    for fut in futures:
        if not fut.done():  # a sleeper cancelled meanwhile
            fut.set_result(None)


class Metronome:
    """Wakes coroutines at chosen ``time.monotonic()`` instants, from a thread of its own."""

    def __init__(self) -> None:
        self._heap: list[Wake] = []
        self._order = itertools.count()  # equal instants wake in the order asked
        self._cond = threading.Condition()
        self._stopped = False
        self._thread: threading.Thread | None = None
        self._phase_use = [0] * PHASES  # running schedules per phase slot
        # Wake-ups handed to their loop whose sleepers have not resumed yet: until
        # they do, their tick is due now, though it has left the heap.
        self._handed: set[asyncio.Future[None]] = set()

    def plan_start(self, period: float, now: float) -> tuple[float, int]:
        """A start time in ``[now, now + period)`` in the least used phase slot: (start, slot).

        Phases are ``start mod period``, on the ``time.monotonic()`` line, so
        schedules of the same period share one frame of reference. Give the
        slot back with ``release`` when the schedule ends.
        """
        width = period / PHASES
        base = now - (now % period)  # the start of the current period

        def start_of(slot: int) -> float:
            t = base + slot * width
            return t if t >= now else t + period

        with self._cond:  # the metronome may serve more than one event loop
            use = self._phase_use
            # the least used slot, the soonest one among equals
            slot = min(range(PHASES), key=lambda i: (use[i], start_of(i)))
            use[slot] += 1
        return start_of(slot), slot

    def release(self, slot: int) -> None:
        with self._cond:
            self._phase_use[slot] = max(0, self._phase_use[slot] - 1)

    @property
    def realtime_busy(self) -> bool:
        """Whether any realtime trial holds a phase slot now (a heuristic read, no lock)."""
        return any(self._phase_use)

    def next_due(self) -> float:
        """The earliest wake-up asked for (a realtime tick, ``time.monotonic()``), inf if none.

        -inf while a wake-up is handed to its loop and its sleeper has not resumed:
        that tick is due now, though it has left the heap. Read without the lock
        (atomic reads under the GIL): lockstep work consults it to stay clear of
        the next realtime tick (server/lockstep_pacing.py).
        """
        if self._handed:
            return -math.inf
        try:
            return self._heap[0][0]
        except IndexError:
            return math.inf

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        if self.running:
            return
        self._stopped = False
        self._thread = threading.Thread(target=self._run, name="metronome", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread; sleepers still waiting are woken at once (their tick runs early)."""
        with self._cond:
            self._stopped = True
            pending, self._heap = self._heap, []
            self._cond.notify()
        self._hand_over(pending)
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None

    async def sleep_until(self, due: float) -> None:
        """Return at ``due`` (``time.monotonic()`` seconds) or soon after; at once if past.

        Without a running metronome this falls back on ``asyncio.sleep``, with
        its millisecond granularity.
        """
        if due <= time.monotonic():
            return
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[None] = loop.create_future()
        with self._cond:
            queued = self.running and not self._stopped
            if queued:
                heapq.heappush(self._heap, (due, next(self._order), loop, fut))
                if self._heap[0][3] is fut:  # a new earliest wake-up: re-time the thread's sleep
                    self._cond.notify()
        if queued:
            try:
                await fut
            finally:
                with self._cond:
                    self._handed.discard(fut)
            return
        while (delay := due - time.monotonic()) > 0:
            await asyncio.sleep(max(delay, EARLY_RESLEEP_S))

    def _run(self) -> None:
        try:
            self._serve_wakeups()
        except BaseException:
            log.exception("the metronome stopped; realtime ticks fall back on the loop's timers")
            raise
        finally:
            # Whatever ended the thread, nobody is left waiting for it: later
            # sleepers see it stopped and sleep on their loop instead.
            with self._cond:
                self._stopped = True
                pending, self._heap = self._heap, []
            self._hand_over(pending)

    def _serve_wakeups(self) -> None:
        clock = time.monotonic
        with self._cond:
            while not self._stopped:
                if not self._heap:
                    self._cond.wait()
                    continue
                delay = self._heap[0][0] - clock()
                if delay > 0.0:
                    self._cond.wait(delay)
                    continue
                now = clock()
                due: list[Wake] = []
                while self._heap and self._heap[0][0] <= now:
                    due.append(heapq.heappop(self._heap))
                # (a sleeper cancelled meanwhile has already left: under this lock)
                self._handed.update(w[3] for w in due if not w[3].done())
                self._hand_over(due)

    def _hand_over(self, wakes: list[Wake]) -> None:
        by_loop: dict[asyncio.AbstractEventLoop, list[asyncio.Future[None]]] = {}
        for _, _, loop, fut in wakes:
            by_loop.setdefault(loop, []).append(fut)
        for loop, futures in by_loop.items():
            try:
                loop.call_soon_threadsafe(_wake, futures)
            except RuntimeError:  # a closed loop: nobody waits on it any more
                self._handed.difference_update(futures)
            except Exception:  # one bad loop must not keep the others' ticks waiting
                log.exception("could not wake %d sleepers of %r", len(futures), loop)
                self._handed.difference_update(futures)
