"""Field geometry of the penalty field.

Frame (used by every module of the core, the protocol and the agents):
  - origin at the centre of the field (the SPL convention);
  - x points from the striker towards the goal it attacks, so the goal line is
    at ``x = goal_line_x`` and the goal centre at ``(goal_line_x, 0)``;
  - y points to the left as seen by the striker;
  - theta is counter-clockwise from +x, in (-pi, pi]; theta = 0 faces the goal.
Units: metres, seconds, radians.

In this frame the paper's target condition (equation 15), theta * y' < 0, reads
directly: a striker turned left (theta > 0) wants the keeper on the right
(y' < 0), and the other way round.

Dimensions and where they come from:
  - Field 9.0 m x 6.0 m, penalty area 0.6 m deep x 2.2 m wide, penalty mark
    1.3 m from the goal line, goal posts 0.1 m in diameter: the SPL rule book
    (2014 edition, figure 1 and 2; the 2013 field is the same size).
  - Goal 1.40 m wide between the inner edges of the posts: the paper, section 4.1
    (its field is "a scaled version of the official SPL field").
  - Goal depth 0.5 m and the 65 mm orange ball: SPL rule books of the period.
  - Robot footprint radius 0.12 m: a NAO's shoulders are about 0.27 m wide
    (Aldebaran's NAO H25 data sheet gives 0.275 m), seen from above a standing
    NAO fits a circle of about that radius.
  - Dive reach 0.27 m beyond the body: the paper, figure 8 ("the length covered
    by the goalkeeper's leg after a dive").
  - Kicking distance 0.19 m from the penalty mark: the paper, equation 15.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class FieldGeometry:
    field_length: float = 9.0
    field_width: float = 6.0
    goal_width: float = 1.40
    goal_depth: float = 0.50
    post_radius: float = 0.05
    penalty_area_length: float = 0.60
    penalty_area_width: float = 2.20
    penalty_mark_distance: float = 1.30
    ball_radius: float = 0.0325
    robot_radius: float = 0.12
    dive_reach: float = 0.27
    kick_distance: float = 0.19
    striker_start_behind_ball: float = 0.50

    @property
    def goal_line_x(self) -> float:
        return self.field_length / 2.0

    @property
    def half_goal(self) -> float:
        return self.goal_width / 2.0

    @property
    def penalty_mark(self) -> tuple[float, float]:
        return (self.goal_line_x - self.penalty_mark_distance, 0.0)

    @property
    def post_centres(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Centres of the left (+y) and right (-y) posts, on the goal line."""
        off = self.half_goal + self.post_radius
        return ((self.goal_line_x, off), (self.goal_line_x, -off))

    @property
    def box_x_min(self) -> float:
        return self.goal_line_x - self.penalty_area_length

    @property
    def box_half_width(self) -> float:
        return self.penalty_area_width / 2.0

    @property
    def keeper_start(self) -> tuple[float, float, float]:
        """Keeper centred on its goal line, just in front of it, facing the striker.

        2 cm clear of the line, so it does not start touching the box wall.
        """
        return (self.goal_line_x - self.robot_radius - 0.02, 0.0, math.pi)

    @property
    def striker_start(self) -> tuple[float, float, float]:
        """Striker behind the ball on the penalty mark, facing the goal."""
        mx, my = self.penalty_mark
        return (mx - self.striker_start_behind_ball, my, 0.0)

    @property
    def keeper_line_x(self) -> float:
        """The keeper's line of motion (figure 8(a)): parallel to the goal line."""
        return self.keeper_start[0]

    def in_box(self, x: float, y: float) -> bool:
        return self.box_x_min <= x <= self.goal_line_x and abs(y) <= self.box_half_width

    def to_dict(self) -> dict[str, float]:
        """Every dimension plus the derived points, for the wire and for the docs."""
        base = {name: getattr(self, name) for name in self.__dataclass_fields__}
        mx, my = self.penalty_mark
        base.update(
            goal_line_x=self.goal_line_x,
            penalty_mark_x=mx,
            penalty_mark_y=my,
            box_x_min=self.box_x_min,
            keeper_line_x=self.keeper_line_x,
        )
        return base


DEFAULT_GEOMETRY = FieldGeometry()


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi]."""
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi
