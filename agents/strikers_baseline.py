"""Baseline strikers for calibrating the game against HAG.

- ``corner``: picks a random goal corner at once, lines up and kicks.
- ``feint``: lines up on one corner, holds it for a random 0 to 2.5 s while
  the keeper follows, then switches to the other corner and kicks: the
  deception the game must reward.
- ``random``: random walking inputs held for random durations, and a kick
  whenever it happens to press the button with the ball in reach.
"""

from __future__ import annotations

from agents.base import Agent
from agents.striker_skills import aim_at, approach, line_up
from arena_core.types import NEUTRAL, Action, Observation, Role

CORNER_INSET = 0.10  # m inside the post: where a corner shot is aimed


def corner_target(geometry_goal_x: float, half_goal: float, side: int) -> tuple[float, float]:
    return (geometry_goal_x + 0.2, side * (half_goal - CORNER_INSET))


KICK = Action(kick=True)


class CornerStriker(Agent):
    name = "corner"
    roles = (Role.STRIKER,)

    def start_trial(self, index: int) -> None:
        self.side = 1 if self.rng.random() < 0.5 else -1
        g = self.geometry
        self.target = corner_target(g.goal_line_x, g.half_goal, self.side)

    def act(self, obs: Observation) -> Action:
        _ready, walk = approach(obs, aim_at(obs, self.target), self.geometry)
        return KICK if walk is None else walk


class FeintStriker(Agent):
    """Turn to one corner, hold it a while as the keeper follows, switch, shoot."""

    name = "feint"
    roles = (Role.STRIKER,)
    max_wait_s = 2.5  # a feint holds for a random time up to this, once lined up

    def start_trial(self, index: int) -> None:
        self.side = 1 if self.rng.random() < 0.5 else -1
        self.switched = False
        self.lined_up_t: float | None = None
        self.wait_s = float(self.rng.uniform(0.0, self.max_wait_s))
        g = self.geometry
        self.first = corner_target(g.goal_line_x, g.half_goal, self.side)
        self.second = corner_target(g.goal_line_x, g.half_goal, -self.side)

    def act(self, obs: Observation) -> Action:
        g = self.geometry
        if not self.switched:
            aim = aim_at(obs, self.first)
            ready, walk = approach(obs, aim, g)
            if ready and self.lined_up_t is None:
                self.lined_up_t = obs.t
            if self.lined_up_t is not None and obs.t - self.lined_up_t >= self.wait_s:
                self.switched = True
            return line_up(obs, aim, g) if walk is None else walk
        ready, walk = approach(obs, aim_at(obs, self.second), g)
        return KICK if walk is None else walk


class RandomStriker(Agent):
    name = "random"
    roles = (Role.STRIKER,)

    def start_trial(self, index: int) -> None:
        self.held = NEUTRAL
        self.until = 0.0

    def act(self, obs: Observation) -> Action:
        if obs.t >= self.until:
            r = self.rng.uniform(-1.0, 1.0, 3)
            self.held = Action(float(r[0]), float(r[1]), float(r[2]))
            self.until = obs.t + float(self.rng.uniform(0.2, 1.5))
        kick = bool(self.rng.random() < 0.05)
        return Action(self.held.dx, self.held.dy, self.held.dtheta, kick=kick)


__all__ = ["CornerStriker", "FeintStriker", "RandomStriker"]
