"""HAG, the heuristic autonomous goalkeeper of section 5.1.

Given the striker's current heading (as the keeper senses it: delayed and
noisy), the expected ball path is the line from the ball along that heading.
HAG walks to the point where that line meets its line of motion in front of the
goal, never leaving the box, and dives when it sees the ball moving towards the
goal line and predicts that the ball passes beside it within its dive's reach.
"""

from __future__ import annotations

import math

from agents.base import Agent
from server.core.geometry import FieldGeometry, wrap_angle
from server.core.types import Action, Observation, Role

GAIN = 6.0  # proportional gain, per metre of error, on the walk fraction
MIN_BALL_SPEED = 0.3  # m/s towards the goal line that counts as a shot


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
        s = obs.opponent
        if math.cos(s.theta) <= 1e-3:
            y = obs.ball.y
        else:
            y = obs.ball.y + math.tan(s.theta) * (self.line_x - obs.ball.x)
        return max(-self.limit, min(self.limit, y))

    def act(self, obs: Observation) -> Action:
        own = obs.own
        dive = self._dive(obs)
        if dive:
            return Action(dive=dive)
        ey = self.target_y(obs) - own.y
        ex = self.line_x - own.x
        # Errors in the field frame into the keeper's own frame.
        c, s = math.cos(own.theta), math.sin(own.theta)
        lx = c * ex + s * ey
        ly = -s * ex + c * ey
        turn = wrap_angle(math.pi - own.theta)
        return Action(_clip(GAIN * lx), _clip(GAIN * ly), _clip(2.0 * turn))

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
    return max(-1.0, min(1.0, v))
