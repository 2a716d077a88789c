"""The metronome: wake-ups never early, in order, safe to cancel; phases spread.

No assertion here is about how precise the wake-ups are (that is a figure of
benchmarks/bench_server_realtime.py, on a shared machine); these check what
must hold however loaded the machine is.
"""

from __future__ import annotations

import asyncio
import contextlib
import heapq
import math
import time

import pytest

from server.metronome import PHASES, Metronome


@pytest.fixture
def metronome() -> Metronome:
    m = Metronome()
    m.start()
    yield m  # type: ignore[misc]
    m.stop()


def test_wakes_never_before_due_and_in_order(metronome: Metronome) -> None:
    woke: list[tuple[int, float, float]] = []

    async def sleeper(i: int, due: float) -> None:
        await metronome.sleep_until(due)
        woke.append((i, due, time.monotonic()))

    async def go() -> None:
        t0 = time.monotonic() + 0.01
        # asked out of order, some at the same instant
        dues = [t0 + 0.004, t0, t0 + 0.002, t0, t0 + 0.006]
        await asyncio.gather(*(sleeper(i, d) for i, d in enumerate(dues)))

    asyncio.run(go())
    assert len(woke) == 5
    assert all(now >= due for _, due, now in woke)
    # by due time; equal instants in the order they were asked (1 before 3)
    assert [i for i, _, _ in woke] == [1, 3, 2, 0, 4]


def test_a_past_instant_returns_at_once(metronome: Metronome) -> None:
    async def go() -> float:
        t = time.monotonic()
        await metronome.sleep_until(t - 1.0)
        return time.monotonic() - t

    assert asyncio.run(go()) < 0.5  # no sleep: not the 1 s of a wrong sign


def test_a_cancelled_sleeper_does_not_disturb_the_others(metronome: Metronome) -> None:
    async def go() -> tuple[bool, float, float]:
        t0 = time.monotonic()
        doomed = asyncio.ensure_future(metronome.sleep_until(t0 + 0.01))
        kept = asyncio.ensure_future(metronome.sleep_until(t0 + 0.02))
        after = asyncio.ensure_future(metronome.sleep_until(t0 + 0.03))
        await asyncio.sleep(0)
        doomed.cancel()
        await kept
        woke = time.monotonic() - t0
        await after  # a sleeper queued after the cancelled one still wakes, in order
        return doomed.cancelled(), woke, time.monotonic() - t0

    cancelled, kept_woke, after_woke = asyncio.run(go())
    assert cancelled
    assert kept_woke >= 0.02  # never early: the cancel did not wake it
    assert kept_woke <= after_woke and after_woke >= 0.03


def test_two_event_loops_share_one_metronome(metronome: Metronome) -> None:
    import threading

    results: list[bool] = []

    def other_loop() -> None:
        async def go() -> None:
            due = time.monotonic() + 0.01
            await metronome.sleep_until(due)
            results.append(time.monotonic() >= due)

        asyncio.run(go())

    t = threading.Thread(target=other_loop)
    t.start()

    async def here() -> None:
        due = time.monotonic() + 0.015
        await metronome.sleep_until(due)
        results.append(time.monotonic() >= due)

    asyncio.run(here())
    t.join(timeout=10)
    assert results == [True, True]


def test_without_its_thread_it_sleeps_on_the_loop() -> None:
    m = Metronome()  # never started

    async def go() -> tuple[float, float]:
        due = time.monotonic() + 0.02
        await m.sleep_until(due)
        return due, time.monotonic()

    due, now = asyncio.run(go())
    assert now >= due


def test_stop_wakes_whoever_still_waits() -> None:
    m = Metronome()
    m.start()

    async def go() -> float:
        t0 = time.monotonic()
        waiting = asyncio.ensure_future(m.sleep_until(t0 + 30.0))
        await asyncio.sleep(0.01)
        m.stop()
        await asyncio.wait_for(waiting, 5.0)
        return time.monotonic() - t0

    assert asyncio.run(go()) < 5.0
    assert not m.running


