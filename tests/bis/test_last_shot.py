"""No timeout while a shot has a chance (issue 21): the last-shot rule.

From ``ExecutionParams.time_limit_s - last_shot_s`` on, BIS lines up for the shot
likeliest to score and takes it. The case: a keeper who stands still on the
centre line, sensed exactly, against BIS with the open-shot case of the target
test off and no learning (so only equation 15's regions, which a centred keeper
never meets: docs/bis.md). With a 10 s limit and the rule from 4 s on, it shoots
between 4 and 10 s; without the rule the trial runs out its time.
"""

from __future__ import annotations

import math

import numpy as np

from agents.bis.shaping import ShapingParams
from agents.bis.shot import ShotModel, ShotParams
from agents.bis.striker import BisStriker, ExecutionParams
from agents.registry import make_agent
from arena_core.rollout import iter_set
from arena_core.types import Role, SensingConfig, TrialConfig

EXACT = SensingConfig(full_visibility=True)
LIMIT_S = 10.0


def play(last_shot_s: float) -> tuple[str, float | None]:
    striker = BisStriker(
        ShapingParams(learn=False, shot=ShotParams(open_shot=False)),
        ExecutionParams(time_limit_s=LIMIT_S, last_shot_s=last_shot_s),
    )
    keeper = make_agent("keeper-still", Role.KEEPER)
    cfg = TrialConfig(time_limit_s=LIMIT_S, striker_sensing=EXACT, keeper_sensing=EXACT)
    (played,) = iter_set(striker, keeper, 1, 3, cfg, keep_annotations=False)
    return played.result.outcome.value, played.result.kick_time_s


def test_bis_takes_its_best_shot_as_the_limit_nears() -> None:
    outcome, kick_t = play(last_shot_s=6.0)
    assert outcome != "timeout"
    assert kick_t is not None and LIMIT_S - 6.0 <= kick_t < LIMIT_S


def test_without_the_rule_the_same_trial_runs_out_its_time() -> None:
    assert play(last_shot_s=0.0) == ("timeout", None)


def test_the_best_shot_against_a_centred_keeper_is_a_corner() -> None:
    """best_aim over the headings inside the posts: a centred keeper, either corner."""
    z = np.array([3.0, 0.0, 0.0, 4.36, 0.0, 0.0])
    theta, p = ShotModel().best_aim(z, 0.0, 1.0)
    lim = math.atan2(0.70 - 0.0325, 1.3)
    assert 0.25 < abs(theta) <= lim + 1e-9 and p > 0.0
