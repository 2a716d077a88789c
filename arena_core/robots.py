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

import pymunk

from arena_core.chipmunk import set_angular_velocity, set_velocity
from arena_core.types import Action, RobotLimits

_cos, _sin, _sqrt = math.cos, math.sin, math.sqrt


class Walk:
    """Current walking velocity of one robot, in its own frame.

    Built for one robot of one trial: ``handle`` is its body as
    ``chipmunk.handle`` gives it, and the limits and the control step are read
    once here, since ``drive`` runs every control tick.
    """

    __slots__ = ("_back", "_dv", "_dw", "_fwd", "_h", "_side", "_turn", "frozen", "vx", "vy", "w")

    def __init__(self, handle: object, lim: RobotLimits, dt: float) -> None:
        self.vx = 0.0
        self.vy = 0.0
        self.w = 0.0
        self.frozen = False  # kicking or lying after a dive: no walking
        self._h = handle
        self._fwd, self._back, self._side, self._turn = (
            lim.forward,
            lim.backward,
            lim.sideways,
            lim.turn,
        )
        self._dv = lim.accel * dt
        self._dw = lim.turn_accel * dt

    def drive(self, heading: float, a: Action) -> None:
        """Approach the velocity ``a`` asks for within the acceleration limits and
        set it on the body.

        ``heading`` is the body's current angle (the caller has it already).
        """
        if self.frozen:
            vx = vy = w = 0.0
        else:
            # The request, scaled into the speed ellipse (sum of squared fractions
            # at most one).
            dx, dy, dth = a[0], a[1], a[2]
            tx = dx * (self._fwd if dx >= 0.0 else self._back)
            ty = dy * self._side
            tw = dth * self._turn
            n = dx * dx + dy * dy + dth * dth
            if n > 1.0:
                r = 1.0 / _sqrt(n)
                tx, ty, tw = tx * r, ty * r, tw * r
            # Each axis steps towards its target by at most one acceleration step,
            # written out three times: a helper would be six calls a tick.
            dv = self._dv
            v = self.vx
            if v < tx:
                v += dv
                vx = tx if v > tx else v
            else:
                v -= dv
                vx = tx if v < tx else v
            v = self.vy
            if v < ty:
                v += dv
                vy = ty if v > ty else v
            else:
                v -= dv
                vy = ty if v < ty else v
            v = self.w
            dw = self._dw
            if v < tw:
                v += dw
                w = tw if v > tw else v
            else:
                v -= dw
                w = tw if v < tw else v
        if w != self.w or w != 0.0:
            set_angular_velocity(self._h, w)  # a body of infinite moment keeps it otherwise
        self.vx, self.vy, self.w = vx, vy, w
        c, s = _cos(heading), _sin(heading)
        set_velocity(self._h, (c * vx - s * vy, s * vx + c * vy))

    def stop(self) -> None:
        """Stand still (a robot moved by ``set_scene``); the body is set on the next ``drive``."""
        self.vx = self.vy = self.w = 0.0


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