def test_plan_start_spreads_schedules_over_the_period() -> None:
    m = Metronome()
    period = 0.02
    width = period / PHASES
    now = 100.0 + 3.4 * width  # within slot 3 of its period
    starts = [m.plan_start(period, now) for _ in range(2 * PHASES)]
    slots = [s for _, s in starts]
    # the first schedule takes the soonest slot not before now (4: slot 3 began
    # before now), then the next ones around the period; two rounds fill every slot twice
    assert slots[:3] == [4, 5, 6]
    assert sorted(slots) == sorted(list(range(PHASES)) * 2)
    for start, slot in starts:
        assert now <= start < now + period
        off = (start - slot * width) % period  # the slot's phase, up to rounding either side
        assert min(off, period - off) < 1e-9
    # a released slot is the one the next schedule gets
    m.release(9)
    assert m.plan_start(period, now)[1] == 9


def test_after_stop_a_sleeper_falls_back_on_its_loop() -> None:
    m = Metronome()
    m.start()
    m.stop()

    async def go() -> tuple[float, float]:
        due = time.monotonic() + 0.02
        await asyncio.wait_for(m.sleep_until(due), 5.0)  # not queued on a dead thread
        return due, time.monotonic()

    due, now = asyncio.run(go())
    assert now >= due


class _BrokenLoop:
    """A loop that cannot be called from another thread (what a bug would look like)."""

    def call_soon_threadsafe(self, *args: object) -> None:
        raise ValueError("broken")


def test_one_bad_loop_does_not_stop_the_others(
    metronome: Metronome, caplog: pytest.LogCaptureFixture
) -> None:
    async def go() -> bool:
        loop = asyncio.get_running_loop()
        t0 = time.monotonic()
        bad: asyncio.Future[None] = loop.create_future()
        with metronome._cond:  # an entry for a broken loop, due first
            entry = (t0 + 0.005, -1, _BrokenLoop(), bad)
            heapq.heappush(metronome._heap, entry)  # type: ignore[arg-type]
            metronome._cond.notify()
        await asyncio.wait_for(metronome.sleep_until(t0 + 0.02), 5.0)
        await asyncio.wait_for(metronome.sleep_until(t0 + 0.03), 5.0)
        # the broken loop's wake-up is not left counted as handed over, due for ever
        after = metronome.next_due()
        bad.cancel()
        return metronome.running and after == math.inf

    assert asyncio.run(go())
    assert "could not wake" in caplog.text


def test_realtime_busy_while_a_schedule_holds_a_phase_slot() -> None:
    m = Metronome()  # not started: the slots are plain bookkeeping
    assert not m.realtime_busy
    _, a = m.plan_start(0.02, 100.0)
    _, b = m.plan_start(0.02, 100.0)
    assert m.realtime_busy
    m.release(a)
    assert m.realtime_busy  # the other schedule still runs
    m.release(b)
    assert not m.realtime_busy


def _block_until_handed_over(metronome: Metronome, due: float) -> None:
    """Hold the loop thread (as a long callback would) until ``due`` has left the heap."""
    give_up = time.monotonic() + 10.0
    while metronome.next_due() == due and time.monotonic() < give_up:
        time.sleep(0.0005)  # releases the GIL: the metronome's thread hands the wake-up over
    assert metronome.next_due() != due, "the metronome never handed the wake-up over"


@pytest.mark.parametrize("cancel", [False, True])
def test_a_wake_up_handed_over_is_due_until_its_sleeper_resumes(
    metronome: Metronome, cancel: bool
) -> None:
    async def go() -> tuple[float, float]:
        due = time.monotonic() + 0.005
        sleeper = asyncio.ensure_future(metronome.sleep_until(due))
        await asyncio.sleep(0)  # in the heap
        _block_until_handed_over(metronome, due)
        handed = metronome.next_due()  # out of the heap, its tick not yet run
        if cancel:
            sleeper.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await sleeper
        return handed, metronome.next_due()

    handed, after = asyncio.run(go())
    assert handed == -math.inf
    assert after == math.inf  # nothing left behind, cancelled or not
