from __future__ import annotations

import math

import pytest

from arena_core.geometry import DEFAULT_GEOMETRY as G
from arena_core.geometry import wrap_angle


def test_dimensions_follow_the_paper_and_the_spl_rule_book() -> None:
    assert G.goal_width == pytest.approx(1.40)  # paper, section 4.1
    assert G.goal_line_x == pytest.approx(4.5)  # half of the 9 m SPL field
    # The penalty mark is 1.3 m in front of the goal line, on the centre line of the goal.
    assert G.penalty_mark == pytest.approx((4.5 - 1.3, 0.0))
    assert G.box_x_min == pytest.approx(4.5 - 0.6)
    assert G.box_half_width == pytest.approx(1.1)
    # Posts stand just outside the 1.40 m opening: inner edges at +-0.70 m.
    (lx, ly), (rx, ry) = G.post_centres
    assert ly - G.post_radius == pytest.approx(0.70)
    assert ry + G.post_radius == pytest.approx(-0.70)
    assert lx == rx == G.goal_line_x


def test_frame_start_poses_face_each_other_across_the_mark() -> None:
    sx, sy, st = G.striker_start
    kx, ky, kt = G.keeper_start
    mx, _ = G.penalty_mark
    assert sx < mx < kx < G.goal_line_x  # x runs from the striker towards the goal
    assert st == 0.0 and sy == 0.0  # the striker faces the goal
    assert kt == pytest.approx(math.pi) and ky == 0.0  # the keeper faces the striker
    assert G.in_box(kx, ky)
    assert not G.in_box(*G.penalty_mark)


def test_to_dict_carries_derived_points_for_the_wire() -> None:
    d = G.to_dict()
    assert d["goal_width"] == 1.40
    assert d["penalty_mark_x"] == pytest.approx(3.2)
    assert d["keeper_line_x"] == pytest.approx(G.keeper_start[0])


@pytest.mark.parametrize(
    ("a", "wrapped"),
    [
        (0.0, 0.0),
        (math.pi, math.pi),
        (-math.pi, math.pi),
        (3 * math.pi / 2, -math.pi / 2),
        (7.0, 7.0 - 2 * math.pi),
    ],
)
def test_wrap_angle(a: float, wrapped: float) -> None:
    assert wrap_angle(a) == pytest.approx(wrapped)
