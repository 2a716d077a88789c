"""Lockstep pacing (server/lockstep_pacing.py): work waits for room before a realtime tick."""

from __future__ import annotations

import asyncio
import time

from server.lockstep_pacing import LOCKSTEP_SLICE_S, MIN_ROOM_S, LockstepPacer
from server.metronome import Metronome


def test_no_realtime_tick_due_means_no_wait() -> None:
    async def main() -> bool:
        pacer = LockstepPacer(Metronome(), longest_wait_s=1.0)
        return await pacer.make_room(0.005)

    assert asyncio.run(main()) is False


def test_work_waits_until_the_realtime_tick_due_within_its_room_has_passed() -> None:
    async def main() -> tuple[bool, float, float, bool]:
        metronome = Metronome()
        metronome.start()
        try:
            due = time.monotonic() + 0.004
            realtime = asyncio.create_task(metronome.sleep_until(due))
            await asyncio.sleep(0)  # the realtime sleeper is in the metronome's heap
            assert metronome.next_due() == due
            pacer = LockstepPacer(metronome, longest_wait_s=5.0)
            waited = await pacer.make_room(0.050)  # the tick is due well within 50 ms
            resumed = time.monotonic()
            await realtime
            return waited, due, resumed, realtime.done()
        finally:
            metronome.stop()

    waited, due, resumed, realtime_done = asyncio.run(main())
    assert waited and resumed > due and realtime_done


def test_a_slice_ends_after_its_budget_and_the_room_follows_the_measured_cost() -> None:
    async def main() -> tuple[bool, bool]:
        pacer = LockstepPacer(Metronome(), longest_wait_s=1.0)
        fresh = await pacer.slice_over(pacer.since)
        over = await pacer.slice_over(pacer.since + 2 * LOCKSTEP_SLICE_S)
        return fresh, over

    assert asyncio.run(main()) == (False, True)
    pacer = LockstepPacer(Metronome(), longest_wait_s=1.0)
    pacer.measured_tick(0.00001)
    assert pacer.tick_room == MIN_ROOM_S
    pacer.measured_setup(0.004)
    assert pacer.setup_room == 0.008


def test_work_waits_for_a_handed_over_realtime_tick_to_run() -> None:
    """The metronome has popped the wake-up and queued it on the loop: the realtime
    task runs before lockstep work does, though nothing is left in the heap."""

    async def main() -> list[str]:
        metronome = Metronome()
        metronome.start()
        order: list[str] = []
        try:
            due = time.monotonic() + 0.005

            async def realtime() -> None:
                await metronome.sleep_until(due)
                order.append("realtime")

            task = asyncio.create_task(realtime())
            await asyncio.sleep(0)  # in the heap
            give_up = time.monotonic() + 10.0
            while metronome.next_due() == due and time.monotonic() < give_up:
                time.sleep(0.0005)  # the loop busy, as in a long callback: the hand-over queues
            await LockstepPacer(metronome, longest_wait_s=5.0).make_room(MIN_ROOM_S)
            order.append("lockstep")
            await task
        finally:
            metronome.stop()
        return order

    assert asyncio.run(main()) == ["realtime", "lockstep"]
