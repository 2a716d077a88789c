"""Human-model strikers: per-subject parameters, pad-like inputs, registry."""

from __future__ import annotations

import numpy as np
import pytest

from agents.bis.tactics import PSI, boundaries
from agents.human_model import STYLES, HumanModelStriker, Subject
from agents.registry import make_agent, names
from arena_core.rollout import iter_set


def test_subjects_are_deterministic_and_differ() -> None:
    assert Subject.of(3) == Subject.of(3)
    subjects = [Subject.of(n) for n in range(30)]
    assert len({s.skill for s in subjects}) == 30
    assert {s.style for s in subjects} == set(STYLES)
    for s in subjects:
        assert 0.0 <= s.skill <= 1.0 and s.reaction_s > 0 and s.push > PSI


def test_registry() -> None:
    assert "human-model" in names()
    agent = make_agent("human-model:4")
    assert isinstance(agent, HumanModelStriker) and agent.subject.index == 4
    with pytest.raises(ValueError, match="subject number"):
        make_agent("human-model:abc")
    with pytest.raises(ValueError, match=">= 0"):
        make_agent("human-model:-1")


def test_plain_name_draws_a_subject_per_set() -> None:
    agent = make_agent("human-model")
    assert isinstance(agent, HumanModelStriker)
    seen = set()
    for seed in range(6):
        next(iter_set(agent, make_agent("hag"), 1, seed))
        seen.add(agent.subject.index)
    assert len(seen) > 1


def test_inputs_look_like_a_pad() -> None:
    p = next(iter_set(make_agent("human-model:0"), make_agent("hag"), 1, 3))
    cols = ("striker_action_dx", "striker_action_dy", "striker_action_dtheta")
    a = np.array([p.trace.column(c) for c in cols], dtype=float).T
    # Crossing psi on and off gives several tactics, each lasting many ticks on average.
    cuts = boundaries(a)
    assert len(cuts) > 3
    assert len(a) / (len(cuts) - 1) > 5
    assert np.max(np.abs(a)) > PSI
    # Piecewise near-constant: most tick-to-tick changes are stick noise, well below psi.
    steps = np.abs(np.diff(a, axis=0))
    assert np.median(steps) < 0.1


def test_same_seed_same_trial() -> None:
    def rows() -> list[object]:
        return next(iter_set(make_agent("human-model:7"), make_agent("hag"), 1, 9)).trace.rows

    assert rows() == rows()


def test_skill_is_spread_over_the_population() -> None:
    # Stratified: the k-th least skilled subject's skill lies in [k/30, (k+1)/30].
    skills = sorted(Subject.of(n).skill for n in range(30))
    for k, s in enumerate(skills):
        assert k / 30 <= s <= (k + 1) / 30
    # Skill shows in the parameters: the best react faster and aim deeper in the corner.
    best = max(range(30), key=lambda n: Subject.of(n).skill)
    worst = min(range(30), key=lambda n: Subject.of(n).skill)
    assert Subject.of(best).reaction_s < Subject.of(worst).reaction_s
    assert Subject.of(best).aim_noise < Subject.of(worst).aim_noise
