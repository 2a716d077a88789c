"""Robots collide with each other, the ball and the posts; the step sizes are settable."""

from __future__ import annotations

import math

from arena_core.geometry import DEFAULT_GEOMETRY as G
from arena_core.trial import PenaltyTrial
from arena_core.types import Action, Outcome, Pose, Vec2
from tests.core.scenes import exact_config, run, shoot

# A walk that keeps pushing into an obstacle sinks into it by about one control
# tick of motion plus the solver's slop before the contact pushes back.
SINK = 0.025


def test_robots_do_not_pass_through_each_other() -> None:
    trial = PenaltyTrial(exact_config(), seed=1)
    kx = G.keeper_start[0]
    # The striker walks straight at the keeper from 0.6 m away, beside the ball.
    trial.set_scene(striker=Pose(kx - 0.6, 0.0, 0.0), ball=Vec2(0.0, 2.0))
    for _ in range(300):  # 6 s at full speed: far more than the gap
        trial.step(Action(dx=1.0))
        s, k = trial.state().striker, trial.state().keeper
        assert math.hypot(s.x - k.x, s.y - k.y) >= 2 * G.robot_radius - SINK


def test_a_walking_robot_pushes_the_ball() -> None:
    trial = PenaltyTrial(exact_config(), seed=2)
    ball_x = trial.state().ball.x
    for _ in range(150):  # 3 s forward: the striker reaches the ball and pushes it
        trial.step(Action(dx=1.0))
    assert trial.state().ball.x > ball_x + 0.05
    assert trial.state().striker.x < trial.state().ball.x  # still behind it


def test_a_robot_is_stopped_by_a_post() -> None:
    trial = PenaltyTrial(exact_config(), seed=3)
    (px, py), _ = G.post_centres
    trial.set_scene(striker=Pose(px - 0.5, py, 0.0), keeper=Pose(G.box_x_min + 0.2, -0.8, math.pi))
    for _ in range(200):
        trial.step(Action(dx=1.0))
    s = trial.state().striker
    assert math.hypot(s.x - px, s.y - py) >= G.robot_radius + G.post_radius - SINK


def test_the_ball_bounces_off_a_post() -> None:
    trial = PenaltyTrial(exact_config(), seed=4)
    trial.set_scene(keeper=Pose(G.box_x_min + 0.2, -0.9, math.pi))
    (px, py), _ = G.post_centres
    mx, my = G.penalty_mark
    shoot(trial, 1.6, math.atan2(py - my, px - mx))
    run(trial)
    # It came back off the post rather than through it.
    assert trial.state().ball.x < px


def test_physics_substeps_are_settable_and_agree() -> None:
    outcomes = []
    for substeps in (1, 2, 4):
        trial = PenaltyTrial(exact_config(physics_substeps=substeps), seed=5)
        trial.set_scene(keeper=Pose(G.box_x_min + 0.2, -0.9, math.pi))
        shoot(trial, 1.6, 0.0)
        run(trial)
        outcomes.append(trial.outcome)
    assert outcomes == [Outcome.GOAL] * 3
