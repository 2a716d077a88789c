"""The walking model of a NAO-like robot: action in, body velocity out.

An action ``[dx, dy, dtheta]`` asks for fractions of the maximum forward,
sideways and turning speeds in the robot's own frame (x forward, y left). Like a
real walking engine, the request is first scaled into the walk's speed ellipse
(full speed forward and full speed sideways at once is not possible), then the
walk approaches it with bounded acceleration. The result is written as the
velocity of the robot's pymunk body, in the field frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymunk

from server.core.types import Action, RobotLimits


@dataclass(slots=True)
class Walk:
    """Current walking velocity of one robot, in its own frame."""

    vx: float = 0.0
    vy: float = 0.0
    w: float = 0.0
    frozen: bool = False  # kicking or lying after a dive: no walking

    def target(self, a: Action, lim: RobotLimits) -> tuple[float, float, float]:
        if self.frozen:
            return 0.0, 0.0, 0.0
        fx = a.dx * (lim.forward if a.dx >= 0.0 else lim.backward)
        fy = a.dy * lim.sideways
        fw = a.dtheta * lim.turn
        # Into the speed ellipse: sum of squared fractions at most one.
        n = a.dx * a.dx + a.dy * a.dy + a.dtheta * a.dtheta
        if n > 1.0:
            s = 1.0 / math.sqrt(n)
            fx, fy, fw = fx * s, fy * s, fw * s
        return fx, fy, fw

    def apply(
        self,
        body: pymunk.Body,
        heading: float,
        target: tuple[float, float, float],
        lim: RobotLimits,
        dt: float,
    ) -> None:
        """Approach ``target`` within the acceleration limits; set the body's velocity.

        ``heading`` is the body's current angle (the caller has it already; reading
        it from pymunk again costs more than the rest of this method).
        """
        if self.frozen:
            vx = vy = w = 0.0
        else:
            dv = lim.accel * dt
            vx = _approach(self.vx, target[0], dv)
            vy = _approach(self.vy, target[1], dv)
            w = _approach(self.w, target[2], lim.turn_accel * dt)
        if w != self.w or w != 0.0:
            body.angular_velocity = w  # a body of infinite moment keeps it otherwise
        self.vx, self.vy, self.w = vx, vy, w
        c, s = math.cos(heading), math.sin(heading)
        body.velocity = (c * vx - s * vy, s * vx + c * vy)


def _approach(v: float, target: float, step: float) -> float:
    if v < target:
        return min(v + step, target)
    return max(v - step, target)


def ball_in_reach(
    robot: pymunk.Body,
    ball_xy: tuple[float, float],
    robot_radius: float,
    ball_radius: float,
    reach: float,
    half_width: float,
) -> bool:
    """True when the ball lies in front of the robot, within its foot's reach."""
    dx = ball_xy[0] - robot.position.x
    dy = ball_xy[1] - robot.position.y
    c, s = math.cos(robot.angle), math.sin(robot.angle)
    lx = c * dx + s * dy
    ly = -s * dx + c * dy
    near = robot_radius + ball_radius
    return near - 0.02 <= lx <= near + reach and abs(ly) <= half_width
