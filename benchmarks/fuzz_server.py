"""The long fuzzing run: many fuzzed messages against ``arena serve``, and its REST API.

    .venv/bin/python benchmarks/fuzz_server.py [--messages 100000] [--seed 1]
        [--rest-examples 100] [--no-rest] [--report-every 5000] [--max-seconds S]

(``make fuzz`` runs it at the default size.) The server runs in its own process,
as ``arena serve`` with the fuzz tests' widened per-connection budgets
(tests/fuzz/serve_process.py: each message is answered for what it is, not
``rate_limited``). Messages are drawn from docs/schema/client_message.json and
mutated as in the suite (tests/fuzz/messages.py), sent as a connection's first
message (10 %), a spectator's (60 %) and a lockstep player's (30 %), each answer
judged by tests/fuzz/oracle.py against docs/protocol.md. Every message is also
given to ``server.admission.parse`` in this process, which must never raise and
must answer as the oracle says. Then Schemathesis runs over every REST operation
with ``--rest-examples`` examples each.

Printed: the messages sent per place, the answers the docs do not allow
(``misfits``, target 0, the first few in full), exceptions of ``admission.parse``
(target 0), tracebacks in the server's log (target 0), the server's RSS at the
start, every ``--report-every`` messages and at the end, and the REST failures.
Exit status 1 if any target is missed. ``--max-seconds`` ends the websocket part
early (the figures are then those of the messages sent so far).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import traceback
from collections import Counter
from pathlib import Path

import httpx
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from arena_core.protocol import ErrorMsg
from server import admission
from tests.fuzz import oracle, serve_process
from tests.fuzz.messages import Probe, probe
from tests.fuzz.sessions import Misfit, Player, Spectator, first, kind_of
from tests.fuzz.test_rest_fuzz import KNOWN, failures, schemathesis


class TimeUp(BaseException):
    """``--max-seconds`` ran out (a BaseException: hypothesis lets it through at once)."""


PLACES = ("first", "spectator", "player")
WEIGHTS = (1, 6, 3)


class Run:
    def __init__(
        self, server: serve_process.ServeProcess, match_id: str, every: int, keep: Path
    ) -> None:
        self.server = server
        self.keep = keep  # each misfit's probe, to replay
        self.match_id = match_id
        self.spectator = Spectator(server.port, match_id)
        self.player = Player(server.url, server.port)
        self.every = every
        self.sent: Counter[str] = Counter()
        self.kinds: Counter[str] = Counter()
        self.misfits: list[str] = []
        self.parse_errors: list[str] = []
        self.parse_misfits: list[str] = []
        self.rss: list[tuple[int, int]] = [(0, server.rss_kib())]
        self.t0 = time.monotonic()
        self.deadline: float | None = None

    def one(self, place: str, p: Probe) -> None:
        if self.deadline is not None and time.monotonic() > self.deadline:
            raise TimeUp
        kind = kind_of(p)
        self.kinds[kind] += 1
        self._parse(p, kind)
        try:
            if place == "first":
                first(self.server.port, self.match_id, p)
            elif place == "spectator":
                self.spectator.send(p)
            else:
                self.player.send(p)
        except (Misfit, AssertionError) as e:
            self.misfits.append(f"{place}: {e}"[:2000])
            self._keep(place, p)
            self.spectator.close()  # start clean: a misfit may leave answers unread
            self.player.close()
        except Exception as e:  # no answer in time (a timeout), a reset, ...
            self.misfits.append(f"{place}: {type(e).__name__}: {e}: {p.describe()}"[:2000])
            self._keep(place, p)
            self.spectator.close()
            self.player.close()
        self.sent[place] += 1
        n = sum(self.sent.values())
        if n % self.every == 0:
            self.rss.append((n, self.server.rss_kib()))
            rate = n / (time.monotonic() - self.t0)
            print(
                f"  {n:7d} messages, {rate:5.0f}/s, misfits {len(self.misfits)}, "
                f"RSS {self.rss[-1][1] / 1024:.1f} MiB",
                flush=True,
            )

    def _keep(self, place: str, p: Probe) -> None:
        name = f"misfit_{len(self.misfits)}_{place}_{'bin' if p.binary else 'text'}_{p.pieces}"
        (self.keep / name).write_bytes(p.payload)

    def _parse(self, p: Probe, kind: str) -> None:
        """``admission.parse`` in this process: never raises, answers as the oracle says."""
        if kind == oracle.NOT_UTF8:  # a text frame: the transport's 1007; as bytes, bad_json
            kind = oracle.INVALID
        try:
            got = admission.parse(p.payload)
        except Exception:
            self.parse_errors.append(f"{traceback.format_exc()[-1500:]}\n{p.describe()}")
            return
        code = got.code.value if isinstance(got, ErrorMsg) else None
        if not oracle.answer_fits(kind, code):
            self.parse_misfits.append(f"parse: {code} for a {kind} message: {p.describe()}")

    def close(self) -> None:
        self.spectator.close()
        self.player.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--messages", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rest-examples", type=int, default=100)
    ap.add_argument("--no-rest", action="store_true")
    ap.add_argument("--report-every", type=int, default=5000)
    ap.add_argument("--max-seconds", type=float, default=None)
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="arena_fuzz_"))
    # the watched match waits for its human seat all run long: past the default hour of
    # waiting_expiry_s it ended, and every later probe was answered match_not_found
    server = serve_process.start(
        tmp / "arena.sqlite3",
        tmp / "serve.log",
        serve_process.wide_args(("--limit", "waiting_expiry_s=10000000")),
    )
    print(f"arena serve at {server.url} (log {server.log})", flush=True)
    try:
        r = httpx.post(f"{server.url}/api/matches", json={"striker": {"kind": "human"}}, timeout=10)
        run = Run(server, r.json()["id"], args.report_every, tmp)
        print(f"RSS at the start: {run.rss[0][1] / 1024:.1f} MiB", flush=True)
        places = st.sampled_from(
            [p for p, w in zip(PLACES, WEIGHTS, strict=True) for _ in range(w)]
        )

        @seed(args.seed)
        @settings(
            max_examples=args.messages,
            database=None,
            deadline=None,
            phases=["generate"],  # count every case; a misfit is recorded, not shrunk
            suppress_health_check=list(HealthCheck),
        )
        @given(places, probe())
        def fuzz(place: str, p: Probe) -> None:
            run.one(place, p)

        t = time.monotonic()
        if args.max_seconds is not None:
            run.deadline = t + args.max_seconds
        try:
            fuzz()
        except TimeUp:
            print(f"--max-seconds {args.max_seconds:.0f} ran out", flush=True)
        elapsed = time.monotonic() - t
        run.close()
        time.sleep(1.0)
        end_rss = server.rss_kib()
        tracebacks = server.failures_since(0)
        rest = None
        if not args.no_rest:
            rest = schemathesis(server.url, args.rest_examples, args.seed, tmp / "junit.xml")
        total = sum(run.sent.values())
        rate = total / elapsed
        print(f"\n{total} fuzzed messages in {elapsed:.0f} s ({rate:.0f}/s): {dict(run.sent)}")
        print(f"oracle verdicts: {dict(run.kinds)}")
        print(
            f"matches the player used: {run.player.matches}, "
            f"spectator connections: {run.spectator.connections}"
        )
        print(f"misfits (answers the docs do not allow): {len(run.misfits)}; probes kept in {tmp}")
        for m in run.misfits[:5]:
            print(f"  {m}")
        print(
            f"admission.parse: exceptions {len(run.parse_errors)}, misfits {len(run.parse_misfits)}"
        )
        for m in (run.parse_errors + run.parse_misfits)[:5]:
            print(f"  {m}")
        print(f"tracebacks in the server's log: {len(tracebacks)}")
        for tb in tracebacks[:3]:
            print(tb[-1500:])
        start_rss = run.rss[0][1]
        print(
            f"server RSS: start {start_rss / 1024:.1f} MiB, end {end_rss / 1024:.1f} MiB "
            f"(+{(end_rss - start_rss) / 1024:.1f} MiB); samples "
            + ", ".join(f"{n}: {kib / 1024:.1f}" for n, kib in run.rss)
        )
        rest_bad: set[tuple[str, str]] = set()
        if rest is not None:
            found = failures(rest.stdout)
            rest_bad = found - set(KNOWN)
            summary = [line for line in rest.stdout.splitlines() if "generated," in line]
            print(f"REST (Schemathesis, {args.rest_examples} examples an operation): {summary}")
            print(f"  failures: {sorted(found)}; not among the known ones: {sorted(rest_bad)}")
        missed = run.misfits or run.parse_errors or run.parse_misfits or tracebacks or rest_bad
        return 1 if missed else 0
    finally:
        print(f"server exit code: {server.stop()}")


if __name__ == "__main__":
    sys.exit(main())
