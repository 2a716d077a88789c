from __future__ import annotations

import dataclasses

import pytest

from agents.base import Agent
from agents.goalkeeper_heuristic import HeuristicGoalkeeper
from agents.goalkeeper_operator import MACHINE, Habits, Operator
from agents.goalkeeper_strategic import StrategicGoalkeeper
from agents.registry import make_agent
from agents.striker_skills import aim_at, line_up, ready_to_kick
from agents.strikers_baseline import CornerStriker, FeintStriker
from arena_core.geometry import DEFAULT_GEOMETRY
from arena_core.rollout import iter_set, play_trial
from arena_core.types import Action, Observation, Role
from tournament.sets import config_for

SEEDS = range(100, 106)


class WideCornerStriker(CornerStriker):
    """A habitual striker: a random corner each trial, always 3 cm inside the post, no feint."""

    def act(self, obs: Observation) -> Action:
        g = self.geometry
        aim = aim_at(obs, (g.goal_line_x + 0.2, self.side * (g.half_goal - 0.03)))
        if ready_to_kick(obs, aim, g):
            return Action(kick=True)
        return line_up(obs, aim, g)


def outcomes(striker: Agent, keeper: Agent, trials: int, seed: int) -> list[str]:
    cfg = config_for(striker, keeper)
    return [
        p.result.outcome.value
        for p in iter_set(striker, keeper, trials, seed, cfg, keep_annotations=False)
    ]


def test_registered_with_full_visibility_and_variants() -> None:
    k = make_agent("strategic", Role.KEEPER)
    assert isinstance(k, StrategicGoalkeeper) and k.learning
    assert StrategicGoalkeeper.roles == (Role.KEEPER,)
    assert config_for(CornerStriker(), k).keeper_sensing.full_visibility
    assert not config_for(CornerStriker(), k).striker_sensing.full_visibility
    assert not config_for(CornerStriker(), HeuristicGoalkeeper()).keeper_sensing.full_visibility
    fixed = make_agent("strategic:no-learning", Role.KEEPER)
    assert isinstance(fixed, StrategicGoalkeeper) and not fixed.learning
    with pytest.raises(ValueError, match="unknown variant"):
        make_agent("strategic:psychic", Role.KEEPER)
    with pytest.raises(ValueError, match="cannot play striker"):
        make_agent("strategic", Role.STRIKER)


def test_harder_than_hag_against_the_feint_striker_yet_beatable() -> None:
    # 4 sets of 25 trials (the paper's set length) on fixed seeds, the same for both keepers.
    seeds = range(100, 104)
    hag = sum(outcomes(FeintStriker(), HeuristicGoalkeeper(), 25, s).count("goal") for s in seeds)
    strat = sum(outcomes(FeintStriker(), StrategicGoalkeeper(), 25, s).count("goal") for s in seeds)
    print(f"feint's goals: vs HAG {hag}/100, vs strategic {strat}/100")
    assert strat <= 0.75 * hag, (hag, strat)
    # A human can be deceived: the feint still scores against him.
    assert strat >= 5, (hag, strat)


def test_human_limits_make_it_beatable() -> None:
    # The same keeper with none of a person's limits hardly concedes to the feint.
    seeds = range(100, 104)
    human = sum(outcomes(FeintStriker(), StrategicGoalkeeper(), 25, s).count("goal") for s in seeds)
    machine = sum(
        outcomes(FeintStriker(), StrategicGoalkeeper(operator=MACHINE), 25, s).count("goal")
        for s in seeds
    )
    print(f"feint's goals: vs human operator {human}/100, vs machine operator {machine}/100")
    assert machine < human


def test_adapts_to_the_feint_striker_over_a_set() -> None:
    # The operator starts out believing the side the striker shows (prior 6:1), so
    # the feint fools him early in a set; he learns that this striker's first side
    # is a feint and stops biting. Without learning he keeps biting.
    first, late, late_fixed = [], [], []
    for s in range(8):
        o = outcomes(FeintStriker(), StrategicGoalkeeper(), 12, 700 + s)
        fixed = outcomes(FeintStriker(), StrategicGoalkeeper(learning=False), 12, 700 + s)
        first += o[:4]
        late += o[6:]
        late_fixed += fixed[6:]
    rate = lambda xs: sum(x == "goal" for x in xs) / len(xs)  # noqa: E731
    print(
        f"conceded to feint: trials 1-4 {rate(first):.2f}, trials 7-12 {rate(late):.2f}, "
        f"trials 7-12 without learning {rate(late_fixed):.2f}"
    )
    assert rate(late) <= rate(first) - 0.1
    assert rate(late) < rate(late_fixed) - 0.1


