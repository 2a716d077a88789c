from __future__ import annotations

import math

import pytest

from agents.goalkeeper_heuristic import HeuristicGoalkeeper
from agents.registry import make_agent
from arena_core.geometry import DEFAULT_GEOMETRY as G
from arena_core.rollout import play_set
from arena_core.trial import PenaltyTrial
from arena_core.types import (
    Action,
    Observation,
    Outcome,
    Pose,
    Role,
    SensingConfig,
    TrialConfig,
    Vec2,
)

EXACT = SensingConfig(full_visibility=True)


def obs(
    striker_theta: float,
    keeper: Pose | None = None,
    kicked: bool = False,
    ball_v: Vec2 = Vec2(0.0, 0.0),  # noqa: B008 (an immutable tuple)
) -> Observation:
    mx, my = G.penalty_mark
    return Observation(
        0,
        0.0,
        keeper or Pose(*G.keeper_start),
        Pose(mx - 0.2, 0.0, striker_theta),
        Vec2(mx, my),
        ball_v,
        kicked,
        False,
        0.0,
    )


def keeper() -> HeuristicGoalkeeper:
    k = HeuristicGoalkeeper()
    k.reset(G, Role.KEEPER, 0)
    return k


def test_target_is_where_the_heading_line_from_the_ball_meets_the_keeper_line() -> None:
    # Ball at (3.2, 0); heading atan(0.25): over 4.36 - 3.2 = 1.16 m the line moves 0.29 m left.
    k = keeper()
    assert k.target_y(obs(math.atan(0.25))) == pytest.approx(0.25 * (G.keeper_line_x - 3.2))
    # A heading far to the side is clamped to the box.
    assert k.target_y(obs(1.4)) == pytest.approx(G.box_half_width - G.robot_radius)


def test_walks_towards_the_target_side() -> None:
    a = keeper().act(obs(0.3))
    # The keeper faces -x, so the field's +y is its own right: a negative dy.
    assert a.dy < -0.5 and a.dive == 0


def test_dives_to_the_side_the_ball_will_pass() -> None:
    at_centre = Pose(G.keeper_line_x, 0.0, math.pi)
    # Ball moving at 1.6 m/s to pass 0.3 m to the field's left of the keeper.
    vx = 1.6
    vy = vx * 0.3 / (G.keeper_line_x - 3.2)
    a = keeper().act(obs(0.0, at_centre, kicked=True, ball_v=Vec2(vx, vy)))
    assert a.dive == -1  # the field's +y is the keeper's right
    a = keeper().act(obs(0.0, at_centre, kicked=True, ball_v=Vec2(vx, -vy)))
    assert a.dive == 1
    # A ball at its body, or not yet kicked, gives no dive.
    assert keeper().act(obs(0.0, at_centre, kicked=True, ball_v=Vec2(vx, 0.0))).dive == 0
    assert keeper().act(obs(0.0, at_centre, kicked=False, ball_v=Vec2(vx, vy))).dive == 0


def test_follows_a_turned_striker_in_a_real_trial() -> None:
    cfg = TrialConfig(keeper_sensing=EXACT)
    trial = PenaltyTrial(cfg, seed=1)
    mx, _ = G.penalty_mark
    trial.set_scene(striker=Pose(mx - 0.2, 0.0, 0.35))
    k = keeper()
    for _ in range(200):  # 4 s
        trial.step(Action(), k.act(trial.observation(Role.KEEPER)))
    expected = math.tan(0.35) * (G.keeper_line_x - mx)
    assert trial.state().keeper.y == pytest.approx(expected, abs=0.05)


def test_hag_rejects_the_striker_role() -> None:
    with pytest.raises(ValueError, match="cannot play striker"):
        make_agent("hag", Role.STRIKER)


def test_calibration_feint_beats_a_straight_corner_shot() -> None:
    # The game needs deception: over the same 30 seeds a feint scores clearly more.
    corner = play_set(make_agent("corner"), make_agent("hag"), 30, seed=100)
    feint = play_set(make_agent("feint"), make_agent("hag"), 30, seed=100)
    goals = lambda rs: sum(r.outcome is Outcome.GOAL for r in rs)  # noqa: E731
    assert goals(feint) >= goals(corner) + 6
