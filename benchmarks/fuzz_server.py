"""The long fuzzing run: many fuzzed messages against ``arena serve``, and its REST API.

    .venv/bin/python benchmarks/fuzz_server.py [--messages 100000] [--seed 1]
        [--workers 4] [--batch 25] [--rest-examples 100] [--rest-timeout 3600] [--no-rest]
        [--report-every 5000] [--max-seconds S] [--tracemalloc FILE]

(``make fuzz`` runs it at the default size.) The server runs in its own process,
as ``arena serve`` with the fuzz tests' widened per-connection budgets
(tests/fuzz/serve_process.py: each message is answered for what it is, not
``rate_limited``). Messages are drawn from docs/schema/client_message.json and
mutated as in the suite (tests/fuzz/messages.py), sent as a connection's first
message (10 %), a spectator's (60 %) and a lockstep player's (30 %), each answer
judged by tests/fuzz/oracle.py against docs/protocol.md. Every message is also
given to ``server.admission.parse`` in the sending process, which must never
raise and must answer as the oracle says. Then Schemathesis runs over every REST
operation with ``--rest-examples`` examples each.

``--workers`` processes send at once, each with its own spectator, player and
lockstep matches and its share of the messages, drawn by hypothesis from a seed
of its own (``--seed`` and its index: the same messages on every run, whatever
order the server meets them in), ``--batch`` messages per hypothesis example
(its bookkeeping is paid once for them). A round trip is mostly waiting on a
loaded machine, so several at once keep both the server and the client busy.

Printed: the messages sent per place, the answers the docs do not allow
(``misfits``, target 0, the first few in full), exceptions of ``admission.parse``
(target 0), tracebacks in the server's log (target 0), the server's RSS at the
start, every ``--report-every`` messages and at the end; all before the REST
step (so that a Schemathesis timeout never loses them), then its failures.
Exit status 1 if any target is missed. ``--max-seconds`` ends the websocket part
early (the figures are then those of the messages sent so far). ``--tracemalloc
FILE`` runs the server with ``ARENA_TRACEMALLOC=FILE`` (server/heap_trace.py) and
asks it for a report (``SIGUSR1``) at the start and at every ``--report-every``:
what grew, by traceback (the server runs slower, traced).
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import queue
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from collections import Counter
from dataclasses import dataclass, field
from multiprocessing.sharedctypes import Synchronized
from pathlib import Path
from typing import Any

import httpx
from hypothesis import HealthCheck, Phase, given, seed, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from arena_core.protocol import ErrorMsg
from server import admission, heap_trace
from tests.fuzz import oracle, serve_process
from tests.fuzz.messages import Probe, probe
from tests.fuzz.sessions import Misfit, Player, Spectator, first, kind_of
from tests.fuzz.test_rest_fuzz import KNOWN, failures, schemathesis

# Where each probe goes, in turn: 10 % first messages, 60 % a spectator's, 30 % a player's
# (a fixed cycle: hypothesis's own draw of a place favoured the first one, 36 % in a run)
CYCLE = (
    "spectator", "player", "spectator", "first", "spectator",
    "player", "spectator", "spectator", "player", "spectator",
)  # fmt: skip
KEEP_TEXTS = 20  # misfits and exceptions kept in full per worker (all are counted)


class Stop(BaseException):
    """This worker's share is sent, or ``--max-seconds`` ran out (a BaseException:
    hypothesis lets it through at once)."""


@dataclass
class Figures:
    """What one worker saw (sent back to the main process)."""

    worker: int
    sent: Counter[str] = field(default_factory=Counter)
    kinds: Counter[str] = field(default_factory=Counter)
    misfits: int = 0
    misfit_texts: list[str] = field(default_factory=list)
    parse_errors: int = 0
    parse_misfits: int = 0
    parse_texts: list[str] = field(default_factory=list)
    matches: int = 0
    connections: int = 0
    seconds: float = 0.0
    crashed: str = ""

    @property
    def total(self) -> int:
        return sum(self.sent.values())


class Run:
    """One worker's sessions on the server: each probe sent where it was drawn for."""

    def __init__(
        self,
        worker: int,
        url: str,
        port: int,
        match_id: str,
        keep: Path,
        progress: Synchronized[int],
        misfits: Synchronized[int],
    ) -> None:
        self.figures = Figures(worker)
        self.port, self.match_id, self.keep = port, match_id, keep
        self.spectator = Spectator(port, match_id)
        self.player = Player(url, port)
        self.progress, self.shared_misfits = progress, misfits

    def one(self, place: str, p: Probe) -> None:
        f = self.figures
        kind = kind_of(p)
        f.kinds[kind] += 1
        self._parse(p, kind)
        try:
            if place == "first":
                first(self.port, self.match_id, p, kind)
            elif place == "spectator":
                self.spectator.send(p, kind)
            else:
                self.player.send(p, kind)
        except (Misfit, AssertionError) as e:
            self._misfit(f"{place}: {e}", place, p)
        except Exception as e:  # no answer in time (a timeout), a reset, ...
            self._misfit(f"{place}: {type(e).__name__}: {e}: {p.describe()}", place, p)
        f.sent[place] += 1
        with self.progress.get_lock():
            self.progress.value += 1

    def _misfit(self, text: str, place: str, p: Probe) -> None:
        f = self.figures
        f.misfits += 1
        with self.shared_misfits.get_lock():
            self.shared_misfits.value += 1
        if len(f.misfit_texts) < KEEP_TEXTS:
            f.misfit_texts.append(f"worker {f.worker}: {text}"[:2000])
        kind = "bin" if p.binary else "text"
        name = f"misfit_w{f.worker}_{f.misfits}_{place}_{kind}_{p.pieces}"
        (self.keep / name).write_bytes(p.payload)
        self.spectator.close()  # start clean: a misfit may leave answers unread
        self.player.close()

    def _parse(self, p: Probe, kind: str) -> None:
        """``admission.parse`` in this process: never raises, answers as the oracle says."""
        if kind == oracle.NOT_UTF8:  # a text frame: the transport's 1007; as bytes, bad_json
            kind = oracle.INVALID
        f = self.figures
        try:
            got = admission.parse(p.payload)
        except Exception:
            f.parse_errors += 1
            if len(f.parse_texts) < KEEP_TEXTS:
                f.parse_texts.append(f"{traceback.format_exc()[-1500:]}\n{p.describe()}")
            return
        code = got.code.value if isinstance(got, ErrorMsg) else None
        if not oracle.answer_fits(kind, code):
            f.parse_misfits += 1
            if len(f.parse_texts) < KEEP_TEXTS:
                f.parse_texts.append(f"parse: {code} for a {kind} message: {p.describe()}")

    def close(self) -> None:
        self.spectator.close()
        self.player.close()
        self.figures.matches = self.player.matches
        self.figures.connections = self.spectator.connections


