"""The match runner: the asyncio shell around one match's rules (``server.match_rules``).

``Match`` does the I/O the rules ask for as data: it queues their messages to
the connections' outboxes, keeps their timers on the loop (``call_later``),
hands finished trials to the record writer and, once a row is committed, tells
the rules so (``trial_recorded``). It gives the rules their clock
(``time.monotonic``) and token source (``new_token``). It takes the rules' steps in
the order they check (``MatchRules``' phases: a step out of turn raises) and owns
their timing: waiting for the seats, the agents' resets off the loop, the
intermissions, and each tick's wake-up:

- realtime: an absolute schedule on the metronome (``server/metronome.py``),
  whose phase slot spreads matches over the control period;
- lockstep: when the rules wait for inputs, a future that their ``TickDue``
  resolves; a match of in-process agents only (nothing to wait for) is played
  in the lockstep worker process (``server/lockstep_worker.py``, a subclass of
  this one), or, with ``ServerSettings.lockstep_worker`` off, here in the gaps
  between realtime ticks, a slice at a time (``lockstep_pacing.py``).

It plays a set exactly as ``arena_core.rollout.iter_set`` does, so a lockstep
match with remote agents gives the same trials as the in-process set.
"""

from __future__ import annotations

import asyncio
import logging
import secrets
import time
from collections.abc import Callable
from concurrent.futures import Future

from arena_core.protocol import (
    ClientAnnotation,
    ErrorMsg,
    Input,
    MatchCreate,
)
from arena_core.types import Role, TrialResult
from server.lockstep_pacing import LockstepPacer
from server.match_config import trial_config_for
from server.match_effects import (
    SET_COMPLETE,
    CancelTimer,
    Close,
    Frame,
    Peer,
    RecordEvent,
    RecordStart,
    RecordTrial,
    Send,
    SetTimer,
    StopMatch,
    TickDue,
    error_reason,
)
from server.match_rules import MatchRules
from server.metronome import Metronome
from server.records import Records
from server.roster import Refusal
from server.seats import Seat
from server.settings import ServerSettings
from server.tick_stats import TickStats

log = logging.getLogger("arena.match")
MAX_BEHIND_TICKS = 5  # realtime: further behind than this, re-base the schedule


def new_token() -> str:
    """A seat token, the rules' token source: 128 random bits in hex, never starting with
    "-", so ``--token T`` parses on any command line (a urlsafe token began with "-" one
    time in 64, and argparse took it for an option)."""
    return secrets.token_hex(16)


def make_rules(
    match_id: str,
    spec: MatchCreate,
    seats: dict[Role, Seat],
    settings: ServerSettings,
    created_at: float,
    keep_traces: bool,
) -> MatchRules:
    """A match's rules on the server's clock and token source (the server's and the
    lockstep worker's: server/lockstep_worker.py)."""
    config = trial_config_for(spec)
    return MatchRules(
        match_id,
        spec,
        seats,
        settings,
        config,
        created_at,
        clock=time.monotonic,
        new_token=new_token,
        keep_traces=keep_traces,
    )


