"""Lockstep matches of in-process agents only, played in a worker process.

Such a match never waits for a client, so it ticks as fast as it can. On the
event loop that ticks the realtime matches it had to be paced
(server/lockstep_pacing.py) and still cost them +1.1 to +1.4 ms of tick
lateness p99: it held the GIL, which the metronome's thread needs to hand a
realtime wake-up to the loop. Here it runs in another process, with its own
interpreter and GIL, one for all such matches of the server:

- the worker (``python -m server.lockstep_worker FD``, started on the first such
  match) holds the match's real rules (``MatchRules``) and agents, made from the
  spec as the hub makes them, and plays them round-robin, a tick each, as
  ``Match`` does (so its trials are ``arena_core.rollout.iter_set``'s). It is not
  niced: at nice 5 it played no trial in 8 s at a load of 40 (the first such
  match waited out its imports), where on the loop they shared the server's share;
- what the rules ask for comes back in batches, at most every ``FLUSH_S``
  while it works: events and frames for the spectators (a frame replaced by a
  newer one of the same peer and kind within a batch, as ``Outbox`` would),
  the records (the trace packed in the worker: the server only writes the
  bytes), and the view of the match (status, trial, pause) for the REST API;
- in the server, ``WorkerMatch`` is a ``Match`` whose rules are a mirror of the
  worker's, never ticked: the listing, ``MatchInfo``, the console and the lobby
  read it as before. It writes the records through the same ``Records``, says
  ``trial_recorded`` once a row is committed, and ends the match
  (``set_end``, ``match_end``, the closes) itself, after the worker's last word;
- a spectator is a peer number in the worker: its welcome (with the trial's
  state) is made there; it gets the mirror's broadcasts once that welcome is
  sent. Pause, resume and end are commands to the worker;
- the channel is a socket pair of length-prefixed pickles
  (``multiprocessing.connection.Connection``); a thread of the server reads it
  and hands each batch to the loop. The worker exits when it is told to or when
  the server's end of the channel closes (the server was killed); a worker that
  dies ends its matches with ``error: lockstep worker exited`` and the next such
  match starts a new one.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import dataclasses
import logging
import math
import os
import pickle
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from arena_core.protocol import Clock, MatchCreate, MatchStatus, SeatKind
from arena_core.trace import Trace
from arena_core.types import Role
from server.match_effects import (
    ERROR_PREFIX,
    Close,
    Frame,
    RecordEvent,
    RecordStart,
    RecordTrial,
    Send,
    error_reason,
)
from server.matches import Match, make_rules
from server.record_types import PackedTrace

if TYPE_CHECKING:
    from agents.bis.templates import Templates
    from arena_core.trial import PenaltyTrial
    from server.match_effects import Peer
    from server.match_rules import MatchRules
    from server.records import Records
    from server.seats import Seat
    from server.settings import ServerSettings
    from server.tick_stats import TickStats

log = logging.getLogger("arena.lockstep_worker")
FLUSH_S = 0.02  # a working worker sends what it has at most this often (50 a second)
VIEW_EVERY_S = 0.25  # ... and the tick it reached, for the console, this often
END_TIMEOUT_S = 5.0  # a match told to end that the worker does not end in this is ended
QUIT_TIMEOUT_S = 5.0  # the worker is killed if it has not exited this long after quit
LOST = f"{ERROR_PREFIX}lockstep worker exited"
CHECKOUT = Path(__file__).resolve().parents[1]

# An agent seat as the worker makes it: agent name, templates key, templates (None: sent).
AgentSeat = tuple[str, str | None, "Templates | None"]


def offloaded(spec: MatchCreate) -> bool:
    """Whether ``spec`` is a lockstep match of in-process agents only (played in the worker)."""
    return spec.clock is Clock.LOCKSTEP and all(
        getattr(spec, r.value).kind is SeatKind.AGENT for r in Role
    )


# --- the server's side ---------------------------------------------------------------------


@dataclasses.dataclass(slots=True)
class TrialView:
    """What the mirror shows of the worker's trial (``MatchRules.trial``'s readers: the
    console's ``t`` and ``in_trial``, ``current_tick``)."""

    tick: int = 0
    t: float = 0.0
    done: bool = False


