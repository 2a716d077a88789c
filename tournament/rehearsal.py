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
(tournament/study_report.py).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import re
import signal
import sqlite3
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

from agents.base import Agent
from agents.registry import make_agent
from arena_core.geometry import DEFAULT_GEOMETRY
from arena_core.protocol import STICK_DEAD_ZONE
from arena_core.study_protocol import ProtocolError, StudyProtocol, load_protocol
from arena_core.types import Observation, Outcome, Pose, Role, Vec2
from server.study_data import trial_rows
from tournament.study_report import study_report, write_study_report

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [  # as tests/chromium.py starts it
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
STEP_POLL_S = 0.2
PAD_DELTA = 0.1  # stick moves smaller than this (tremor) are not sent to the page
REST = 0.1  # |action| under this is a thumb at rest (the models' lowest push level is 0.25)
DIVE_PRESS_S = 0.1
ACTION_TIMEOUT_MS = 5000
LEAVE_TIMEOUT_MS = 30000  # a card clicked and not left by then is clicked again

# The Gamepad API stub: one standard pad whose axes and A button the driver sets
# through ``window.__rehearsalPad.set({axes, a})``. Documented in docs/study.md.
PAD_SCRIPT = """
(() => {
  const button = (on) => ({ pressed: on, touched: on, value: on ? 1 : 0 });
  const pad = {
    id: "arena rehearsal pad (STANDARD GAMEPAD)", index: 0, connected: true,
    mapping: "standard", timestamp: 0, axes: [0, 0, 0, 0],
    buttons: Array.from({ length: 17 }, () => button(false)),
  };
  window.__rehearsalPad = {
    set(v) {
      pad.axes = v.axes.slice();
      pad.buttons[0] = button(Boolean(v.a));
      pad.timestamp = performance.now();
    },
  };
  Object.defineProperty(navigator, "getGamepads", { value: () => [pad], configurable: true });
})();
"""


class RehearsalError(Exception):
    """The rehearsal could not run (no browser, no server, a bad protocol)."""


def stick(v: float, psi: float = STICK_DEAD_ZONE) -> float:
    """The stick position that input.js's dead zone turns into ``v`` (the inverse of it).

    A model's action under ``REST`` is its tremor around a thumb at rest, which a pad's
    dead zone swallows: the stick stays at 0."""
    if abs(v) < REST:
        return 0.0
    return math.copysign(min(1.0, psi + abs(v) * (1.0 - psi)) + 1e-4, v)


@dataclass
class Participant:
    code: str
    subject: int
    expert: bool = False

    def brain(self, role: str) -> Agent:
        if role == "striker":
            return make_agent(f"human-model:{self.subject}", Role.STRIKER)
        if self.expert:
            return make_agent("strategic", Role.KEEPER)
        return make_agent(f"human-keeper:{self.subject}", Role.KEEPER)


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


@dataclass
class PageDriver:
    """One page's participant: frames in (Playwright's view of its websocket), pad out."""

    page: Any
    who: Participant
    brain: Agent | None = None
    role: str | None = None
    want: dict[str, Any] = field(default_factory=lambda: {"axes": [0.0] * 4, "a": False})
    sent: dict[str, Any] = field(default_factory=lambda: {"axes": [0.0] * 4, "a": False})
    changed: asyncio.Event = field(default_factory=asyncio.Event)
    dive: int = 0
    frames: int = 0
    trials_started: int = 0
    dives: int = 0  # dive keys pressed
    pad_sends: int = 0

    def on_websocket(self, ws: Any) -> None:
        if "/ws/matches/" in ws.url:
            ws.on("framereceived", self.on_frame)

    def on_frame(self, payload: str | bytes) -> None:
        if isinstance(payload, bytes) or not payload.startswith('{"type":'):
            return
        head = payload[:24]
        if '"state"' in head:
            self.frames += 1
            self._state(json.loads(payload))
        elif '"welcome"' in head:
            self._welcome(json.loads(payload))
        elif '"event"' in head:
            self._event(json.loads(payload))

    def _welcome(self, m: dict[str, Any]) -> None:
        seats = m["match"]["seats"]
        role = next(r for r in ("striker", "keeper") if seats[r]["kind"] == "human")
        if self.brain is None or role != self.role or m["match"]["id"] != getattr(self, "mid", ""):
            self.mid = m["match"]["id"]
            self.role = role
            self.brain = self.who.brain(role)
            self.brain.reset(DEFAULT_GEOMETRY, Role(role), hash((self.who.code, self.mid)) & 0xFFFF)
            snap = m.get("snapshot") or {}
            if snap.get("in_trial"):
                self.brain.start_trial(int(snap.get("trial", 0)))

    def _event(self, m: dict[str, Any]) -> None:
        if self.brain is None:
            return
        if m.get("kind") == "trial_start":
            self.trials_started += 1
            self.dive = 0
            self.brain.start_trial(int(m.get("trial", 0)))
            self._set(0.0, 0.0, 0.0, False)
        elif m.get("kind") == "outcome":
            d = m.get("detail") or {}
            with contextlib.suppress(ValueError):
                self.brain.end_trial(Outcome(d.get("outcome", "timeout")))
            self._set(0.0, 0.0, 0.0, False)

    def _state(self, m: dict[str, Any]) -> None:
        if self.brain is None or self.role is None:
            return
        s = m["state"]
        own, opp = (
            (s["striker"], s["keeper"]) if self.role == "striker" else (s["keeper"], s["striker"])
        )
        dived = s["keeper_dive"] != 0 if self.role == "striker" else False
        obs = Observation(
            m["tick"],
            m["t"],
            Pose(own["x"], own["y"], own["theta"]),
            Pose(opp["x"], opp["y"], opp["theta"]),
            Vec2(s["ball"]["x"], s["ball"]["y"]),
            Vec2(s["ball_velocity"]["x"], s["ball_velocity"]["y"]),
            bool(s["kicked"]),
            dived,
            0.0,
        )
        a = self.brain.act(obs)
        if a.dive and not self.dive:
            self.dive = int(a.dive)
            asyncio.get_running_loop().create_task(self._press_dive(self.dive))
        self._set(a.dx, a.dy, a.dtheta, bool(a.kick))

    def _set(self, dx: float, dy: float, dtheta: float, kick: bool) -> None:
        # the standard mapping: stick up and left are negative (input.js)
        axes = [stick(-dy), stick(-dx), stick(-dtheta), 0.0]
        old = self.sent["axes"]
        moved = any(
            abs(a - b) >= PAD_DELTA or (a == 0.0) != (b == 0.0)
            for a, b in zip(axes, old, strict=True)
        )
        if moved or kick != self.sent["a"]:
            self.want = {"axes": axes, "a": kick}
            self.changed.set()

    async def _press_dive(self, side: int) -> None:
        key = "KeyZ" if side > 0 else "KeyC"
        self.dives += 1
        await self.page.keyboard.down(key)
        await asyncio.sleep(DIVE_PRESS_S)
        await self.page.keyboard.up(key)

    async def pad_updates(self) -> None:
        """Newest wins: the page gets the latest stick, never a queue of old ones."""
        while True:
            await self.changed.wait()
            self.changed.clear()
            want = self.want
            self.sent = want
            self.pad_sends += 1
            try:
                await self.page.evaluate("v => window.__rehearsalPad.set(v)", want)
            except Exception:  # the page navigated or closed meanwhile
                return


CLICKS = {
    "consent": "#consent-agree",
    "instructions": "#begin",
    "break": "#break-skip",
    "failed": "#failed-next",
}


async def _click_through(page: Any, step: str, who: Participant, failures: list[str]) -> bool:
    """Do what a participant does on the card ``step``; True once the results show.

    After a click it waits for the page to leave the card (its request to the server
    answered), as a person waits, instead of clicking again on a slow server.
    """
    t = ACTION_TIMEOUT_MS
    if step == "results":
        return True
    if step == "setup":
        await page.fill("input[name=participant]", who.code, timeout=t)
        await page.click("#setup-form button", timeout=t)
    elif step in CLICKS:
        if step == "instructions" and not await page.is_enabled("#begin", timeout=t):
            return False
        if step == "failed":
            failures.append(await page.text_content("#failed-reason", timeout=t) or "")
        await page.click(CLICKS[step], timeout=t)
    else:
        return False  # the game, a break's countdown, a pause: nothing to click
    await page.wait_for_function(
        "s => document.body.dataset.step !== s", arg=step, timeout=LEAVE_TIMEOUT_MS
    )
    return False


async def play_participant(
    browser: Any,
    url: str,
    who: Participant,
    deadline_s: float,
    stop: asyncio.Event,
    log: Callable[[str], None],
) -> dict[str, Any]:
    """One participant through the study page, from the code to the results card.

    A card that changes under a click (the page moved on meanwhile) is read again;
    a participant not done within ``deadline_s`` is given up and reported so.
    """
    from playwright.async_api import Error as PlaywrightError

    ctx = await browser.new_context(viewport={"width": 1000, "height": 760})
    page = await ctx.new_page()
    await page.add_init_script(PAD_SCRIPT)
    d = PageDriver(page, who)
    page.on("websocket", d.on_websocket)
    updater = asyncio.get_running_loop().create_task(d.pad_updates())
    started = time.monotonic()
    failures: list[str] = []
    summary = ""
    try:
        await page.goto(f"{url}/study.html")
        while True:
            if time.monotonic() - started > deadline_s:
                failures.append(f"not done after {deadline_s:.0f} s")
                break
            if stop.is_set():
                failures.append("stopped")
                break
            step = "?"
            try:
                step = await page.evaluate("document.body.dataset.step || ''")
                if await _click_through(page, step, who, failures):
                    summary = await page.text_content("#results-summary") or ""
                    break
            except PlaywrightError as e:  # a timeout: the card changed under the click
                log(f"{who.code} on {step!r}: {str(e).splitlines()[0]} (reading the page again)")
            await asyncio.sleep(STEP_POLL_S)
    finally:
        updater.cancel()
        await ctx.close()
    took = time.monotonic() - started
    log(
        f"{who.code}: done in {took:.0f} s, {d.trials_started} trials, {d.frames} frames, "
        f"{d.pad_sends} pad changes, {d.dives} dives: {summary}"
    )
    return {
        "code": who.code,
        "seconds": round(took, 1),
        "trials": d.trials_started,
        "frames": d.frames,
        "pad_changes": d.pad_sends,
        "dives": d.dives,
        "failures": failures,
    }


def start_server(
    protocol: Path, db: Path, port: int | None, log: Path
) -> tuple[subprocess.Popen[bytes], str]:
    """``arena serve --study FILE --db PATH`` as its own process; its URL once it answers."""
    cmd = [
        sys.executable, "-m", "arena_cli.main", "serve", "--study", str(protocol), "--db", str(db),
        "--port", str(port or 0), "--no-exhibition", "--log-level", "warning",
    ]  # fmt: skip
    with log.open("wb") as out:
        # A session of its own: a Ctrl-C at the terminal reaches the rehearsal, which closes
        # the pages first and then stops the server itself.
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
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
) -> tuple[str, bool]:
    """Run the rehearsal; returns its summary line (the numbers are in ``out``/rehearsal.json)
    and whether it went as the protocol asks: every page done, the records exact."""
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
    proc, url = start_server(protocol, db, port, out / "serve.log")
    started = time.monotonic()
    try:
        httpx.post(f"{url}/api/stats/reset", timeout=10)
        deadlines = {
            p.code: 120.0 + sum(b.trials * (b.time_limit_s + 15.0) for b in proto.plan_for(p.code))
            for p in people
        }
        played = asyncio.run(play_all(url, people, browsers, log, deadlines))
        try:
            stats = httpx.get(f"{url}/api/stats", timeout=10).json()
        except httpx.HTTPError:
            stats = {}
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