class Match:
    def __init__(
        self,
        match_id: str,
        spec: MatchCreate,
        seats: dict[Role, Seat],
        settings: ServerSettings,
        records: Records,
        stats: TickStats,
        keep_traces: bool = True,
        metronome: Metronome | None = None,
    ) -> None:
        self.id = match_id
        self.records = records
        self.stats = stats
        self.metronome = metronome or Metronome()  # not started: asyncio.sleep's precision
        self.rules = make_rules(match_id, spec, seats, settings, time.time(), keep_traces)
        self.next_match: Callable[[], str | None] | None = None
        self.overruns = 0
        self._end = asyncio.Event()
        self._unpaused = asyncio.Event()  # clear while an operator holds the match paused
        self._unpaused.set()
        self._seats_changed = asyncio.Event()
        self._ready: asyncio.Future[None] | None = None
        self._timers: dict[str, asyncio.TimerHandle] = {}
        self._pending_records: list[asyncio.Future[None]] = []
        self._task: asyncio.Task[None] | None = None
        dt = self.rules.config.control_dt
        self._pacer = LockstepPacer(self.metronome, dt) if self.rules.lockstep else None

    # --- doing what the rules ask --------------------------------------------------------

    def _apply(self) -> None:
        for e in self.rules.effects():
            match e:  # the most frequent first: frames and events, every tick
                case Frame(peer, text, kind):
                    peer.frame(text, kind)
                case Send(peers, text):
                    for peer in peers:
                        peer.event(text)
                case Close(peer, code, reason):
                    peer.close(code, reason)
                case SetTimer(key, at):
                    self._set_timer(key, at)
                case CancelTimer(key):
                    if (handle := self._timers.pop(key, None)) is not None:
                        handle.cancel()
                case TickDue():
                    if (ready := self._ready) is not None and not ready.done():
                        ready.set_result(None)
                case RecordEvent(trial, tick, kind, detail):
                    self.records.add_event(self.id, trial, tick, kind, detail)
                case RecordTrial(row, result, misses):
                    fut = self.records.add_trial(row)
                    self._record_pending(self._acknowledge(fut, result, misses))
                case RecordStart():
                    self.records.start_match(self.id)
                case StopMatch():  # the rules ended the match (a seat abandoned)
                    self._end.set()
                    self._unpaused.set()

    def _record_pending(self, ack: asyncio.Future[None]) -> None:
        """Keep ``ack`` until it is done, and only the writes not acknowledged yet: a done one
        kept its Task, coroutine and Context for the match's life (a 1000-trial match held
        1000 of them; issue 23's fuzz run, docs/server.md "Memory")."""
        self._pending_records = [f for f in self._pending_records if not f.done()]
        self._pending_records.append(ack)

    def _set_timer(self, key: str, at: float) -> None:
        old = self._timers.pop(key, None)
        if old is not None:
            old.cancel()
        loop = asyncio.get_running_loop()
        self._timers[key] = loop.call_later(max(0.0, at - time.monotonic()), self._fire, key)

    def _fire(self, key: str) -> None:
        self._timers.pop(key, None)
        self.rules.timer_fired(key, time.monotonic())
        self._apply()

    def _acknowledge(
        self, fut: Future[None], result: TrialResult, misses: dict[str, int]
    ) -> asyncio.Future[None]:
        async def ack() -> None:
            try:
                await asyncio.wrap_future(fut)
            except Exception:
                log.exception("trial %d of %s was not recorded", result.index, self.id)
                return
            self.rules.trial_recorded(result, misses)
            self._apply()

        return asyncio.ensure_future(ack())

    # --- what connections call (server/connections.py) --------------------------------

    def join_seat(
        self,
        role: Role,
        token: str | None,
        peer: Peer,
        name: str,
        with_state: bool,
        observations: bool = True,
    ) -> Refusal | bool:
        """Seat ``peer`` as ``role`` if ``token`` is right: resumed, or why not (nothing sent)."""
        got = self.rules.join_seat(role, token, peer, name, with_state, observations)
        self._apply()
        if not isinstance(got, Refusal):
            self._seats_changed.set()
        return got

    def spectators_full(self) -> str | None:
        """Why one more spectator cannot watch (the worker's match counts its joining too)."""
        return self.rules.roster.spectators_full()

    def watch(self, peer: Peer) -> None:
        """Add a spectator (admitted by the caller): its welcome is queued."""
        self.rules.add_spectator(peer)
        self._apply()

    def unwatch(self, peer: Peer) -> None:
        self.rules.remove_spectator(peer)

    def leave_seat(self, role: Role, peer: Peer) -> None:
        """The connection dropped: neutral at once, the seat kept for the grace period."""
        self.rules.leave_seat(role, peer, time.monotonic())
        self._apply()

    def release_seat(self, role: Role, peer: Peer, reason: str) -> None:
        """The player left on purpose (``leave``, or a normal close): free the seat at once."""
        self.rules.release_seat(role, peer, reason, time.monotonic())
        self._apply()

    def take_input(self, role: Role, msg: Input, now: float) -> ErrorMsg | None:
        err = self.rules.take_input(role, msg, now)
        self._apply()
        return err

    def take_annotation(self, role: Role, msg: ClientAnnotation, now: float) -> ErrorMsg | None:
        return self.rules.take_annotation(role, msg, now)

    def concede(self, role: Role, now: float) -> ErrorMsg | None:
        """``role`` gives the trial in play up; the loop ends it at its next tick."""
        err = self.rules.concede(role, now)
        self._apply()
        return err

    # --- what the operator calls (server/operator_api.py) ---------------------------------

    @property
    def paused(self) -> bool:
        return self.rules.paused

    def pause(self, note: str = "") -> str | None:
        """Hold the match: no tick is played and no trial starts until ``resume``."""
        why = self.rules.pause(time.monotonic(), note)
        if why is None:
            self._unpaused.clear()
        self._apply()
        return why

    def resume(self) -> str | None:
        why = self.rules.resume(time.monotonic())
        if why is None:
            self._unpaused.set()
        self._apply()
        return why

    async def _while_paused(self) -> bool:
        """Wait out an operator's pause; whether it waited (the schedule starts again)."""
        if self._unpaused.is_set():
            return False
        await self._unpaused.wait()
        return True

    # --- lifecycle ------------------------------------------------------------------------

    def start(self) -> None:
        self._task = asyncio.get_running_loop().create_task(self._run(), name=f"match {self.id}")

    def end(self, reason: str) -> None:
        """Stop the match at once (an unfinished trial is not recorded)."""
        self.rules.end(reason)
        self._end.set()
        self._apply()

    async def wait_done(self) -> None:
        if self._task is not None:
            await asyncio.shield(self._task)

    async def _run(self) -> None:
        try:
            await self._play_set()
        except Exception as e:
            log.exception("match %s failed", self.id)
            self.rules.end(error_reason(e))  # the first reason stays
        finally:
            await self._finish()

    async def _play_set(self) -> None:
        rules = self.rules
        while rules.waiting_for_seats:
            self._seats_changed.clear()
            waiter = asyncio.ensure_future(self._seats_changed.wait())
            ender = asyncio.ensure_future(self._end.wait())
            await asyncio.wait((waiter, ender), return_when=asyncio.FIRST_COMPLETED)
            waiter.cancel()
            ender.cancel()
            if self._end.is_set():
                return
        resets = rules.begin()
        self._apply()
        for reset in resets:
            # Off the event loop: a reset may build the agent's model (BIS: 5-20 ms
            # of numpy), which on the loop would stall every other match's ticks.
            await asyncio.to_thread(reset)
        while (i := rules.next_trial()) is not None:
            if rules.intermission_s > 0 and await self._sleep_or_end(rules.intermission_s):
                return
            await self._while_paused()
            if self._end.is_set():
                return
            await self._play_trial(i)

    async def _sleep_or_end(self, seconds: float) -> bool:
        try:
            await asyncio.wait_for(self._end.wait(), seconds)
        except TimeoutError:
            return False
        return True

    async def _finish(self) -> None:
        rules = self.rules
        ended_at = time.time()
        if self._pending_records:  # every trial played is stored before the match says ended
            await asyncio.gather(*self._pending_records, return_exceptions=True)
        reason = rules.finish(ended_at)
        rules.set_end()
        self._apply()
        nxt = None
        if self.next_match is not None and reason == SET_COMPLETE:
            try:
                nxt = self.next_match()
            except Exception:
                log.exception("could not start the next match after %s", self.id)
        try:
            ended = self.records.end_match(self.id, rules.ended_at or time.time(), reason)
            await asyncio.wrap_future(ended)
        except Exception:
            log.exception("could not record the end of %s", self.id)
        rules.match_end(nxt)
        self._apply()
        for handle in self._timers.values():
            handle.cancel()
        self._timers.clear()

    # --- one trial ------------------------------------------------------------------------

    async def _play_trial(self, index: int) -> None:
        if self.rules.lockstep:
            await self._run_trial(index, None)
            return
        # Realtime: the trial's schedule takes the least used phase slot of the
        # control period (server/metronome.py), and its set-up (a new field, the
        # agents' start, the first frames) runs at that slot's instant too, not
        # at whatever moment the intermission ended: set-up is the biggest burst
        # of work a match makes, and in another match's slot it made its ticks late.
        metronome = self.metronome
        start, slot = metronome.plan_start(self.rules.config.control_dt, time.monotonic())
        try:
            await metronome.sleep_until(start)
            await self._run_trial(index, start)
        finally:
            metronome.release(slot)

    async def _run_trial(self, index: int, start: float | None) -> None:
        """Play one trial; ``start`` is the realtime schedule's tick 0, None in lockstep."""
        rules, pacer = self.rules, self._pacer
        # The clock of the schedule and of the inputs' arrival (connections.py) is
        # time.monotonic, not loop.time: under uvloop the latter counts whole
        # milliseconds. Ticks wake on the metronome (server/metronome.py), whose
        # thread is precise to tens of microseconds where loop timers are not.
        clock = time.monotonic
        if pacer is not None:  # the set-up (a new field, the agents' start) is work too
            await pacer.give_way()
            await pacer.make_room(pacer.setup_room)
        began = clock()
        trial = rules.start_trial(index)
        self._apply()
        ended = self._end.is_set
        if start is None:
            assert pacer is not None
            pacer.measured_setup(clock() - began)
            # A match of in-process agents never waits for inputs: it works in the gaps
            # between realtime ticks, a slice at a time (server/lockstep_pacing.py).
            while not trial.done and not ended():
                if await self._while_paused():
                    continue
                if await self._await_inputs(clock()):
                    pacer.since = clock()
                else:
                    await pacer.slice_over(clock())
                    await pacer.make_room(pacer.tick_room)
                    # A seat that joined meanwhile: await its answer to the welcome's tick.
                    if await self._await_inputs(clock()):
                        pacer.since = clock()
                now = clock()
                rules.tick(trial, now)
                self._apply()
                pacer.measured_tick(clock() - now)
        else:
            dt = self.rules.config.control_dt
            sleep_until = self.metronome.sleep_until
            k = 0
            while not trial.done and not ended():
                if await self._while_paused():
                    start = clock() - k * dt  # the trial's clock stood still meanwhile
                    continue
                k += 1
                due = start + k * dt
                await sleep_until(due)
                now = clock()
                late = now - due
                self.stats.lateness(late)
                if late > MAX_BEHIND_TICKS * dt:
                    start = now - k * dt
                    self.overruns += 1
                rules.tick(trial, now)
                self._apply()
        if trial.done:
            if pacer is not None:  # the agents' end of trial, the row handed to the writer
                await pacer.make_room(pacer.setup_room)
            rules.trial_over(trial)
            self._apply()

    async def _await_inputs(self, now: float) -> bool:
        """Lockstep: wait for the rules' ``TickDue`` if they wait for inputs; whether they did."""
        if not self.rules.needs_inputs(now):
            return False
        fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self._ready = fut
        self._apply()  # the deadline timer
        try:
            await fut
        finally:
            self._ready = None
        return True
