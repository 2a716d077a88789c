"""Where a viewer's camera looks from: behind the striker, or straight down on the area.

Frame: the field frame of ``arena_core/geometry.py`` with z up (metres).
"""

from __future__ import annotations

import math
from typing import Any

from arena_core.geometry import FieldGeometry

CameraView = str  # "behind" (the striker's view of the goal) or "top"
DEFAULT_FOV = 75.0 * math.pi / 180.0  # viser's (three.js's) default
TOP_FOV = 0.2  # rad: from 25 m up, 5 m across; this narrow a view is nearly orthographic
TOP_HEIGHT = 25.0


def place_camera(cam: Any, g: FieldGeometry, view: CameraView) -> None:
    """Point ``cam`` (a client's camera or the server's initial camera) at the penalty area.

    ``top`` looks down on the area from far above with a narrow field of view:
    viser has perspective cameras only, and from 25 m the depth of the scene
    (under 1 m) changes the scale by under 4%, so lengths read as on a plan.
    Position is set before look_at (viser moves look_at with the position).
    """
    cx = g.goal_line_x - 1.2
    if view == "top":
        cam.fov = TOP_FOV
        # A little behind the vertical (1 degree), so "up" on screen is +x: the goal on top.
        cam.position = (cx - 0.45, 0.0, TOP_HEIGHT)
        cam.look_at = (cx, 0.0, 0.0)
    else:
        cam.fov = DEFAULT_FOV
        cam.position = (g.penalty_mark[0] - 1.7, -1.5, 1.6)
        cam.look_at = (g.goal_line_x - 0.6, 0.0, 0.15)
    if hasattr(cam, "up_direction"):
        cam.up_direction = (0.0, 0.0, 1.0)
    else:
        cam.up = (0.0, 0.0, 1.0)