class WorkerMatch(Match):
    """A ``Match`` played in the worker; ``rules`` mirrors the worker's rules."""

    def __init__(
        self,
        match_id: str,
        spec: MatchCreate,
        seats: dict[Role, Seat],
        settings: ServerSettings,
        records: Records,
        stats: TickStats,
        keep_traces: bool,
        worker: LockstepWorker,
        agents: dict[Role, AgentSeat],
    ) -> None:
        super().__init__(match_id, spec, seats, settings, records, stats, keep_traces)
        self._pacer = None
        self._worker = worker
        self._agents = agents
        self._keep_traces = keep_traces
        self._process: WorkerProcess | None = None
        self._peers: dict[int, Peer] = {}
        self._pid_of: dict[Peer, int] = {}
        self._joining: set[Peer] = set()  # welcome asked of the worker, not sent yet
        self._next_pid = 0
        self._finished = asyncio.Event()
        self._view = TrialView()
        self._gave_up: asyncio.TimerHandle | None = None
        # A pause or resume sent to the worker and not yet seen in its views: views sent
        # before the worker read the command still carry the old value, which must not undo
        # the mirror's (a second pause would then be accepted).
        self._pending_paused: bool | None = None

    # --- lifecycle ----------------------------------------------------------------------

    def start(self) -> None:
        """Hand the match to the worker (its spectators go there from now on), then wait."""
        rules = self.rules
        create = ("create", self.id, rules.spec, self._keep_traces, rules.created_at)
        try:
            self._process = self._worker.open(self, create, self._agents)
        except Exception as e:  # no worker process: the match ends at once
            log.exception("match %s: the lockstep worker could not start", self.id)
            rules.end(error_reason(e))
            self._finished.set()
        super().start()

    async def _run(self) -> None:
        try:
            await self._finished.wait()
        except Exception as e:
            log.exception("match %s failed", self.id)
            self.rules.end(error_reason(e))  # the first reason stays
        finally:
            if self._gave_up is not None:
                self._gave_up.cancel()
            self._welcome_joining()
            await self._finish()
            self._worker.close(self)

    def end(self, reason: str) -> None:
        super().end(reason)
        if self._finished.is_set():
            return
        if self._process is not None:
            self._process.send(("end", self.id, reason))
        if self._gave_up is None:
            loop = asyncio.get_running_loop()
            self._gave_up = loop.call_later(END_TIMEOUT_S, self._finished.set)

    def lost(self) -> None:
        """The worker died: the match ends as crashed."""
        if not self._finished.is_set():
            self.rules.end(LOST)
            self._finished.set()

    def _welcome_joining(self) -> None:
        """Spectators whose welcome the worker did not send get the mirror's (no trial)."""
        rules = self.rules
        rules.trial = None  # the mirror's welcome: no trial in it
        for peer in list(self._joining):
            self._joining.discard(peer)
            rules.add_spectator(peer)
        self._apply()

    # --- what the worker says ----------------------------------------------------------

    def heard(self, msg: tuple[Any, ...]) -> None:
        kind = msg[0]
        if kind == "send":
            for pid in msg[2]:
                if (peer := self._peers.get(pid)) is not None:
                    peer.event(msg[3])
        elif kind == "frame":
            if (peer := self._peers.get(msg[2])) is not None:
                peer.frame(msg[3], msg[4])
        elif kind == "welcomed":
            if (peer := self._peers.get(msg[2])) is not None and peer in self._joining:
                self._joining.discard(peer)
                self.rules.spectators.add(peer)
        elif kind == "close":
            if (peer := self._peers.get(msg[2])) is not None:
                peer.close(msg[3], msg[4])
        elif kind == "view":
            self._saw(msg)
        elif kind == "start":
            r = self.rules
            r.mirror(MatchStatus.RUNNING, r.trial_index, r.paused, r.trial)
            self.records.start_match(self.id)
        elif kind == "event":
            _, _, trial, tick, what, detail = msg
            self.records.add_event(self.id, trial, tick, what, detail)
        elif kind == "trial":
            _, _, row, result, misses = msg
            self.rules.results.append(result)
            fut = self.records.add_trial(row)
            self._record_pending(self._acknowledge(fut, result, misses))
        elif kind == "finished":
            _, _, reason, trial_index = msg
            rules = self.rules
            rules.mirror(rules.status, trial_index, False, rules.trial)
            rules.end(reason or "ended")  # the first reason stays (an operator's end, say)
            self._pending_paused = None
            self._finished.set()

    def _saw(self, msg: tuple[Any, ...]) -> None:
        _, _, status, trial_index, paused, tick, t, done = msg
        rules, view = self.rules, self._view
        if self._pending_paused is None or self._pending_paused == paused:
            self._pending_paused = None
        else:
            paused = rules.paused
        view.tick, view.t, view.done = tick, t, done
        trial = rules.trial
        if trial is None and tick >= 0:
            trial = cast("PenaltyTrial", view)
        rules.mirror(MatchStatus(status), trial_index, paused, trial)

    # --- what connections and the operator call -----------------------------------------

    def watch(self, peer: Peer) -> None:
        if self._finished.is_set() or self._process is None:
            super().watch(peer)  # the mirror's welcome
            return
        pid = self._next_pid
        self._next_pid += 1
        self._peers[pid] = peer
        self._pid_of[peer] = pid
        self._joining.add(peer)
        self._process.send(("watch", self.id, pid))

    def unwatch(self, peer: Peer) -> None:
        super().unwatch(peer)
        self._joining.discard(peer)
        pid = self._pid_of.pop(peer, None)
        if pid is not None:
            self._peers.pop(pid, None)
            if self._process is not None and not self._finished.is_set():
                self._process.send(("unwatch", self.id, pid))

    def spectators_full(self) -> str | None:
        n = len(self.rules.spectators) + len(self._joining)
        if n >= self.rules.settings.max_connections_per_match:
            return f"this match has {n} spectators (limit)"
        return None

    def pause(self, note: str = "") -> str | None:
        why = self.rules.pause(time.monotonic(), note)
        self.rules.effects()  # the worker's rules broadcast and record it
        if why is None and self._process is not None:
            self._pending_paused = True
            self._process.send(("pause", self.id, note))
        return why

    def resume(self) -> str | None:
        why = self.rules.resume(time.monotonic())
        self.rules.effects()
        if why is None and self._process is not None:
            self._pending_paused = False
            self._process.send(("resume", self.id))
        return why


