"""The keepers a person would try against BIS (issue 21), each on a hand-checked case."""

from __future__ import annotations

import itertools
import math

import pytest

from agents.goalkeeper_variants import (
    CENTRE_LIMIT_M,
    PERSON_KEEPERS,
    WANDER_HOLD_S,
    WANDER_LIMIT_M,
    CentreKeeper,
    StillDiveKeeper,
    StillKeeper,
    WanderKeeper,
)
from agents.registry import make_agent
from arena_core.geometry import DEFAULT_GEOMETRY as G
from arena_core.types import NEUTRAL, Observation, Pose, Role, Vec2


def obs(
    striker_theta: float = 0.0,
    t: float = 0.0,
    kicked: bool = False,
    ball: Vec2 | None = None,
    ball_v: Vec2 = Vec2(0.0, 0.0),  # noqa: B008 (an immutable tuple)
) -> Observation:
    mx, my = G.penalty_mark
    return Observation(
        int(t / 0.02),
        t,
        Pose(*G.keeper_start),
        Pose(mx - 0.2, 0.0, striker_theta),
        ball or Vec2(mx, my),
        ball_v,
        kicked,
        False,
        0.0,
    )


def built(cls: type, seed: int = 0):  # type: ignore[no-untyped-def]
    k = cls()
    k.reset(G, Role.KEEPER, seed)
    k.start_trial(0)
    return k


def test_the_four_are_registered_by_name() -> None:
    assert set(PERSON_KEEPERS) == {
        "keeper-still",
        "keeper-still-dive",
        "keeper-centre",
        "keeper-wander",
    }
    for name, cls in PERSON_KEEPERS.items():
        assert type(make_agent(name, Role.KEEPER)) is cls


def test_still_keeper_sends_the_neutral_input_even_at_a_shot() -> None:
    k = built(StillKeeper)
    assert k.act(obs(0.4)) == NEUTRAL
    # A shot passing 0.3 m to the keeper's side, the case HAG dives at: still nothing.
    shot = obs(0.0, 5.0, kicked=True, ball=Vec2(3.5, 0.0), ball_v=Vec2(1.5, 0.5))
    assert k.act(shot) == NEUTRAL


def test_still_dive_keeper_stands_then_dives_towards_the_ball() -> None:
    k = built(StillDiveKeeper)
    assert k.act(obs(0.4)) == NEUTRAL  # the striker aims at a corner: it does not walk
    # The ball at (3.5, 0) moving (1.5, 0.3) crosses the keeper's line (x = 4.36) at
    # y = 0.3 * 0.86 / 1.5 = 0.172 m, field +y. The keeper faces -x (theta = pi), so
    # field +y is its right: dive -1.
    shot = obs(0.0, 5.0, kicked=True, ball=Vec2(3.5, 0.0), ball_v=Vec2(1.5, 0.3))
    assert k.act(shot).dive == -1
    # A shot straight at it (0.0 m off, within half a body) is no dive.
    assert k.act(obs(0.0, 5.0, kicked=True, ball_v=Vec2(1.5, 0.0))).dive == 0


def test_centre_keeper_follows_the_heading_only_near_the_centre() -> None:
    k = built(CentreKeeper)
    dx = G.keeper_line_x - G.penalty_mark[0]  # 1.16 m from the ball to the keeper's line
    # A heading at 0.05 m on the keeper's line: followed as HAG follows it.
    small = math.atan2(0.05, dx)
    assert k.target_y(obs(small)) == pytest.approx(0.05)
    # At a corner (0.46 m): HAG would go there; this keeper stops at 0.12 m, either side.
    assert k.target_y(obs(0.38)) == pytest.approx(CENTRE_LIMIT_M)
    assert k.target_y(obs(-0.38)) == pytest.approx(-CENTRE_LIMIT_M)
    # It walks towards +y (its right: the keeper faces -x, its own y is field -y).
    assert k.act(obs(0.38)).dy < 0


def test_wander_keeper_walks_to_seeded_points_near_the_centre_ignoring_the_striker() -> None:
    a, b = built(WanderKeeper, seed=7), built(WanderKeeper, seed=7)
    points_a, points_b = [], []
    for i in range(500):  # 10 s at 50 Hz, the striker's heading swinging corner to corner
        t = 0.02 * i
        theta = 0.4 * math.sin(t)
        points_a.append(a.target_y(obs(theta, t)))
        points_b.append(b.target_y(obs(-theta, t)))
    assert points_a == points_b  # the same seed, whatever the striker does
    assert all(abs(p) <= WANDER_LIMIT_M for p in points_a)
    changes = sum(1 for p, q in itertools.pairwise(points_a) if p != q)
    lo, hi = WANDER_HOLD_S
    assert 10.0 / hi - 1 <= changes <= 10.0 / lo  # a new point every 0.5-2 s
    # It dives on the kick like HAG.
    shot = obs(0.0, 11.0, kicked=True, ball=Vec2(3.5, 0.0), ball_v=Vec2(1.5, 0.3))
    assert a.act(shot).dive == -1
