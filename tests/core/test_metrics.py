from __future__ import annotations

import math

import pytest

from arena_core.metrics import blocking_point, d_star
from arena_core.types import Pose

LINE_X = 4.38


def test_d_star_striker_facing_straight_ahead() -> None:
    # Heading 0 from (3.0, 0): the line meets x = 4.38 at y = 0, so the keeper
    # at (4.38, 0.3) is 0.3 m from the blocking point.
    assert d_star(Pose(3.0, 0.0, 0.0), Pose(4.38, 0.3, math.pi), LINE_X) == pytest.approx(0.3)


def test_d_star_striker_turned_left() -> None:
    # tan(theta) = 0.5: over 4.38 - 3.0 = 1.38 m the line rises 0.69 m, so the
    # blocking point is (4.38, 0.69); a keeper at (4.38, -0.1) is 0.79 m away.
    theta = math.atan(0.5)
    assert blocking_point(Pose(3.0, 0.0, theta), LINE_X) == pytest.approx((4.38, 0.69))
    assert d_star(Pose(3.0, 0.0, theta), Pose(4.38, -0.1, 0.0), LINE_X) == pytest.approx(0.79)


def test_d_star_off_the_line_uses_euclidean_distance() -> None:
    # Blocking point (4.38, 0); keeper 0.3 m in front of the line and 0.4 m aside: 0.5 m.
    assert d_star(Pose(3.0, 0.0, 0.0), Pose(4.08, 0.4, 0.0), LINE_X) == pytest.approx(0.5)


def test_d_star_undefined_when_facing_away() -> None:
    assert d_star(Pose(3.0, 0.0, math.pi / 2), Pose(4.38, 0.0, 0.0), LINE_X) is None
    assert d_star(Pose(3.0, 0.0, math.pi), Pose(4.38, 0.0, 0.0), LINE_X) is None