def worker(
    index: int,
    share: int,
    args: argparse.Namespace,
    where: tuple[str, int, str, Path],
    progress: Synchronized[int],
    misfits: Synchronized[int],
    stop: Any,
    results: Any,
) -> None:
    """Sends ``share`` probes of its own seed; puts its ``Figures`` on ``results``."""
    url, port, match_id, keep = where
    run = Run(index, url, port, match_id, keep, progress, misfits)
    batch = max(1, args.batch)

    @seed(args.seed * 1000 + index)
    @settings(
        max_examples=2 * math.ceil(share / batch) + 10,  # ended by Stop once share is sent
        database=None,
        deadline=None,
        phases=[Phase.generate],  # count every case; a misfit is recorded, not shrunk
        suppress_health_check=list(HealthCheck),
    )
    @given(st.lists(probe(), min_size=batch, max_size=batch))
    def fuzz(probes: list[Probe]) -> None:
        for p in probes:
            n = run.figures.total
            if n >= share or stop.is_set():
                raise Stop
            run.one(CYCLE[(n + index) % len(CYCLE)], p)

    t0 = time.monotonic()
    try:
        fuzz()
    except Stop:
        pass
    except BaseException:
        run.figures.crashed = traceback.format_exc()[-3000:]
    finally:
        run.figures.seconds = time.monotonic() - t0
        run.close()
        results.put(run.figures)


