"""HAG, the heuristic autonomous goalkeeper of section 5.1.

Given the striker's current heading (as the keeper senses it: delayed and
noisy), the expected ball path is the line from the ball along that heading.
HAG walks to the point where that line meets its line of motion in front of the
goal, never leaving the box, and dives when it sees the ball moving towards the
goal line and predicts that the ball passes beside it within its dive's reach.
"""

from __future__ import annotations

import math
from typing import Any

from agents.base import Agent
from arena_core.geometry import FieldGeometry, wrap_angle
from arena_core.types import Action, Observation, Role

GAIN = 6.0  # proportional gain, per metre of error, on the walk fraction
MIN_BALL_SPEED = 0.3  # m/s towards the goal line that counts as a shot
DIVE_LEFT, DIVE_RIGHT = Action(dive=1), Action(dive=-1)
_cos, _sin, _tan, _PI = math.cos, math.sin, math.tan, math.pi
_new: Any = tuple.__new__  # an Action without its Python-level __new__: the tick loop's cost


class HeuristicGoalkeeper(Agent):
    name = "hag"
    roles = (Role.KEEPER,)

    def __init__(self) -> None:
        super().__init__()
        self._read_geometry()

    def reset(self, geometry: FieldGeometry, role: Role, seed: int) -> None:
        super().reset(geometry, role, seed)
        self._read_geometry()

    def _read_geometry(self) -> None:
        # FieldGeometry's derived points are properties: read them once per set.
        g = self.geometry
        self.line_x = g.keeper_line_x
        self.limit = g.box_half_width - g.robot_radius

    def target_y(self, obs: Observation) -> float:
        theta = obs.opponent[2]
        bx, by = obs.ball
        y = by if _cos(theta) <= 1e-3 else by + _tan(theta) * (self.line_x - bx)
        lim = self.limit
        m = y if y < lim else lim  # max(-lim, min(lim, y)) without the calls
        return m if m > -lim else -lim

    def act(self, obs: Observation) -> Action:
        ox, oy, oth = obs.own
        if obs.kicked:
            dive = self._dive(obs)
            if dive:
                return DIVE_LEFT if dive > 0 else DIVE_RIGHT
        ey = self.target_y(obs) - oy
        ex = self.line_x - ox
        # Errors in the field frame into the keeper's own frame.
        c, s = _cos(oth), _sin(oth)
        lx = c * ex + s * ey
        ly = -s * ex + c * ey
        turn = wrap_angle(_PI - oth)
        return _new(Action, (_clip(GAIN * lx), _clip(GAIN * ly), _clip(2.0 * turn), False, 0))

    def _dive(self, obs: Observation) -> int:
        if not obs.kicked:
            return 0
        g = self.geometry
        vx, vy = obs.ball_velocity
        if vx < MIN_BALL_SPEED:
            return 0
        own = obs.own
        cross_y = obs.ball.y + vy / vx * (own.x - obs.ball.x)
        off = cross_y - own.y
        if abs(off) < g.robot_radius * 0.5 or abs(off) > g.robot_radius + g.dive_reach + 0.1:
            return 0
        # Side in the keeper's own frame: its left is +y of its frame.
        side_field = 1.0 if off > 0 else -1.0
        return 1 if side_field * math.cos(own.theta) > 0 else -1


def _clip(v: float) -> float:
    # max(-1.0, min(1.0, v)) without the two calls, NaN included (it gives 1.0).
    m = v if v < 1.0 else 1.0
    return m if m > -1.0 else -1.0