class WorkerProcess:
    """One worker process, the channel to it and the thread that reads it."""

    def __init__(self, owner: LockstepWorker, settings: ServerSettings) -> None:
        self.owner = owner
        self.matches: dict[str, WorkerMatch] = {}
        self.templates_sent: set[str] = set()
        self.loop = asyncio.get_running_loop()
        mine, theirs = socket.socketpair()
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(CHECKOUT), env.get("PYTHONPATH")) if p)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "server.lockstep_worker", str(theirs.fileno())],
            pass_fds=(theirs.fileno(),),
            stdin=subprocess.DEVNULL,
            env=env,
            cwd=CHECKOUT,
        )
        theirs.close()
        self.conn = Connection(mine.detach())
        self._send_lock = threading.Lock()
        self.alive = True
        self.send(("hello", dataclasses.replace(settings, template_files=())))
        self._reader = threading.Thread(target=self._read, name="lockstep-worker", daemon=True)
        self._reader.start()

    def send(self, cmd: tuple[Any, ...]) -> None:
        if not self.alive:
            return
        data = pickle.dumps(cmd, pickle.HIGHEST_PROTOCOL)
        try:
            with self._send_lock:
                self.conn.send_bytes(data)
        except OSError:
            self.alive = False

    def _read(self) -> None:
        """(Its own thread) Each batch to the loop, in order; the worker's end when it goes."""
        conn, loop = self.conn, self.loop
        try:
            while True:
                batch = pickle.loads(conn.recv_bytes())
                loop.call_soon_threadsafe(self._dispatch, batch)
        except (EOFError, OSError):
            pass
        except RuntimeError:  # the loop is closed: the server is gone
            return
        try:  # reaped here: the channel closes as the process ends (killed, crashed, quit)
            self.proc.wait(QUIT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(QUIT_TIMEOUT_S)
        with contextlib.suppress(RuntimeError):
            loop.call_soon_threadsafe(self._lost)

    def _dispatch(self, batch: list[tuple[Any, ...]]) -> None:
        matches = self.matches
        for msg in batch:
            m = matches.get(msg[1])
            if m is None:
                continue
            try:
                m.heard(msg)
            except Exception:
                log.exception("lockstep worker: could not carry out %s for %s", msg[0], msg[1])

    def _lost(self) -> None:
        self.alive = False
        if self.matches:
            log.error("the lockstep worker exited with %d matches", len(self.matches))
        for m in list(self.matches.values()):
            m.lost()
        self.owner.forget(self)

    def stop(self) -> None:
        """(A thread) Tell the worker to quit, wait for it (then kill it), close the channel."""
        self.send(("quit",))
        try:
            self.proc.wait(QUIT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(QUIT_TIMEOUT_S)
        self.alive = False
        self.conn.close()
        self._reader.join(QUIT_TIMEOUT_S)


class LockstepWorker:
    """The hub's worker process for agents-only lockstep matches, started when first needed."""

    def __init__(self, settings: ServerSettings) -> None:
        self.settings = settings
        self.process: WorkerProcess | None = None
        self.started = 0  # processes started (a new one after one died)

    def open(
        self, match: WorkerMatch, create: tuple[Any, ...], seats: dict[Role, AgentSeat]
    ) -> WorkerProcess:
        p = self.process
        if p is None or not p.alive:
            p = self.process = WorkerProcess(self, self.settings)
            self.started += 1
        agents: dict[Role, AgentSeat] = {}
        for role, (name, key, templates) in seats.items():
            if key is not None and key in p.templates_sent:
                templates = None  # the worker has them
            elif key is not None:
                p.templates_sent.add(key)
            agents[role] = (name, key, templates)
        p.matches[match.id] = match
        p.send((*create, agents))
        return p

    def close(self, match: WorkerMatch) -> None:
        p = match._process
        if p is not None:
            p.matches.pop(match.id, None)
            p.send(("drop", match.id))

    def forget(self, p: WorkerProcess) -> None:
        if self.process is p:
            self.process = None

    async def stop(self) -> None:
        p, self.process = self.process, None
        if p is not None:
            await asyncio.to_thread(p.stop)


# --- the worker's side ----------------------------------------------------------------------


@dataclasses.dataclass(eq=False, slots=True)
class RemotePeer:
    """A spectator in the worker: its number in the server's ``WorkerMatch``."""

    pid: int

    def event(self, text: str) -> None:  # the worker forwards the rules' effects instead
        raise NotImplementedError

    def frame(self, text: str, kind: str) -> None:
        raise NotImplementedError

    def close(self, code: int, reason: str = "") -> None:
        raise NotImplementedError

    async def wait_closed(self, timeout: float = 5.0) -> None:
        raise NotImplementedError


class Outgoing:
    """The batch the worker sends next: a frame replaces the unsent one of its peer and kind
    (an event to that peer fixes the frames before it, as in ``Outbox``)."""

    def __init__(self) -> None:
        self.items: list[tuple[Any, ...] | None] = []
        self._frames: dict[tuple[str, int, str], int] = {}

    def add(self, item: tuple[Any, ...]) -> None:
        self.items.append(item)

    def frame(self, match_id: str, pid: int, text: str, kind: str) -> None:
        key = (match_id, pid, kind)
        if (i := self._frames.get(key)) is not None:
            self.items[i] = None
        self._frames[key] = len(self.items)
        self.items.append(("frame", match_id, pid, text, kind))

    def send(self, match_id: str, pids: tuple[int, ...], text: str) -> None:
        if self._frames:
            for pid in pids:
                for kind in ("state", "observation"):
                    self._frames.pop((match_id, pid, kind), None)
        self.items.append(("send", match_id, pids, text))

    def take(self) -> list[tuple[Any, ...]]:
        out = [i for i in self.items if i is not None]
        self.items = []
        self._frames.clear()
        return out


class Played:
    """One match in the worker: its rules, its peers and the steps of its set."""

    def __init__(self, cmd: tuple[Any, ...], settings: ServerSettings, worker: Worker) -> None:
        from agents import registry
        from server.seats import Seat

        _, match_id, spec, keep_traces, created_at, agents = cmd
        seats = {}
        for role, (name, key, templates) in agents.items():
            if key is not None:
                templates = worker.templates.setdefault(key, templates)
            agent = registry.make_agent(name, role, templates)
            seats[role] = Seat(role, SeatKind.AGENT, name, agent=agent)
        self.id: str = match_id
        self.rules: MatchRules = make_rules(
            match_id, spec, seats, settings, created_at, keep_traces
        )
        self.peers: dict[int, RemotePeer] = {}
        self.out = worker.out
        self.wake = 0.0  # monotonic time of its next step (inf: paused)
        self.finished = False
        self.view_at = -math.inf
        self.steps = self._steps()

    def carry_out(self) -> None:
        """The rules' effects, as messages to the server."""
        mid, out = self.id, self.out
        for e in self.rules.effects():
            match e:
                case Frame(peer, text, kind):
                    out.frame(mid, cast(RemotePeer, peer).pid, text, kind)
                case Send(peers, text) if peers:
                    out.send(mid, tuple(cast(RemotePeer, p).pid for p in peers), text)
                case Close(peer, code, reason):
                    out.add(("close", mid, cast(RemotePeer, peer).pid, code, reason))
                case RecordEvent(trial, tick, kind, detail):
                    out.add(("event", mid, trial, tick, kind, detail))
                case RecordTrial(row, result, misses):
                    assert isinstance(row.trace, Trace)
                    packed = PackedTrace.of(row.trace, row.keep_trace)
                    row = dataclasses.replace(row, trace=packed)
                    out.add(("trial", mid, row, result, misses))
                case RecordStart():
                    out.add(("start", mid))
                case _:  # timers, TickDue, StopMatch: no open seat, nothing waits
                    pass

    def view(self, now: float) -> None:
        r = self.rules
        trial = r.trial
        tick, t, done = (-1, 0.0, False) if trial is None else (trial.tick, trial.t, trial.done)
        self.out.add(("view", self.id, r.status.value, r.trial_index, r.paused, tick, t, done))
        self.view_at = now

    def _steps(self) -> Iterator[float]:
        """The set, a step (a tick, mostly) at a time; yields when to step next."""
        rules, clock = self.rules, time.monotonic
        resets = rules.begin()
        self.carry_out()
        for reset in resets:
            reset()
        self.view(clock())
        while (i := rules.next_trial()) is not None:
            if rules.intermission_s > 0:
                until = clock() + rules.intermission_s
                while clock() < until and not rules.stopping:
                    yield until
            while rules.paused and not rules.stopping:
                yield math.inf
            if rules.stopping:
                return
            trial = rules.start_trial(i)
            self.carry_out()
            self.view(clock())
            while not trial.done and not rules.stopping:
                if rules.paused:
                    yield math.inf
                    continue
                rules.tick(trial, clock())
                self.carry_out()
                yield 0.0
            if trial.done:
                rules.trial_over(trial)
                self.carry_out()
                self.view(clock())

    def command(self, cmd: tuple[Any, ...]) -> None:
        kind, rules, now = cmd[0], self.rules, time.monotonic()
        if kind == "watch":
            peer = self.peers[cmd[2]] = RemotePeer(cmd[2])
            rules.add_spectator(peer)
            self.carry_out()
            self.out.add(("welcomed", self.id, peer.pid))
        elif kind == "unwatch":
            if (gone := self.peers.pop(cmd[2], None)) is not None:
                rules.remove_spectator(gone)
        elif kind == "pause":
            rules.pause(now, cmd[2])
            self.carry_out()
            self.view(now)
        elif kind == "resume":
            rules.resume(now)
            self.carry_out()
            self.wake = 0.0
            self.view(now)
        elif kind == "end":
            rules.end(cmd[2])
            self.carry_out()
            self.wake = 0.0  # the set's steps see it at once


class Worker:
    """The worker process's loop: commands in, a step of each match due, batches out."""

    def __init__(self, conn: Connection) -> None:
        self.conn = conn
        self.out = Outgoing()
        self.matches: dict[str, Played] = {}
        self.templates: dict[str, Templates | None] = {}
        self.settings: ServerSettings | None = None
        self._flushed = time.monotonic()

    def run(self) -> None:
        conn = self.conn
        while True:
            now = time.monotonic()
            due = [m for m in self.matches.values() if m.wake <= now and not m.finished]
            if not due:
                self.flush()
                wakes = [m.wake for m in self.matches.values() if not m.finished]
                wakes = [w for w in wakes if w < math.inf]
                timeout = max(0.0, min(wakes) - now) if wakes else None
                if not conn.poll(timeout):
                    continue
            while conn.poll(0):
                if not self.command(pickle.loads(conn.recv_bytes())):
                    self.flush()
                    return
            for m in due:
                self.step(m)
            now = time.monotonic()
            if now - self._flushed >= FLUSH_S:
                for m in self.matches.values():
                    if now - m.view_at >= VIEW_EVERY_S:
                        m.view(now)
                self.flush()

    def step(self, m: Played) -> None:
        if m.finished:
            return
        try:
            m.wake = next(m.steps)
            return
        except StopIteration:
            reason = m.rules.end_reason
        except Exception as e:
            log.exception("match %s failed", m.id)
            reason = m.rules.end_reason or error_reason(e)
        m.wake = math.inf
        m.finished = True
        m.view(time.monotonic())
        self.out.add(("finished", m.id, reason, m.rules.trial_index))

    def command(self, cmd: tuple[Any, ...]) -> bool:
        """Carry out one command from the server; False for ``quit``."""
        kind = cmd[0]
        if kind == "quit":
            return False
        if kind == "hello":
            self.settings = cmd[1]
        elif kind == "create":
            assert self.settings is not None
            try:
                self.matches[cmd[1]] = Played(cmd, self.settings, self)
            except Exception as e:
                log.exception("match %s could not start", cmd[1])
                self.out.add(("finished", cmd[1], error_reason(e), 0))
        elif kind == "drop":
            self.matches.pop(cmd[1], None)
        elif (m := self.matches.get(cmd[1])) is not None:
            m.command(cmd)
        return True

    def flush(self) -> None:
        self._flushed = time.monotonic()
        batch = self.out.take()
        if batch:
            self.conn.send_bytes(pickle.dumps(batch, pickle.HIGHEST_PROTOCOL))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="the server's lockstep worker (not for users)")
    parser.add_argument("fd", type=int, help="this end of the server's socket pair")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C is the server's to handle
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    from agents import registry

    registry.names()  # the optional agents, imported before the first match
    conn = Connection(args.fd)
    try:
        Worker(conn).run()
    except (EOFError, BrokenPipeError, ConnectionResetError):
        pass  # the server went away
    finally:
        conn.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
