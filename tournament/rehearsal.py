"""``arena study rehearse``: people-like participants play a study protocol in real browsers.

One ``arena serve --study FILE --db PATH`` process; M headless Chromium pages at once
open ``/study.html`` and go through it as a participant does (code, consent,
instructions, blocks, breaks, results). What each page's participant does comes from a
person model (``Participant.brain``) fed by the frames the page itself receives, read
from its websocket as Playwright sees them: the state frames (what the page draws, so
what a person sees) give the model its ``Observation``; the model's stick goes to the
page through a Gamepad API stub (``PAD_SCRIPT``: ``navigator.getGamepads`` overridden
by ``page.add_init_script``), and a keeper's dive through the keyboard (Z / C). The
page's own code reads both as it reads a person's (web/static/js/input.js).

Who plays: codes P01, P02... are the human-model strikers (``human-model:N``); K01 is
the expert keeper (the strategic keeper, the paper's EHCG), K02... human-model keepers
(``human-keeper:N``), for a protocol whose groups take those codes (studies/paper2013.toml).
Their reaction times are the models' own. Then the records are checked (every trial
the protocol asks for, none lost, none twice) and the report is written
(tournament/study_report.py). One page's driving is tournament/rehearsal_page.py.
"""

from __future__ import annotations

import asyncio
import json
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx

from arena_core.study_protocol import ProtocolError, StudyProtocol, load_protocol
from server.study_data import trial_rows
from tournament.rehearsal_page import Participant, play_participant
from tournament.study_report import study_report, write_study_report

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [  # headless, and nothing that reaches out to the network (the tests use these too)
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
KEEPER_SHARE = 6  # one participant in six keeps goal (5 of the paper's 30: its 10 runs)


class RehearsalError(Exception):
    """The rehearsal could not run (no browser, no server, a bad protocol)."""


def participants_for(protocol: StudyProtocol, n: int) -> list[Participant]:
    """``n`` codes, one in ``KEEPER_SHARE`` a keeper when the protocol takes K codes."""

    def takes(code: str) -> bool:
        try:
            return bool(protocol.plan_for(code))
        except ValueError:
            return False

    keepers = max(1, round(n / KEEPER_SHARE)) if n > 1 and takes("K01") else 0
    out = [Participant(f"K{i + 1:02d}", i, expert=i == 0) for i in range(keepers)]
    out += [Participant(f"P{i + 1:02d}", i) for i in range(n - keepers)]
    for p in out:
        if not takes(p.code):
            raise RehearsalError(f"the protocol gives participant {p.code} no blocks")
    return out


def start_server(
    protocol: Path, db: Path, port: int | None, log: Path, cpus: set[int] | None = None
) -> tuple[subprocess.Popen[bytes], str]:
    """``arena serve --study FILE --db PATH`` as its own process; its URL once it answers.

    ``cpus``: the CPUs the server may run on (``os.sched_setaffinity``), None for all."""
    cmd = [
        sys.executable, "-m", "arena_cli.main", "serve", "--study", str(protocol), "--db", str(db),
        "--port", str(port or 0), "--no-exhibition", "--log-level", "warning",
    ]  # fmt: skip
    with log.open("wb") as out:
        # A session of its own: a Ctrl-C at the terminal reaches the rehearsal, which closes
        # the pages first and then stops the server itself.
        proc = subprocess.Popen(
            cmd,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=None if cpus is None else lambda: os.sched_setaffinity(0, cpus),
        )
    deadline = time.monotonic() + 60
    while True:
        if proc.poll() is not None:
            raise RehearsalError(f"arena serve exited: {log.read_text(errors='replace')[-2000:]}")
        if time.monotonic() > deadline:
            proc.kill()
            raise RehearsalError("arena serve did not start within 60 s")
        found = re.search(r"(http://127\.0\.0\.1:\d+)/", log.read_text(errors="replace"))
        if found:
            try:
                if httpx.get(f"{found.group(1)}/api/health", timeout=2).status_code == 200:
                    return proc, found.group(1)
            except httpx.HTTPError:
                pass
        time.sleep(0.1)


def cpu_seconds(pid: int) -> float:
    """The user + system CPU time a process has used so far (from /proc), 0 if unknown."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def stop_server(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)  # as Ctrl-C: every match ends, the writes finish
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


async def play_all(
    url: str,
    people: list[Participant],
    browsers: int,
    log: Callable[[str], None],
    deadlines: dict[str, float],
) -> list[dict[str, Any]]:
    try:
        from playwright.async_api import async_playwright
    except ModuleNotFoundError:
        raise RehearsalError("the rehearsal needs playwright (pip install playwright)") from None
    if not Path(CHROMIUM).is_file():
        raise RehearsalError(
            f"the rehearsal drives Chromium at {CHROMIUM}: apt-get install chromium"
        )
    gate = asyncio.Semaphore(browsers)
    # Ctrl-C (or SIGTERM) ends the rehearsal at the pages' next look: each closes its page,
    # then the server stops and the records so far are checked and reported.
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)

    async def one(browser: Any, who: Participant) -> dict[str, Any]:
        async with gate:
            if stop.is_set():
                return {"code": who.code, "failures": ["not started: stopped"], "trials": 0}
            try:
                return await play_participant(browser, url, who, deadlines[who.code], stop, log)
            except Exception as e:  # one participant's page must not end the others'
                log(f"{who.code}: failed: {type(e).__name__}: {str(e).splitlines()[0]}")
                return {"code": who.code, "failures": [f"{type(e).__name__}: {e}"], "trials": 0}

    async with async_playwright() as pw:
        browser = await pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            return list(await asyncio.gather(*(one(browser, p) for p in people)))
        finally:
            await browser.close()
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.remove_signal_handler(sig)


@dataclass(frozen=True, slots=True)
class RecordCheck:
    """Data trials the protocol asks for against those stored, per participant and block."""

    expected: int
    stored: int
    missing: tuple[str, ...]  # "P01 block 1 trial 3"
    twice: tuple[str, ...]

    @property
    def exact(self) -> bool:
        return not self.missing and not self.twice and self.expected == self.stored


def check_records(
    conn: sqlite3.Connection, protocol: StudyProtocol, people: list[Participant]
) -> RecordCheck:
    rows = [r for r in trial_rows(conn) if r["protocol_digest"] == protocol.digest]
    seen = Counter((r["participant"], r["block"], r["trial"]) for r in rows if r["data"])
    expected, missing = 0, []
    for p in people:
        for k, b in enumerate(protocol.plan_for(p.code)):
            if b.practice:
                continue
            expected += b.trials
            missing += [
                f"{p.code} block {k} trial {t}"
                for t in range(b.trials)
                if (p.code, k, t) not in seen
            ]
    twice = tuple(f"{c} block {k} trial {t} ({n} times)" for (c, k, t), n in seen.items() if n > 1)
    return RecordCheck(expected, sum(seen.values()), tuple(missing), twice)


def rehearse(
    protocol: Path,
    db: Path,
    participants: int,
    browsers: int,
    out: Path,
    port: int | None = None,
    seed: int = 0,
    log: Callable[[str], None] = lambda line: print(line, file=sys.stderr, flush=True),
    server_cpus: set[int] | None = None,
) -> tuple[str, bool]:
    """Run the rehearsal; returns its summary line (the numbers are in ``out``/rehearsal.json)
    and whether it went as the protocol asks: every page done, the records exact.

    ``server_cpus`` pins the server to those CPUs; the pages (Playwright, Chromium) run
    where this process may run (``os.sched_setaffinity`` before calling, to pin them)."""
    try:
        proto = load_protocol(protocol)
    except ProtocolError as e:
        raise RehearsalError(str(e)) from None
    people = participants_for(proto, participants)
    for p in people:
        p.subject = (p.subject + seed) % 30 if not p.expert else p.subject
    # The longest plans first, so that the keepers' runs do not start last.
    people.sort(key=lambda p: -sum(b.trials for b in proto.plan_for(p.code)))
    db.parent.mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    proc, url = start_server(protocol, db, port, out / "serve.log", server_cpus)
    started = time.monotonic()
    try:
        httpx.post(f"{url}/api/stats/reset", timeout=10)
        cpu0 = cpu_seconds(proc.pid)  # the server's start-up, not the study's
        deadlines = {
            p.code: 120.0 + sum(b.trials * (b.time_limit_s + 15.0) for b in proto.plan_for(p.code))
            for p in people
        }
        played = asyncio.run(play_all(url, people, browsers, log, deadlines))
        try:
            stats = httpx.get(f"{url}/api/stats", timeout=10).json()
        except httpx.HTTPError:
            stats = {}
        server_cpu = cpu_seconds(proc.pid)
    finally:
        stop_server(proc)
    wall = time.monotonic() - started
    conn = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True)
    conn.row_factory = sqlite3.Row
    try:
        check = check_records(conn, proto, people)
        rep = study_report(conn)
    finally:
        conn.close()
    write_study_report(rep, out, str(db), out / "report.json")
    result = {
        "participants": len(people),
        "browsers": browsers,
        "wall_s": round(wall, 1),
        "server_cpu_s": round(server_cpu, 1),
        "server_cpus": sorted(server_cpus) if server_cpus is not None else None,
        # the server's CPU from the stats' reset to the end, per realtime tick it played
        # (each rehearsal match has one page seat: the page's cost with its match's)
        "server_us_per_tick": (
            round(1e6 * (server_cpu - cpu0) / stats["ticks"]) if stats.get("ticks") else None
        ),
        "protocol_digest": proto.digest,
        "expected_data_trials": check.expected,
        "stored_data_trials": check.stored,
        "missing": list(check.missing),
        "twice": list(check.twice),
        "exact": check.exact,
        "tick_lateness": stats,
        "pages": played,
    }
    (out / "rehearsal.json").write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    late = stats.get("p99_ms")
    failed = [p["code"] for p in played if p["failures"]]
    line = (
        f"{len(people)} participants on {browsers} pages in {wall:.0f} s"
        f"{f' ({len(failed)} with failures: ' + ', '.join(failed) + ')' if failed else ''}: "
        f"{check.stored}/{check.expected} data trials stored"
        f" ({len(check.missing)} missing, {len(check.twice)} twice); "
        f"realtime tick lateness p99 {'-' if late is None else f'{late:.2f} ms'} over "
        f"{int(stats.get('ticks', 0))} ticks; report: {out / 'report.md'}"
    )
    return line, check.exact and not failed
