"""The viewer's plots of one trial, in one browser's GUI panel (viser's uPlot charts).

Three charts against the trial's time: d* with the dive reach (figure 8), the
actions of both robots, and the keeper's lateral position (y) as it was
against as the striker estimated it (its observation: delayed and noisy).
Each has a cursor, a marker at the current time, so a replay's plots show the
whole trial and where the scene is in it. A series longer than ``MAX_POINTS``
is thinned to every k-th sample (the cursor's sample is always kept).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import viser
import viser.uplot

from web.frames import Actions, ViewFrame

MAX_POINTS = 600
REDRAW_EVERY_S = 0.2  # live: the plots are sent at most this often
CURSOR_RGB = "#e5484d"
KEEPER_Y_RANGE = (-1.2, 1.2)  # m: the penalty area is 2.2 m wide


def _series(label: str, stroke: str, width: float = 1.5, **kw: Any) -> viser.uplot.Series:
    return viser.uplot.Series(label=label, stroke=stroke, width=width, **kw)  # type: ignore[typeddict-item]


def _cursor(label: str = "now") -> viser.uplot.Series:
    return viser.uplot.Series(
        label=label,
        stroke=CURSOR_RGB,
        width=0,
        points=viser.uplot.Series_Points(show=True, size=9, space=0, fill=CURSOR_RGB),
    )


def thinned(n: int, keep: int | None) -> list[int]:
    """Indices 0..n-1 thinned to at most about MAX_POINTS, always with ``keep`` and the last."""
    if n <= 0:
        return []
    step = max(1, math.ceil(n / MAX_POINTS))
    idx = list(range(0, n, step))
    if idx[-1] != n - 1:
        idx.append(n - 1)
    if keep is not None and 0 <= keep < n and keep not in idx:
        idx.append(keep)
        idx.sort()
    return idx


class TrialPlots:
    def __init__(self, gui: viser.GuiApi, reach: float) -> None:
        self.reach = reach
        self.drawn_at = -math.inf
        self.cursor_t: float | None = None
        x = viser.uplot.Scale(time=False, auto=True)
        self.dstar = gui.add_uplot(
            data=(np.zeros(1), np.zeros(1), np.full(1, reach), np.full(1, np.nan)),
            series=(
                viser.uplot.Series(label="t (s)"),
                _series("d* (m)", "#f5c400", 2),
                _series("dive reach", "#999999", 1, dash=(6.0, 4.0)),
                _cursor(),
            ),
            scales={"x": x, "y": viser.uplot.Scale(auto=False, range=(0.0, 1.2))},
            title="d* against time (figure 8)",
            aspect=2.1,
        )
        self.actions = gui.add_uplot(
            data=(*(np.zeros(1) for _ in range(6)), np.full(1, np.nan)),
            series=(
                viser.uplot.Series(label="t (s)"),
                _series("striker dx", "#266ee0"),
                _series("striker dtheta", "#8fb8ff"),
                _series("keeper dy", "#e24a2a"),
                _series("keeper dx", "#f0a08e"),
                _series("keeper dtheta", "#a0522d"),
                _cursor(),
            ),
            scales={"x": x, "y": viser.uplot.Scale(auto=False, range=(-1.05, 1.05))},
            title="actions (fraction of top speed)",
            aspect=2.1,
        )
        self.estimate = gui.add_uplot(
            data=(np.zeros(1), np.zeros(1), np.full(1, np.nan), np.full(1, np.nan)),
            series=(
                viser.uplot.Series(label="t (s)"),
                _series("keeper y, true", "#e24a2a", 2),
                _series("as the striker estimated it", "#266ee0", 1.5, dash=(4.0, 3.0)),
                _cursor(),
            ),
            # A fixed range: uPlot's automatic one turns NaN (the cursor's empty samples) into none.
            scales={"x": x, "y": viser.uplot.Scale(auto=False, range=KEEPER_Y_RANGE)},
            title="keeper y (m): true and the striker's estimate",
            aspect=2.1,
        )

    def draw(
        self,
        frames: Sequence[ViewFrame],
        actions: Sequence[Actions],
        estimates: Sequence[tuple[float, float] | None],
        cursor: int | None,
        now: float | None = None,
    ) -> bool:
        """Send the charts for ``frames`` with the cursor at index ``cursor``.

        ``now`` (monotonic seconds) throttles live redraws to ``REDRAW_EVERY_S``;
        returns whether anything was sent.
        """
        if now is not None and now - self.drawn_at < REDRAW_EVERY_S:
            return False
        self.drawn_at = now if now is not None else -math.inf
        n = len(frames)
        idx = thinned(n, cursor)
        if not idx:
            self.clear()
            return True
        t = np.array([frames[i].t for i in idx])
        mark = np.full(len(idx), np.nan)
        at = idx.index(cursor) if cursor is not None and cursor in idx else None
        self.cursor_t = None if at is None else float(t[at])
        d = np.array([np.nan if frames[i].d_star is None else frames[i].d_star for i in idx])
        if at is not None:
            mark[at] = d[at] if np.isfinite(d[at]) else 0.0
        self.dstar.data = (t, d, np.full(len(idx), self.reach), mark)
        a = np.array([actions[i] if i < len(actions) else (0.0,) * 6 for i in idx])
        amark = np.full(len(idx), np.nan)
        if at is not None:
            amark[at] = -1.0
        self.actions.data = (t, a[:, 0], a[:, 2], a[:, 4], a[:, 3], a[:, 5], amark)
        true_y = np.array([frames[i].keeper.y for i in idx])
        est = [estimates[i] if i < len(estimates) else None for i in idx]
        est_y = np.array([np.nan if e is None else e[1] for e in est])
        emark = np.full(len(idx), np.nan)
        if at is not None:
            emark[at] = true_y[at]
        self.estimate.data = (t, true_y, est_y, emark)
        return True

    def clear(self) -> None:
        self.cursor_t = None
        self.dstar.data = (np.zeros(1), np.zeros(1), np.full(1, self.reach), np.full(1, np.nan))
        self.actions.data = (*(np.zeros(1) for _ in range(6)), np.full(1, np.nan))
        self.estimate.data = (np.zeros(1), np.zeros(1), np.full(1, np.nan), np.full(1, np.nan))
