"""The target test's open-shot case (issue 21, agents/bis/shot.py) on hand-worked cases.

Every case: the striker lined up behind the ball on the penalty mark (x = 3.2) for a
corner shot along theta = 0.38 rad, the keeper on its line (x' = 4.36), so the
ball meets the keeper's line dx = 1.16 m on: at y_s = tan(0.38) * 1.16 = 0.46332 m,
with sd 0.1 * 1.16 / cos^2(0.38) = 0.13451 m (heading sd 0.1 rad here, keeper sd 0).
The posts allow |y| < (0.70 - 0.0325) * 1.16 / 1.3 = 0.59562 m at that line. The
ball arrives 0.6 + (1.6 - sqrt(1.6^2 - 2 * 0.35 * 1.16 / cos 0.38)) / 0.35 =
1.46195 s after the kick command; less the dive's 0.4 s and the keeper's 0.2 s
delay, the keeper can walk t = 0.86195 s: from rest at full mobility
0.5 * 0.5 * 0.5^2 + 0.25 * (t - 0.5) = 0.15299 m. Its dive covers R = 0.12 + 0.27
+ 0.0325 = 0.4225 m. P(goal) = Phi((U - y_s) / sd) - Phi((edge - y_s) / sd).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.bis.shaping import ShapingModel, ShapingParams
from agents.bis.shot import ShotModel, ShotParams
from agents.bis.templates import load_default
from arena_core.geometry import DEFAULT_GEOMETRY as G

THETA = 0.38
PARAMS = ShotParams(p_goal=0.4, heading_sd=0.1, keeper_sd=0.0)


def lined_up(keeper_y: float, theta: float = THETA) -> np.ndarray:
    """Region coordinates: the striker at the kick spot for ``theta``, the keeper on its line."""
    mx, _ = G.penalty_mark
    d = G.robot_radius + G.ball_radius + 0.05
    return np.array(
        [mx - d * math.cos(theta), -d * math.sin(theta), theta, G.keeper_line_x, keeper_y, 0.0]
    )


def p(keeper_y: float, v: float = 0.0, mobility: float = 1.0, dive: float = 1.0) -> float:
    return float(ShotModel(PARAMS).p_goal(lined_up(keeper_y), v, mobility, dive)[0])


def test_a_centred_keeper_and_a_corner_shot() -> None:
    # A keeper believed not to move (mobility 0): its reach ends at 0.4225 m,
    # Phi(0.9905) - Phi(-0.2966) = 0.8390 - 0.3834.
    assert p(0.0, mobility=0.0) == pytest.approx(0.45657, abs=2e-4)
    # A keeper that moves as HAG does: the edge is 0.15299 m further out.
    assert p(0.0, mobility=1.0) == pytest.approx(0.03950, abs=2e-4)
    # So at p_goal = 0.4 the corner shot is a target against the first, not the second.
    model = ShotModel(PARAMS)
    assert model.p_goal(lined_up(0.0), 0.0, 0.0)[0] >= PARAMS.p_goal
    assert model.p_goal(lined_up(0.0), 0.0, 1.0)[0] < PARAMS.p_goal


def test_a_keeper_already_moving_towards_the_shot() -> None:
    # 0.2 m on the far side, believed immobile: the edge at 0.2225 m, P = 0.80064.
    assert p(-0.2, v=0.0, mobility=0.0) == pytest.approx(0.80064, abs=2e-4)
    # Walking towards the shot at 0.2 m/s: it keeps that speed for t, the edge moves
    # 0.2 * 0.86195 = 0.17239 m nearer the shot: P = 0.53187.
    assert p(-0.2, v=0.2, mobility=0.0) == pytest.approx(0.53187, abs=2e-4)
    # Walking away from it: no better than standing (it may turn back, here not modelled).
    assert p(-0.2, v=-0.2, mobility=0.0) == pytest.approx(0.80064, abs=2e-4)


def test_a_keeper_at_the_edge_of_its_reach() -> None:
    # The keeper 0.4225 m from the crossing: half the shots pass beyond its reach,
    # Phi(0.9905) - Phi(0) = 0.33734.
    edge = 0.46332 - 0.4225
    assert p(edge, mobility=0.0) == pytest.approx(0.33734, abs=3e-4)
    # If it is believed not to dive, only its body and the ball's radius (0.1525 m)
    # cover the line: P = Phi(0.9905) - Phi(-2.0088) = 0.81498.
    assert p(edge, mobility=0.0, dive=0.0) == pytest.approx(0.81498, abs=3e-4)


def test_a_striker_not_lined_up_has_no_shot() -> None:
    z = lined_up(-0.3)
    z[0] -= 0.1  # 10 cm behind the kick spot
    assert ShotModel(PARAMS).p_goal(z, 0.0, 0.0)[0] == 0.0


def test_best_aim_picks_the_open_corner() -> None:
    theta, prob = ShotModel(PARAMS).best_aim(lined_up(-0.25), 0.0, 1.0)
    assert theta > 0.2 and prob > 0.5  # the keeper is on the right (-y): shoot left


def test_the_one_target_test_uses_the_open_shot_and_the_learned_mobility() -> None:
    """``locate`` (eq. 4, Algorithm 1, eq. 14, the kick) holds the open-shot case."""
    model = ShapingModel(load_default(), ShapingParams(shot=PARAMS))
    z = lined_up(0.0)
    assert model.mobility == 1.0
    assert model.locate(z) == (model.locate(z)[0], False)  # a centred keeper, as HAG moves
    model.mobility = 0.0  # follows no feint ...
    assert not model.locate(z)[1]  # ... but moved as HAG does during past shots
    model.reaction = 0.0
    region, ok = model.locate(z)
    assert ok and model.is_target[region]
    # Algorithm 1's batched test agrees with the one-state test.
    many = model._locate_many(np.stack([z, lined_up(0.0, 0.0)]))
    assert model.is_target[many[0]] and not model.is_target[many[1]]


def test_mobility_is_learned_from_eq13_responses() -> None:
    """mobility = (P + sum e o) / (P + sum e^2): the keeper's lateral change o on the one
    the templates expect, e, least squares with a prior P at gain 1."""
    model = ShapingModel(load_default())
    tau = int(np.flatnonzero(model._template_lateral != 0.0)[0])
    prior = model._follow_xx
    span = max(float(model.dt[tau]), 1.0)  # one segment, never merged
    e = float(model._template_lateral[tau]) * span / model.params.n_bar
    # A keeper that does not move: o = 0, so the gain falls below 1.
    model.update_responses(tau, [np.zeros(3), np.zeros(3)], [0.0, span])
    assert model.mobility == pytest.approx(prior / (prior + e * e))
    # Then one segment of twice the expected change: 0 and 2 average to gain 1.
    moved = np.array([0.0, 2.0 * e, 0.0])
    model.update_responses(tau, [np.zeros(3), moved], [span, 2 * span])
    assert model.mobility == pytest.approx(1.0)
    off = ShapingModel(load_default(), ShapingParams(learn=False))
    off.update_responses(tau, [np.zeros(3), np.zeros(3)], [0.0, span])
    assert off.mobility == 1.0


def test_reaction_is_the_mean_gain_of_past_shots() -> None:
    model = ShapingModel(load_default())
    model.update_reaction(0.0)
    model.update_reaction(0.5)
    assert model.reaction == pytest.approx((2.0 + 0.5) / 4.0)  # two prior shots at gain 1
    assert model.reach_gain == max(model.mobility, model.reaction)


def test_dive_belief_counts_dives_at_shots_in_reach() -> None:
    model = ShapingModel(load_default())
    assert model.dive_belief == 1.0
    model.update_dive(False)
    model.update_dive(False)
    assert model.dive_belief == pytest.approx(2.0 / 4.0)  # two prior dives of four shots