def test_operator_limits_are_validated() -> None:
    Operator().validate()
    MACHINE.validate()
    for bad in (
        {"reaction_min_s": -0.1},
        {"reaction_min_s": 0.4, "reaction_max_s": 0.3},
        {"dead_zone": 1.0},
        {"trust": 1.5},
        {"stick_noise": float("nan")},
        {"prior_feint": 0.0},
    ):
        with pytest.raises(ValueError, match="Operator"):
            StrategicGoalkeeper(operator=Operator(**bad))  # type: ignore[arg-type]


def test_learns_feint_habits_and_reset_forgets() -> None:
    k = StrategicGoalkeeper()
    outcomes(FeintStriker(), k, 6, 7)
    h = k.habits
    # The feint striker shoots from its second side: episode 1 is abandoned, episode 2 real.
    assert h.left[0] >= 4 and h.shot_from[1] >= 4
    # From the credulous prior 6/7: 6 feints give p_1 = 6 / 13, 6 shots p_2 = 12 / 13.
    assert h.p_real(1) < 0.5 < 0.9 < h.p_real(2)
    assert len(h.feint_holds[0]) == h.left[0] and h.widths
    k.reset(DEFAULT_GEOMETRY, Role.KEEPER, 1)
    assert k.habits == StrategicGoalkeeper().habits and k.habits.left == [0, 0, 0]
    # After reset it plays a trial exactly as a fresh keeper does on the same seeds.
    fresh = StrategicGoalkeeper()
    fresh.reset(DEFAULT_GEOMETRY, Role.KEEPER, 1)
    traces = []
    for keeper in (k, fresh):
        striker = FeintStriker()
        striker.reset(DEFAULT_GEOMETRY, Role.STRIKER, 3)
        traces.append(play_trial(striker, keeper, 11, 0, config_for(striker, keeper)).trace.rows)
    assert traces[0] == traces[1]


def test_belief_from_counts_and_feint_timing_hand_checked() -> None:
    h = Habits()
    assert h.p_real(1) == 0.5  # Beta(1, 1) prior: no commitment before any evidence
    h.left[0] = 2
    h.feint_holds[0] = [1.0, 2.0]
    # p = (0 + 1) / (0 + 2 + 2) = 0.25
    assert h.p_real(1) == pytest.approx(0.25)
    # held 1.5 s: one of two feints lasted longer, S = (1 + 1) / (2 + 2) = 0.5,
    # p' = 0.25 / (0.25 + 0.75 * 0.5) = 0.4
    assert h.p_real_after(1, 1.5) == pytest.approx(0.4)
    # held 3 s, longer than every feint: S = 1/4, p' = 0.25 / (0.25 + 0.1875) = 0.5714...
    assert h.p_real_after(1, 3.0) == pytest.approx(0.25 / 0.4375)
    # width: one pseudo-shot at the prior 0.43 plus shots at 0.5 and 0.6 -> 1.53 / 3 = 0.51
    h.widths = [0.5, 0.6]
    assert h.width() == pytest.approx(0.51)
    # the operator's credulous prior 6:1, no evidence: p = 6 / (6 + 1) = 0.857...;
    # after 3 feints and no shot: p = 6 / (6 + 3 + 1) = 0.6
    op = StrategicGoalkeeper().habits
    assert op.p_real(2) == pytest.approx(6 / 7)
    op.left[1] = 3
    assert op.p_real(2) == pytest.approx(0.6)


def test_stays_central_until_it_has_a_reason() -> None:
    # A striker standing still behind the ball, facing the goal centre: no side
    # is read, so the keeper holds the centre of its line.
    class Still(Agent):
        roles = (Role.STRIKER,)

    k = StrategicGoalkeeper()
    s = Still()
    k.reset(DEFAULT_GEOMETRY, Role.KEEPER, 0)
    s.reset(DEFAULT_GEOMETRY, Role.STRIKER, 0)
    cfg = config_for(s, k)
    played = play_trial(s, k, 5, 0, dataclasses.replace(cfg, time_limit_s=3.0))
    ys = played.trace.column("keeper_y")
    assert max(abs(float(y)) for y in ys if y is not None) < 0.02
    notes = [n for _, role, n in played.trace.annotations if role == "keeper"]
    assert notes and all(n["read_side"] == 0 for n in notes)
