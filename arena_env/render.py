"""Pictures of a trial for ``render()``: a numpy top view, or the viser viewer.

``TopView(geometry).draw(state)`` is an (H, W, 3) uint8 image of the field seen
from above, x to the right and y up, as the README's frame: grass, lines, the
goal, the striker (blue) and keeper (red) with a tick showing their heading, the
keeper's dive leg, the ball (orange). The static field is drawn once.
``ViserView`` shows the same state in the 3D scene of ``arena view``
(``web/scene.py``), paced to the control rate.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from arena_core.geometry import FieldGeometry
from arena_core.types import WorldState

GRASS = (34, 104, 48)
LINE = (245, 245, 245)
GOAL = (210, 210, 210)
STRIKER = (38, 110, 224)
KEEPER = (226, 74, 42)
BALL = (255, 140, 0)
MARGIN_M = 0.7  # the surround drawn beyond the field lines
LINE_M = 0.05


class TopView:
    def __init__(self, geometry: FieldGeometry, px_per_m: float = 60.0) -> None:
        self.g = geometry
        self.s = px_per_m
        self.x0 = -geometry.field_length / 2 - MARGIN_M
        self.y1 = geometry.field_width / 2 + MARGIN_M
        self.w = round((geometry.field_length + 2 * MARGIN_M) * px_per_m)
        self.h = round((geometry.field_width + 2 * MARGIN_M) * px_per_m)
        self.background = self._field()

    def _px(self, x: float, y: float) -> tuple[float, float]:
        """(column, row) of field point (x, y)."""
        return (x - self.x0) * self.s, (self.y1 - y) * self.s

    def _disc(self, img: np.ndarray, x: float, y: float, r: float, rgb: tuple[int, ...]) -> None:
        cx, cy = self._px(x, y)
        rp = r * self.s
        c0, c1 = max(0, int(cx - rp)), min(self.w, int(cx + rp) + 2)
        r0, r1 = max(0, int(cy - rp)), min(self.h, int(cy + rp) + 2)
        if c0 >= c1 or r0 >= r1:
            return
        rows, cols = np.ogrid[r0:r1, c0:c1]
        mask = (cols + 0.5 - cx) ** 2 + (rows + 0.5 - cy) ** 2 <= rp * rp
        img[r0:r1, c0:c1][mask] = rgb

    def _segment(
        self,
        img: np.ndarray,
        a: tuple[float, float],
        b: tuple[float, float],
        width_m: float,
        rgb: tuple[int, ...],
    ) -> None:
        ax, ay = self._px(*a)
        bx, by = self._px(*b)
        half = max(0.5, width_m * self.s / 2)
        c0, c1 = max(0, int(min(ax, bx) - half)), min(self.w, int(max(ax, bx) + half) + 2)
        r0, r1 = max(0, int(min(ay, by) - half)), min(self.h, int(max(ay, by) + half) + 2)
        if c0 >= c1 or r0 >= r1:
            return
        rows, cols = np.ogrid[r0:r1, c0:c1]
        px, py = cols + 0.5 - ax, rows + 0.5 - ay
        dx, dy = bx - ax, by - ay
        n = dx * dx + dy * dy
        u = np.clip((px * dx + py * dy) / n, 0.0, 1.0) if n > 0 else np.zeros_like(px * py)
        mask = (px - u * dx) ** 2 + (py - u * dy) ** 2 <= half * half
        img[r0:r1, c0:c1][mask] = rgb

    def _field(self) -> np.ndarray:
        g = self.g
        img = np.empty((self.h, self.w, 3), dtype=np.uint8)
        img[:] = GRASS
        hx, hy = g.field_length / 2, g.field_width / 2
        corners = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
        for i in range(4):
            self._segment(img, corners[i], corners[(i + 1) % 4], LINE_M, LINE)
        self._segment(img, (0.0, -hy), (0.0, hy), LINE_M, LINE)
        bx, bw = g.box_x_min, g.box_half_width
        for a, b in (((bx, -bw), (bx, bw)), ((bx, bw), (hx, bw)), ((bx, -bw), (hx, -bw))):
            self._segment(img, a, b, LINE_M, LINE)
        mx, my = g.penalty_mark
        self._disc(img, mx, my, 0.05, LINE)
        gy, depth = g.half_goal + g.post_radius, g.goal_depth
        for a, b in (((hx, gy), (hx + depth, gy)), ((hx, -gy), (hx + depth, -gy))):
            self._segment(img, a, b, LINE_M, GOAL)
        self._segment(img, (hx + depth, gy), (hx + depth, -gy), LINE_M, GOAL)
        for px, py in g.post_centres:
            self._disc(img, px, py, g.post_radius, LINE)
        return img

    def draw(self, state: WorldState) -> np.ndarray:
        g = self.g
        img = self.background.copy()
        r = g.robot_radius
        for pose, rgb in ((state.striker, STRIKER), (state.keeper, KEEPER)):
            self._disc(img, pose.x, pose.y, r, rgb)
            tip = (pose.x + r * math.cos(pose.theta), pose.y + r * math.sin(pose.theta))
            self._segment(img, (pose.x, pose.y), tip, 0.04, LINE)
        if state.keeper_dive:
            k = state.keeper
            side = k.theta + state.keeper_dive * math.pi / 2  # +1: the keeper's own left
            reach = r + g.dive_reach
            foot = (k.x + reach * math.cos(side), k.y + reach * math.sin(side))
            self._segment(img, (k.x, k.y), foot, 0.08, KEEPER)
        self._disc(img, state.ball.x, state.ball.y, max(g.ball_radius, 0.05), BALL)
        return img


class ViserView:
    """The state in viser's 3D scene (the viewer's field), at most ``fps`` frames a second."""

    def __init__(self, geometry: FieldGeometry, fps: float, port: int = 0) -> None:
        import viser

        from web.scene import FieldScene

        self.server = viser.ViserServer(host="127.0.0.1", port=port or _free_port())
        self.scene = FieldScene(self.server, geometry)
        self.period = 1.0 / fps
        self._next = time.monotonic()
        print(f"arena_env: the trial in 3D at http://127.0.0.1:{self.server.get_port()}")

    def show(self, state: WorldState) -> None:
        from web.frames import ViewFrame

        self.scene.show(
            ViewFrame(
                state.tick,
                state.t,
                state.striker,
                state.keeper,
                state.ball,
                state.kicked,
                state.keeper_dive,
                state.d_star,
            )
        )
        # Pace to real time, as a human watching expects (rgb_array never waits).
        delay = self._next - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        self._next = max(self._next, time.monotonic() - self.period) + self.period

    def close(self) -> None:
        self.server.stop()


class Renderer:
    """``render()`` and ``close()`` of the single-agent and parallel environments: the
    top view (``rgb_array``) or the viser scene (``human``), each made at first use."""

    def __init__(self, mode: str | None) -> None:
        self.mode = mode
        self._top: TopView | None = None
        self._viser: ViserView | None = None

    def render(self, episode: Any) -> np.ndarray | None:
        """The episode's trial as ``mode`` asks (an image, or None once shown)."""
        trial = episode.trial
        if trial is None or self.mode is None:
            return None
        if self.mode == "rgb_array":
            if self._top is None:
                self._top = TopView(episode.geometry)
            return self._top.draw(trial.state())
        if self._viser is None:
            self._viser = ViserView(episode.geometry, 1.0 / episode.config.control_dt)
        self._viser.show(trial.state())
        return None

    def close(self) -> None:
        if self._viser is not None:
            self._viser.close()
            self._viser = None


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port
