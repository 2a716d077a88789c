"""One study page played by a person model: the page's frames in, a gamepad and keys out.

``play_participant`` opens ``/study.html`` in a Playwright page and goes through it as
a participant does (code, consent, instructions, blocks, breaks, results), clicking a
card and waiting for the page to leave it. ``PageDriver`` reads the frames the page
itself receives, from its websocket as Playwright sees it: the state frames (what the
page draws, so what a person sees) become the model's ``Observation``; the model's
stick goes to the page through a Gamepad API stub (``PAD_SCRIPT``:
``navigator.getGamepads`` overridden by ``page.add_init_script``) and a keeper's dive
through the keyboard (Z / C). The page's own code reads both as it reads a person's
(web/static/js/input.js). tournament/rehearsal.py runs many of these against a server.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.base import Agent
from agents.registry import make_agent
from arena_core.geometry import DEFAULT_GEOMETRY
from arena_core.protocol import STICK_DEAD_ZONE
from arena_core.types import Observation, Outcome, Pose, Role, Vec2

STEP_POLL_S = 0.2  # a card is read again this often
# ... and the game this often: nothing to click there, and each look is a round trip to the
# page (Playwright's pipe, the page's main thread) that the pad changes and dives queue behind
GAME_POLL_S = 1.0
PAD_DELTA = 0.1  # stick moves smaller than this (tremor) are not sent to the page
REST = 0.1  # |action| under this is a thumb at rest (the models' lowest push level is 0.25)
DIVE_PRESS_S = 0.1
ACTION_TIMEOUT_MS = 5000
LEAVE_TIMEOUT_MS = 30000  # a card clicked and not left by then is clicked again


# The Gamepad API stub: one standard pad whose axes and A and B buttons the driver (or a
# test) sets through ``window.__rehearsalPad.set({axes, a, b})``. Documented in docs/study.md.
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
      pad.buttons[1] = button(Boolean(v.b));
      pad.timestamp = performance.now();
    },
  };
  Object.defineProperty(navigator, "getGamepads", { value: () => [pad], configurable: true });
})();
"""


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


