"""Kick, dive, box and the referee's outcomes, on scenes set by hand."""

from __future__ import annotations

import math

import pytest

from arena_core.geometry import DEFAULT_GEOMETRY as G
from arena_core.trial import PenaltyTrial, TrialOver
from arena_core.types import Action, Outcome, Pose, Vec2
from tests.core.scenes import exact_config, kinds, run, shoot

KICK = Action(kick=True)


def lined_up(trial: PenaltyTrial, heading: float = 0.0) -> None:
    """Striker right behind the ball on the mark, facing ``heading``."""
    mx, my = G.penalty_mark
    d = G.robot_radius + G.ball_radius + 0.04
    trial.set_scene(striker=Pose(mx - d * math.cos(heading), my - d * math.sin(heading), heading))


def keeper_aside(trial: PenaltyTrial) -> None:
    trial.set_scene(keeper=Pose(G.box_x_min + 0.2, -(G.box_half_width - 0.2), math.pi))


def test_kick_out_of_reach_is_rejected_and_does_not_use_the_kick() -> None:
    trial = PenaltyTrial(exact_config(), seed=1)
    events = trial.step(KICK)  # the striker starts 0.5 m behind the ball
    assert kinds(events) == ["kick_rejected"]
    assert trial.referee.kick_command_t is None
    lined_up(trial)
    trial.step()  # release the button: a kick is a press, not a hold
    assert "kick" in kinds(trial.step(KICK))


def test_kick_with_the_ball_behind_is_rejected() -> None:
    trial = PenaltyTrial(exact_config(), seed=1)
    lined_up(trial, heading=math.pi)  # lined up for the other direction...
    trial.set_scene(striker=Pose(trial.state().striker.x, 0.0, 0.0))  # ...but facing the goal
    assert kinds(trial.step(KICK)) == ["kick_rejected"]


def test_kick_strikes_after_the_windup_along_the_heading() -> None:
    cfg = exact_config()
    trial = PenaltyTrial(cfg, seed=1)
    keeper_aside(trial)
    heading = 0.2
    lined_up(trial, heading)
    events = trial.step(KICK)
    assert kinds(events) == ["kick"]
    ticks_to_contact = math.ceil(cfg.kick.windup_s / cfg.control_dt)
    struck = []
    for _ in range(ticks_to_contact + 1):
        struck += [e for e in trial.step(KICK) if e.kind == "ball_struck"]
    assert len(struck) == 1
    # No noise in this config: the ball leaves at the kick speed along the heading.
    assert struck[0].detail["speed"] == pytest.approx(cfg.kick.speed)
    assert struck[0].detail["heading"] == pytest.approx(heading, abs=1e-6)
    v = trial.state().ball_velocity
    assert math.atan2(v.y, v.x) == pytest.approx(heading, abs=0.02)


def test_only_one_kick_per_trial() -> None:
    trial = PenaltyTrial(exact_config(), seed=2)
    keeper_aside(trial)
    lined_up(trial)
    events = []
    for i in range(200):
        if trial.done:
            break
        events += trial.step(Action(kick=i % 2 == 0))  # press again and again
    assert kinds(events).count("kick") == 1
    assert kinds(events).count("ball_struck") == 1


def test_kick_noise_varies_with_the_seed() -> None:
    headings = set()
    for seed in range(5):
        trial = PenaltyTrial(seed=seed)
        lined_up(trial)
        evs = run(trial, KICK, max_ticks=60)
        headings.add(round(next(e for e in evs if e.kind == "ball_struck").detail["heading"], 6))
    assert len(headings) == 5


def test_goal_when_the_whole_ball_crosses_between_the_posts() -> None:
    trial = PenaltyTrial(exact_config(), seed=3)
    keeper_aside(trial)
    shoot(trial, 1.6, 0.0)
    events = run(trial)
    assert trial.outcome is Outcome.GOAL
    assert kinds(events)[-1] == "outcome"
    ball_x = trial.trace.column("ball_x")
    # The tick before the goal the ball was not yet wholly over the line.
    assert ball_x[-1] - G.ball_radius <= G.goal_line_x < trial.state().ball.x - G.ball_radius


def test_wide_shot_is_missed() -> None:
    trial = PenaltyTrial(exact_config(), seed=3)
    keeper_aside(trial)
    shoot(trial, 1.6, math.atan2(1.2, 1.3))  # aimed 1.2 m left of the goal centre
    run(trial)
    assert trial.outcome is Outcome.MISSED
    assert "out of play" in trial.referee.reason


