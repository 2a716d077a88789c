"""One trial's frames in the viewer, as they arrive live or from a stored trace."""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

from web.frames import NO_ACTIONS, Actions, TraceFrames, ViewFrame

# a live trial's frames kept for stepping and the plots: the last two minutes at 50 Hz
# (a trial may last an hour); past it the oldest tenth goes
MAX_LIVE_FRAMES = 6000


@dataclass
class Timeline:
    """One trial's frames (live: as they arrive; replay: the whole trace) and the plots' signals."""

    frames: list[ViewFrame] = field(default_factory=list)
    actions: list[Actions] = field(default_factory=list)
    estimates: list[tuple[float, float] | None] = field(default_factory=list)
    notes: TraceFrames | None = None  # a replay's annotations, by tick

    @classmethod
    def of_trace(cls, tf: TraceFrames) -> Timeline:
        n = len(tf.frames)
        acts = list(tf.actions) if len(tf.actions) == n else [NO_ACTIONS] * n
        ests: list[tuple[float, float] | None] = (
            list(tf.keeper_estimates) if len(tf.keeper_estimates) == n else [None] * n
        )
        return cls(list(tf.frames), acts, ests, tf)

    def add(self, f: ViewFrame, actions: Actions, keep: int = MAX_LIVE_FRAMES) -> int:
        """Appends a frame; the number of oldest frames dropped to keep at most ``keep``."""
        self.frames.append(f)
        self.actions.append(actions)
        self.estimates.append(None)  # a spectator is not sent the striker's observation
        if len(self.frames) <= keep:
            return 0
        drop = len(self.frames) - keep + keep // 10
        del self.frames[:drop], self.actions[:drop], self.estimates[:drop]
        return drop

    @property
    def duration_s(self) -> float:
        return self.frames[-1].t if self.frames else 0.0

    def index_at(self, t: float) -> int:
        """The last frame at or before ``t`` (clamped)."""
        times = [f.t for f in self.frames]
        return max(0, min(len(times) - 1, bisect.bisect_right(times, t + 1e-9) - 1))