@dataclass
class PageDriver:
    """One page's participant: frames in (Playwright's view of its websocket), pad out."""

    page: Any
    who: Participant
    brain: Agent | None = None
    role: str | None = None
    match_id: str = ""
    want: dict[str, Any] = field(default_factory=lambda: {"axes": [0.0] * 4, "a": False})
    sent: dict[str, Any] = field(default_factory=lambda: {"axes": [0.0] * 4, "a": False})
    changed: asyncio.Event = field(default_factory=asyncio.Event)
    dive: int = 0
    frames: int = 0
    trials_started: int = 0
    dives: int = 0  # dive keys pressed
    pad_sends: int = 0
    # The driver's own lag (docs/study.md): each state frame's lateness at the driver (its
    # arrival less its trial time, over the least of the trial), the round trip of each pad
    # change to the page, and each dive's ticks from the frame it answered to the server's
    # dive event.
    frame_late_s: list[float] = field(default_factory=list)
    pad_rtt_s: list[float] = field(default_factory=list)
    dive_lag_ticks: list[int] = field(default_factory=list)
    _offset: float = math.inf
    _latest: str | None = None  # the newest state frame not read yet
    frames_read: int = 0  # state frames the model acted on (the rest were behind a newer one)
    _dive_tick: int | None = None

    def on_websocket(self, ws: Any) -> None:
        if "/ws/matches/" in ws.url:
            ws.on("framereceived", self.on_frame)

    def on_frame(self, payload: str | bytes) -> None:
        """Latest wins, as on the page: a state frame is kept, and the newest one kept is
        read once the frames that came with it are in, so a driver that fell behind acts
        on what the page shows now, not on a backlog (which grew to seconds on a loaded
        machine). Events and the welcome are read in order, each at once; a state frame
        from before them is dropped."""
        if isinstance(payload, bytes) or not payload.startswith('{"type":'):
            return
        head = payload[:24]
        if '"state"' in head:
            self.frames += 1
            if self._latest is None:
                asyncio.get_running_loop().call_soon(self._read_latest)
            self._latest = payload
        elif '"welcome"' in head:
            self._latest = None
            self._welcome(json.loads(payload))
        elif '"event"' in head:
            self._latest = None
            self._event(json.loads(payload))

    def _read_latest(self) -> None:
        payload, self._latest = self._latest, None
        if payload is not None:
            self.frames_read += 1
            self._state(json.loads(payload))

    def _welcome(self, m: dict[str, Any]) -> None:
        seats = m["match"]["seats"]
        role = next(r for r in ("striker", "keeper") if seats[r]["kind"] == "human")
        if self.brain is None or role != self.role or m["match"]["id"] != self.match_id:
            self.match_id = m["match"]["id"]
            self.role = role
            self.brain = self.who.brain(role)
            # a new match (a block, or a block resumed) is a new set for the model
            seed = zlib.crc32(f"{self.who.code}/{self.match_id}".encode())
            self.brain.reset(DEFAULT_GEOMETRY, Role(role), seed)
            snap = m.get("snapshot") or {}
            if snap.get("in_trial"):
                self.brain.start_trial(int(snap.get("trial", 0)))

    def _event(self, m: dict[str, Any]) -> None:
        if self.brain is None:
            return
        if m.get("kind") == "dive" and self._dive_tick is not None:
            self.dive_lag_ticks.append(int(m.get("tick", 0)) - self._dive_tick)
            self._dive_tick = None
        if m.get("kind") == "trial_start":
            self.trials_started += 1
            self.dive = 0
            self._offset = math.inf
            self._dive_tick = None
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
        offset = time.monotonic() - float(m["t"])
        self._offset = min(self._offset, offset)
        self.frame_late_s.append(offset - self._offset)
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
            self._dive_tick = int(m["tick"])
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

    def lag(self) -> dict[str, Any]:
        """The driver's lag, in ms (frames, pad round trips) and ticks (dives)."""
        return {
            "frame_late_ms_p50": _pct(self.frame_late_s, 50),
            "frame_late_ms_p99": _pct(self.frame_late_s, 99),
            "pad_rtt_ms_p50": _pct(self.pad_rtt_s, 50),
            "pad_rtt_ms_p99": _pct(self.pad_rtt_s, 99),
            "dive_lag_ticks": self.dive_lag_ticks,
        }

    async def pad_updates(self) -> None:
        """Newest wins: the page gets the latest stick, never a queue of old ones."""
        while True:
            await self.changed.wait()
            self.changed.clear()
            want = self.want
            self.sent = want
            self.pad_sends += 1
            t0 = time.monotonic()
            try:
                await self.page.evaluate("v => window.__rehearsalPad.set(v)", want)
            except Exception:  # the page navigated or closed meanwhile
                return
            self.pad_rtt_s.append(time.monotonic() - t0)


def _pct(xs: list[float], q: float) -> float | None:
    return None if not xs else round(float(np.percentile(xs, q)) * 1e3, 1)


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
            await asyncio.sleep(GAME_POLL_S if step == "game" else STEP_POLL_S)
    finally:
        updater.cancel()
        await ctx.close()
    took = time.monotonic() - started
    lag = d.lag()
    log(
        f"{who.code}: done in {took:.0f} s, {d.trials_started} trials, {d.frames} frames "
        f"({d.frames_read} read), {d.pad_sends} pad changes, {d.dives} dives (lag {lag}): {summary}"
    )
    return {
        "code": who.code,
        "seconds": round(took, 1),
        "trials": d.trials_started,
        "frames": d.frames,
        "frames_read": d.frames_read,
        "pad_changes": d.pad_sends,
        "dives": d.dives,
        "lag": lag,
        "failures": failures,
    }
