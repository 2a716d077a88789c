"""The terminal status line of ``arena teleop``.

One line, rewritten in place on a terminal (carriage return and erase to the
end of the line), e.g.::

  connected | striker | pad: Xbox 360 Controller | trial 2/5 | 41.3 s left
  | last: goal (marked successful) | rtt 4 ms        (on one line)

Messages (a pad unplugged, a reconnection) are printed on lines of their own
above it. When the output is not a terminal (a log file, a test), the line is
printed only when something other than the clock or the round-trip time
changed, so a log holds a line per change rather than fifty per second.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, TextIO

REDRAW_S = 0.1  # a terminal is redrawn at most ten times a second


@dataclass(frozen=True, slots=True)
class Status:
    connection: str = "connecting"  # connecting, connected, reconnecting (n), closed
    role: str = ""
    pad: str = ""  # the pad's name, or "pad disconnected"
    trial: int | None = None  # 1-based, as players count
    trials: int | None = None
    time_left_s: float | None = None
    last_outcome: str | None = None
    last_mark: bool | None = None  # the player's mark of the last trial
    rtt_ms: float | None = None


def render(s: Status) -> str:
    parts = [s.connection, s.role or "?"]
    if s.pad:
        parts.append(f"pad: {s.pad}")
    of = "" if s.trials is None else f"/{s.trials}"
    parts.append("trial -" if s.trial is None else f"trial {s.trial}{of}")
    if s.time_left_s is not None:
        parts.append(f"{max(0.0, s.time_left_s):.1f} s left")
    if s.last_outcome is not None:
        mark = {True: "marked successful", False: "marked not successful", None: "Y/X to mark"}
        parts.append(f"last: {s.last_outcome} ({mark[s.last_mark]})")
    parts.append("rtt -" if s.rtt_ms is None else f"rtt {s.rtt_ms:.0f} ms")
    return " | ".join(parts)


def _steady(s: Status) -> Status:
    """The fields whose change is worth a line in a log."""
    return replace(s, time_left_s=None, rtt_ms=None)


class StatusLine:
    def __init__(
        self,
        stream: TextIO | None = None,
        tty: bool | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.status = Status()
        self._clock = clock
        self._drawn = ""
        self._drawn_at = -1e9
        self._logged: Status | None = None

    def update(self, **changes: Any) -> None:
        """Change fields of the status and redraw (rate-limited on a terminal)."""
        before = self.status
        self.status = replace(before, **changes)
        if self.tty:
            now = self._clock()
            steady_changed = _steady(self.status) != _steady(before)
            if steady_changed or now - self._drawn_at >= REDRAW_S:
                self._draw(now)
        elif _steady(self.status) != self._logged:
            self._logged = _steady(self.status)
            self.stream.write(render(self.status) + "\n")
            self.stream.flush()

    def _draw(self, now: float) -> None:
        text = render(self.status)
        if text != self._drawn:
            self.stream.write("\r\x1b[K" + text)
            self.stream.flush()
            self._drawn = text
        self._drawn_at = now

    def say(self, message: str) -> None:
        """A message on a line of its own; the status line is redrawn below it."""
        if self.tty:
            self.stream.write("\r\x1b[K" + message + "\n")
            self._drawn = ""
            self._draw(self._clock())
        else:
            self.stream.write(message + "\n")
            self.stream.flush()

    def close(self) -> None:
        if self.tty and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
