"""Human-model keepers: per-subject parameters, a person's lag before the dive, registry."""

from __future__ import annotations

import pytest

from agents.human_model_keeper import HumanModelKeeper, KeeperSubject
from agents.registry import make_agent, names
from arena_core.rollout import iter_set
from arena_core.types import Role


def test_subjects_are_deterministic_and_spread() -> None:
    assert KeeperSubject.of(5) == KeeperSubject.of(5)
    subjects = [KeeperSubject.of(n) for n in range(30)]
    assert len({s.skill for s in subjects}) == 30
    best = max(subjects, key=lambda s: s.skill)
    worst = min(subjects, key=lambda s: s.skill)
    assert best.reaction_s < worst.reaction_s and best.follow > worst.follow
    assert all(0.15 <= s.reaction_s <= 0.3 for s in subjects)


def test_registry() -> None:
    assert "human-keeper" in names()
    agent = make_agent("human-keeper:4")
    assert isinstance(agent, HumanModelKeeper) and agent.subject.index == 4
    with pytest.raises(ValueError, match="subject number"):
        make_agent("human-keeper:x")
    with pytest.raises(ValueError, match=">= 0"):
        make_agent("human-keeper:-2")
    with pytest.raises(ValueError, match="cannot play striker"):
        make_agent("human-keeper:1", role=Role.STRIKER)


def _set(subject: int, seed: int) -> list[tuple[str, list[int], list[float], float | None]]:
    out = []
    for p in iter_set(make_agent("feint"), make_agent(f"human-keeper:{subject}"), 6, seed):
        out.append(
            (
                p.result.outcome.value,
                [int(v or 0) for v in p.trace.column("keeper_action_dive")],
                [float(v or 0.0) for v in p.trace.column("t")],
                p.result.kick_time_s,
            )
        )
    return out


def test_same_seed_same_trials() -> None:
    assert _set(3, 11) == _set(3, 11)


def test_dives_once_and_never_before_a_reaction_after_the_kick() -> None:
    """A person sees the kick a reaction time late, then takes dive_delay_s to press."""
    subject = 2
    s = KeeperSubject.of(subject)
    dived = 0
    for _, dives, ts, kick in _set(subject, 0) + _set(subject, 1):
        at = [t for d, t in zip(dives, ts, strict=True) if d]
        assert len(at) <= 1  # one press
        if at and kick is not None and at[0] > kick:
            dived += 1
            assert at[0] - kick >= s.reaction_s + s.dive_delay_s - 0.021
    assert dived > 0