def test_post_is_hit_and_reported() -> None:
    trial = PenaltyTrial(exact_config(), seed=3)
    keeper_aside(trial)
    (px, py), _ = G.post_centres
    mx, my = G.penalty_mark
    shoot(trial, 1.6, math.atan2(py - my, px - mx))  # straight at the left post
    events = run(trial)
    assert "post" in kinds(events)
    assert trial.outcome in (Outcome.MISSED, Outcome.GOAL)


def test_slow_ball_stops_before_the_line_and_is_missed() -> None:
    trial = PenaltyTrial(exact_config(), seed=3)
    keeper_aside(trial)
    shoot(trial, 0.5, 0.0)  # 0.5^2 / (2 * 0.35) = 0.36 m of roll, 1.3 m needed
    run(trial)
    assert trial.outcome is Outcome.MISSED
    assert trial.referee.reason == "ball at rest before the line"
    assert trial.state().ball.x < G.goal_line_x


def test_keeper_in_the_path_saves() -> None:
    trial = PenaltyTrial(exact_config(), seed=3)
    shoot(trial, 1.6, 0.0)  # the keeper stands on the goal centre
    events = run(trial)
    assert "keeper_touch" in kinds(events)
    assert trial.outcome is Outcome.SAVED


def _shot_beside_keeper(dive: int) -> PenaltyTrial:
    # Ball aimed to cross the keeper's line 0.30 m to the field's right (-y):
    # past the body (0.12 m + ball), within the dive's reach (0.12 + 0.27 m).
    trial = PenaltyTrial(exact_config(), seed=4)
    mx, my = G.penalty_mark
    target_y = -0.30
    heading = math.atan2(target_y - my, G.keeper_line_x - mx)
    # The keeper faces -x, so the field's -y is its own left (+1).
    trial.step(keeper_action=Action(dive=dive))
    shoot(trial, 1.6, heading)
    run(trial)
    return trial


def test_dive_covers_the_reach_beyond_the_body() -> None:
    assert _shot_beside_keeper(dive=0).outcome is Outcome.GOAL
    assert _shot_beside_keeper(dive=+1).outcome is Outcome.SAVED
    assert _shot_beside_keeper(dive=-1).outcome is Outcome.GOAL  # the wrong side


def test_dive_commits_the_keeper() -> None:
    trial = PenaltyTrial(exact_config(), seed=5)
    events = trial.step(keeper_action=Action(dive=1))
    assert kinds(events) == ["dive"]
    assert trial.state().keeper_dive == 1
    start = trial.state().keeper
    for _ in range(100):
        trial.step(keeper_action=Action(dx=1.0, dy=1.0, dtheta=1.0, dive=-1))
    end = trial.state().keeper
    assert math.hypot(end.x - start.x, end.y - start.y) < 1e-3
    assert trial.state().keeper_dive == 1  # a second dive does nothing


def test_keeper_cannot_leave_the_box() -> None:
    trial = PenaltyTrial(exact_config(time_limit_s=20.0), seed=6)
    for action in (Action(dx=1.0), Action(dy=1.0), Action(dy=-1.0), Action(dx=-1.0)):
        for _ in range(250):  # 5 s of full speed into each wall
            trial.step(keeper_action=action)
            k = trial.state().keeper
            assert G.box_x_min <= k.x - G.robot_radius + 0.02
            assert k.x + G.robot_radius <= G.goal_line_x + 0.02
            assert abs(k.y) + G.robot_radius <= G.box_half_width + 0.02


def test_timeout_without_a_kick() -> None:
    cfg = exact_config(time_limit_s=1.0)
    trial = PenaltyTrial(cfg, seed=7)
    run(trial)
    assert trial.outcome is Outcome.TIMEOUT
    assert trial.result().duration_s == pytest.approx(1.0)
    assert trial.result().kick_time_s is None


def test_dribbled_goal_does_not_count() -> None:
    trial = PenaltyTrial(exact_config(), seed=8)
    keeper_aside(trial)
    trial.set_scene(ball=Vec2(G.goal_line_x + 0.1, 0.0))
    run(trial)
    assert trial.outcome is Outcome.MISSED
    assert trial.referee.reason == "ball in the goal without a kick"


def test_step_after_the_outcome_raises() -> None:
    trial = PenaltyTrial(exact_config(time_limit_s=0.1), seed=9)
    run(trial)
    with pytest.raises(TrialOver):
        trial.step()
