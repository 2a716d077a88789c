"""``arena teleop --study``: a participant's session of the served protocol, with a pad.

The same session as the study page's (``/api/study/sessions``, docs/study.md): the
server keeps the participant's place and hands out each block's seat; this client
shows the consent and the instructions in the terminal (A, or Start, goes on), waits
out the breaks, and plays each block's match through ``TeleopClient``. A block that
ends early (a dropped connection past its grace, a restart of the server) is asked
for again: the server starts the rest of it at the next trial, so nothing is played
twice. It ends when the session is done or ended, or on Ctrl-C.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from dataclasses import dataclass
from typing import Any

import httpx

from arena_core.protocol import admin_headers
from arena_core.types import Role
from teleop.config import DEFAULT_CONFIG, TeleopConfig
from teleop.pad import Pad
from teleop.pad_client import ClientOptions, TeleopClient, TeleopError, parse_match_url
from teleop.status import StatusLine

CONFIRM_BUTTONS = frozenset({"a", "start"})
RETRY_S = 1.0  # the server cannot be reached: ask again this often
POLL_S = 0.02  # the pad between blocks (the control rate)


@dataclass(frozen=True, slots=True)
class StudyOptions:
    url: str  # the server, http://HOST:PORT
    participant: str
    config: TeleopConfig = DEFAULT_CONFIG
    confirm: bool = True  # wait for A before the consent and each block (False: go on)
    unreachable_for_s: float = 300.0  # give up when the server is gone this long


def counted(n: int, one: str) -> str:
    """``1 trial``, ``2 trials``."""
    return f"{n} {one}" + ("" if n == 1 else "s")


class StudyClient:
    def __init__(
        self,
        options: StudyOptions,
        pad: Pad,
        status: StatusLine | None = None,
        stop: asyncio.Event | None = None,
    ) -> None:
        self.options = options
        self.pad = pad
        self.status = status or StatusLine()
        self.stop = stop or asyncio.Event()
        self.base = parse_match_url(options.url).http_base
        self.session: dict[str, Any] = {}
        self.matches: list[str] = []  # the block matches played, in order

    async def run(self) -> int:
        """0 when the session is done (or left with Ctrl-C), 1 when it cannot go on."""
        try:
            async with httpx.AsyncClient(
                base_url=self.base, timeout=10.0, headers=admin_headers()
            ) as http:
                return await self._walk(http)
        except TeleopError as e:
            self.status.say(f"arena teleop: {e}")
            return 1

    async def _call(self, http: httpx.AsyncClient, method: str, path: str, **kw: Any) -> Any:
        """One request, retried while the server cannot be reached (a restart)."""
        gone_since: float | None = None
        while not self.stop.is_set():
            try:
                r = await http.request(method, path, **kw)
            except httpx.TransportError as e:
                now = time.monotonic()
                if gone_since is None:
                    gone_since = now
                    self.status.say(f"cannot reach {self.base} ({e}); trying again")
                if now - gone_since > self.options.unreachable_for_s:
                    raise TeleopError(f"the server was gone for {now - gone_since:.0f} s") from e
                await self._sleep(RETRY_S)
                continue
            if r.status_code == 409:
                return None
            if r.status_code >= 400:
                try:
                    detail = r.json().get("detail", r.text)
                except ValueError:
                    detail = r.text
                raise TeleopError(f"{method} {path}: HTTP {r.status_code}: {detail}")
            return r.json()
        return None

    async def _sleep(self, seconds: float) -> None:
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self.stop.wait(), seconds)

    async def _confirm(self, text: str) -> None:
        """Print ``text`` and wait for A (or Start) on the pad."""
        for line in text.strip().splitlines():
            self.status.say(line.strip())
        if not self.options.confirm:
            return
        self.status.say("press A (or Start) to go on")
        held = True  # a button still down from the last trial does not count
        while not self.stop.is_set():
            buttons = self.pad.poll().buttons
            pressed = bool(buttons & CONFIRM_BUTTONS)
            if pressed and not held:
                return
            held = pressed
            await self._sleep(POLL_S)

    async def _walk(self, http: httpx.AsyncClient) -> int:
        protocol = await self._call(http, "GET", "/api/study/protocol")
        body = {"participant": self.options.participant}
        self.session = await self._call(http, "POST", "/api/study/sessions", json=body) or {}
        if self.stop.is_set():
            return 0
        sid = self.session["id"]
        self.status.say(f"{protocol['title']}: participant {self.options.participant}")
        while not self.stop.is_set():
            s = await self._call(http, "GET", f"/api/study/sessions/{sid}")
            if s is None:
                continue
            self.session = s
            if s["state"] in ("done", "ended"):
                self._results(s)
                return 0
            if s["state"] == "paused":
                self.status.update(connection="paused by the experimenter")
                await self._sleep(RETRY_S)
                continue
            if s["consented_at"] is None:
                await self._confirm(protocol.get("consent") or "")
                await self._call(http, "POST", f"/api/study/sessions/{sid}/consent")
                continue
            pos = s["position"]
            block = s["blocks"][pos["block"]]
            if not s["block_started"]:  # its instructions first; a block begun goes on
                left = (s["break_until"] or 0.0) - s["now"]
                if left > 0:
                    self.status.say(f"a break: the next block starts in {left:.0f} s")
                    await self._sleep(left)
                intro = protocol.get("instructions", "") if pos["block"] == 0 else ""
                what = "practice" if block["practice"] else f"block {pos['block'] + 1}"
                head = f"{what}: you play the {block['role']}, {counted(block['trials'], 'trial')}"
                await self._confirm("\n".join((intro, head, block["instructions"])))
            seat = await self._call(http, "POST", f"/api/study/sessions/{sid}/next")
            if seat is None or self.stop.is_set():
                continue
            await self._play(seat)
        return 0

    async def _play(self, seat: dict[str, Any]) -> None:
        self.matches.append(seat["match_id"])
        trial = seat["first_trial"] + 1
        self.status.say(f"block {seat['block_name']}: trial {trial} of {seat['trials']}")
        options = ClientOptions(
            role=Role(seat["role"]),
            url=seat["ws_url"],
            token=seat["token"],
            config=self.options.config,
            linger_s=0.0,
        )
        # One block's match; whatever ends it (set complete, lost, the server gone), the
        # session says what comes next.
        await TeleopClient(options, self.pad, self.status, self.stop).run()

    def _results(self, s: dict[str, Any]) -> None:
        self.status.say(f"session {s['state']}: thank you")
        for b in s["blocks"]:
            if b["practice"] or not b["played"]:
                continue
            played = counted(b["played"], "trial")
            if b["role"] == "striker":
                self.status.say(f"  {b['name']}: {counted(b['goals'], 'goal')} in {played}")
            else:
                against = counted(b["goals"], "goal")
                self.status.say(f"  {b['name']}: {against} against in {played}")
