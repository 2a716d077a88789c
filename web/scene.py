"""The penalty field in viser's 3D scene: field, goals, robots, ball and the overlays.

World frame = the field frame of ``arena_core/geometry.py`` with z up (metres).
``FieldScene(target, geometry)`` draws the static field once, for every browser
(``target`` a ``ViserServer``) or for one (a ``ClientHandle``: each viewer's own
scene); ``show(frame)`` moves the robots and the ball and redraws the d*
construction of figure 8(a); ``show_overlay(overlay)`` draws a BIS striker's
regions and plan; ``show_trails(frames)`` the paths so far. All only assign
properties of existing nodes, and viser sends the newest value of a node, so a
slow browser never holds back the match.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import viser

from arena_core.geometry import FieldGeometry
from arena_core.metrics import blocking_point
from web.camera import place_camera
from web.frames import ViewFrame
from web.overlays import BisOverlay, Ellipse, RegionShape

RGB = tuple[int, int, int]
STRIKER_RGB: RGB = (38, 110, 224)
KEEPER_RGB: RGB = (226, 74, 42)
BALL_RGB: RGB = (255, 140, 0)
LINE_RGB: RGB = (245, 245, 245)
GRASS_RGB: RGB = (34, 104, 48)
BLOCK_RGB: RGB = (255, 214, 0)
CURRENT_RGB: RGB = (0, 229, 255)
NEXT_RGB: RGB = (255, 64, 200)
TARGET_RGB: RGB = (255, 190, 60)
PLAN_RGB: RGB = (200, 255, 120)

LINE_W = 0.05  # SPL field lines are 5 cm wide
POST_HEIGHT = 0.80
BODY_HEIGHT = 0.45
OVERLAY_Z = 0.015  # just above the carpet, under the robots' feet
TRAIL_POINTS = 400  # a trail keeps at most this many points (every k-th frame)
LABEL_CHARS = 48  # a 3D label longer than this is cut (it would run off the view)

Target = viser.ViserServer | viser.ClientHandle
# The BIS overlays that can be shown or hidden one by one (the label always follows).
OVERLAY_PARTS = {
    "current": "current region",
    "targets": "target regions",
    "next": "expected next region",
    "plan": "planned tactics",
}


def short(text: str, n: int = LABEL_CHARS) -> str:
    return text if len(text) <= n else text[: n - 1] + "…"


def yaw(theta: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of a rotation by ``theta`` about +z."""
    return (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))