CHECKPOINTS = (5_000, 20_000, 50_000, 100_000)  # the RSS plateau's figures (issue 23)


def rss_checkpoints(rss: list[tuple[int, int]], end_kib: int) -> str:
    """The RSS at the first sample at or past each of ``CHECKPOINTS`` reached, at the end, and
    its growth from the first checkpoint on (the first matches' and records' warm-up before)."""
    got = []
    for c in CHECKPOINTS:
        at = next(((n, kib) for n, kib in rss if n >= c), None)
        if at is not None:
            got.append((c, at[1]))
    if not got:
        return f"RSS checkpoints: none reached; end {end_kib / 1024:.1f} MiB"
    later = [kib for n, kib in rss if n >= got[0][0]] + [end_kib]
    return (
        "RSS checkpoints (MiB): "
        + ", ".join(f"{c}: {kib / 1024:.1f}" for c, kib in got)
        + f", end {end_kib / 1024:.1f}; from {got[0][0]} on: {min(later) / 1024:.1f}-"
        f"{max(later) / 1024:.1f}, end minus first {(end_kib - got[0][1]) / 1024:+.1f}"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--messages", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=4, help="processes sending at once")
    ap.add_argument("--batch", type=int, default=25, help="probes per hypothesis example")
    ap.add_argument("--rest-examples", type=int, default=100)
    ap.add_argument("--no-rest", action="store_true")
    ap.add_argument(
        "--rest-timeout", type=float, default=3600.0, help="seconds for the Schemathesis step"
    )
    ap.add_argument("--report-every", type=int, default=5000)
    ap.add_argument("--max-seconds", type=float, default=None)
    ap.add_argument(
        "--tracemalloc", type=Path, default=None, help="the server's heap reports to this file"
    )
    args = ap.parse_args()
    if args.messages < 1 or args.workers < 1:
        ap.error("--messages and --workers must be at least 1")

    tmp = Path(tempfile.mkdtemp(prefix="arena_fuzz_"))
    if args.tracemalloc is not None:
        os.environ[heap_trace.ENV] = str(args.tracemalloc.resolve())
    # the watched match waits for its human seat all run long: past the default hour of
    # waiting_expiry_s it ended, and every later probe was answered match_not_found
    server = serve_process.start(
        tmp / "arena.sqlite3",
        tmp / "serve.log",
        serve_process.wide_args(("--limit", "waiting_expiry_s=10000000")),
    )
    load = os.getloadavg()
    print(f"arena serve at {server.url} (log {server.log}); load {load[0]:.1f}", flush=True)
    try:
        r = httpx.post(f"{server.url}/api/matches", json={"striker": {"kind": "human"}}, timeout=10)
        match_id = r.json()["id"]
        rss = [(0, server.rss_kib())]
        print(f"RSS at the start: {rss[0][1] / 1024:.1f} MiB", flush=True)
        heap_report = args.tracemalloc is not None
        if heap_report:
            server.proc.send_signal(signal.SIGUSR1)
        ctx = mp.get_context("fork")
        progress, misfits = ctx.Value("q", 0), ctx.Value("q", 0)
        stop, results = ctx.Event(), ctx.Queue()
        shares = [
            args.messages // args.workers + (i < args.messages % args.workers)
            for i in range(args.workers)
        ]
        where = (server.url, server.port, match_id, tmp)
        t0 = time.monotonic()
        procs = [
            ctx.Process(
                target=worker,
                args=(i, n, args, where, progress, misfits, stop, results),
                daemon=True,
            )
            for i, n in enumerate(shares)
            if n > 0
        ]
        for p in procs:
            p.start()
        got: list[Figures] = []
        next_report = args.report_every
        while len(got) < len(procs):
            try:
                got.append(results.get(timeout=0.5))
            except queue.Empty:
                if not any(p.is_alive() for p in procs):
                    break
            if args.max_seconds is not None and time.monotonic() - t0 > args.max_seconds:
                if not stop.is_set():
                    print(f"--max-seconds {args.max_seconds:.0f} ran out", flush=True)
                stop.set()
            n = progress.value
            while n >= next_report:
                rss.append((n, server.rss_kib()))
                if heap_report:
                    server.proc.send_signal(signal.SIGUSR1)
                elapsed = time.monotonic() - t0
                load = os.getloadavg()
                print(
                    f"  {n:7d} messages, {n / elapsed:5.0f}/s, misfits {misfits.value}, "
                    f"RSS {rss[-1][1] / 1024:.1f} MiB, load {load[0]:.1f}",
                    flush=True,
                )
                next_report += args.report_every
        elapsed = time.monotonic() - t0
        for p in procs:
            p.join(30)
        lost = len(procs) - len(got)
        time.sleep(1.0)  # the server's last answers and records settle
        end_rss = server.rss_kib()
        tracebacks = server.failures_since(0)

        sent: Counter[str] = Counter()
        kinds: Counter[str] = Counter()
        for f in got:
            sent.update(f.sent)
            kinds.update(f.kinds)
        total = sum(sent.values())
        n_misfits = sum(f.misfits for f in got)
        parse_errors = sum(f.parse_errors for f in got)
        parse_misfits = sum(f.parse_misfits for f in got)
        crashed = [f for f in got if f.crashed]
        load = os.getloadavg()
        print(
            f"\n{total} fuzzed messages in {elapsed:.0f} s ({total / elapsed:.0f}/s, "
            f"{len(procs)} workers, load {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}): {dict(sent)}"
        )
        print(f"oracle verdicts: {dict(kinds)}")
        print(
            f"matches the players used: {sum(f.matches for f in got)}, "
            f"spectator connections: {sum(f.connections for f in got)}"
        )
        print(f"misfits (answers the docs do not allow): {n_misfits}; probes kept in {tmp}")
        for f in got:
            for m in f.misfit_texts[:3]:
                print(f"  {m}")
        print(f"admission.parse: exceptions {parse_errors}, misfits {parse_misfits}")
        for f in got:
            for m in f.parse_texts[:3]:
                print(f"  {m}")
        for f in crashed:
            print(f"worker {f.worker} crashed:\n{f.crashed}")
        if lost:
            print(f"workers that sent no figures back: {lost}")
        print(f"tracebacks in the server's log: {len(tracebacks)}")
        for tb in tracebacks[:3]:
            print(tb[-1500:])
        start_rss = rss[0][1]
        print(
            f"server RSS: start {start_rss / 1024:.1f} MiB, end {end_rss / 1024:.1f} MiB "
            f"(+{(end_rss - start_rss) / 1024:.1f} MiB); samples "
            + ", ".join(f"{n}: {kib / 1024:.1f}" for n, kib in rss),
            flush=True,
        )
        print(rss_checkpoints(rss, end_rss), flush=True)
        missed = bool(n_misfits or parse_errors or parse_misfits or tracebacks or crashed or lost)
        if not args.no_rest:
            t = time.monotonic()
            try:
                rest = schemathesis(
                    server.url, args.rest_examples, args.seed, tmp / "junit.xml", args.rest_timeout
                )
            except subprocess.TimeoutExpired as e:
                print(f"REST (Schemathesis): no result in {e.timeout:.0f} s", flush=True)
                return 1
            found = failures(rest.stdout)
            rest_bad = found - set(KNOWN)
            summary = [line for line in rest.stdout.splitlines() if "generated," in line]
            print(
                f"REST (Schemathesis, {args.rest_examples} examples an operation, "
                f"{time.monotonic() - t:.0f} s, exit {rest.returncode}): {summary}"
            )
            print(f"  failures: {sorted(found)}; not among the known ones: {sorted(rest_bad)}")
            missed = missed or bool(rest_bad) or (rest.returncode != 0 and not KNOWN)
        return 1 if missed else 0
    finally:
        print(f"server exit code: {server.stop()}")


if __name__ == "__main__":
    sys.exit(main())
