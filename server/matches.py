"""The match runtime: one asyncio task drives a set of ``PenaltyTrial`` tick by tick.

``Match.run`` waits until every open seat has joined, resets the in-process
agents once for the set (``agent_seed``) and plays ``trials`` trials with
``trial_seed``, exactly as ``arena_core.rollout.iter_set`` does, so a lockstep
match with remote agents gives the same trials as the in-process set.

Each tick (``_tick``): in-process agents act on their observation, open seats
give the input their clock allows (``Seat.action_for_tick``), the trial steps,
events and the next tick's frames go into every client's outbox. Nothing in a
tick awaits a client. The realtime clock sleeps to an absolute schedule; the
lockstep clock waits on a future that the last expected input (or the
deadline timer, or a disconnection) resolves. A finished trial goes to the
record writer; its ``trial_recorded`` event is sent when the row is committed.
"""

from __future__ import annotations

import asyncio
import dataclasses
import functools
import logging
import time
from collections.abc import Callable
from concurrent.futures import Future

from agents import registry
from arena_core.geometry import DEFAULT_GEOMETRY
from arena_core.protocol import (
    ClientAnnotation,
    Clock,
    CloseCode,
    ErrorCode,
    ErrorMsg,
    Input,
    MatchCreate,
    MatchInfo,
    MatchStatus,
    SeatKind,
    SeatSpec,
    Seeds,
    SensingSpec,
    Snapshot,
    TrialResultMsg,
    encode,
)
from arena_core.rollout import agent_seed, trial_seed
from arena_core.trial import PenaltyTrial
from arena_core.types import (
    Action,
    Role,
    SensingConfig,
    TrialConfig,
    TrialResult,
    plain_annotation,
    sanitize_action,
)
from server import encoding
from server.metronome import Metronome
from server.outbox import Outbox
from server.records import Records, TrialRow
from server.seats import Seat
from server.settings import ServerSettings
from server.tick_stats import TickStats

log = logging.getLogger("arena.match")
ROLES = (Role.STRIKER, Role.KEEPER)
MAX_BEHIND_TICKS = 5  # realtime: further behind than this, re-base the schedule
LOCKSTEP_SLICE_S = 0.0005  # a lockstep match of in-process agents yields after this much work
LOCKSTEP_REST_S = 0.002  # ... and rests this long when realtime trials are running
SET_COMPLETE = "set complete"
SERVER_STOPPED = "server stopped"
ERROR_PREFIX = "error: "  # end_reason of a match that crashed: "error: TypeError: ..."


@functools.lru_cache(maxsize=256)
def agent_wants_full_visibility(name: str) -> bool:
    """Whether the agent ``name`` (``NAME[:VARIANT]``) declares ``wants_full_visibility``.

    The in-process runner (``tournament/sets.py``) gives such an agent
    exact sensing; the server does the same for a seat it plays or a
    ``remote_agent`` seat naming it, so lockstep over the network equals
    in-process. A remote seat's name is only a label: an unknown one is False.
    """
    try:
        agent = registry.make_agent(name)
    except Exception:  # a label that names no agent, or a variant its factory refuses
        return False
    return bool(getattr(agent, "wants_full_visibility", False))


def _seat_full_visibility(seat: SeatSpec) -> bool:
    if seat.kind is SeatKind.HUMAN or seat.agent is None:
        return False
    return agent_wants_full_visibility(seat.agent)


def trial_config_for(spec: MatchCreate) -> TrialConfig:
    """The core's config of a match: its sensing for both robots, exact for an agent asking."""
    base = TrialConfig()
    delay, full = spec.sensing.opponent_delay_s, spec.sensing.full_visibility

    def sensing(cfg: SensingConfig, seat: SeatSpec) -> SensingConfig:
        exact = full or _seat_full_visibility(seat)
        return dataclasses.replace(cfg, opponent_delay_s=delay, full_visibility=exact)

    cfg = dataclasses.replace(
        base,
        time_limit_s=spec.time_limit_s,
        striker_sensing=sensing(base.striker_sensing, spec.striker),
        keeper_sensing=sensing(base.keeper_sensing, spec.keeper),
    )
    cfg.validate()
    return cfg


