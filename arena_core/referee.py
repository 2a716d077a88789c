"""The referee of a penalty trial: reads the physics, never moves it.

Rules (after the SPL penalty shootout and section 4.2 of the paper):
  - the striker has ``time_limit_s`` to kick, and one kick;
  - ``goal``: the whole ball is over the goal line between the posts after the kick;
  - ``saved``: the kicked ball did not score and the keeper touched it;
  - ``missed``: the kicked ball did not score and the keeper did not touch it:
    wide of the posts, out of the field, or at rest before the line; also a ball
    pushed out of play or into the goal without a kick (a dribbled goal does
    not count: the striker has a single straight kick);
  - ``timeout``: no kick within the time limit;
  - ``conceded``: a player gave the trial up before the kick (``concede``; the match
    server's ``concede`` message: the striker did not score).
Exactly one outcome per trial; once given it never changes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from arena_core.geometry import FieldGeometry
from arena_core.types import Outcome, TrialConfig


@dataclass(slots=True)
class Referee:
    geometry: FieldGeometry
    config: TrialConfig
    kick_command_t: float | None = None
    contact_t: float | None = None  # when the foot met the ball
    keeper_touched: bool = False
    post_hit: bool = False
    outcome: Outcome | None = None
    reason: str = ""
    # Lines of the field the judgement needs, read once from the geometry's properties.
    _line: float = field(init=False, default=0.0)  # x past which the whole ball is over
    _half_goal: float = field(init=False, default=0.0)
    _half_width: float = field(init=False, default=0.0)
    _back: float = field(init=False, default=0.0)
    _far: float = field(init=False, default=0.0)
    _goal_x: float = field(init=False, default=0.0)

    def __post_init__(self) -> None:
        g = self.geometry
        self._goal_x = g.goal_line_x
        self._line = g.goal_line_x + g.ball_radius
        self._half_goal = g.half_goal
        self._half_width = g.field_width / 2.0
        self._back = -g.field_length / 2.0
        self._far = g.goal_line_x + g.goal_depth + 0.5

    def _decide(self, outcome: Outcome, reason: str) -> Outcome:
        self.outcome = outcome
        self.reason = reason
        return outcome

    def _not_scored(self, reason: str) -> Outcome:
        if self.keeper_touched:
            return self._decide(Outcome.SAVED, reason)
        return self._decide(Outcome.MISSED, reason)

    def concede(self, role: str) -> Outcome | None:
        """``role`` gives the trial up: ``conceded``, unless an outcome is given or the kick
        was commanded (a ball in play is judged where it goes). None if refused."""
        if self.outcome is not None or self.kick_command_t is not None:
            return None
        return self._decide(Outcome.CONCEDED, f"the {role} conceded")

    def judge(self, t: float, bx: float, by: float, speed: float) -> Outcome | None:
        """Call once per control tick after the physics; returns the outcome once decided."""
        if self.outcome is not None:
            return self.outcome
        kicked = self.contact_t is not None
        if bx > self._line and abs(by) < self._half_goal:
            if kicked:
                return self._decide(Outcome.GOAL, "ball over the goal line")
            return self._decide(Outcome.MISSED, "ball in the goal without a kick")
        out_of_field = (
            abs(by) > self._half_width
            or bx < self._back
            or bx > self._far
            or (bx > self._goal_x and abs(by) >= self._half_goal)
        )
        if out_of_field:
            return self._not_scored("ball out of play" if kicked else "ball out before the kick")
        if kicked:
            assert self.contact_t is not None
            since = t - self.contact_t
            if since > 0.1 and speed < self.config.ball_rest_speed:
                return self._not_scored("ball at rest before the line")
            if since > self.config.settle_limit_s:
                return self._not_scored("ball still rolling at the settle limit")
        elif self.kick_command_t is None and t >= self.config.time_limit_s:
            return self._decide(Outcome.TIMEOUT, "no kick in time")
        return None
