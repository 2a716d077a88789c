"""The paper's d* (figure 8(a)): how far the keeper is from the optimal blocking position.

The optimal position is where the line along the striker's heading, from the
striker's position, meets the keeper's line of motion (the line parallel to the
goal line through the keeper's start, ``x = keeper_line_x``). d* is the distance
from the keeper to that point. When the striker faces away from the goal the
line never meets the keeper's line and d* is undefined (None).
"""

from __future__ import annotations

import math

from arena_core.types import Pose

_MIN_COS = 1e-6
_cos, _tan, _hypot = math.cos, math.tan, math.hypot


def blocking_point(striker: Pose, keeper_line_x: float) -> tuple[float, float] | None:
    c = math.cos(striker.theta)
    if c <= _MIN_COS:
        return None
    y = striker.y + math.tan(striker.theta) * (keeper_line_x - striker.x)
    return (keeper_line_x, y)


def d_star(striker: Pose, keeper: Pose, keeper_line_x: float) -> float | None:
    # blocking_point inlined (the tick loop computes d* every tick): the same operations.
    sx, sy, theta = striker
    if _cos(theta) <= _MIN_COS:
        return None
    return _hypot(keeper[0] - keeper_line_x, keeper[1] - (sy + _tan(theta) * (keeper_line_x - sx)))
