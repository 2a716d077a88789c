"""The live plot of d* against time (the paper's figure 8), in viser's GUI panel.

One trial at a time: d* (m) against the trial's time (s), with the dive reach
(0.27 m, figure 8's dotted line) for reference: above it, a keeper that dives
at the last moment cannot reach the ball's line. Ticks where d* is undefined
(the striker faces away from the keeper's line) are left out of the series.
"""

from __future__ import annotations

import numpy as np
import viser
import viser.uplot

from server.core.geometry import FieldGeometry

# Sending every tick of a 60 s trial (3000 points) 50 times a second would be
# wasteful; the plot is redrawn at most this often while a trial runs.
REDRAW_EVERY_S = 0.2


class DStarPlot:
    def __init__(self, server: viser.ViserServer, geometry: FieldGeometry) -> None:
        self.reach = geometry.dive_reach
        self.ts: list[float] = []
        self.ds: list[float] = []
        self._drawn_t = -1.0
        self.handle = server.gui.add_uplot(
            data=self._arrays(),
            series=(
                viser.uplot.Series(label="t (s)"),
                viser.uplot.Series(label="d* (m)", stroke="#f5c400", width=2),
                viser.uplot.Series(label="dive reach", stroke="#bbbbbb", width=1, dash=(6.0, 4.0)),
            ),
            scales={
                "x": viser.uplot.Scale(time=False, auto=True),
                "y": viser.uplot.Scale(auto=False, range=(0.0, 1.2)),
            },
            title="d* against time (figure 8)",
            aspect=1.6,
        )

    def _arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # uPlot needs at least one x value to lay out its axes.
        ts = np.asarray(self.ts or [0.0])
        ds = np.asarray(self.ds or [0.0])
        return ts, ds, np.full(len(ts), self.reach)

    def clear(self) -> None:
        self.ts, self.ds = [], []
        self._drawn_t = -1.0
        self.handle.data = self._arrays()

    def add(self, t: float, d_star: float | None) -> None:
        """Append a live sample; earlier times than the last start a new trial's curve."""
        if self.ts and t < self.ts[-1]:
            self.clear()
        if d_star is not None:
            self.ts.append(t)
            self.ds.append(d_star)
        if t - self._drawn_t >= REDRAW_EVERY_S:
            self.redraw(t)

    def redraw(self, t: float | None = None) -> None:
        self.handle.data = self._arrays()
        self._drawn_t = self.ts[-1] if t is None and self.ts else (t or 0.0)

    def set_series(self, ts: list[float], ds: list[float]) -> None:
        """Replace the curve (replays: the trial up to the scrubbed instant)."""
        self.ts, self.ds = list(ts), list(ds)
        self.redraw()