def result_msg(r: TrialResult) -> TrialResultMsg:
    return TrialResultMsg.model_validate(r.to_json())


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
        self.spec = spec
        self.seats = seats
        self.settings = settings
        self.records = records
        self.stats = stats
        self.keep_traces = keep_traces
        self.metronome = metronome or Metronome()  # not started: asyncio.sleep's precision
        self.config = trial_config_for(spec)
        self.geometry = DEFAULT_GEOMETRY
        self.lockstep = spec.clock is Clock.LOCKSTEP
        default_pause = 0.0 if self.lockstep else 2.0
        self.intermission_s = (
            spec.intermission_s if spec.intermission_s is not None else default_pause
        )
        self.spectators: set[Outbox] = set()
        self.status = MatchStatus.WAITING
        self.created_at = time.time()
        self.ended_at: float | None = None
        self.end_reason: str | None = None
        self.next_match: Callable[[], str | None] | None = None
        self.trial_index = 0
        self.trial: PenaltyTrial | None = None
        self.results: list[TrialResult] = []
        self.overruns = 0
        self._end = asyncio.Event()
        self._seats_changed = asyncio.Event()
        self._ready: asyncio.Future[None] | None = None
        self._pending_records: list[asyncio.Future[None]] = []
        self._task: asyncio.Task[None] | None = None
        self._limits = (settings.max_inputs_per_tick, self.config.control_dt)

    # --- lifecycle ----------------------------------------------------------------------

    def start(self) -> None:
        self._task = asyncio.get_running_loop().create_task(self._run(), name=f"match {self.id}")

    @property
    def ended(self) -> bool:
        return self.status is MatchStatus.ENDED

    def end(self, reason: str) -> None:
        """Stop the match at once (an unfinished trial is not recorded)."""
        if self.end_reason is None:
            self.end_reason = reason
        self._end.set()
        self._wake_lockstep()

    async def wait_done(self) -> None:
        if self._task is not None:
            await asyncio.shield(self._task)

    async def _run(self) -> None:
        try:
            await self._play_set()
        except Exception as e:
            log.exception("match %s failed", self.id)
            self.end_reason = self.end_reason or error_reason(e)
        finally:
            await self._finish()

    async def _play_set(self) -> None:
        if not await self._wait_for_seats():
            return
        self.status = MatchStatus.RUNNING
        self.records.start_match(self.id)
        seed = self.spec.seed
        for seat in self.seats.values():
            if seat.agent is not None:
                # Off the event loop: a reset may build the agent's model (BIS: 5-20 ms
                # of numpy), which on the loop would stall every other match's ticks.
                await asyncio.to_thread(
                    seat.agent.reset, self.geometry, seat.role, agent_seed(seed, seat.role)
                )
        for i in range(self.spec.trials):
            self.trial_index = i
            if self.intermission_s > 0 and await self._sleep_or_end(self.intermission_s):
                return
            if self._end.is_set():
                return
            await self._play_trial(i, trial_seed(seed, i))
            if self._end.is_set():
                return
        self.end_reason = SET_COMPLETE

    async def _wait_for_seats(self) -> bool:
        while not all(s.connected for s in self.seats.values() if s.is_open):
            self._seats_changed.clear()
            waiter = asyncio.ensure_future(self._seats_changed.wait())
            ender = asyncio.ensure_future(self._end.wait())
            await asyncio.wait((waiter, ender), return_when=asyncio.FIRST_COMPLETED)
            waiter.cancel()
            ender.cancel()
            if self._end.is_set():
                return False
        return True

    async def _sleep_or_end(self, seconds: float) -> bool:
        try:
            await asyncio.wait_for(self._end.wait(), seconds)
        except TimeoutError:
            return False
        return True

    async def _finish(self) -> None:
        self.status = MatchStatus.ENDED
        self.ended_at = time.time()
        self.trial = None
        reason = self.end_reason or "ended"
        if self._pending_records:
            await asyncio.gather(*self._pending_records, return_exceptions=True)
        if reason == SET_COMPLETE:
            goals = sum(r.outcome.value == "goal" for r in self.results)
            self._broadcast(
                encoding.event(
                    "set_end",
                    self.trial_index,
                    0,
                    0.0,
                    {"results": [r.to_json() for r in self.results], "goals": goals},
                )
            )
        nxt = None
        if self.next_match is not None and reason == SET_COMPLETE:
            try:
                nxt = self.next_match()
            except Exception:
                log.exception("could not start the next match after %s", self.id)
        try:
            await asyncio.wrap_future(self.records.end_match(self.id, self.ended_at, reason))
        except Exception:
            log.exception("could not record the end of %s", self.id)
        self._broadcast(
            encoding.event(
                "match_end", self.trial_index, 0, 0.0, {"reason": reason, "next_match": nxt}
            )
        )
        for seat in self.seats.values():
            if seat.grace is not None:
                seat.grace.cancel()
                seat.grace = None
        # A server that stops says so with 1001 (going away), after match_end.
        code = CloseCode.GOING_AWAY if reason == SERVER_STOPPED else CloseCode.NORMAL
        for c in self.clients():
            c.close(code, "server shutting down" if code == CloseCode.GOING_AWAY else "match over")

    # --- one trial ----------------------------------------------------------------------

    async def _play_trial(self, index: int, seed: int) -> None:
        if self.lockstep:
            await self._run_trial(index, seed, None)
            return
        # Realtime: the trial's schedule takes the least used phase slot of the
        # control period (server/metronome.py), and its set-up (a new field, the
        # agents' start, the first frames) runs at that slot's instant too, not
        # at whatever moment the intermission ended: set-up is the biggest burst
        # of work a match makes, and in another match's slot it made its ticks late.
        metronome = self.metronome
        start, slot = metronome.plan_start(self.config.control_dt, time.monotonic())
        try:
            await metronome.sleep_until(start)
            await self._run_trial(index, seed, start)
        finally:
            metronome.release(slot)

    async def _run_trial(self, index: int, seed: int, start: float | None) -> None:
        """Play one trial; ``start`` is the realtime schedule's tick 0, None in lockstep."""
        trial = PenaltyTrial(self.config, seed, index, self.geometry)
        self.trial = trial
        for seat in self.seats.values():
            seat.new_trial()
            if seat.agent is not None:
                seat.agent.start_trial(index)
        self._broadcast(
            encoding.event(
                "trial_start",
                index,
                0,
                0.0,
                {
                    "index": index,
                    "trial_seed": seed,
                    "set_seed": self.spec.seed,
                    "agent_seeds": self._agent_seeds(),
                    "time_limit_s": self.config.time_limit_s,
                },
            )
        )
        self._send_frames(trial)
        # The clock of the schedule and of the inputs' arrival (connections.py) is
        # time.monotonic, not loop.time: under uvloop the latter counts whole
        # milliseconds. Ticks wake on the metronome (server/metronome.py), whose
        # thread is precise to tens of microseconds where loop timers are not.
        clock = time.monotonic
        if start is None:
            # In-process agents only never wait for inputs: such a match gives the loop
            # back after LOCKSTEP_SLICE_S of its own work (a tick count would let a slow
            # agent's ticks hold every realtime match up for 16 of them).
            since = clock()
            while not trial.done and not self._end.is_set():
                waited = await self._await_inputs(trial.tick)
                now = clock()
                if waited:
                    since = now
                elif now - since > LOCKSTEP_SLICE_S:
                    # Realtime trials first: while any runs, rest after each slice (a
                    # lockstep match then takes at most a fifth of the loop), else just
                    # let the others run.
                    rest = LOCKSTEP_REST_S if self.metronome.realtime_busy else 0.0
                    await asyncio.sleep(rest)
                    since = clock()
                    now = since
                self._tick(trial, now)
        else:
            dt = self.config.control_dt
            sleep_until = self.metronome.sleep_until
            k = 0
            while not trial.done and not self._end.is_set():
                k += 1
                due = start + k * dt
                await sleep_until(due)
                now = clock()
                late = now - due
                self.stats.lateness(late)
                if late > MAX_BEHIND_TICKS * dt:
                    start = now - k * dt
                    self.overruns += 1
                self._tick(trial, now)
        if trial.done:
            self._trial_over(trial)

    def _tick(self, trial: PenaltyTrial, now: float) -> None:
        if trial.done:
            return
        tick = trial.tick
        actions: dict[Role, Action] = {}
        notes = trial.trace.annotations
        for role in ROLES:
            seat = self.seats[role]
            if seat.agent is not None:
                # The one boundary of an agent's output (numpy values become floats).
                actions[role] = sanitize_action(seat.agent.act(trial.observation(role)))
                note = seat.agent.annotation()
                if note is not None:
                    seat.notes.append((tick, plain_annotation(note)))
            else:
                actions[role] = seat.action_for_tick(tick, now, self.lockstep, self.settings.hold_s)
        for role in ROLES:  # striker first, as in-process, so traces compare equal
            seat = self.seats[role]
            for note_tick, data in seat.notes:
                notes.append((note_tick, role.value, data))
                self._to_watchers(
                    encoding.annotation(self.trial_index, note_tick, role.value, data)
                )
            seat.notes.clear()
        for role in ROLES:
            seat = self.seats[role]
            if seat.agent is not None:
                seat.applied = actions[role]
        events = trial.step(actions[Role.STRIKER], actions[Role.KEEPER])
        for e in events:
            self._broadcast(encoding.core_event(self.trial_index, e))
        if self.lockstep:
            for role in ROLES:
                seat = self.seats[role]
                if seat.is_open and seat.connected and not seat.answered(tick):
                    self._broadcast(
                        encoding.event(
                            "input_missed",
                            self.trial_index,
                            tick,
                            tick * self.config.control_dt,
                            {"role": role.value, "misses": seat.misses},
                        )
                    )
        if not trial.done:
            self._send_frames(trial)

    def _trial_over(self, trial: PenaltyTrial) -> None:
        result = trial.result()
        self.results.append(result)
        outcome = result.outcome
        for seat in self.seats.values():
            if seat.agent is not None:
                seat.agent.end_trial(outcome)
        misses = {r.value: self.seats[r].misses for r in ROLES}
        humans = tuple(r.value for r in ROLES if self.seats[r].kind is SeatKind.HUMAN)
        row = TrialRow(self.id, result, trial.trace, misses, humans, self.keep_traces)
        fut = self.records.add_trial(row)
        self._pending_records.append(self._acknowledge(fut, result, misses))

    def _acknowledge(
        self, fut: Future[None], result: TrialResult, misses: dict[str, int]
    ) -> asyncio.Future[None]:
        async def ack() -> None:
            try:
                await asyncio.wrap_future(fut)
            except Exception:
                log.exception("trial %d of %s was not recorded", result.index, self.id)
                return
            self._broadcast(
                encoding.event(
                    "trial_recorded",
                    result.index,
                    0,
                    0.0,
                    {"result": result.to_json(), "misses": misses},
                )
            )

        return asyncio.ensure_future(ack())

    # --- seats and clients --------------------------------------------------------------

    def join_seat(
        self,
        seat: Seat,
        client: Outbox,
        name: str,
        with_state: bool,
        welcome: Callable[[bool], None],
    ) -> bool:
        """Give ``seat`` to ``client`` (taking it over from an older connection); resumed?

        ``welcome(resumed)`` queues the client's welcome before the seat's
        outbox is attached, so the welcome is always the first message the
        client gets; its own ``seat_joined`` / ``seat_resumed`` follows.
        """
        old = seat.client
        if old is not None and old is not client:
            old.event(_replaced())
            old.close(CloseCode.REPLACED, "replaced")
            seat.client = None
        resumed = seat.ever_joined
        if seat.grace is not None:
            seat.grace.cancel()
            seat.grace = None
        seat.client_name = name
        seat.with_state = with_state
        seat.ever_joined = True
        welcome(resumed)
        seat.client = client
        kind = "seat_resumed" if resumed else "seat_joined"
        self._seat_event(kind, {"role": seat.role.value, "client": name})
        self._seats_changed.set()
        return resumed

    def leave_seat(self, seat: Seat, client: Outbox) -> None:
        """The connection dropped: neutral at once, the seat kept for the grace period."""
        if seat.client is not client:
            return  # replaced already
        seat.drop()
        self._wake_lockstep()
        if self.ended:
            return
        self._seat_event("seat_dropped", {"role": seat.role.value, "client": seat.client_name})
        loop = asyncio.get_running_loop()
        seat.grace = loop.call_later(self.settings.grace_s, self._free_seat, seat)

    def release_seat(self, seat: Seat, client: Outbox, reason: str) -> None:
        """The player left on purpose (``leave``, or a normal close): free the seat at once."""
        if seat.client is not client:
            return  # replaced already
        seat.drop()
        self._wake_lockstep()
        if self.ended:
            return
        seat.free()
        self._seat_event(
            "seat_freed", {"role": seat.role.value, "client": seat.client_name, "reason": reason}
        )

    def _free_seat(self, seat: Seat) -> None:
        seat.grace = None
        if seat.client is not None or self.ended:
            return
        seat.free()
        self._seat_event(
            "seat_freed",
            {"role": seat.role.value, "client": seat.client_name, "reason": "grace_expired"},
        )

    def _seat_event(self, kind: str, detail: dict[str, object]) -> None:
        trial = self.trial
        tick = trial.tick if trial is not None and not trial.done else 0
        t = tick * self.config.control_dt
        self._broadcast(encoding.event(kind, self.trial_index, tick, t, detail))
        self.records.add_event(self.id, self.trial_index, tick, kind, detail)

    def take_input(self, seat: Seat, msg: Input, now: float) -> ErrorMsg | None:
        trial = self.trial
        tick = trial.tick if trial is not None and not trial.done else None
        err = seat.take_input(msg, now, tick, self.lockstep, self._limits)
        if err is None and self._ready is not None:
            self._wake_lockstep()
        return err

    def take_annotation(self, seat: Seat, msg: ClientAnnotation, now: float) -> ErrorMsg | None:
        trial = self.trial
        tick = trial.tick if trial is not None and not trial.done else None
        return seat.take_annotation(msg, now, tick, self._limits)

    # --- lockstep -----------------------------------------------------------------------

    def _awaited(self, tick: int) -> list[Seat]:
        return [
            s for s in self.seats.values() if s.is_open and s.connected and not s.answered(tick)
        ]

    async def _await_inputs(self, tick: int) -> bool:
        if not self._awaited(tick):
            return False
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[None] = loop.create_future()
        self._ready = fut
        timer = loop.call_later(self.spec.lockstep_deadline_s, _resolve, fut)
        try:
            await fut
        finally:
            timer.cancel()
            self._ready = None
        return True

    def _wake_lockstep(self) -> None:
        fut = self._ready
        if fut is None or fut.done():
            return
        trial = self.trial
        if trial is None or self._end.is_set() or not self._awaited(trial.tick):
            fut.set_result(None)

    # --- sending ------------------------------------------------------------------------

    def clients(self) -> list[Outbox]:
        players = [s.client for s in self.seats.values() if s.client is not None]
        return players + list(self.spectators)

    def _broadcast(self, text: str) -> None:
        for c in self.clients():
            c.event(text)

    def _to_watchers(self, text: str) -> None:
        for c in self.spectators:
            c.event(text)
        for s in self.seats.values():
            if s.client is not None and s.with_state:
                s.client.event(text)

    def time_left(self, trial: PenaltyTrial) -> float:
        return max(0.0, self.config.time_limit_s - trial.t)

    def _send_frames(self, trial: PenaltyTrial) -> None:
        left = self.time_left(trial)
        state_text: str | None = None
        for role in ROLES:
            seat = self.seats[role]
            c = seat.client
            if c is None:
                continue
            c.frame(
                encoding.observation_frame(
                    self.trial_index, trial.observation(role), left, seat.ack_seq
                ),
                "observation",
            )
            if seat.with_state:
                state_text = state_text or self._state_text(trial, left)
                c.frame(state_text, "state")
        if self.spectators:
            state_text = state_text or self._state_text(trial, left)
            for c in self.spectators:
                c.frame(state_text, "state")

    def _state_text(self, trial: PenaltyTrial, left: float) -> str:
        s, k = self.seats[Role.STRIKER], self.seats[Role.KEEPER]
        return encoding.state_frame(
            self.trial_index, trial.state(), left, (s.applied, k.applied), (s.ack_seq, k.ack_seq)
        )

    # --- describing ---------------------------------------------------------------------

    def _agent_seeds(self) -> dict[str, int]:
        return {r.value: agent_seed(self.spec.seed, r) for r in ROLES}

    def config_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self.config)

    def seeds(self, role: Role | None) -> Seeds:
        seeds = self._agent_seeds()
        return Seeds(
            set_seed=self.spec.seed,
            agent_seed=None if role is None else seeds[role.value],
            agent_seeds=seeds,  # type: ignore[arg-type]
        )

    def info(self, with_tokens: bool = False) -> MatchInfo:
        return MatchInfo(
            id=self.id,
            label=self.spec.label,
            status=self.status,
            clock=self.spec.clock,
            trials=self.spec.trials,
            seed=self.spec.seed,
            time_limit_s=self.config.time_limit_s,
            control_dt=self.config.control_dt,
            sensing=SensingSpec.model_validate(self.spec.sensing.model_dump()),
            seats={r.value: self.seats[r].info(with_tokens) for r in ROLES},
            trial=self.trial_index,
            results=[result_msg(r) for r in self.results],
            lockstep_deadline_s=self.spec.lockstep_deadline_s,
            intermission_s=self.intermission_s,
            hold_s=self.settings.hold_s,
            grace_s=self.settings.grace_s,
            created_at=self.created_at,
            ended_at=self.ended_at,
            end_reason=self.end_reason if self.ended else None,
            misses={r.value: self.seats[r].total_misses for r in ROLES},
            has_study=self.spec.study is not None,
            ws_path=f"/ws/matches/{self.id}",
            spectators=len(self.spectators),
        )

    def snapshot(self, role: Role | None, with_state: bool) -> Snapshot:
        trial = self.trial
        in_trial = trial is not None and not trial.done
        obs = state = None
        if trial is not None and in_trial:
            left = self.time_left(trial)
            if role is not None:
                obs = encoding.observation_msg(trial.observation(role))
            if role is None or with_state:
                state = encoding.state_msg(trial.state())
        else:
            left = self.config.time_limit_s
        return Snapshot(
            status=self.status,
            trial=self.trial_index,
            in_trial=in_trial,
            tick=trial.tick if trial is not None else 0,
            t=trial.t if trial is not None else 0.0,
            time_left_s=left,
            results=[result_msg(r) for r in self.results],
            last_seq=None if role is None else self.seats[role].last_seq,
            observation=obs,
            state=state,
        )


def error_reason(e: BaseException) -> str:
    """A crashed match's ``end_reason``: ``error: TypeError: what it said`` (one line, bounded)."""
    text = " ".join(str(e).split())
    reason = f"{ERROR_PREFIX}{type(e).__name__}" + (f": {text}" if text else "")
    return reason if len(reason) <= 200 else reason[:199] + "…"


def _replaced() -> str:
    return encode(ErrorMsg(code=ErrorCode.REPLACED, message="this seat joined from elsewhere"))


def _resolve(fut: asyncio.Future[None]) -> None:
    if not fut.done():
        fut.set_result(None)