def roll(phi: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of a rotation by ``phi`` about +x."""
    return (math.cos(phi / 2), math.sin(phi / 2), 0.0, 0.0)


def polyline(points: np.ndarray, z: float = OVERLAY_Z, closed: bool = False) -> np.ndarray:
    """Segments (N, 2, 3) joining consecutive 2D points; the last to the first if ``closed``."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    ends = np.roll(p, -1, axis=0) if closed else p[1:]
    starts = p if closed else p[:-1]
    seg = np.zeros((len(starts), 2, 3))
    seg[:, 0, :2], seg[:, 1, :2] = starts, ends
    seg[:, :, 2] = z
    return seg


def rectangle(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return polyline(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), 0.002, closed=True)


def field_lines(g: FieldGeometry) -> np.ndarray:
    """Boundary, halfway line, centre circle, both penalty areas and marks."""
    hx, hy = g.field_length / 2, g.field_width / 2
    circle = np.stack(
        [
            0.75 * np.cos(np.linspace(0, 2 * np.pi, 64)),
            0.75 * np.sin(np.linspace(0, 2 * np.pi, 64)),
        ],
        axis=1,
    )
    parts = [
        rectangle(-hx, -hy, hx, hy),
        polyline(np.array([[0.0, -hy], [0.0, hy]]), 0.002),
        polyline(circle, 0.002, closed=True),
    ]
    for s in (1.0, -1.0):
        bx = s * g.box_x_min
        parts.append(
            rectangle(min(bx, s * hx), -g.box_half_width, max(bx, s * hx), g.box_half_width)
        )
        mx = s * g.penalty_mark[0]
        parts.append(polyline(np.array([[mx - 0.05, 0.0], [mx + 0.05, 0.0]]), 0.002))
        parts.append(polyline(np.array([[mx, -0.05], [mx, 0.05]]), 0.002))
    return np.concatenate(parts)


def disc_points(centre: tuple[float, float], r: float, n: int = 32) -> np.ndarray:
    s = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.stack([centre[0] + r * np.cos(s), centre[1] + r * np.sin(s)], axis=1)


class _Lines:
    """One line-segment node whose segments change; hidden while it has none."""

    def __init__(self, server: Target, name: str, rgb: RGB, thickness: float) -> None:
        self.rgb = rgb
        self.handle = server.scene.add_line_segments(
            name, np.zeros((1, 2, 3)), rgb, thickness=thickness, visible=False
        )
        self.count = 0

    def set(self, segments: list[np.ndarray]) -> None:
        seg = np.concatenate(segments) if segments else np.zeros((0, 2, 3))
        self.count = len(seg)
        if self.count == 0:
            self.handle.visible = False
            return
        self.handle.points = seg.astype(np.float32)
        self.handle.visible = True


class FieldScene:
    def __init__(self, server: Target, geometry: FieldGeometry) -> None:
        self.server = server
        self.g = geometry
        self.frame: ViewFrame | None = None
        self.blocking_visible = True
        self.overlay_parts: set[str] = set(OVERLAY_PARTS)
        self.overlay = BisOverlay()
        self._draw_field()
        self._draw_goals()
        self.robots = {
            "striker": self._add_robot("striker", STRIKER_RGB),
            "keeper": self._add_robot("keeper", KEEPER_RGB),
        }
        self.ball = server.scene.add_icosphere(
            "/ball", radius=geometry.ball_radius, color=BALL_RGB, position=(0, 0, 0)
        )
        self._add_overlay_nodes()
        self.trails = {
            "striker": _Lines(server, "/trails/striker", STRIKER_RGB, 0.015),
            "keeper": _Lines(server, "/trails/keeper", KEEPER_RGB, 0.015),
            "ball": _Lines(server, "/trails/ball", BALL_RGB, 0.012),
        }
        if isinstance(server, viser.ViserServer):
            place_camera(server.initial_camera, geometry, "behind")

    # --- static -------------------------------------------------------------------

    def _draw_field(self) -> None:
        g, sc = self.g, self.server.scene
        sc.set_up_direction("+z")
        sc.add_box(
            "/field/carpet",
            dimensions=(g.field_length + 1.4, g.field_width + 1.4, 0.02),
            color=GRASS_RGB,
            position=(0.0, 0.0, -0.011),
            cast_shadow=False,
        )
        sc.add_line_segments("/field/lines", field_lines(g), LINE_RGB, thickness=LINE_W)
        # The keeper's line of motion (figure 8(a)), faint, across the goal mouth.
        kx = g.keeper_line_x
        sc.add_line_segments(
            "/field/keeper_line",
            polyline(np.array([[kx, -g.box_half_width], [kx, g.box_half_width]]), 0.004),
            (170, 220, 170),
            thickness=0.012,
        )
        sc.add_light_hemisphere("/light/sky", intensity=1.2)
        sc.add_light_directional("/light/sun", intensity=1.5, position=(2.0, -3.0, 6.0))

    def _draw_goals(self) -> None:
        g, sc = self.g, self.server.scene
        r = g.post_radius
        for side, sx in (("goal", 1.0), ("own_goal", -1.0)):
            x = sx * g.goal_line_x
            back = x + sx * g.goal_depth
            off = g.half_goal + r
            for name, y in (("left", off), ("right", -off)):
                sc.add_cylinder(
                    f"/{side}/post_{name}",
                    radius=r,
                    height=POST_HEIGHT,
                    color=(250, 250, 250),
                    position=(x, y, POST_HEIGHT / 2),
                )
            sc.add_cylinder(
                f"/{side}/crossbar",
                radius=r,
                height=2 * off,
                color=(250, 250, 250),
                wxyz=roll(math.pi / 2),
                position=(x, 0.0, POST_HEIGHT),
            )
            net = []
            for y in np.linspace(-off, off, 9):
                net.append([[back, y, 0.0], [back, y, POST_HEIGHT]])
            for z in np.linspace(0.0, POST_HEIGHT, 5):
                net.append([[back, -off, z], [back, off, z]])
            for y in (-off, off):
                net += [
                    [[x, y, POST_HEIGHT], [back, y, POST_HEIGHT]],
                    [[x, y, 0.0], [back, y, 0.0]],
                ]
            sc.add_line_segments(f"/{side}/net", np.array(net), (210, 210, 210), thickness=0.01)

    def _add_robot(self, role: str, rgb: RGB) -> dict[str, viser.SceneNodeHandle]:
        g, sc = self.g, self.server.scene
        base = f"/robots/{role}"
        nodes: dict[str, viser.SceneNodeHandle] = {"root": sc.add_frame(base, show_axes=False)}
        nodes["body"] = sc.add_frame(f"{base}/body", show_axes=False)
        sc.add_cylinder(
            f"{base}/body/torso",
            radius=g.robot_radius * 0.8,
            height=BODY_HEIGHT,
            color=rgb,
            position=(0.0, 0.0, BODY_HEIGHT / 2),
        )
        sc.add_icosphere(
            f"{base}/body/head",
            radius=0.065,
            color=(235, 235, 235),
            position=(0, 0, BODY_HEIGHT + 0.07),
        )
        # The heading: a visor on the head's front and an arrow on the ground.
        sc.add_box(
            f"{base}/body/visor",
            dimensions=(0.03, 0.09, 0.03),
            color=(20, 20, 20),
            position=(0.06, 0.0, BODY_HEIGHT + 0.08),
        )
        arrow = np.array([[0.0, 0.0], [0.34, 0.0], [0.27, 0.05], [0.34, 0.0], [0.27, -0.05]])
        sc.add_line_segments(f"{base}/heading", polyline(arrow, 0.01), rgb, thickness=0.025)
        sc.add_line_segments(
            f"{base}/footprint",
            polyline(disc_points((0.0, 0.0), g.robot_radius), 0.006, closed=True),
            rgb,
            thickness=0.015,
        )
        sc.add_label(f"{base}/label", role, position=(0.0, 0.0, BODY_HEIGHT + 0.25))
        if role == "keeper":
            nodes["leg"] = sc.add_box(
                f"{base}/leg",
                dimensions=(0.07, g.dive_reach, 0.05),
                color=rgb,
                position=(0.0, g.robot_radius + g.dive_reach / 2, 0.03),
                visible=False,
            )
        return nodes

    def _add_overlay_nodes(self) -> None:
        sc = self.server.scene
        self.block_point = sc.add_cylinder(
            "/overlays/blocking/point", radius=0.05, height=0.01, color=BLOCK_RGB, visible=False
        )
        self.block_lines = _Lines(self.server, "/overlays/blocking/aim", BLOCK_RGB, 0.012)
        self.reach_lines = _Lines(self.server, "/overlays/blocking/reach", (255, 255, 255), 0.02)
        self.d_label = sc.add_label("/overlays/blocking/d_star", "d*", visible=False)
        self.current_lines = _Lines(self.server, "/overlays/bis/current", CURRENT_RGB, 0.02)
        self.next_lines = _Lines(self.server, "/overlays/bis/expected_next", NEXT_RGB, 0.02)
        self.target_lines = _Lines(self.server, "/overlays/bis/targets", TARGET_RGB, 0.014)
        self.plan_lines = _Lines(self.server, "/overlays/bis/plan", PLAN_RGB, 0.016)
        self.bis_label = sc.add_label("/overlays/bis/text", "", visible=False)

    # --- per frame ----------------------------------------------------------------

    def show(self, f: ViewFrame) -> None:
        """Move everything to frame ``f``."""
        g = self.g
        self.frame = f
        with self.server.atomic():
            for role, pose in (("striker", f.striker), ("keeper", f.keeper)):
                n = self.robots[role]
                n["root"].position = (pose.x, pose.y, 0.0)
                n["root"].wxyz = yaw(pose.theta)
            # A diving keeper falls towards its dive side (+1: its own left, +y locally).
            k = self.robots["keeper"]
            k["body"].wxyz = roll(-1.35 * f.keeper_dive)
            k["leg"].visible = f.keeper_dive != 0
            if f.keeper_dive:
                k["leg"].position = (0.0, f.keeper_dive * (g.robot_radius + g.dive_reach / 2), 0.03)
            self.ball.position = (f.ball.x, f.ball.y, g.ball_radius)
            self._show_blocking(f)

    def set_blocking_visible(self, visible: bool) -> None:
        """Toggle figure 8(a)'s construction (blocking point, aim, reach, d* label)."""
        self.blocking_visible = visible
        if self.frame is not None:
            with self.server.atomic():
                self._show_blocking(self.frame)

    def show_trails(self, frames: Sequence[ViewFrame] | None) -> None:
        """Paths of both robots and the ball over ``frames``; None (or empty) clears them."""
        frames = frames or ()
        step = max(1, len(frames) // TRAIL_POINTS)
        picked = list(frames[::step])
        if frames and picked[-1] is not frames[-1]:
            picked.append(frames[-1])
        with self.server.atomic():
            for name, line in self.trails.items():
                if len(picked) < 2:
                    line.set([])
                    continue
                if name == "ball":
                    pts = np.array([(f.ball.x, f.ball.y) for f in picked])
                else:
                    pts = np.array([(getattr(f, name).x, getattr(f, name).y) for f in picked])
                line.set([polyline(pts, 0.01)])

    def _show_blocking(self, f: ViewFrame) -> None:
        """Figure 8(a): the striker's heading meets the keeper's line at the optimal point."""
        g = self.g
        p = blocking_point(f.striker, g.keeper_line_x)
        if p is None or not self.blocking_visible:
            self.block_point.visible = False
            self.d_label.visible = False
            self.block_lines.set([])
            self.reach_lines.set([])
            return
        self.block_point.position = (p[0], p[1], 0.006)
        self.block_point.visible = True
        aim = polyline(np.array([[f.striker.x, f.striker.y], p]), 0.02)
        miss = polyline(np.array([[f.keeper.x, f.keeper.y], p]), 0.03)
        self.block_lines.set([aim, miss])
        # The dive reach either side of the optimal point: a keeper further than
        # this (d* > 0.27 m) cannot reach the ball's line with a dive.
        r = g.dive_reach
        self.reach_lines.set([polyline(np.array([[p[0], p[1] - r], [p[0], p[1] + r]]), 0.008)])
        d = f.d_star
        self.d_label.text = "d* undefined" if d is None else f"d* = {d:.2f} m"
        self.d_label.position = ((f.keeper.x + p[0]) / 2 - 0.25, (f.keeper.y + p[1]) / 2, 0.3)
        self.d_label.visible = True

    def set_overlay_parts(self, parts: set[str]) -> None:
        """Which BIS overlays to draw, of OVERLAY_PARTS; redraws the last annotation."""
        self.overlay_parts = set(parts) & set(OVERLAY_PARTS)
        self.show_overlay(self.overlay)

    def show_overlay(self, o: BisOverlay | None) -> None:
        """Draw a BIS annotation's regions and plan; ``None`` clears them."""
        o = o or BisOverlay()
        self.overlay = o
        on = self.overlay_parts
        with self.server.atomic():
            self.current_lines.set(_region_segments(o.current) if "current" in on else [])
            self.next_lines.set(_region_segments(o.expected_next) if "next" in on else [])
            targets = [s for r in o.targets for s in _region_segments(r)]
            self.target_lines.set(targets if "targets" in on else [])
            self.plan_lines.set(self._plan_segments(o) if "plan" in on else [])
            label = o.text or (f"region {o.current.label}" if o.current and o.current.label else "")
            if o.plan:
                label += ("  " if label else "") + "plan: " + " > ".join(s.label for s in o.plan)
            self.bis_label.text = short(label)
            self.bis_label.visible = bool(label)
            if self.frame is not None:
                s = self.frame.striker
                self.bis_label.position = (s.x - 0.2, s.y, BODY_HEIGHT + 0.5)

    def _plan_segments(self, o: BisOverlay) -> list[np.ndarray]:
        out: list[np.ndarray] = []
        for side in ("striker", "keeper"):
            planned = [getattr(s, side) for s in o.plan if getattr(s, side) is not None]
            pts = list(planned)
            if self.frame is not None and pts:
                here = getattr(self.frame, side)
                pts = [(here.x, here.y), *pts]
            if len(pts) >= 2:
                out.append(polyline(np.array(pts), 0.025))
            for p in planned:
                out.append(polyline(disc_points(p, 0.04, 12), 0.025, closed=True))
        return out


def _ellipse_segments(e: Ellipse | None) -> list[np.ndarray]:
    if e is None:
        return []
    if e.a < 1e-3:  # a region with no spread: a small ring marks its mean
        return [polyline(disc_points(e.centre, 0.05, 16), closed=True)]
    return [polyline(e.points(), closed=True)]


def _region_segments(r: RegionShape | None) -> list[np.ndarray]:
    if r is None:
        return []
    return _ellipse_segments(r.striker) + _ellipse_segments(r.keeper)
