"""What a viewer session shows, without viser: its mode, the trial's frames, the frame on
screen, play or pause, the speed.

``Playback`` is pure (no GUI, no clock, no thread): each step returns the frame to
put on screen, or None when nothing moves, and ``web.session.ViewerSession`` draws it.
A session is in one of three modes:

- ``idle``: nothing to show yet;
- ``live``: following a running match's frames as they arrive (the last
  ``web.timeline.MAX_LIVE_FRAMES`` of the trial are kept, so a paused live view can
  step and seek within them, and Play returns to the newest frame);
- ``replay``: a stored trial, played at the session's speed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from web.frames import Actions, ViewFrame
from web.timeline import Timeline

Mode = Literal["idle", "live", "replay"]
Shown = tuple[int, float | None]  # the frame to put on screen, at this time (None: its own)


@dataclass
class Playback:
    mode: Mode = "idle"
    pinned: bool = False  # chosen by the person: not moved on to the next live match
    timeline: Timeline = field(default_factory=Timeline)
    index: int = 0  # the frame shown
    playing: bool = True  # live: following the newest frame; replay: playing
    speed: float = 1.0
    replay_t: float = 0.0  # the time shown (s), between frames while a replay plays

    @property
    def frame(self) -> ViewFrame | None:
        frames = self.timeline.frames
        return frames[self.index] if frames else None

    def show(self, index: int, t: float | None = None) -> ViewFrame:
        """Make frame ``index`` the one shown, at ``t`` (clamped to the trial) or its own."""
        tl = self.timeline
        self.index = index
        f = tl.frames[index]
        self.replay_t = f.t if t is None else max(0.0, min(t, tl.duration_s))
        return f

    def toggle(self) -> Shown | None:
        """Play/pause: live, Play goes to the newest frame; at a replay's end, to its start."""
        self.playing = not self.playing
        if not self.playing or not self.timeline.frames:
            return None
        if self.mode == "live":
            return len(self.timeline.frames) - 1, None
        if self.mode == "replay" and self.replay_t >= self.timeline.duration_s:
            return 0, None
        return None

    def step(self, ticks: int) -> Shown | None:
        """Pause, and the frame ``ticks`` control ticks back or forward (clamped)."""
        if not self.timeline.frames:
            return None
        self.playing = False
        return max(0, min(len(self.timeline.frames) - 1, self.index + ticks)), None

    def seek(self, t: float) -> Shown | None:
        """The frame at time ``t`` (s) of the trial."""
        if not self.timeline.frames:
            return None
        return self.timeline.index_at(t), t

    def advance(self, dt: float) -> Shown | None:
        """A playing replay ``dt`` seconds (times the speed) on; at the end it pauses."""
        if self.mode != "replay" or not self.playing or not self.timeline.frames:
            return None
        if self.replay_t >= self.timeline.duration_s:
            self.playing = False
            return None
        t = self.replay_t + dt * self.speed
        return self.timeline.index_at(t), t

    def start_live(self, pinned: bool | None = None) -> None:
        """Follow a match live from its next frame (``pinned`` None: as it was)."""
        if pinned is not None:
            self.pinned = pinned
        self.mode = "live"
        self.new_trial()

    def start_replay(self, timeline: Timeline, pinned: bool) -> None:
        """A stored trial, paused at its start (``show(0)`` puts it on screen)."""
        self.pinned = pinned
        self.mode = "replay"
        self.timeline = timeline
        self.playing = False
        self.index = 0

    def stop(self) -> None:
        self.mode = "idle"

    def new_trial(self) -> None:
        """A new live trial: no frames yet, following the newest."""
        self.timeline = Timeline()
        self.index = 0
        self.playing = True

    def is_new_trial(self, trial: int, current: int, f: ViewFrame) -> bool:
        """Whether a live frame of ``trial`` (the status says ``current``) starts a trial."""
        return trial != current or bool(self.timeline.frames and f.t < self.timeline.frames[-1].t)

    def add_live(self, f: ViewFrame, actions: Actions) -> int | None:
        """A live frame in; the frame to show (the newest), or None when paused."""
        dropped = self.timeline.add(f, actions)
        self.index = max(0, self.index - dropped)
        return len(self.timeline.frames) - 1 if self.playing else None
