"""Same seed and inputs, same trace; and invariants over random play (hypothesis)."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from agents.registry import make_agent
from arena_core.geometry import DEFAULT_GEOMETRY as G
from arena_core.rollout import play_set, play_trial
from arena_core.trial import PenaltyTrial
from arena_core.types import Action, TrialConfig


def _trace(seed: int) -> list[tuple[object, ...]]:
    played = play_trial(make_agent("feint"), make_agent("hag"), seed=seed)
    return played.trace.rows


def test_same_seed_gives_a_bit_identical_trace() -> None:
    for agent_seed in (1, 2):
        s1, k1 = make_agent("feint"), make_agent("hag")
        s2, k2 = make_agent("feint"), make_agent("hag")
        from arena_core.types import Role

        for a, b in ((s1, s2), (k1, k2)):
            role = Role.STRIKER if a is s1 else Role.KEEPER
            a.reset(G, role, agent_seed)
            b.reset(G, role, agent_seed)
        r1 = play_trial(s1, k1, seed=11).trace
        r2 = play_trial(s2, k2, seed=11).trace
        assert r1.rows == r2.rows  # exact equality of every float
        assert r1.events == r2.events


def test_different_seeds_give_different_traces() -> None:
    assert _trace(1) != _trace(2)


def test_sets_are_reproducible() -> None:
    a = play_set(make_agent("corner"), make_agent("hag"), 4, seed=3)
    b = play_set(make_agent("corner"), make_agent("hag"), 4, seed=3)
    assert a == b


action = st.builds(
    Action,
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.booleans(),
    st.sampled_from([-1, 0, 1, 7]),
)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    striker=st.lists(action, min_size=1, max_size=8),
    keeper=st.lists(action, min_size=1, max_size=8),
)
def test_any_inputs_give_exactly_one_outcome_and_no_unnoticed_exit(
    seed: int, striker: list[Action], keeper: list[Action]
) -> None:
    trial = PenaltyTrial(TrialConfig(time_limit_s=4.0), seed=seed)
    outcomes = []
    i = 0
    while not trial.done:
        # Hold each input for 10 ticks, cycling: long enough to move and kick.
        events = trial.step(striker[(i // 10) % len(striker)], keeper[(i // 10) % len(keeper)])
        outcomes += [e for e in events if e.kind == "outcome"]
        i += 1
        s = trial.state()
        assert all(math.isfinite(v) for v in (*s.striker, *s.keeper, *s.ball, *s.ball_velocity))
        if not trial.done:
            # A ball outside the field is always judged the tick it leaves.
            assert abs(s.ball.y) <= G.field_width / 2
            assert -G.field_length / 2 <= s.ball.x <= G.goal_line_x + G.goal_depth + 0.5
    assert len(outcomes) == 1
    assert trial.outcome is not None
    assert outcomes[0].detail["outcome"] == trial.outcome.value


def test_nan_and_out_of_range_actions_never_reach_the_physics() -> None:
    bad = Action(float("nan"), float("inf"), -5.0, False, 3)
    a = PenaltyTrial(seed=4)
    b = PenaltyTrial(seed=4)
    for _ in range(50):
        a.step(bad, bad)
        # What sanitising gives: NaN and infinities -> 0, -5 -> -1, an unknown dive -> none.
        b.step(Action(0.0, 0.0, -1.0), Action(0.0, 0.0, -1.0))
    assert a.trace.rows == b.trace.rows
